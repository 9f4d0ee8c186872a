"""CoTDiffusion behind the harness (``peria-bench run --agent baselines.cotdiffusion.agent:CoTDiffusionAgent``).

Per primitive (closed loop, methods.md §6.3): the subgoal image is generated from the episode's
general instruction, its first top keyframe x_0 and the current one; the shared ``goal`` actor
acts toward it.  It reads no sub-instruction: ``info["plan"]`` (an oracle planner's) is ignored,
no privileged key is read, and the step count only seeds the sampling noise.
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

    def load_planner(self, folder: str) -> CoTDiffusion:
        from baselines.cotdiffusion.model import CoTDiffusion  # model code only once an agent is built

        return CoTDiffusion.load(folder, self.device).eval()

    def reset(self, instruction: str, obs: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        super().reset(instruction, obs, info)
        self.first = np.array(obs["top_rgb"], copy=True)

    def propose(self, planner: CoTDiffusion, obs: dict[str, np.ndarray], info: dict[str, Any]) -> Plan:
        if self.first is None:
            raise RuntimeError("CoTDiffusionAgent.propose before reset: no first keyframe")
        image = planner.subgoal(self.first, obs["top_rgb"], self.instruction, seed=self._step)
        return Plan(subgoal_image=image, extras={"source": "cotdiffusion"})
