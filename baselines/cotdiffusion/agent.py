"""CoTDiffusion behind the harness (``peria-bench run --agent baselines.cotdiffusion.agent:CoTDiffusionAgent``).

Per primitive (closed loop, methods.md §6.3): the subgoal image is generated from the episode's
general instruction, its first top keyframe x_0 and the current one; the shared ``goal`` actor
acts toward it.  It reads no sub-instruction: ``info["plan"]`` (an oracle planner's) is ignored,
no privileged key is read, and the step count only seeds the sampling noise.  A multimodal (VIMA)
prompt (``info["prompt"]`` at reset) is read as in training: its template as the instruction and its
pictures (``prompt_images.images`` at V's size, taken at the first plan) into S's picture slots.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from peria_agents.base import Plan
from peria_agents.planner import PlannerAgent

if TYPE_CHECKING:
    from baselines.cotdiffusion.model import CoTDiffusion


class CoTDiffusionAgent(PlannerAgent):
    """CoTDiffusion: the editor conditioned on the instruction + learned alignment / progress tokens.

    ``checkpoint``: a CoTDiffusion checkpoint; default ``cotdiffusion/<domain>``.
    """

    name = "cotdiffusion"
    plans_in = "image"
    default_checkpoint = "cotdiffusion/blocks_bowls"

    def __init__(self, *args: Any, **kw: Any):
        super().__init__(*args, **kw)
        self.first: np.ndarray | None = None
        self._words: str = ""
        self._pictures: Any = None  # the prompt's pictures, uint8 [n, 3, h, w] (None: not taken yet)

    def load_planner(self, folder: str) -> CoTDiffusion:
        from baselines.cotdiffusion.model import CoTDiffusion  # model code only once an agent is built

        return CoTDiffusion.load(folder, self.device).eval()

    def reset(self, instruction: str, obs: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        super().reset(instruction, obs, info)
        self.first = np.array(obs["top_rgb"], copy=True)
        self._words, self._pictures = instruction, None  # the prompt's pictures are taken at the first plan

    def propose(self, planner: CoTDiffusion, obs: dict[str, np.ndarray], info: dict[str, Any]) -> Plan:
        if self.first is None:
            raise RuntimeError("CoTDiffusionAgent.propose before reset: no first keyframe")
        if self._pictures is None:
            from peria_agents.components import prompt_images  # torch only once an episode plans

            self._pictures = prompt_images.images(self.prompt, planner.cfg.vision_config().image_size)
            self._words = prompt_images.template(self.prompt if len(self._pictures) else None, self.instruction)
        pictures = self._pictures if len(self._pictures) else None  # text prompts: as before
        image = planner.subgoal(self.first, obs["top_rgb"], self._words, seed=self._step, pictures=pictures)
        return Plan(subgoal_image=image, extras={"source": "cotdiffusion"})
