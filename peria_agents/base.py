"""The one interface every agent implements; the harness is the only caller.

An agent is reset with the episode's prompt and first observation, then asked for one env action
per step.  Planners may also expose their plan (sub-instruction and/or subgoal image) through
``plan``, so the harness can score language and vision planning separately from acting.

``spec`` declares what the agent needs and the harness builds the env from it (views, image
size, depth).  Information an agent may see is an allow-list (``AGENT_INFO_KEYS``): privileged
annotations reach an agent only if it declares ``privileged=True`` (the oracle), and the harness
enforces this.  When the harness runs with an oracle planner (``--planner oracle-language``,
``oracle-image``, ``oracle-both``) it hands the ground-truth next sub-instruction and/or subgoal
keyframe to the agent as ``info["plan"]`` (a :class:`Plan`), so that acting errors can be told
apart from planning errors.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: ``info`` keys every agent receives: the prompt (``instruction`` text and, at reset, ``prompt``:
#: the ``MultimodalPrompt`` with its image assets), its own past keyframes, and proprioceptive
#: outcome of the last primitive (grasped / ik_failed / sim_steps).  Everything else the env puts in
#: ``info`` (``annotations``, but also ``success`` and ``progress``, which are evaluation signals) is
#: withheld from non-privileged agents.  ``domain`` (``"blocks_bowls"``, ``"letters"`` or ``"vima"``)
#: is added by the harness, so that a learned agent can pick its per-domain checkpoints, as a LIBERO
#: policy knows its suite.  ``plan`` is added by the harness in oracle-planner mode.
AGENT_INFO_KEYS: tuple[str, ...] = ("instruction", "prompt", "keyframes", "primitive", "elapsed_steps", "domain")


@dataclass(frozen=True)
class AgentSpec:
    """What an agent needs from the env; the harness creates the env accordingly.

    ``views``: cameras rendered into ``obs`` (``"top"``, ``"front"``); ``image_size``: (width,
    height) of every camera; ``depth``: add ``<view>_depth`` (metres); ``segmentation``: add
    ``<view>_segmentation`` (the simulator's per-actor ids: ground-truth masks, so results record
    it); ``privileged``: the agent reads ``info["annotations"]`` (only oracles may declare this).
    """

    views: tuple[str, ...] = ("top",)
    image_size: tuple[int, int] = (128, 96)
    depth: bool = False
    privileged: bool = False
    segmentation: bool = False

    @property
    def obs_mode(self) -> str:
        """The env ``obs_mode`` that gives these observations."""
        if self.depth and self.segmentation:
            return "rgb+depth+segmentation"
        return "rgbd" if self.depth else ("rgb+segmentation" if self.segmentation else "rgb")

    def obs_keys(self) -> tuple[str, ...]:
        """The observation keys the agent receives."""
        kinds = ("rgb",) + (("depth",) if self.depth else ()) + (("segmentation",) if self.segmentation else ())
        return tuple(f"{v}_{k}" for v in self.views for k in kinds)

    def env_kwargs(self) -> dict[str, Any]:
        """The env keyword arguments that honour this spec."""
        return {"views": tuple(self.views), "image_size": tuple(self.image_size), "obs_mode": self.obs_mode}


@dataclass
class Plan:
    """A high-level plan for the next step: what to do (language) and/or what it should look like.

    ``subgoal_image`` is a top-down RGB image (HxWx3 uint8, the size of the agent's ``top_rgb``)
    of the state after the next sub-task.  ``extras`` carries free-form data (e.g. ``source``).
    """

    subinstruction: str | None = None
    subgoal_image: np.ndarray | None = None
    extras: dict[str, Any] = field(default_factory=dict)


#: What an agent plans in (``Agent.plans_in``), as ``peria-bench list agents`` shows it.
PLANS_IN: tuple[str, ...] = ("nothing", "language", "image", "both", "skills")


class Agent(ABC):
    """Base class of all agents (see the module docstring for the contract).

    Class attributes the registry reads without building the agent: ``name``, ``spec``,
    ``plans_in`` (one of :data:`PLANS_IN`) and ``default_checkpoint`` (a checkpoint name, see
    :mod:`peria_agents.checkpoints`, or ``None`` for agents without weights).
    """

    name: str = "agent"
    spec: AgentSpec = AgentSpec()
    plans_in: str = "nothing"
    default_checkpoint: str | None = None

    def reset(self, instruction: str, obs: dict[str, np.ndarray], info: dict[str, Any]) -> None:  # noqa: B027
        """Start an episode with its prompt and first observation."""

    def plan(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> Plan | None:
        """Optional: the agent's plan for the next step, scored against the ground truth.

        The harness calls it once per step, right before ``act`` with the same arguments; an
        agent that plans inside ``act`` can return a cached plan here.
        """
        return None

    @abstractmethod
    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        """The next env action (a ``Box(6)`` pick-place primitive)."""

    def close(self) -> None:  # noqa: B027
        """Release resources (models, servers) at the end of a run."""


def exposes_plans(agent: Agent) -> bool:
    """Whether the agent overrides ``plan`` (so its plans are scored).

    A stand-in for an agent running in another process (the harness's ``AgentProcess``) says so
    with its ``plans_exposed`` attribute, as the agent process reported it.
    """
    declared = getattr(agent, "plans_exposed", None)
    if isinstance(declared, bool):
        return declared
    return type(agent).plan is not Agent.plan
