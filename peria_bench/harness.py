"""The evaluation harness: runs agents on envs, the one place where the two meet.

- Each episode's reset seed is derived from (run seed, env id, episode index), so results do not
  depend on the number of workers or the order episodes run in.
- Agents see only the allow-listed ``info`` keys (``peria_agents.base.AGENT_INFO_KEYS``); the
  privileged annotations reach an agent only if its spec says ``privileged=True``.  The env is
  built from the agent's spec (views, image size, depth).
- With an oracle planner the harness computes the ground-truth next sub-instruction (from the
  annotations) and/or the ground-truth next keyframe (by replaying the agent's actions in a second
  env with the same seed and executing the oracle's next step there; env rollouts are bitwise
  deterministic per (seed, actions)) and hands them to the agent as ``info["plan"]``.  The same
  ground truth scores the plans of agents that expose ``plan`` (Tables 2 and 3 of the paper).
- Every finished episode is appended to ``episodes.jsonl``; a rerun with the same ``--out``
  skips the episodes found there (resume).  An episode that crashes, hangs past the timeout or
  kills its worker process is recorded as a failure with its reason and never stops the run.
"""

from __future__ import annotations

import json
import os
import pickle
import time
import traceback
from collections import OrderedDict, defaultdict, deque
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from peria_agents.base import AGENT_INFO_KEYS, Agent, AgentSpec, Plan, exposes_plans
from peria_bench import metrics
from peria_bench.recording import EpisodeVideo, ImageRecorder
from peria_envs.splits import episode_seed

PRIVILEGED_KEYS = ("annotations",)
PLANNERS = ("oracle-language", "oracle-image", "oracle-both")
RESULTS_SCHEMA = "peria-bench-results/1"


def task_name(env_id: str) -> str:
    return env_id.split("/")[-1].rsplit("-v", 1)[0]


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


def visible_info(info: dict[str, Any], agent: Agent) -> dict[str, Any]:
    """The part of ``info`` an agent may see: everything for oracles, the allow-list otherwise."""
    if agent.spec.privileged:
        return dict(info)
    return {k: info[k] for k in AGENT_INFO_KEYS if k in info}


def visible_obs(obs: dict[str, Any], agent: Agent) -> dict[str, Any]:
    """The observation keys the agent declared (everything for oracles)."""
    if agent.spec.privileged:
        return obs
    keys = agent.spec.obs_keys()
    return {k: v for k, v in obs.items() if k in keys}


def _same_actions(a: list[np.ndarray], b: list[np.ndarray]) -> bool:
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))


