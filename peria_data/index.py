"""A collection folder's index (``dataset.json``: its shards and per-task counts) and the summary
table ``peria-bench collect`` prints at the end."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from peria_data import format as fmt
from peria_data import writing

if TYPE_CHECKING:
    from peria_data.collect import CollectConfig, Summary


def task_counts(cfg: CollectConfig) -> dict[str, dict[str, Any]]:
    """Per task: demos kept and failed, train / test, steps and horizon summed, shards (from the sidecars)."""
    out: dict[str, dict[str, Any]] = {}
    for env_id in cfg.env_ids:
        out[env_id] = {"kept": 0, "failed": 0, "train": 0, "test": 0, "steps": 0, "horizon": 0, "shards": 0}
    from peria_data.collect import plan_units

    for u in plan_units(cfg):
        _, js = fmt.shard_paths(cfg.out, u.env_id, u.shard)
        meta = fmt.read_sidecar(js)
        t = out[u.env_id]
        t["shards"] += 1
        t["kept"] += meta["peria"]["kept"]
        t["failed"] += meta["peria"]["failed"]
        for e in meta["episodes"]:
            t[e["split"]] += 1
            t["steps"] += e["elapsed_steps"]
            t["horizon"] += e["info"]["horizon"]
    return out


def write_index(cfg: CollectConfig) -> None:
    """``dataset.json``: the shards and counts of the folder (deterministic: no timings)."""
    from peria_data.collect import plan_units

    counts = task_counts(cfg)
    shards = {
        env_id: [str(fmt.shard_paths(".", u.env_id, u.shard)[0]) for u in plan_units(cfg) if u.env_id == env_id]
        for env_id in cfg.env_ids
    }
    index = {
        "format": fmt.FORMAT,
        "format_version": fmt.FORMAT_VERSION,
        "config": cfg.content_config(),
        "episodes_per_task": cfg.episodes,
        "tasks": {e: {**counts[e], "files": shards[e]} for e in cfg.env_ids},
        "demos": sum(c["kept"] for c in counts.values()),
        "failed": sum(c["failed"] for c in counts.values()),
    }
    # merge tasks collected into the same folder by earlier runs with other --tasks
    path = Path(cfg.out) / fmt.INDEX_FILE
    if path.exists():
        try:
            old = json.loads(path.read_text())
            for e, v in old.get("tasks", {}).items():
                index["tasks"].setdefault(e, v)
            index["demos"] = sum(v["kept"] for v in index["tasks"].values())
            index["failed"] = sum(v["failed"] for v in index["tasks"].values())
        except (json.JSONDecodeError, KeyError):
            pass
    index["tasks"] = dict(sorted(index["tasks"].items()))
    writing.commit_bytes(path, (json.dumps(index, indent=2, sort_keys=True) + "\n").encode())


def print_summary(summary: Summary, out: str) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{out}: {summary.demos} demos kept, {summary.failed} failed oracle episodes excluded")
    for col in ("task", "demos", "train", "test", "failed", "mean steps", "mean horizon"):
        table.add_column(col, justify="left" if col == "task" else "right")
    for env_id, t in summary.per_task.items():
        n = max(t["kept"], 1)
        table.add_row(
            env_id,
            str(t["kept"]),
            str(t["train"]),
            str(t["test"]),
            str(t["failed"]),
            f"{t['steps'] / n:.1f}",
            f"{t['horizon'] / n:.1f}",
        )
    Console(width=None if sys.stdout.isatty() else 120).print(table)
    rate = ""
    if summary.episodes_now and summary.seconds > 0:
        n = summary.episodes_now
        rate = (
            f": {n} episode{'s' * (n != 1)} in {summary.seconds:.1f} s including env creation "
            f"({60 * n / summary.seconds:.1f} per minute)"
        )
    print(
        f"{summary.units_done_now} shard(s) collected now{rate}; {summary.units_skipped} were already complete "
        f"({summary.backend} backend, {summary.workers} worker(s))"
    )
