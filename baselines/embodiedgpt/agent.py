"""EmbodiedGPT behind the harness (``peria-bench run --agent baselines.embodiedgpt.agent:EmbodiedGPTAgent``).

Closed loop, one plan per primitive: from the current top keyframe, the instruction and the
sub-instructions planned so far, the model writes the remaining plan greedily; the shared language
actor (``cliport/language``) executes its first step.  By default only that first step is generated
(greedy decoding makes it the first step of the whole chain); ``full_plan=True`` also generates the
rest of the chain into ``plan().extras["remaining_plan"]`` (slower).  A multimodal (VIMA) prompt is
read as its template with its pictures in place (``info["prompt"]`` at reset).
"""

from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from peria_agents.base import Plan
from peria_agents.planner import PlannerAgent

if TYPE_CHECKING:
    from baselines.embodiedgpt.model import EmbodiedGPT


class EmbodiedGPTAgent(PlannerAgent):
    """An MLLM planner (vision tokens through an embodied-former into the LM) driving the language actor."""

    name = "embodiedgpt"
    plans_in = "language"
    default_checkpoint = "embodiedgpt/blocks_bowls"

    def __init__(self, checkpoint: str | os.PathLike | None = None, actor: str | os.PathLike | None = None,
                 threads: int = 1, device: str = "cpu", full_plan: bool = False, max_steps: int = 12):
        super().__init__(checkpoint=checkpoint, actor=actor, threads=threads, device=device)
        self.full_plan, self.max_steps = bool(full_plan), int(max_steps)

    def load_planner(self, folder: str) -> EmbodiedGPT:
        from baselines.embodiedgpt.model import EmbodiedGPT  # model code only once an agent is built

        return EmbodiedGPT.load(folder, self.device).eval()

    def reset(self, instruction: str, obs: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        super().reset(instruction, obs, info)
        self._words, self._pictures = instruction, None  # the prompt's pictures are encoded at the first plan

    def propose(self, planner: EmbodiedGPT, obs: dict[str, np.ndarray], info: dict[str, Any]) -> Plan:
        t0 = time.perf_counter()
        import torch

        from peria_agents.components import prompt_images

        if self._pictures is None:
            pics = prompt_images.images(self.prompt, planner.vision.cfg.image_size)
            self._words = prompt_images.template(self.prompt if len(pics) else None, self.instruction)
            self._pictures = planner.patch_tokens(pics) if len(pics) else torch.zeros(0)
        x = torch.from_numpy(np.ascontiguousarray(obs["top_rgb"])).permute(2, 0, 1)[None]
        steps = planner.plan_patches(planner.patch_tokens(x), self._words, self.history,
                                     self.max_steps if self.full_plan else 1,
                                     self._pictures if len(self._pictures) else None)
        extras: dict[str, Any] = {"source": "embodiedgpt", "plan_seconds": 0.0}
        if self.full_plan:
            extras["remaining_plan"] = steps
        extras["plan_seconds"] = round(time.perf_counter() - t0, 4)
        return Plan(subinstruction=steps[0] if steps else "", extras=extras)