class GroundTruthKeyframes:
    """Ground-truth subgoal keyframes: a shadow env replays the agent's actions, then the oracle's step.

    When the agent then takes exactly the oracle's action, the shadow is already in the agent's
    state and nothing is replayed; otherwise the shadow is reset with the episode seed and replays.
    ``desync`` counts replays whose image differs from the real env's (it should stay 0).
    """

    def __init__(self, make_env, seed: int):
        self._make_env = make_env
        self.env = None
        self.seed = seed
        self.actions: list[np.ndarray] = []
        self.applied: list[np.ndarray] | None = None
        self.desync = 0
        self.seconds = 0.0

    def record(self, action) -> None:
        self.actions.append(np.array(action, copy=True))

    def keyframe(self, next_action, current_obs: dict[str, np.ndarray] | None = None) -> np.ndarray:
        t0 = time.perf_counter()
        if self.env is None:
            self.env = self._make_env()
        if self.applied is None or not _same_actions(self.applied, self.actions):
            obs, _ = self.env.reset(seed=self.seed)
            self.applied = []
            for a in self.actions:
                obs = self.env.step(a)[0]
                self.applied.append(a)
            if current_obs is not None and not np.array_equal(obs["top_rgb"], current_obs["top_rgb"]):
                self.desync += 1
        a = np.asarray(next_action, dtype=np.float32)  # what the oracle agent would send
        obs = self.env.step(a)[0]
        self.applied.append(a)
        self.seconds += time.perf_counter() - t0
        return np.asarray(obs["top_rgb"]).copy()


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
    if planner is not None and planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; choose from {', '.join(PLANNERS)}")
    t0, c0 = time.perf_counter(), time.process_time()
    base = env.unwrapped
    result = EpisodeResult(env_id, index, seed, False, 0.0, 0, 0, "", run_seed=run_seed, planner=planner)
    result.level = getattr(base, "level", "train")
    result.domain = getattr(type(base), "DOMAIN", "")
    result.family = getattr(type(base), "FAMILY", "")
    info: dict[str, Any] = {}
    lang = planner in ("oracle-language", "oracle-both")
    image = planner in ("oracle-image", "oracle-both")
    scored = exposes_plans(agent)
    gt = GroundTruthKeyframes(make_shadow, seed) if make_shadow is not None else None
    gt_images: list[np.ndarray | None] = []
    pred_images: list[np.ndarray | None] = []
    vid = None
    try:
        obs, info = env.reset(seed=seed)
        result.horizon, result.instruction = int(base.horizon), str(base.instruction)
        vid = EpisodeVideo(result.instruction, getattr(base, "prompt", None)) if video else None
        agent.reset(base.instruction, visible_obs(obs, agent), visible_info(info, agent))
        if recorder is not None:
            recorder.frame(base, obs, None)
        if vid is not None:
            vid.frame(base, obs, 0, None, None, None, "-")
        done = False
        while not done:
            ann = info.get("annotations") or {}
            gt_text = ann.get("next_subinstruction")
            next_action = ann.get("next_action")
            if gt_text:
                result.subinstructions.append(gt_text)
            vinfo = visible_info(info, agent)
            gt_img = None
            if image and next_action is not None and gt is not None:
                gt_img = gt.keyframe(next_action, obs)
            fed = None
            if planner is not None:
                fed = Plan(subinstruction=gt_text if lang else None, subgoal_image=gt_img if image else None,
                           extras={"source": planner})
                vinfo["plan"] = fed
            vobs = visible_obs(obs, agent)
            own = agent.plan(vobs, vinfo) if scored else None
            if own is not None and own.subgoal_image is not None and gt_img is None and next_action is not None and gt is not None:
                gt_img = gt.keyframe(next_action, obs)
            action = agent.act(vobs, vinfo)
            obs, _, terminated, truncated, info = env.step(action)
            result.steps += 1
            if gt is not None:
                gt.record(action)
            if own is not None:
                step: dict[str, Any] = {"step": result.steps, "subinstruction": own.subinstruction, "gt_subinstruction": gt_text}
                if own.subgoal_image is not None and gt_img is not None:
                    step["ssim"] = round(metrics.ssim(own.subgoal_image, gt_img), 6)
                    step["psnr"] = round(metrics.psnr(own.subgoal_image, gt_img), 4)
                result.plan_steps.append(step)
                pred_images.append(own.subgoal_image)
                gt_images.append(gt_img)
            if recorder is not None:
                recorder.frame(base, obs, result.subinstructions[-1] if result.subinstructions else None)
            if vid is not None:
                shown = own if own is not None else fed
                source = "agent" if own is not None else (planner or "-")
                vid.frame(base, obs, result.steps, shown.subinstruction if shown else None,
                          shown.subgoal_image if shown else None, gt_text, source)
            done = terminated or truncated
    except Exception as exc:  # an episode that crashes is a failure with its reason, never a dead run
        result.error = f"{type(exc).__name__}: {exc}"
        result.error += "\n" + traceback.format_exc(limit=3)
    # retrieval consistency needs each subgoal image against every ground-truth keyframe
    for step, pred in zip(result.plan_steps, pred_images):
        if pred is not None and any(g is not None for g in gt_images):
            step["image_ssim_row"] = [round(metrics.ssim(pred, g), 6) if g is not None else None for g in gt_images]
    result.success = bool(info.get("success", False)) and result.error is None
    result.progress = float(info.get("progress", 0.0))
    if gt is not None:
        result.planner_seconds, result.plan_desync = round(gt.seconds, 4), gt.desync
    result.seconds = time.perf_counter() - t0
    result.cpu_seconds = round(time.process_time() - c0, 4)
    return result, vid


class EnvCache:
    """The most recently used envs of a process (creating one costs ~0.4 s, the first ~10 s)."""

    def __init__(self, max_envs: int = 2):
        self.max_envs = max_envs
        self.envs: OrderedDict[tuple, Any] = OrderedDict()

    def get(self, env_id: str, kwargs: dict[str, Any], slot: str = "main"):
        import gymnasium as gym

        key = (env_id, slot, tuple(sorted((k, repr(v)) for k, v in kwargs.items())))
        if key in self.envs:
            self.envs.move_to_end(key)
            return self.envs[key]
        while len(self.envs) >= self.max_envs:
            _, old = self.envs.popitem(last=False)
            old.close()
        env = gym.make(env_id, **kwargs)
        self.envs[key] = env
        return env

    def close(self) -> None:
        for env in self.envs.values():
            env.close()
        self.envs.clear()


