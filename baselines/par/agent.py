"""PAR behind the harness (``peria-bench run --agent baselines.par.agent:PARAgent``).

Closed loop, one plan per primitive: the reporter captions the current top keyframe, the planner
reads only that caption (text) with the instruction and the sub-instructions planned so far and
writes the next sub-instruction, and the shared language actor (``cliport/language``) executes
it.  A multimodal (VIMA) prompt is read once, at the first plan: the reporter captions each of its
pictures and the captions take the placeholders' places (``baselines.par.pictures``).
``plan().extras`` carries the reporter's caption (``report``), the instruction as the planner read
it (``prompt_report``, first plan of a multimodal prompt) and the seconds each part took.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from peria_agents.base import Plan
from peria_agents.planner import PlannerAgent


class PARParts:
    """The two parts of one PAR checkpoint folder (``config.json`` naming ``reporter`` and ``planner``)."""

    def __init__(self, folder: str | Path, device: str = "cpu"):
        from baselines.par.model import Planner, Reporter  # model code only once an agent is built

        folder = Path(folder)
        cfg = json.loads((folder / "config.json").read_text())
        if cfg.get("component") != "par":
            raise ValueError(f"{folder} is not a PAR checkpoint (component {cfg.get('component')!r})")
        self.reporter = Reporter.load(folder / cfg["reporter"], device).eval()
        self.planner = Planner.load(folder / cfg["planner"], device).eval()

    def report(self, top_rgb: np.ndarray) -> str:
        """The reporter's caption of an HxWx3 uint8 keyframe."""
        import torch

        x = torch.from_numpy(np.ascontiguousarray(top_rgb)).permute(2, 0, 1)
        return self.reporter.caption(x)

    def read_prompt(self, prompt: Any, instruction: str) -> str:
        """The instruction as the text-only planner reads it: ``instruction`` for a text prompt, else
        the template with the reporter's caption of each picture in its placeholder's place."""
        from peria_agents.components import prompt_images

        pics = prompt_images.images(prompt, self.reporter.vision.cfg.image_size)
        return self.read_pictures(prompt.template, pics) if len(pics) else instruction

    def read_pictures(self, template: str, pics: Any) -> str:
        """``template`` with the reporter's caption of each picture (uint8 ``[n, 3, h, w]``, reading order) in place."""
        from baselines.par import pictures

        return pictures.fill(template, [self.reporter.caption(p) for p in pics])


class PARAgent(PlannerAgent):
    """Planner-Actor-Reporter: a captioner reports, a text-only LM plans, the language actor acts."""

    name = "par"
    plans_in = "language"
    default_checkpoint = "par/blocks_bowls"

    def load_planner(self, folder: str) -> PARParts:
        return PARParts(folder, self.device)

    def reset(self, instruction: str, obs: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        super().reset(instruction, obs, info)
        self._words: str | None = None  # the prompt is read at the first plan

    def propose(self, planner: PARParts, obs: dict[str, np.ndarray], info: dict[str, Any]) -> Plan:
        t0 = time.perf_counter()
        extras: dict[str, Any] = {"source": "par"}
        if self._words is None:
            self._words = planner.read_prompt(self.prompt, self.instruction)
            if self._words != self.instruction:
                extras["prompt_report"] = self._words
        caption = planner.report(obs["top_rgb"])
        t1 = time.perf_counter()
        step = planner.planner.next_step(self._words, caption, self.history)
        t2 = time.perf_counter()
        return Plan(subinstruction=step, extras={**extras, "report": caption,
                                                 "report_seconds": round(t1 - t0, 4), "plan_seconds": round(t2 - t1, 4)})
