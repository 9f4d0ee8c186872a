"""Dataset speed: oracle demos per minute with 1 and 2 collection workers, and DataLoader items per
second (0 and 2 workers) of the PyTorch datasets; writes the "Datasets" section of docs/performance.md.

Run:  .venv/bin/python benchmarks/dataset_speed.py --out docs/performance.md

The section is delimited by HTML comments and replaced in place on a rerun (appended the first
time); the rest of the file is left alone.  Collection wall times include starting the worker
processes and building the envs (seconds each), which a real collection pays once per worker and
task; the per-demo column excludes them (sum over shards of the time spent rolling out and
writing, from ``runs.jsonl``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

BEGIN = "<!-- dataset_speed:begin -->"
END = "<!-- dataset_speed:end -->"
TASKS = ("PERIA/PutBlockInMatchingBowl-v0", "PERIA/StackAllBlocks-v0", "PERIA/MoveColorBlocktoArea-v0")


def _cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def _git() -> str:
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain"], capture_output=True, text=True, check=False
        ).stdout.strip()
        return f"commit {rev}" + (" with uncommitted changes in the working tree" if dirty else "")
    except OSError:
        return "unknown"


def _cpu() -> float:
    """User + system CPU seconds of this process and of its finished children (the workers)."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def bench_collect(root: Path, workers: int, episodes: int, shard_size: int) -> dict:
    from peria_data import collect

    out = root / f"collect_w{workers}"
    shutil.rmtree(out, ignore_errors=True)
    cfg = collect.CollectConfig(str(out), TASKS, episodes, seed=0, shard_size=shard_size)
    load0 = os.getloadavg()[0]
    r0 = _cpu()
    t0 = time.perf_counter()
    s = collect.collect(cfg, workers=workers, progress=False)
    wall = time.perf_counter() - t0
    cpu = _cpu() - r0
    unit_s = sum(json.loads(line)["seconds"] for line in open(out / "runs.jsonl"))
    n = s.demos + s.failed
    return {
        "workers": workers,
        "episodes": n,
        "demos": s.demos,
        "failed": s.failed,
        "wall": wall,
        "per_min": 60 * n / wall,
        "cpu": cpu,
        "per_cpu_min": 60 * n / cpu,
        "unit_s_per_demo": unit_s / n,
        "load": (load0, os.getloadavg()[0]),
        "out": out,
    }


