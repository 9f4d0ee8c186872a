"""CLIPort behind the harness's Agent interface (``peria-bench run --agent cliport``).

The variant decides what the agent is conditioned on: ``e2e`` (the end-to-end baseline) uses the
episode's general instruction at every step and needs no planner; ``language`` / ``goal`` /
``both`` are low-level actors that read ``info["plan"]`` (the sub-instruction and/or the subgoal
image), given by a planner agent or by the harness's ``--planner oracle-language|oracle-image|
oracle-both``.  Like CLIPort in LoHoRavens, the agent never decides to stop: episodes end on
success or at the step limit (oracle termination).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from peria_agents.base import Agent, AgentSpec

#: Committed checkpoints (``checkpoints/cliport/<variant>``), used when no checkpoint is given.
CHECKPOINT_ROOT = Path(__file__).resolve().parents[2] / "checkpoints" / "cliport"
PLANNER_FOR = {"language": "oracle-language", "goal": "oracle-image", "both": "oracle-both"}


def committed_checkpoints() -> list[str]:
    """Names of the committed checkpoints: ``<variant>`` (Blocks&Bowls) and ``<suite>/<variant>``."""
    return sorted(str(p.parent.relative_to(CHECKPOINT_ROOT)) for p in CHECKPOINT_ROOT.rglob("model.safetensors"))


def resolve_checkpoint(ck: str | os.PathLike) -> Path:
    """A checkpoint folder, or the committed checkpoint of that name (``e2e``, ``vima/goal``, ...)."""
    path = Path(ck)
    committed = committed_checkpoints()
    if str(ck) in committed and not (path / "config.json").exists():
        return CHECKPOINT_ROOT / str(ck)
    if path.exists():
        return path
    raise FileNotFoundError(f"no CLIPort checkpoint at {path}; committed ones: {', '.join(committed)}; "
                            "train one with python -m baselines.cliport.train")


class CLIPortAgent(Agent):
    """Pick = argmax of the attention map, place = argmax of the transport volume, per step.

    ``checkpoint``: a checkpoint folder, or the name of a committed one: a variant (``e2e``,
    ``language``, ``goal``, ``both``: the Blocks&Bowls actors) or ``letters/<variant>`` /
    ``vima/<variant>`` (one actor per domain, as in the paper); default ``e2e``.
    """

    name = "cliport"

    def __init__(self, checkpoint: str | os.PathLike | None = None, variant: str | None = None,
                 clip_weights: str | None = None, threads: int = 1):
        from baselines.cliport.model import CLIPort
        from baselines.common.camera import TopCamera

        ck = checkpoint if checkpoint is not None else (variant or "e2e")
        path = resolve_checkpoint(ck)
        torch.set_num_threads(max(1, int(threads)))
        self.model = CLIPort.load(path, clip_weights=clip_weights)
        self.cfg = self.model.cfg
        if variant is not None and variant != self.cfg.variant:
            raise ValueError(f"checkpoint {path} is a {self.cfg.variant!r} CLIPort, not {variant!r}")
        self.checkpoint = str(path)
        self.spec = AgentSpec(views=("top",), image_size=tuple(self.cfg.obs_size), depth=self.cfg.depth)
        self.cam = TopCamera(*self.cfg.image_size)
        self.instruction = ""
        self.last: dict[str, Any] = {}
        self.fallbacks = 0  # steps whose plan lacked the condition (counted, see _condition)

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
        from baselines.cliport.data import decode_action, height_from_depth, pool_rgb

        text, goal = self._condition(obs, info)
        pool = self.cfg.pool
        rgb = pool_rgb(torch.from_numpy(np.ascontiguousarray(obs["top_rgb"])).permute(2, 0, 1)[None], pool)
        height = None
        if self.cfg.depth:
            if "top_depth" not in obs:
                raise RuntimeError("this CLIPort needs top_depth (its spec asks the harness for depth)")
            depth = torch.from_numpy(np.ascontiguousarray(obs["top_depth"], dtype=np.float32)).reshape(1, 1, *obs["top_depth"].shape[:2])
            height = height_from_depth(depth, self.cam.camera_height, pool)
        g = None
        if goal is not None:
            g = pool_rgb(torch.from_numpy(np.ascontiguousarray(goal)).permute(2, 0, 1)[None], pool)
        pick, place = self.model.predict(rgb, height, text, g)
        hmap = height[0, 0].numpy() if height is not None else None
        action = decode_action(pick, place, hmap, self.cam, self.cfg)
        self.last = {"pick": pick.tolist(), "place": place.tolist(), "text": text}
        return action
