"""PERIA behind the harness (``peria-bench run --agent peria_agents.peria.agent:PERIAAgent``).

Closed loop, one plan per primitive (:class:`~peria_agents.planner.PlannerAgent`): from the current
top keyframe, the general instruction and the sub-instructions planned so far this episode, the
MLLM generates the next sub-instruction and K ``[IMG]`` tokens, the output projector turns them
into the frozen image editor's condition, and the editor imagines the subgoal image; the shared
``both`` actor acts on the two.  A language-only checkpoint (``--no-vision``, K = 0) plans only the
sub-instruction and is executed by the ``language`` actor.  A multimodal (VIMA) prompt is read as
its template with its pictures in place (``info["prompt"]`` at reset,
:mod:`peria_agents.components.prompt_images`).  The agent reads nothing else from ``info`` but
``domain`` (through the base class): no privileged key.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from peria_agents.base import Plan
from peria_agents.planner import PlannerAgent


class PERIAAgent(PlannerAgent):
    """PERIA: perceive, reason, imagine; the shared actor acts (see the module docstring)."""

    name = "peria"
    plans_in = "both"
    default_checkpoint = "peria/blocks_bowls"

    def load_planner(self, folder: str) -> Any:
        from peria_agents.peria.model import PERIA

        model = PERIA.load(folder, self.device).eval()
        if not model.cfg.img_tokens:
            self.plans_in = "language"  # the language-only ablation: executed by the language actor
        return model

    def reset(self, instruction: str, obs: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        from peria_agents.components import prompt_images  # model code only once an episode starts
        from peria_agents.peria.data import IMAGE_SIZE

        super().reset(instruction, obs, info)
        self._pictures = prompt_images.images(self.prompt, IMAGE_SIZE)
        self._words = prompt_images.template(self.prompt if len(self._pictures) else None, instruction)

    def propose(self, planner: Any, obs: dict[str, np.ndarray], info: dict[str, Any]) -> Plan:
        text, image = planner.plan(obs["top_rgb"], self._words, self.history, seed=self._step, assets=self._pictures)
        return Plan(subinstruction=text, subgoal_image=image, extras={"source": "peria"})