#: envs kept between in-process ``evaluate`` calls (e.g. evaluation inside a training loop)
INPROCESS_ENVS = EnvCache(max_envs=4)


class EpisodeRunner:
    """Runs work items in one process: builds envs from the agent's spec and caches recent ones."""

    def __init__(self, agent: Agent, config: RunConfig, cache: EnvCache | None = None):
        self.agent = agent
        self.config = config
        self.cache = cache or EnvCache(max_envs=3)
        self._owns_cache = cache is None

    def env_kwargs(self) -> dict[str, Any]:
        kw = dict(self.agent.spec.env_kwargs())
        kw.update(self.config.env_kwargs)
        return kw

    def env(self, env_id: str, shadow: bool = False):
        return self.cache.get(env_id, self.env_kwargs(), "shadow" if shadow else "main")

    def run(self, item: WorkItem) -> EpisodeResult:
        planner = self.config.planner
        out = Path(self.config.out) if self.config.out else None
        try:
            env = self.env(item.env_id)
        except Exception as exc:
            r = EpisodeResult(item.env_id, item.index, item.seed, False, 0.0, 0, 0, "", run_seed=item.run_seed)
            r.error = f"env creation failed: {type(exc).__name__}: {exc}"
            return r
        needs_shadow = planner in ("oracle-image", "oracle-both") or exposes_plans(self.agent)
        make_shadow = (lambda: self.env(item.env_id, shadow=True)) if needs_shadow else None
        recorder = ImageRecorder() if (item.images and out is not None) else None
        result, vid = run_episode(env, self.agent, item.env_id, item.index, item.seed, recorder,
                                  run_seed=item.run_seed, planner=planner, make_shadow=make_shadow,
                                  video=item.video and out is not None)
        result.worker = f"pid{os.getpid()}"
        result.finished_at = round(time.time(), 3)
        if out is not None:
            try:
                if recorder is not None and recorder.tops:
                    recorder.save(out / "images", task_name(item.env_id))
                if vid is not None:
                    outcome = "success" if result.success else "fail"
                    rel = Path("videos") / f"{task_name(item.env_id)}_s{item.run_seed}_e{item.index}_{outcome}.mp4"
                    vid.save(out / rel, outcome)
                    result.video = str(rel)
            except Exception as exc:  # recording must never lose the episode
                result.error = result.error or f"recording failed: {type(exc).__name__}: {exc}"
        return result

    def close(self) -> None:
        if self._owns_cache:
            self.cache.close()


# ----------------------------------------------------------------------------- scheduling
class Scheduler:
    """Hands out pending items, keeping each worker on the env it already has (env creation is slow)."""

    def __init__(self, items: list[WorkItem]):
        self.queues: OrderedDict[str, deque[WorkItem]] = OrderedDict()
        for it in items:
            self.queues.setdefault(it.env_id, deque()).append(it)

    def __len__(self) -> int:
        return sum(len(q) for q in self.queues.values())

    def next(self, prefer: str | None = None, busy: tuple[str, ...] = ()) -> WorkItem | None:
        if prefer is not None and self.queues.get(prefer):
            return self.queues[prefer].popleft()
        live = [(env_id, q) for env_id, q in self.queues.items() if q]
        if not live:
            return None
        env_id, q = max(live, key=lambda kv: (kv[0] not in busy, len(kv[1])))
        return q.popleft()


def failure(item: WorkItem, reason: str, planner: str | None = None) -> EpisodeResult:
    r = EpisodeResult(item.env_id, item.index, item.seed, False, 0.0, 0, 0, "", run_seed=item.run_seed, planner=planner)
    r.error = reason
    return r


def _build_agent(agent_blob: bytes) -> Agent:
    from peria_bench.agents import AgentRef

    obj = pickle.loads(agent_blob)
    return obj.build() if isinstance(obj, AgentRef) else obj


def _agent_info_spec(spec: AgentSpec) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(spec).items()}


def _agent_info(agent: Agent) -> dict[str, Any]:
    return {"name": agent.name, "spec": _agent_info_spec(agent.spec)}


def run_inprocess(agent: Agent, config: RunConfig, items: list[WorkItem], on_result, on_start=None) -> dict[str, Any]:
    import peria_envs  # noqa: F401  (registers the envs)

    runner = EpisodeRunner(agent, config, cache=INPROCESS_ENVS)
    try:
        sched = Scheduler(items)
        last = None
        while (item := sched.next(last)) is not None:
            if on_start is not None:
                on_start(item)
            on_result(runner.run(item))
            last = item.env_id
    finally:
        runner.close()
    return _agent_info(agent)


