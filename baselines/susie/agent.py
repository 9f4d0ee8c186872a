"""SuSIE behind the harness (``peria-bench run --agent baselines.susie.agent:SuSIEAgent --planner oracle-language``).

Per primitive: the oracle sub-instruction that the harness hands over as ``info["plan"]``
(``--planner oracle-language``, the relaxed privilege the PERIA paper grants SuSIE) edits the
current top keyframe into the subgoal image; the shared ``goal`` actor acts toward it.  Without
that sub-instruction the agent refuses (it has no planner of its own).  The oracle's subgoal
image (``--planner oracle-both``) is never read.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import numpy as np

from peria_agents.base import Plan
from peria_agents.planner import PlannerAgent

if TYPE_CHECKING:
    from baselines.susie.model import SuSIEPlanner

NEEDS = "oracle-language"
#: planners under which the harness hands over the oracle sub-instruction
TEXT_PLANNERS = ("oracle-language", "oracle-both")


class MissingSubinstruction(RuntimeError):
    """SuSIE was run without the oracle sub-instructions it is granted."""


class SuSIEAgent(PlannerAgent):
    """SuSIE: the image editor fine-tuned on (keyframe, sub-instruction) -> next keyframe.

    ``checkpoint``: a SuSIE (or any image-editor) checkpoint; default ``susie/<domain>``.
    ``mask_threshold``: keep the keyframe outside DiffEdit's automatic mask cut at this level
    (``SuSIESampling.mask_threshold``); default: the checkpoint's setting.
    """

    name = "susie"
    plans_in = "image"
    default_checkpoint = "susie/blocks_bowls"
    #: the harness planner this agent must be run with (its sub-instructions are the oracle's)
    requires_planner = NEEDS

    def __init__(self, checkpoint: str | os.PathLike | None = None, actor: str | os.PathLike | None = None,
                 threads: int = 1, device: str = "cpu", mask_threshold: float | None = None):
        super().__init__(checkpoint=checkpoint, actor=actor, threads=threads, device=device)
        if mask_threshold is not None and not 0 < float(mask_threshold) < 1:
            raise ValueError(f"mask_threshold must be in (0, 1), got {mask_threshold}")
        self.mask_threshold = None if mask_threshold is None else float(mask_threshold)

    def load_planner(self, folder: str) -> SuSIEPlanner:
        from baselines.susie.model import SuSIEPlanner  # model code only once an agent is built

        planner = SuSIEPlanner.load(folder, self.device)
        if self.mask_threshold is not None:
            planner.sampling.mask_threshold = self.mask_threshold
        return planner

    def propose(self, planner: SuSIEPlanner, obs: dict[str, np.ndarray], info: dict[str, Any]) -> Plan:
        fed = info.get("plan")
        source = fed.extras.get("source") if isinstance(fed, Plan) else None
        if source not in TEXT_PLANNERS:
            raise MissingSubinstruction(
                f"SuSIE edits the keyframe with the oracle sub-instruction: run it with --planner {NEEDS} "
                f"(got {'no plan' if fed is None else 'a plan from ' + str(source)})")
        text = fed.subinstruction or ""
        if not text:  # the oracle has nothing left to do: the subgoal is the scene as it is
            return Plan(subgoal_image=obs["top_rgb"].copy(), extras={"source": "susie", "given_subinstruction": ""})
        image = planner.subgoal(obs["top_rgb"], text, seed=self._step)
        # the plan is the image only: the sub-instruction is the oracle's, not SuSIE's (not scored as its language plan)
        return Plan(subgoal_image=image, extras={"source": "susie", "given_subinstruction": text})
