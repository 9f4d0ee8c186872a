"""CLIPort behind the harness's Agent interface (``peria-bench run --agent cliport``).

The variant decides what the agent is conditioned on: ``e2e`` (the end-to-end baseline) uses the
episode's general instruction at every step and needs no planner; ``language`` / ``goal`` /
``both`` are low-level actors that read ``info["plan"]`` (the sub-instruction and/or the subgoal
image), given by a planner agent or by the harness's ``--planner oracle-language|oracle-image|
oracle-both``.  Like CLIPort in LoHoRavens, the agent never decides to stop: episodes end on
success or at the step limit (oracle termination).  The network and the policy are the shared
actor of :mod:`peria_agents.components.actor`.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from peria_agents import checkpoints
from peria_agents.base import Agent, AgentSpec

PLANNER_FOR = {"language": "oracle-language", "goal": "oracle-image", "both": "oracle-both"}


def committed_checkpoints() -> list[str]:
    """Names of the committed CLIPort checkpoints, without the ``cliport/`` prefix: ``<variant>``
    (Blocks&Bowls) and ``<suite>/<variant>``."""
    return sorted(name.removeprefix("cliport/") for name in checkpoints.available("cliport"))


class CLIPortAgent(Agent):
    """The CLIPort baseline and the family of actors fed by a planner.

    ``checkpoint``: a checkpoint folder, or a checkpoint name: ``cliport/<variant>`` (the
    Blocks&Bowls actors: ``e2e``, ``language``, ``goal``, ``both``) or ``cliport/letters/<variant>``
    / ``cliport/vima/<variant>`` (one actor per domain, as in the paper); the ``cliport/`` prefix
    may be left out.  Default ``cliport/e2e``.
    """

    name = "cliport"
    plans_in = "nothing"
    default_checkpoint = "cliport/e2e"

    def __init__(self, checkpoint: str | os.PathLike | None = None, variant: str | None = None,
                 clip_weights: str | None = None, threads: int = 1):
        import torch

        from peria_agents.components.actor.policy import ActorPolicy

        ck = checkpoint if checkpoint is not None else (variant or "e2e")
        path = checkpoints.resolve(ck, prefix="cliport")
        torch.set_num_threads(max(1, int(threads)))
        self.policy = ActorPolicy(path, clip_weights=clip_weights)
        self.cfg = self.policy.cfg
        if variant is not None and variant != self.cfg.variant:
            raise ValueError(f"checkpoint {path} is a {self.cfg.variant!r} CLIPort, not {variant!r}")
        self.checkpoint = str(path)
        self.spec: AgentSpec = self.policy.spec
        self.instruction = ""
        self.fallbacks = 0  # steps whose plan lacked the condition (counted, see _condition)

    @property
    def model(self):
        return self.policy.model

    @property
    def last(self) -> dict[str, Any]:
        return self.policy.last

    def reset(self, instruction: str, obs: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        self.instruction = instruction

    def _condition(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> tuple[str | None, np.ndarray | None]:
        v = self.cfg.variant
        if v == "e2e":
            return self.instruction, None
        plan = info.get("plan")
        need_text, need_goal = self.cfg.uses_text, self.cfg.uses_goal
        if plan is None:
            raise RuntimeError(
                f"the {v!r} CLIPort is a low-level actor: it needs info['plan'] with "
                f"{'a sub-instruction' if need_text else ''}{' and ' if need_text and need_goal else ''}"
                f"{'a subgoal image' if need_goal else ''}; run it under a planner (e.g. --planner {PLANNER_FOR[v]})"
            )
        text = getattr(plan, "subinstruction", None)
        goal = getattr(plan, "subgoal_image", None)
        # a planner with nothing to say (the oracle finds no next step from a state the actor
        # broke) gets an empty condition: an empty sentence, a subgoal equal to the observation
        self.fallbacks += int((need_text and not text) or (need_goal and goal is None))
        if need_goal and goal is None:
            goal = obs["top_rgb"]
        return (text or "" if need_text else None), (goal if need_goal else None)

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        text, goal = self._condition(obs, info)
        return self.policy.act(obs, text, goal)
