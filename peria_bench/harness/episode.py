"""One episode: what the agent may see, the oracle planners' ground truth, and the result line.

``run_episode`` is the loop every backend runs (in this process, in a worker process, in a Ray
actor); it never raises for what the agent or the env does (the error is recorded).
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from peria_agents.base import AGENT_INFO_KEYS, Agent, Plan, exposes_plans
from peria_bench import learned_metrics, metrics
from peria_bench.harness.ground_truth import GroundTruthKeyframes
from peria_bench.recording import EpisodeVideo, ImageRecorder
from peria_envs.splits import episode_seed

PRIVILEGED_KEYS = ("annotations",)
PLANNERS = ("oracle-language", "oracle-image", "oracle-both")


def task_name(env_id: str) -> str:
    return env_id.split("/")[-1].rsplit("-v", 1)[0]


def check_planner(planner: str | None) -> None:
    if planner is not None and planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; choose from {', '.join(PLANNERS)}")


@dataclass
class EpisodeResult:
    """One line of ``episodes.jsonl``."""

    env_id: str
    index: int
    seed: int
    success: bool
    progress: float
    steps: int
    horizon: int
    instruction: str
    #: the ground-truth next sub-instruction at each step (computed from the agent's own states)
    subinstructions: list[str] = field(default_factory=list)
    seconds: float = 0.0
    error: str | None = None
    run_seed: int = 0
    cpu_seconds: float = 0.0  # process CPU time of the episode (wall minus waiting for a core)
    level: str = "train"
    domain: str = ""
    family: str = ""
    planner: str | None = None
    #: per step of an agent that exposes plans: its sub-instruction, the ground truth, and the
    #: fidelity of its subgoal image (ssim, psnr, ssim against every ground-truth keyframe)
    plan_steps: list[dict[str, Any]] = field(default_factory=list)
    planner_seconds: float = 0.0
    plan_desync: int = 0
    video: str | None = None
    worker: str | None = None
    finished_at: float | None = None  # unix time, for throughput measurements

    @property
    def key(self) -> tuple[str, int, int]:
        return (self.env_id, self.run_seed, self.index)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EpisodeResult:
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


@dataclass(frozen=True)
class WorkItem:
    """One episode to run; ``images``/``video`` say what to record for people."""

    env_id: str
    run_seed: int
    index: int
    images: bool = False
    video: bool = False

    @property
    def key(self) -> tuple[str, int, int]:
        return (self.env_id, self.run_seed, self.index)

    @property
    def seed(self) -> int:
        return episode_seed(self.run_seed, self.env_id, self.index)


@dataclass(frozen=True)
class RunConfig:
    """What every worker needs besides the agent: env kwargs, planner mode, output folder."""

    env_kwargs: dict[str, Any] = field(default_factory=dict)
    planner: str | None = None
    out: str | None = None
    #: workers run the agent in a process of its own (``agent_process``): seconds each agent call
    #: may take there, and how many MiB that process's address space may grow by once the agent is
    #: built (``None``: no cap)
    agent_timeout: float | None = 300.0
    agent_memory_mb: float | None = None


def failure(item: WorkItem, reason: str, planner: str | None = None) -> EpisodeResult:
    """The result of an episode that never ran to its end (its worker died, or timed out)."""
    r = EpisodeResult(item.env_id, item.index, item.seed, False, 0.0, 0, 0, "", run_seed=item.run_seed, planner=planner)
    r.error = reason
    return r


#: string plan extras longer than this (characters) are left out of ``plan_steps``
MAX_EXTRA_CHARS = 200


def plan_extras(extras: dict[str, Any]) -> dict[str, Any]:
    """The JSON scalars of a plan's ``extras`` worth keeping beside each scored step (LISA's skill code
    and its nearest sub-task, say): ints, floats, bools, ``None`` and strings up to
    :data:`MAX_EXTRA_CHARS`; numpy scalars become Python ones; ``source`` (the run already says who
    planned) and anything larger (arrays, long reports) are left out."""
    out: dict[str, Any] = {}
    for key, value in extras.items():
        if key == "source":
            continue
        if isinstance(value, np.generic):
            value = value.item()
        if value is None or isinstance(value, (bool, int, float)) or (isinstance(value, str) and len(value) <= MAX_EXTRA_CHARS):
            out[str(key)] = value
    return out


def visible_info(info: dict[str, Any], agent: Agent, domain: str = "") -> dict[str, Any]:
    """The part of ``info`` an agent may see: everything for oracles, the allow-list otherwise;
    ``domain`` (the task's suite) is added for every agent."""
    seen = dict(info) if agent.spec.privileged else {k: info[k] for k in AGENT_INFO_KEYS if k in info}
    if domain:
        seen["domain"] = domain
    return seen


def visible_obs(obs: dict[str, Any], agent: Agent) -> dict[str, Any]:
    """The observation keys the agent declared (everything for oracles)."""
    if agent.spec.privileged:
        return obs
    keys = agent.spec.obs_keys()
    return {k: v for k, v in obs.items() if k in keys}


class _Episode:
    """The state of one running episode; ``run_episode`` drives it step by step."""

    def __init__(self, env, agent: Agent, result: EpisodeResult, planner: str | None, make_shadow,
                 recorder: ImageRecorder | None):
        self.env, self.base, self.agent, self.result = env, env.unwrapped, agent, result
        self.planner, self.recorder = planner, recorder
        self.lang = planner in ("oracle-language", "oracle-both")
        self.image = planner in ("oracle-image", "oracle-both")
        self.scored = exposes_plans(agent)
        self.gt = GroundTruthKeyframes(make_shadow, result.seed) if make_shadow is not None else None
        self.gt_images: list[np.ndarray | None] = []
        self.pred_images: list[np.ndarray | None] = []
        self.vid: EpisodeVideo | None = None
        self.obs: dict[str, Any] = {}
        self.info: dict[str, Any] = {}

    def start(self, video: EpisodeVideo | bool | None) -> None:
        base, r = self.base, self.result
        self.obs, self.info = self.env.reset(seed=r.seed)
        r.horizon, r.instruction = int(base.horizon), str(base.instruction)
        self.vid = EpisodeVideo(r.instruction, getattr(base, "prompt", None)) if video else None
        self.agent.reset(base.instruction, visible_obs(self.obs, self.agent), visible_info(self.info, self.agent, r.domain))
        if self.recorder is not None:
            self.recorder.frame(base, self.obs, None)
        if self.vid is not None:
            self.vid.frame(base, self.obs, 0, None, None, None, "-")

    def _keyframe(self, next_action) -> np.ndarray | None:
        if next_action is None or self.gt is None:
            return None
        return self.gt.keyframe(next_action, self.obs)

    def step(self) -> bool:
        """One primitive of the agent, with its plan scored; True when the episode is over."""
        r, agent = self.result, self.agent
        ann = self.info.get("annotations") or {}
        gt_text, next_action = ann.get("next_subinstruction"), ann.get("next_action")
        if gt_text:
            r.subinstructions.append(gt_text)
        vinfo = visible_info(self.info, agent, r.domain)
        gt_img = self._keyframe(next_action) if self.image else None
        fed = None
        if self.planner is not None:
            fed = Plan(subinstruction=gt_text if self.lang else None, subgoal_image=gt_img if self.image else None,
                       extras={"source": self.planner})
            vinfo["plan"] = fed
        vobs = visible_obs(self.obs, agent)
        own = agent.plan(vobs, vinfo) if self.scored else None
        if own is not None and own.subgoal_image is not None and gt_img is None:
            gt_img = self._keyframe(next_action)
        action = agent.act(vobs, vinfo)
        self.obs, _, terminated, truncated, self.info = self.env.step(action)
        r.steps += 1
        if self.gt is not None:
            self.gt.record(action)
        if own is not None:
            self._score(own, gt_text, gt_img)
        self._record(own, fed, gt_text)
        return bool(terminated or truncated)

    def _score(self, own: Plan, gt_text: str | None, gt_img: np.ndarray | None) -> None:
        step: dict[str, Any] = {"step": self.result.steps, "subinstruction": own.subinstruction,
                                "gt_subinstruction": gt_text}
        if own.subgoal_image is not None and gt_img is not None:
            step["ssim"] = round(metrics.ssim(own.subgoal_image, gt_img), 6)
            step["psnr"] = round(metrics.psnr(own.subgoal_image, gt_img), 4)
        step.update(learned_metrics.score_step(self.result.domain, own.subinstruction, gt_text, own.subgoal_image, gt_img))
        extras = plan_extras(own.extras)
        if extras:
            step["extras"] = extras
        self.result.plan_steps.append(step)
        self.pred_images.append(own.subgoal_image)
        self.gt_images.append(gt_img)

    def _record(self, own: Plan | None, fed: Plan | None, gt_text: str | None) -> None:
        r = self.result
        if self.recorder is not None:
            self.recorder.frame(self.base, self.obs, r.subinstructions[-1] if r.subinstructions else None)
        if self.vid is not None:
            shown = own if own is not None else fed
            source = "agent" if own is not None else (self.planner or "-")
            self.vid.frame(self.base, self.obs, r.steps, shown.subinstruction if shown else None,
                           shown.subgoal_image if shown else None, gt_text, source)

    def finish(self) -> None:
        r = self.result
        # retrieval consistency needs each subgoal image against every ground-truth keyframe
        for step, pred in zip(r.plan_steps, self.pred_images):
            if pred is not None and any(g is not None for g in self.gt_images):
                step["image_ssim_row"] = [round(metrics.ssim(pred, g), 6) if g is not None else None
                                          for g in self.gt_images]
        r.success = bool(self.info.get("success", False)) and r.error is None
        r.progress = float(self.info.get("progress", 0.0))
        if self.gt is not None:
            r.planner_seconds, r.plan_desync = round(self.gt.seconds, 4), self.gt.desync


def _new_result(env, env_id: str, index: int, seed: int, run_seed: int, planner: str | None) -> EpisodeResult:
    base = env.unwrapped
    result = EpisodeResult(env_id, index, seed, False, 0.0, 0, 0, "", run_seed=run_seed, planner=planner)
    result.level = getattr(base, "level", "train")
    result.domain = getattr(type(base), "DOMAIN", "")
    result.family = getattr(type(base), "FAMILY", "")
    return result


def run_episode(
    env,
    agent: Agent,
    env_id: str,
    index: int,
    seed: int,
    recorder: ImageRecorder | None = None,
    *,
    run_seed: int = 0,
    planner: str | None = None,
    make_shadow=None,
    video: EpisodeVideo | bool | None = None,
) -> tuple[EpisodeResult, EpisodeVideo | None]:
    """Run one episode; never raises for what the agent or the env does (the error is recorded)."""
    check_planner(planner)
    t0, c0 = time.perf_counter(), time.process_time()
    result = _new_result(env, env_id, index, seed, run_seed, planner)
    ep = _Episode(env, agent, result, planner, make_shadow, recorder)
    try:
        ep.start(video)
        while not ep.step():
            pass
    except Exception as exc:  # an episode that crashes is a failure with its reason, never a dead run
        result.error = f"{type(exc).__name__}: {exc}"
        result.error += "\n" + traceback.format_exc(limit=3)
    ep.finish()
    result.seconds = time.perf_counter() - t0
    result.cpu_seconds = round(time.process_time() - c0, 4)
    return result, ep.vid