# ----------------------------------------------------------------------------- local process pool
def _fatal_message(tb: str) -> str:
    """A worker's failure to build the agent, as one line (the whole traceback with PERIA_BENCH_DEBUG=1)."""
    if os.environ.get("PERIA_BENCH_DEBUG"):
        return f"the agent could not be built in a worker:\n{tb}"
    last = [line for line in tb.strip().splitlines() if line.strip()][-1]
    return f"the agent could not be built in a worker: {last} (PERIA_BENCH_DEBUG=1 shows the traceback)"


def _worker_main(conn, agent_blob: bytes, config: RunConfig) -> None:
    """Body of a worker process: build the agent once, then run the items the parent sends."""
    try:
        import torch

        torch.set_num_threads(1)  # one core per worker: workers scale, threads would fight
        import peria_envs  # noqa: F401

        agent = _build_agent(agent_blob)
        runner = EpisodeRunner(agent, config)
    except BaseException:
        conn.send(("fatal", traceback.format_exc()))
        return
    conn.send(("ready", _agent_info(agent)))
    try:
        while True:
            item = conn.recv()
            if item is None:
                break
            conn.send(("result", asdict(runner.run(item))))
    except (EOFError, KeyboardInterrupt):
        pass
    finally:
        runner.close()
        agent.close()


class _Proc:
    def __init__(self, ctx, agent_blob: bytes, config: RunConfig):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, agent_blob, config), daemon=True)
        self.proc.start()
        child.close()
        self.ready = False
        self.item: WorkItem | None = None
        self.started = 0.0
        self.last_env: str | None = None


def run_local(
    agent_blob: bytes, config: RunConfig, items: list[WorkItem], workers: int, on_result, on_start=None,
    episode_timeout: float | None = None,
) -> dict[str, Any]:
    """Run items on ``workers`` processes; a dying or hanging worker costs one episode, not the run."""
    import multiprocessing as mp
    from multiprocessing.connection import wait

    ctx = mp.get_context("spawn")  # never fork a process that may hold a renderer
    sched = Scheduler(items)
    procs = [_Proc(ctx, agent_blob, config) for _ in range(max(1, min(workers, len(items))))]
    info: dict[str, Any] = {}
    startup_failures = 0

    def replace(p: _Proc, reason: str) -> _Proc | None:
        """Record the episode ``p`` was running as failed and start a fresh worker if work is left."""
        nonlocal startup_failures
        if p.item is not None:
            on_result(failure(p.item, reason, config.planner))
        elif not p.ready:
            startup_failures += 1
            if startup_failures > 3:
                raise RuntimeError(f"worker processes keep dying at startup ({reason})")
        if p.proc.is_alive():
            p.proc.kill()
        p.proc.join(5)
        p.conn.close()
        return _Proc(ctx, agent_blob, config) if len(sched) else None

    try:
        while len(sched) or any(p.item is not None for p in procs):
            for p in procs:
                if p.ready and p.item is None:
                    busy = tuple(q.item.env_id for q in procs if q.item is not None)
                    item = sched.next(p.last_env, busy)
                    if item is None:
                        continue
                    p.item, p.started, p.last_env = item, time.monotonic(), item.env_id
                    if on_start is not None:
                        on_start(item)
                    p.conn.send(item)
            waiting = [p for p in procs if (p.item is not None or not p.ready)]
            if not waiting:
                break
            ready = wait([p.conn for p in waiting] + [p.proc.sentinel for p in waiting], timeout=1.0)
            for i, p in enumerate(procs):
                if p not in waiting:
                    continue
                if p.conn in ready:
                    try:
                        kind, payload = p.conn.recv()
                    except (EOFError, OSError):
                        p.proc.join(5)
                        procs[i] = replace(p, f"worker process died (exit code {p.proc.exitcode})")
                        continue
                    if kind == "fatal":
                        raise RuntimeError(_fatal_message(payload))
                    if kind == "ready":
                        p.ready, info = True, payload
                    elif kind == "result":
                        on_result(EpisodeResult.from_dict(payload))
                        p.item = None
                        startup_failures = 0
                elif p.proc.sentinel in ready:
                    p.proc.join(5)
                    procs[i] = replace(p, f"worker process died (exit code {p.proc.exitcode})")
                elif episode_timeout and p.item is not None and time.monotonic() - p.started > episode_timeout:
                    procs[i] = replace(p, f"episode timed out after {episode_timeout:.0f} s (worker killed)")
            procs = [p for p in procs if p is not None]
            if not procs and len(sched):
                procs = [_Proc(ctx, agent_blob, config)]
        for p in procs:
            if p.proc.is_alive():
                try:
                    p.conn.send(None)
                except (OSError, BrokenPipeError):
                    pass
    finally:
        for p in procs:
            p.proc.join(10)
            if p.proc.is_alive():
                p.proc.kill()
                p.proc.join(5)
    return info


