"""Planners on top of the shared actor: every planning method proposes a :class:`Plan` per step and
hands it to the same CLIPort-style actor (paper App. C/E), so that a ranking measures planning.

A method subclasses :class:`PlannerAgent` and writes two things: ``load_planner(folder)`` (its
trained model, from a checkpoint folder) and ``propose(planner, obs, info)`` (the plan for the next
primitive: a sub-instruction, a subgoal image, or both).  The base class does the rest, the same way
for every method:

* **checkpoints per domain**: without ``checkpoint=``, the planner of the episode's domain
  (``info["domain"]``, given by the harness) is loaded by name, ``<name>/<domain>``, and cached;
* **the actor** that fits what the method plans in (``language`` -> the language actor, ``image``
  -> the goal actor, ``both`` -> the both actor), the committed ``cliport/[<domain>/]<variant>``
  of the same domain unless ``actor=`` names another;
* **closed loop**: one plan per primitive, from the current keyframe; ``plan()`` and ``act()`` of
  the same step share it, so the harness scores exactly the plan that was acted on;
* subgoal images are resized to the observation's size (``Plan.subgoal_image`` is the size of the
  agent's ``top_rgb``).

Like the CLIPort actors, a planner never stops an episode itself: a plan with nothing left to do
(``subinstruction == ""``) makes the actor act on an empty condition until success or the step limit.
"""

from __future__ import annotations

import os
from abc import abstractmethod
from typing import Any

import numpy as np

from peria_agents import checkpoints
from peria_agents.base import Agent, AgentSpec, Plan

#: The actor variant that executes each kind of plan.
ACTOR_FOR: dict[str, str] = {"language": "language", "image": "goal", "both": "both"}
DEFAULT_DOMAIN = "blocks_bowls"


#: (domain, variant) -> the committed actor a planner gets when that is not ``cliport/[<domain>/]<variant>``:
#: on Blocks&Bowls the language actor whose heads read their own phrases and whose encoder was taught
#: to name objects (docs/cliport.md, "object heads": 83.3 % with oracle steps, against 69.2 % for
#: ``cliport/language_roles`` and 17.5 % for ``cliport/language``); on Letters the phrase-roles one
#: (14.4 % with oracle steps, against 2.2 % for ``cliport/letters/language``)
DEFAULT_ACTORS: dict[tuple[str, str], str] = {("blocks_bowls", "language"): "cliport/language_objects",
                                              ("letters", "language"): "cliport/letters/language_roles"}


def actor_checkpoint(domain: str, variant: str) -> str:
    """The committed actor of a domain: :data:`DEFAULT_ACTORS`, else ``cliport/<variant>`` for
    Blocks&Bowls and ``cliport/<domain>/<variant>`` for the others."""
    if (domain, variant) in DEFAULT_ACTORS:
        return DEFAULT_ACTORS[(domain, variant)]
    return f"cliport/{variant}" if domain == DEFAULT_DOMAIN else f"cliport/{domain}/{variant}"


def resize_image(img: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """An HxWx3 image (uint8, or float in [0, 1]) as uint8 at ``size`` = (W, H), bilinear."""
    import cv2

    a = np.asarray(img)
    if a.dtype != np.uint8:
        a = np.clip(np.rint(a.astype(np.float32) * 255.0), 0, 255).astype(np.uint8)
    if (a.shape[1], a.shape[0]) == tuple(size):
        return a
    interp = cv2.INTER_LINEAR if a.shape[1] < size[0] else cv2.INTER_AREA
    return cv2.resize(a, tuple(int(s) for s in size), interpolation=interp)


class PlannerAgent(Agent):
    """A planning method: ``propose`` plans, the shared actor acts (see the module docstring).

    ``checkpoint``: the planner's checkpoint (folder or name); default ``<name>/<domain>`` for the
    episode's domain.  ``actor``: the actor's checkpoint (folder or ``cliport/...`` name); default
    the committed actor of the domain for :attr:`plans_in`.  ``threads``: torch CPU threads.
    """

    plans_in = "language"
    #: the actor's view of the env: the top keyframe at 128x96 with depth (all committed actors)
    spec = AgentSpec(views=("top",), image_size=(128, 96), depth=True)

    def __init__(self, checkpoint: str | os.PathLike | None = None, actor: str | os.PathLike | None = None,
                 threads: int = 1, device: str = "cpu"):
        import torch

        torch.set_num_threads(max(1, int(threads)))
        self.checkpoint_arg, self.actor_arg, self.device = checkpoint, actor, device
        self._planners: dict[str, Any] = {}
        self._actors: dict[str, Any] = {}
        self.domain = DEFAULT_DOMAIN
        self.instruction = ""
        self.prompt: Any = None  # the episode's MultimodalPrompt (info["prompt"] at reset; None if not given)
        self.history: list[str] = []  # the sub-instructions planned so far this episode
        self._step = 0
        self._cached: tuple[int, Plan] | None = None

    # ------------------------------------------------------------------ what a method writes
    @abstractmethod
    def load_planner(self, folder: str) -> Any:
        """The method's planner, built from a checkpoint folder."""

    @abstractmethod
    def propose(self, planner: Any, obs: dict[str, np.ndarray], info: dict[str, Any]) -> Plan:
        """The plan for the next primitive, from the current observation (and ``self.history``)."""

    # ------------------------------------------------------------------ shared machinery
    def planner_checkpoint(self, domain: str) -> str:
        """The folder of this domain's planner checkpoint."""
        name = self.checkpoint_arg if self.checkpoint_arg is not None else f"{self.name}/{domain}"
        return str(checkpoints.resolve(name))

    @property
    def planner(self) -> Any:
        if self.domain not in self._planners:
            self._planners[self.domain] = self.load_planner(self.planner_checkpoint(self.domain))
        return self._planners[self.domain]

    @property
    def actor(self):
        """The shared actor (:class:`~peria_agents.components.actor.policy.ActorPolicy`) for the domain."""
        if self.domain not in self._actors:
            from peria_agents.components.actor.policy import ActorPolicy

            name = self.actor_arg or actor_checkpoint(self.domain, ACTOR_FOR[self.plans_in])
            self._actors[self.domain] = ActorPolicy(checkpoints.resolve(name, prefix="cliport"))
        return self._actors[self.domain]

    def reset(self, instruction: str, obs: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        self.domain = str(info.get("domain") or DEFAULT_DOMAIN)
        self.instruction = instruction
        self.prompt = info.get("prompt")
        self.history = []
        self._step = 0
        self._cached = None

    def plan(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> Plan:
        if self._cached is None or self._cached[0] != self._step:
            plan = self.propose(self.planner, obs, info)
            if plan.subgoal_image is not None:
                h, w = obs["top_rgb"].shape[:2]
                plan.subgoal_image = resize_image(plan.subgoal_image, (w, h))
            self._cached = (self._step, plan)
        return self._cached[1]

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        plan = self.plan(obs, info)
        self._step += 1
        if plan.subinstruction:
            self.history.append(plan.subinstruction)
        policy = self.actor
        text = (plan.subinstruction or "") if policy.cfg.uses_text else None
        goal = None
        if policy.cfg.uses_goal:
            goal = plan.subgoal_image if plan.subgoal_image is not None else obs["top_rgb"]
        return policy.act(obs, text, goal)