def bench_loader(root: Path, num_workers: int, kind: str, min_items: int, batch_size: int) -> dict:
    from torch.utils.data import DataLoader

    from peria_data import torch_datasets as td

    if kind == "steps (top+front, 128x96)":
        ds = td.DemoStepDataset(root, split=None, views=("top_rgb", "front_rgb"))
    elif kind == "steps (top+front, resized 224x224, float)":
        ds = td.DemoStepDataset(
            root, split=None, views=("top_rgb", "front_rgb"), image_size=(224, 224), float_images=True
        )
    elif kind == "scene captions":
        ds = td.CaptionDataset(root, kind="scene", split=None)
    else:
        ds = td.VQADataset(root, split=None)
    td.close_files()
    loader = DataLoader(
        ds, batch_size=batch_size, shuffle=True, num_workers=num_workers, persistent_workers=num_workers > 0
    )
    n = 0
    next(iter(loader))  # start the workers and open the files before timing
    t0 = time.perf_counter()
    while n < min_items:
        for b in loader:
            n += len(b["env_id"])
    dt = time.perf_counter() - t0
    return {"kind": kind, "num_workers": num_workers, "items": n, "len": len(ds), "per_s": n / dt}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=8, help="episodes per task and per collection run")
    ap.add_argument("--shard-size", type=int, default=2)
    ap.add_argument("--min-items", type=int, default=2000, help="items read per DataLoader measurement")
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--out", default="docs/performance.md", help="markdown file to update ('' to only print)")
    ap.add_argument("--keep", default=None, help="keep the collected data in this folder")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="peria-dataset-speed-"))
    root.mkdir(parents=True, exist_ok=True)
    load_before = os.getloadavg()
    coll = [bench_collect(root, w, args.episodes, args.shard_size) for w in (1, 2)]
    data = coll[0]["out"]
    kinds = ("steps (top+front, 128x96)", "steps (top+front, resized 224x224, float)", "scene captions", "VQA")
    loads = [bench_loader(data, nw, k, args.min_items, args.batch_size) for k in kinds for nw in (0, 2)]
    load_after = os.getloadavg()
    from peria_data.card import dataset_card

    card = dataset_card(data)

    lines = [
        BEGIN,
        "## Datasets",
        "",
        "Generated by `benchmarks/dataset_speed.py` (regenerate with the command below; it replaces only this "
        "section; `benchmarks/env_speed.py` rewrites the part above the first section marker and keeps this one).",
        "",
        f"- date: {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- machine: {_cpu_name()}, {os.cpu_count()} cores, **shared**: other jobs were running "
        f"(load average {load_before[0]:.2f} before, {load_after[0]:.2f} after), so absolute numbers and the "
        "1 -> 2 worker speed-up are lower bounds of what an idle machine gives",
        f"- command: `.venv/bin/python benchmarks/dataset_speed.py --episodes {args.episodes} --shard-size {args.shard_size} "
        f"--min-items {args.min_items} --out docs/performance.md`",
        f"- code: {_git()}",
        f"- collection: {', '.join(f'`{t}`' for t in TASKS)}, {args.episodes} episodes each, seed 0, shard size "
        f"{args.shard_size}, 128x96 top + front keyframes, gzip; local backend (spawn processes)",
        "",
        "### Collection: oracle demos per minute",
        "",
        "| workers | episodes | kept | failed | wall s | demos/min (wall) | CPU s | demos/CPU-min | CPU/wall | s/demo inside workers | load avg during |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for c in coll:
        lines.append(
            f"| {c['workers']} | {c['episodes']} | {c['demos']} | {c['failed']} | {c['wall']:.1f} | **{c['per_min']:.1f}** | "
            f"{c['cpu']:.1f} | {c['per_cpu_min']:.1f} | {c['cpu'] / c['wall']:.2f} | "
            f"{c['unit_s_per_demo']:.2f} | {c['load'][0]:.2f} -> {c['load'][1]:.2f} |"
        )
    speedup = coll[1]["per_min"] / coll[0]["per_min"]
    lines += [
        "",
        f"2 workers / 1 worker: {speedup:.2f}x (wall).  The two runs produce byte-identical files (tested in "
        "`tests/test_datasets.py`).  Wall time includes starting the worker processes (importing torch, ManiSkill, "
        "SAPIEN) and building one env per task and worker.  CPU s counts this process and its workers (user + "
        "system), so CPU/wall is the number of cores the run actually got: on a machine shared with other jobs it "
        "stays below the number of workers, and demos/CPU-min is the rate on a core of its own.  "
        '"s/demo inside workers" is the wall time a worker spends per demo once its env exists (rollout, keyframe '
        "renders, annotations, compression, write), summed over shards.",
        "",
        "### PyTorch datasets: items per second",
        "",
        f"`DataLoader(batch_size={args.batch_size}, shuffle=True)` over the 1-worker collection above, at least "
        f"{args.min_items} items per row, after the first batch (worker start-up and file opening excluded); "
        "`torch.set_num_threads(1)`.",
        "",
        "| dataset | items in set | num_workers=0 items/s | num_workers=2 items/s |",
        "|---|---:|---:|---:|",
    ]
    for k in kinds:
        r0 = next(r for r in loads if r["kind"] == k and r["num_workers"] == 0)
        r2 = next(r for r in loads if r["kind"] == k and r["num_workers"] == 2)
        lines.append(f"| {k} | {r0['len']} | {r0['per_s']:.0f} | {r2['per_s']:.0f} |")
    lines += [
        "",
        "The VQA and caption sets build their text once, in the constructing process (not timed here); "
        "items then read one keyframe chunk each from HDF5 files that each process opened once.",
        "",
        "Dataset card of the benchmark collection:",
        "",
        *card.splitlines()[2:],
        END,
    ]
    section = "\n".join(lines) + "\n"
    print(section)
    if args.out:
        path = Path(args.out)
        doc = path.read_text() if path.exists() else "# Performance\n"
        if BEGIN in doc and END in doc:
            doc = doc[: doc.index(BEGIN)] + section.rstrip("\n") + doc[doc.index(END) + len(END) :]
        else:
            doc = doc.rstrip("\n") + "\n\n" + section
        path.write_text(doc)
    if not args.keep:
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