# ----------------------------------------------------------------------------- ray
class RayEpisodeWorker:
    """A Ray actor holding one agent and its envs (the Ray twin of a local worker process)."""

    def __init__(self, agent_blob: bytes, config: RunConfig):
        import torch

        torch.set_num_threads(1)
        import peria_envs  # noqa: F401

        self.agent = _build_agent(agent_blob)
        self.runner = EpisodeRunner(self.agent, config)

    def info(self) -> dict[str, Any]:
        return _agent_info(self.agent)

    def run(self, item: WorkItem) -> dict[str, Any]:
        return asdict(self.runner.run(item))


def run_ray(
    agent_blob: bytes, config: RunConfig, items: list[WorkItem], workers: int, on_result, on_start=None,
    address: str | None = None, episode_timeout: float | None = None,
) -> dict[str, Any]:
    """Run items on ``workers`` Ray actors (a local cluster unless ``address`` is given)."""
    import sys

    import ray
    from ray.exceptions import GetTimeoutError, RayActorError, RayTaskError

    if not ray.is_initialized():
        prefixes = (sys.prefix, sys.base_prefix)  # the interpreter's own paths come with it
        paths = [p for p in sys.path if p and os.path.isdir(p) and not p.startswith(prefixes) and "site-packages" not in p]
        env_vars = {"PYTHONPATH": os.pathsep.join([os.getcwd(), *paths, os.environ.get("PYTHONPATH", "")])}
        for k in ("VK_ICD_FILENAMES",):
            if k in os.environ:
                env_vars[k] = os.environ[k]
        kwargs: dict[str, Any] = {"address": address, "include_dashboard": False, "log_to_driver": False,
                                  "runtime_env": {"env_vars": env_vars}}
        if address is None:
            kwargs["num_cpus"] = workers
        ray.init(**kwargs)
    actor_cls = ray.remote(num_cpus=1, max_restarts=0)(RayEpisodeWorker)
    sched = Scheduler(items)
    actors = [actor_cls.remote(agent_blob, config) for _ in range(max(1, min(workers, len(items))))]
    last_env: dict[int, str] = {}
    inflight: dict[Any, tuple[int, WorkItem, float]] = {}
    info: dict[str, Any] = {}
    deaths = 0
    try:
        info = ray.get(actors[0].info.remote())
    except RayActorError as exc:
        raise RuntimeError(f"the agent could not be built in a Ray worker: {exc}") from exc

    def dispatch(i: int) -> None:
        busy = tuple(it.env_id for _, it, _ in inflight.values())
        item = sched.next(last_env.get(i), busy)
        if item is None:
            return
        last_env[i] = item.env_id
        if on_start is not None:
            on_start(item)
        inflight[actors[i].run.remote(item)] = (i, item, time.monotonic())

    for i in range(len(actors)):
        dispatch(i)
    while inflight:
        done, _ = ray.wait(list(inflight), num_returns=1, timeout=1.0)
        if not done:
            if episode_timeout:
                for ref, (i, item, t) in list(inflight.items()):
                    if time.monotonic() - t > episode_timeout:
                        ray.kill(actors[i])
                        del inflight[ref]
                        on_result(failure(item, f"episode timed out after {episode_timeout:.0f} s (actor killed)", config.planner))
                        actors[i] = actor_cls.remote(agent_blob, config)
                        last_env.pop(i, None)
                        dispatch(i)
            continue
        ref = done[0]
        i, item, _ = inflight.pop(ref)
        try:
            on_result(EpisodeResult.from_dict(ray.get(ref, timeout=60)))
            deaths = 0
        except (RayActorError, GetTimeoutError) as exc:
            deaths += 1
            if deaths > 3:
                raise RuntimeError(f"Ray workers keep dying: {exc}") from exc
            on_result(failure(item, f"worker process died ({type(exc).__name__})", config.planner))
            actors[i] = actor_cls.remote(agent_blob, config)
            last_env.pop(i, None)
        except RayTaskError as exc:
            on_result(failure(item, f"worker error: {str(exc).splitlines()[0]}", config.planner))
        dispatch(i)
    for a in actors:
        ray.kill(a)
    return info


