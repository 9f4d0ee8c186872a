"""Collect oracle demonstrations into a PERIA dataset (``peria-bench collect``).

The work is cut into units of one (task, shard): a shard holds the episodes with indices
``[k * shard_size, (k + 1) * shard_size)`` of one task, and each episode's reset seed depends only
on (collection seed, env id, episode index) (``peria_envs.splits.episode_seed``).  A unit's output
is therefore a pure function of the configuration, whichever process or machine runs it and in
whatever order; that is what makes ``--workers K``, ``--backend ray`` and a resumed run give the
same files as one uninterrupted process.  A shard is written to a temp file and renamed into place
(HDF5 first, then the JSON sidecar as commit marker), so a killed run leaves either a whole shard
or nothing, and the next run does only the shards that are missing.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from peria_data import format as fmt
from peria_data import writing
from peria_data.index import print_summary, task_counts, write_index
from peria_data.rollout import FAULT_ENV, rollout
from peria_envs.env_cache import EnvCache
from peria_envs.workers import WorkerPool

BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class CollectConfig:
    """Everything that determines a dataset's content (``out`` and ``episodes`` aside).

    ``episodes`` may grow between runs of the same folder (new shards are added, a last partial
    shard is redone); any other difference is refused so a folder never mixes two collections.
    """

    out: str
    env_ids: tuple[str, ...]
    episodes: int
    seed: int = 0
    level: str = "train"
    image_size: tuple[int, int] = (128, 96)
    views: tuple[str, ...] = ("top", "front")
    obs_mode: str = "rgb"
    shard_size: int = 10
    compression: str = "gzip"

    def env_kwargs(self) -> dict[str, Any]:
        return {
            "level": self.level,
            "image_size": list(self.image_size),
            "views": list(self.views),
            "obs_mode": self.obs_mode,
        }  # control_mode: each env's own primitive (PRIMITIVE), recorded per episode in the sidecar

    def make_kwargs(self) -> dict[str, Any]:
        """``env_kwargs`` as ``gym.make`` takes them (tuples where the JSON form has lists)."""
        kw = self.env_kwargs()
        kw["image_size"] = tuple(kw["image_size"])
        kw["views"] = tuple(kw["views"])
        return kw

    def content_config(self) -> dict[str, Any]:
        """The part of the configuration stored in every shard and checked on resume."""
        return {
            "seed": self.seed,
            "shard_size": self.shard_size,
            "compression": self.compression,
            "env_kwargs": self.env_kwargs(),
            "seed_rule": "peria_bench.harness.episode_seed(seed, env_id, episode_id)",
            "split_rule": f"peria_data.format.split_of(layout_seed), {100 - fmt.TEST_PERCENT}/{fmt.TEST_PERCENT}",
        }


@dataclass(frozen=True)
class WorkUnit:
    env_id: str
    shard: int
    episode_ids: tuple[int, ...]


@dataclass
class UnitResult:
    """What a worker reports for one unit (timings are not part of the dataset's content)."""

    env_id: str
    shard: int
    kept: int
    failed: int
    steps: int
    seconds: float
    failures: list[dict[str, Any]] = field(default_factory=list)
    h5_bytes: bytes | None = None  # set by workers whose disk is not the dataset's (Ray)
    json_bytes: bytes | None = None


@dataclass
class Summary:
    """Counts over the whole dataset folder, plus what this run did and how long it took."""

    per_task: dict[str, dict[str, Any]]
    units_done_now: int
    units_skipped: int
    seconds: float
    workers: int
    backend: str
    episodes_now: int = 0

    @property
    def demos(self) -> int:
        return sum(t["kept"] for t in self.per_task.values())

    @property
    def failed(self) -> int:
        return sum(t["failed"] for t in self.per_task.values())


# ====================================================================== planning
def plan_units(cfg: CollectConfig) -> list[WorkUnit]:
    """All units of the configuration, task-major (consecutive units share a worker's env)."""
    units = []
    for env_id in cfg.env_ids:
        for k, start in enumerate(range(0, cfg.episodes, cfg.shard_size)):
            units.append(WorkUnit(env_id, k, tuple(range(start, min(start + cfg.shard_size, cfg.episodes)))))
    return units


def unit_done(cfg: CollectConfig, unit: WorkUnit) -> bool:
    """A unit is done when its sidecar is committed, matches the configuration and its HDF5 checks out."""
    h5, js = fmt.shard_paths(cfg.out, unit.env_id, unit.shard)
    if not js.exists() or not h5.exists():
        return False
    try:
        meta = fmt.read_sidecar(js)
    except fmt.DatasetError:
        return False
    p = meta["peria"]
    if p["config"] != cfg.content_config() or tuple(p["episode_ids"]) != unit.episode_ids:
        return False
    return h5.stat().st_size == p["h5_bytes"]


def prepare_output(cfg: CollectConfig) -> None:
    """Create the folder, refuse a folder of another collection, remove a killed run's temp files."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / fmt.CONFIG_FILE
    want = {"format": fmt.FORMAT, "format_version": fmt.FORMAT_VERSION, **cfg.content_config()}
    if path.exists():
        have = json.loads(path.read_text())
        if have != want:
            diff = sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
            raise SystemExit(
                f"error: {out} holds a collection with other settings ({', '.join(diff)} differ); "
                "use another --out or the same arguments to resume it"
            )
    else:
        writing.commit_bytes(path, (json.dumps(want, indent=2, sort_keys=True) + "\n").encode())
    for tmp in out.glob("*/.*.tmp-*"):
        tmp.unlink(missing_ok=True)


# ====================================================================== one unit
#: the envs of collections run in this process (a worker process has its own cache)
_PROCESS_ENVS = EnvCache()


def run_unit(
    cfg: CollectConfig,
    unit: WorkUnit,
    envs: EnvCache | None = None,
    tick: Callable[[int], None] | None = None,
    commit_to: str | None = None,
) -> UnitResult:
    """Roll out one unit's episodes and write its shard.

    ``commit_to``: the dataset folder to commit into; ``None`` returns the files' bytes in the
    result instead (for workers on machines that do not see the folder).  The HDF5 file is always
    written to disk first, so both ways give byte-identical files.
    """
    from peria_envs.splits import episode_seed

    envs = envs or _PROCESS_ENVS
    env = envs.get(unit.env_id, cfg.make_kwargs())
    t0 = time.perf_counter()
    kept: list[fmt.EpisodeData] = []
    failed: list[fmt.FailedEpisode] = []
    for i in unit.episode_ids:
        r = rollout(env, unit.env_id, i, episode_seed(cfg.seed, unit.env_id, i), cfg.level)
        (kept if isinstance(r, fmt.EpisodeData) else failed).append(r)
        if tick is not None:
            tick(1)
    meta = {"env_id": unit.env_id, "shard": unit.shard, "episode_ids": unit.episode_ids, "config": cfg.content_config(),
            "control_mode": env.unwrapped.primitive_name}
    h5_final, js_final = fmt.shard_paths(commit_to or tempfile.gettempdir(), unit.env_id, unit.shard)
    if commit_to is not None:
        h5_final.parent.mkdir(parents=True, exist_ok=True)
        tmp_dir = h5_final.parent
    else:
        tmp_dir = Path(tempfile.mkdtemp(prefix="peria-shard-"))
    tmp = tmp_dir / f".{h5_final.name}.tmp-{os.getpid()}"
    try:
        writing.write_shard_h5(tmp, meta, kept, cfg.compression)
        h5_bytes = tmp.read_bytes()
        js_bytes = (json.dumps(writing.sidecar(meta, kept, failed, h5_bytes), indent=1, sort_keys=True) + "\n").encode()
        result = UnitResult(
            unit.env_id,
            unit.shard,
            len(kept),
            len(failed),
            sum(e.steps for e in kept),
            time.perf_counter() - t0,
            [f.to_json() for f in failed],
        )
        if commit_to is not None:
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, h5_final)  # HDF5 first, then the sidecar: the sidecar marks the commit
            writing.commit_bytes(js_final, js_bytes)
        else:
            result.h5_bytes, result.json_bytes = h5_bytes, js_bytes
    finally:
        tmp.unlink(missing_ok=True)
        if commit_to is None:
            tmp_dir.rmdir()
    return result


def commit_result(cfg: CollectConfig, result: UnitResult) -> None:
    """Write a unit's returned bytes into the dataset folder (HDF5, then the sidecar)."""
    if result.h5_bytes is None or result.json_bytes is None:
        return
    h5, js = fmt.shard_paths(cfg.out, result.env_id, result.shard)
    writing.commit_bytes(h5, result.h5_bytes)
    writing.commit_bytes(js, result.json_bytes)
    result.h5_bytes = result.json_bytes = None


# ====================================================================== local processes
class _Worker:
    """What a collection worker process holds (the shared pool of ``peria_envs.workers`` runs it)."""

    def __init__(self, cfg: CollectConfig):
        self.cfg = cfg
        self.envs = EnvCache()

    def close(self) -> None:
        self.envs.close()


def _init_worker(cfg: CollectConfig) -> tuple[_Worker, None]:
    return _Worker(cfg), None


def _worker_run(worker: _Worker, unit: WorkUnit, report: Callable[[int], None]) -> UnitResult:
    return run_unit(worker.cfg, unit, envs=worker.envs, tick=report, commit_to=worker.cfg.out)


def _run_local(cfg: CollectConfig, units: list[WorkUnit], workers: int, on_result: Callable, tick: Callable) -> None:
    """One process runs the units in order; more run on the worker pool the harness uses too.

    A worker's exception is raised here; a worker that dies (killed, out of memory) raises
    ``WorkerDied`` (a ``BrokenProcessPool``): the shards finished so far are kept.
    """
    if workers <= 1:
        for u in units:
            on_result(run_unit(cfg, u, tick=tick, commit_to=cfg.out))
        return
    if units:
        WorkerPool(_init_worker, (cfg,), _worker_run, workers, on_progress=tick).run(units, on_result)


# ====================================================================== entry point
def collect(
    cfg: CollectConfig, workers: int = 1, backend: str = "local", progress: bool = True, ray_address: str | None = None
) -> Summary:
    """Collect (or finish collecting) the dataset ``cfg`` describes; returns the whole folder's counts."""
    from tqdm import tqdm

    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    if cfg.episodes < 1 or cfg.shard_size < 1 or workers < 1:
        raise ValueError("episodes, shard_size and workers must be >= 1")
    prepare_output(cfg)
    units = plan_units(cfg)
    todo = [u for u in units if not unit_done(cfg, u)]
    t0 = time.perf_counter()
    bar = tqdm(
        total=sum(len(u.episode_ids) for u in todo),
        disable=not progress,
        unit="demo",
        desc="collect",
        dynamic_ncols=True,
    )
    failed_now = 0

    def tick(n: int) -> None:
        bar.update(n)

    def on_result(r: UnitResult) -> None:
        nonlocal failed_now
        commit_result(cfg, r)
        failed_now += r.failed
        bar.set_postfix_str(f"{r.env_id.split('/')[-1]}#{r.shard} failed {failed_now}")
        if backend == "ray":
            bar.update(r.kept + r.failed)
        with open(Path(cfg.out) / fmt.RUN_LOG, "a") as log:
            log.write(json.dumps({k: v for k, v in asdict(r).items() if not k.endswith("_bytes")}) + "\n")

    try:
        if backend == "ray":
            from peria_data import ray_backend

            ray_backend.run_units(cfg, todo, workers, on_result, address=ray_address)
        else:
            _run_local(cfg, todo, workers, on_result, tick)
    finally:
        bar.close()
    write_index(cfg)
    return Summary(
        task_counts(cfg),
        len(todo),
        len(units) - len(todo),
        time.perf_counter() - t0,
        workers,
        backend,
        sum(len(u.episode_ids) for u in todo),
    )


def main(args) -> int:
    """``peria-bench collect`` (``args`` from ``peria_bench.cli``)."""
    from peria_envs.registration import select

    try:
        env_ids = tuple(select(args.tasks))
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    cfg = CollectConfig(
        out=str(args.out),
        env_ids=env_ids,
        episodes=int(args.episodes),
        seed=int(args.seed),
        level=str(args.level),
        image_size=(int(args.image_size[0]), int(args.image_size[1])),
        obs_mode=str(args.obs_mode),
        shard_size=int(args.shard_size),
        compression=str(args.compression),
    )
    try:
        summary = collect(
            cfg, workers=int(args.workers), backend=str(args.backend), ray_address=getattr(args, "ray_address", None)
        )
    except KeyboardInterrupt:
        print("interrupted: finished shards are kept; rerun the same command to continue", file=sys.stderr)
        return 130
    except Exception:
        traceback.print_exc()
        print("collection stopped: finished shards are kept; rerun the same command to continue", file=sys.stderr)
        return 1
    print_summary(summary, cfg.out)
    return 0


__all__ = [
    "FAULT_ENV",
    "CollectConfig",
    "EnvCache",
    "Summary",
    "UnitResult",
    "WorkUnit",
    "collect",
    "plan_units",
    "print_summary",
    "rollout",
    "run_unit",
    "write_index",
]