# ----------------------------------------------------------------------------- the run
def read_log(path: Path) -> list[EpisodeResult]:
    """Episodes of an append-only log; a line cut short by a kill is skipped."""
    out = []
    if not path.exists():
        return out
    for line in path.read_text().splitlines():
        try:
            out.append(EpisodeResult.from_dict(json.loads(line)))
        except (json.JSONDecodeError, TypeError):
            continue
    return out


def _previous_invocations(path: Path) -> list[dict[str, Any]]:
    try:
        old = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return []
    prov, timing = old.get("provenance") or {}, old.get("timing") or {}
    if "invocations" in prov:
        return list(prov["invocations"])
    return [{"git_revision": prov.get("git_revision"), "git_dirty": prov.get("git_dirty"), "command": prov.get("command"),
             "episodes_run": timing.get("episodes_this_invocation"), "wall_seconds": timing.get("wall_seconds_this_invocation", 0.0),
             "finished_utc": timing.get("finished_utc"), "workers": (old.get("config") or {}).get("workers"),
             "backend": (old.get("config") or {}).get("backend")}]


def _compatible(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """The settings in which a logged run (``run.json``) differs from this one.

    The env code's hash counts too (where the log recorded it): episodes of changed envs must not
    be mixed with new ones under one results file.
    """
    keys = ("agent_target", "agent_kwargs", "checkpoint_sha256", "level", "planner", "env_kwargs")
    clash = [k for k in keys if old.get(k) != new.get(k)]
    if "env_code_sha256" in old and old["env_code_sha256"] != new.get("env_code_sha256"):
        clash.append("env_code_sha256 (the env code changed)")
    return clash


def evaluate(
    agent: Agent | Any,
    env_ids: list[str],
    episodes: int,
    seed: int | list[int] = 0,
    out: Path | None = None,
    save_images: bool = False,
    env_kwargs: dict[str, Any] | None = None,
    progress: bool = True,
    *,
    workers: int = 0,
    backend: str = "local",
    planner: str | None = None,
    video: bool = False,
    resume: bool = True,
    retry_errors: bool = False,
    episode_timeout: float | None = None,
    ray_address: str | None = None,
    command: str | None = None,
) -> tuple[dict[str, Any], list[EpisodeResult]]:
    """Run ``episodes`` episodes of every env for every seed; write results.json and episodes.jsonl under ``out``.

    ``agent`` is an :class:`Agent` or an ``AgentRef`` / registered name (built in each worker).
    ``workers=0`` runs in this process; ``workers>=1`` runs that many worker processes
    (``backend="local"``) or Ray actors (``backend="ray"``), which isolates crashes of the
    simulator or the agent.  With ``out`` set, episodes already in ``out/episodes.jsonl`` are skipped
    (``resume=False`` starts afresh; ``retry_errors`` reruns the ones that failed with an error).
    Returns (per-env summary, episode results in a fixed order).
    """
    from tqdm import tqdm

    from peria_bench import agents as agents_mod
    from peria_bench import provenance
    from peria_bench.agents import AgentRef, checkpoint_hash

    if planner is not None and planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; choose from {', '.join(PLANNERS)}")
    if backend not in ("local", "ray"):
        raise ValueError(f"unknown backend {backend!r}; choose local or ray")
    if isinstance(agent, str):
        agent = AgentRef(agent)
    seeds = [int(s) for s in ([seed] if isinstance(seed, int) else seed)]
    env_kwargs = dict(env_kwargs or {})
    ref = agent if isinstance(agent, AgentRef) else None
    config = {
        "agent": ref.name if ref else agent.name,
        "agent_target": ref.target if ref else f"{type(agent).__module__}:{type(agent).__qualname__}",
        "agent_kwargs": dict(ref.kwargs) if ref else {},
        "checkpoint": ref.checkpoint if ref else getattr(agent, "checkpoint", None),
        "env_ids": list(env_ids),
        "episodes": episodes,
        "seeds": seeds,
        "level": env_kwargs.get("level", "train"),
        "planner": planner,
        "env_kwargs": {k: v for k, v in sorted(env_kwargs.items())},
        "workers": workers,
        "backend": backend if workers else "inprocess",
        "command": command,
    }
    config["checkpoint_sha256"] = checkpoint_hash(config["checkpoint"])
    items = [
        WorkItem(e, s, i, images=save_images and s == seeds[0] and i == 0, video=video)
        for e in env_ids for s in seeds for i in range(episodes)
    ]
    done: dict[tuple[str, int, int], EpisodeResult] = {}
    log_path = out / "episodes.jsonl" if out is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        run_json = out / "run.json"
        logged = {**config, "env_code_sha256": provenance.env_code_hash()}
        if resume and run_json.exists() and log_path.exists():
            clash = _compatible(json.loads(run_json.read_text()), logged)
            if clash:
                raise ValueError(f"{out} holds episodes of a different run (differs in {', '.join(clash)}); "
                                 "use another --out or --fresh")
            wanted = {it.key for it in items}
            done = {r.key: r for r in read_log(log_path) if r.key in wanted and not (retry_errors and r.error)}
        elif log_path.exists():
            log_path.unlink()
        run_json.write_text(json.dumps(logged, indent=2, sort_keys=True, default=list) + "\n")
    pending = [it for it in items if it.key not in done]
    new: list[EpisodeResult] = []
    log = None
    if log_path is not None:
        log = open(log_path, "a")
        if log.tell() and not log_path.read_bytes().endswith(b"\n"):
            log.write("\n")  # a line cut short by a kill stays unparsable and is skipped
    bar = tqdm(total=len(items), initial=len(done), disable=not progress, desc=config["agent"], unit="ep", smoothing=0.1)
    t0 = time.time()

    def on_result(r: EpisodeResult) -> None:
        new.append(r)
        if log is not None:
            log.write(json.dumps(asdict(r)) + "\n")
            log.flush()
        bar.set_postfix_str(f"{task_name(r.env_id)} {'ok' if r.success else ('error' if r.error else 'fail')}")
        bar.update(1)

    agent_info: dict[str, Any] = {}
    try:
        if pending:
            cfg = RunConfig(env_kwargs=env_kwargs, planner=planner, out=str(out) if out is not None else None)
            if workers <= 0:
                agent_obj = agent.build() if isinstance(agent, AgentRef) else agent
                agent_info = run_inprocess(agent_obj, cfg, pending, on_result)
            else:
                blob = pickle.dumps(agent)
                if backend == "ray":
                    agent_info = run_ray(blob, cfg, pending, workers, on_result, address=ray_address,
                                         episode_timeout=episode_timeout)
                else:
                    agent_info = run_local(blob, cfg, pending, workers, on_result, episode_timeout=episode_timeout)
    finally:
        bar.close()
        if log is not None:
            log.close()
    wall = time.time() - t0
    if not agent_info:  # nothing ran in this invocation: read the declared spec off the class
        try:
            obj = agent if not isinstance(agent, AgentRef) else agents_mod.load_class(agent.name)
            if isinstance(getattr(obj, "spec", None), AgentSpec):
                agent_info = {"name": config["agent"], "spec": _agent_info_spec(obj.spec)}
        except ValueError:
            pass
    by_key = dict(done)
    by_key.update({r.key: r for r in new})
    results = [by_key[it.key] for it in items if it.key in by_key]
    summary = summarize(results)
    if out is not None:
        payload: dict[str, Any] = dict(summary)
        payload["aggregate"] = aggregate(summary, seeds)
        payload["config"] = config
        prov = provenance.collect(config, agent_info or None)
        prov["semantic_similarity"] = metrics.semantic_version()
        now = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        # every invocation that wrote into this folder, so a resumed run names all code that ran episodes
        previous = _previous_invocations(out / "results.json") if done else []
        prov["invocations"] = previous + [{
            "git_revision": prov["git_revision"], "git_dirty": prov["git_dirty"], "command": command,
            "episodes_run": len(new), "wall_seconds": round(wall, 2), "finished_utc": now,
            "workers": workers, "backend": config["backend"], "env_code_sha256": prov["envs"]["env_code_sha256"],
        }]
        payload["provenance"] = prov
        payload["timing"] = {"wall_seconds_this_invocation": round(wall, 2), "episodes_this_invocation": len(new),
                             "episodes_resumed": len(done), "finished_utc": now,
                             "wall_seconds_total": round(sum(i["wall_seconds"] for i in prov["invocations"]), 2)}
        payload["schema"] = RESULTS_SCHEMA
        (out / "results.json").write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n")
    return summary, results


# ----------------------------------------------------------------------------- summaries
def _plan_summary(rs: list[EpisodeResult]) -> dict[str, Any] | None:
    steps = [s for r in rs for s in r.plan_steps if s.get("gt_subinstruction")]
    if not steps:
        return None
    out: dict[str, Any] = {"steps": len(steps)}
    if any(s.get("subinstruction") for s in steps):
        out["token_accuracy"] = float(np.mean([metrics.token_accuracy(s.get("subinstruction"), s["gt_subinstruction"]) for s in steps]))
        out["semantic_similarity"] = float(np.mean([metrics.semantic_similarity(s.get("subinstruction"), s["gt_subinstruction"]) for s in steps]))
    img = [s for s in steps if "ssim" in s]
    if img:
        out["image_steps"] = len(img)
        out["subgoal_ssim"] = float(np.mean([s["ssim"] for s in img]))
        out["subgoal_psnr"] = float(np.mean([s["psnr"] for s in img]))
    agree = scored = 0
    for r in rs:
        a, n = metrics.retrieval_consistency(r.plan_steps)
        agree, scored = agree + a, scored + n
    if scored:
        out["consistency"] = agree / scored
        out["consistency_steps"] = scored
    return out


def summarize(results: list[EpisodeResult]) -> dict[str, Any]:
    """Per env id: success rate (with a Wilson 95% interval), progress, per-seed numbers, mean ± std
    over seeds, success by horizon length, and plan metrics for agents that expose plans."""
    by_env: dict[str, list[EpisodeResult]] = defaultdict(list)
    for r in results:
        by_env[r.env_id].append(r)
    out: dict[str, Any] = {}
    for env_id, rs in by_env.items():
        k = sum(r.success for r in rs)
        lo, hi = metrics.wilson_interval(k, len(rs))
        per_seed: dict[str, Any] = {}
        for s in sorted({r.run_seed for r in rs}):
            sr = [r for r in rs if r.run_seed == s]
            per_seed[str(s)] = {
                "episodes": len(sr),
                "successes": sum(r.success for r in sr),
                "success_rate": float(np.mean([r.success for r in sr])),
                "mean_progress": float(np.mean([r.progress for r in sr])),
            }
        sm, ss = metrics.mean_std([v["success_rate"] for v in per_seed.values()])
        pm, ps = metrics.mean_std([v["mean_progress"] for v in per_seed.values()])
        by_h: dict[str, dict[str, int]] = {}
        for r in sorted(rs, key=lambda r: r.horizon):
            h = by_h.setdefault(str(r.horizon), {"episodes": 0, "successes": 0})
            h["episodes"] += 1
            h["successes"] += int(r.success)
        reasons: dict[str, int] = defaultdict(int)
        for r in rs:
            if r.error:
                reasons[r.error.splitlines()[0][:160]] += 1
        entry: dict[str, Any] = {
            "episodes": len(rs),
            "successes": k,
            "success_rate": k / len(rs),
            "success_ci95": [lo, hi],
            "success_mean_over_seeds": sm,
            "success_std_over_seeds": ss,
            "mean_progress": float(np.mean([r.progress for r in rs])),
            "progress_mean_over_seeds": pm,
            "progress_std_over_seeds": ps,
            "mean_steps": float(np.mean([r.steps for r in rs])),
            "mean_horizon": float(np.mean([r.horizon for r in rs])),
            "errors": sum(r.error is not None for r in rs),
            "error_reasons": dict(sorted(reasons.items())),
            "seconds_per_episode": float(np.mean([r.seconds for r in rs])),
            "seeds": per_seed,
            "by_horizon": by_h,
            "domain": next((r.domain for r in rs if r.domain), ""),
            "family": next((r.family for r in rs if r.family), ""),
            "level": next((r.level for r in rs), "train"),
            "planner": next((r.planner for r in rs), None),
        }
        plans = _plan_summary(rs)
        if plans is not None:
            entry["plans"] = plans
        out[env_id] = entry
    return out


def aggregate(summary: dict[str, Any], seeds: list[int]) -> dict[str, Any]:
    """Per family and domain: success averaged over its tasks for each seed, then mean ± std over seeds."""
    groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for s in summary.values():
        groups[f"{s['domain']}/{s['family']}"].append(s)
        groups[f"{s['domain']}/*"].append(s)
    out = {}
    for name, tasks in sorted(groups.items()):
        per_seed = []
        for seed in seeds:
            rates = [t["seeds"][str(seed)]["success_rate"] for t in tasks if str(seed) in t["seeds"]]
            if rates:
                per_seed.append(float(np.mean(rates)))
        m, sd = metrics.mean_std(per_seed)
        out[name] = {"tasks": len(tasks), "success_per_seed": per_seed, "success_mean": m, "success_std": sd}
    return out
