"""What every trainer behind ``peria-bench train --agent NAME`` shares.

A trainer is a :class:`Trainer` registered under the entry-point group ``peria_bench.trainers``:
it adds its own options to the common ones (:func:`add_common_arguments`: ``--data --out --steps
--batch --seed --device``) and trains into a checkpoint folder.  The helpers here give every
trainer the same contract: refuse an ``--out`` that is not its own resumable run
(:func:`check_out_folder`), write ``train_log.jsonl`` and a loss-curve PNG (:func:`write_log`,
:func:`plot_losses`), and record the budget in the checkpoint's config (:func:`budget`).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

LOG_FILE = "train_log.jsonl"
CURVES_FILE = "loss_curves.png"


@dataclass(frozen=True)
class Trainer:
    """A registered trainer: ``add_arguments(parser)`` adds its options (the common ones included),
    ``train(args)`` trains or resumes and returns the checkpoint folder."""

    name: str
    description: str
    add_arguments: Callable[[argparse.ArgumentParser], argparse.ArgumentParser]
    train: Callable[[argparse.Namespace], Path]


def add_common_arguments(p: argparse.ArgumentParser, steps: int = 1000, batch: int = 8) -> argparse.ArgumentParser:
    """The options every trainer takes."""
    p.add_argument("--data", required=True, help="PERIA dataset folder(s), comma-separated (peria-bench collect)")
    p.add_argument("--out", required=True, help="checkpoint folder (resumed if it holds this trainer's state with the same settings)")
    p.add_argument("--steps", type=int, default=steps, help="optimizer steps")
    p.add_argument("--batch", "--batch-size", dest="batch_size", type=int, default=batch, help="examples per optimizer step")
    p.add_argument("--seed", type=int, default=0, help="initialisation, batch order and augmentation seed")
    p.add_argument("--device", default="cpu", help="cpu (default), cuda, cuda:N or auto (cuda when present)")
    p.add_argument("--threads", type=int, default=1, help="torch intra-op CPU threads")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def resolve_device(name: str) -> str:
    """A torch device string; a clear error when CUDA is asked for and absent."""
    import torch

    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ValueError(f"--device {name}: no CUDA device is available here (use --device cpu)")
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")  # deterministic cuBLAS
    elif name != "cpu":
        raise ValueError(f"unknown --device {name!r}; choose cpu, cuda, cuda:N or auto")
    return name


def check_args(args: argparse.Namespace) -> None:
    """Common option checks, before anything is read or written."""
    if args.steps < 1:
        raise ValueError(f"--steps must be >= 1, got {args.steps}")
    if args.batch_size < 1:
        raise ValueError(f"--batch must be >= 1, got {args.batch_size}")
    missing = [d for d in str(args.data).split(",") if d and not Path(d).is_dir()]
    if missing:
        raise ValueError(f"--data: no dataset folder at {', '.join(missing)} (make one with peria-bench collect)")


def check_out_folder(out: Path, state_file: Path) -> None:
    """Refuse an existing non-empty ``out`` that holds no resumable state of this trainer."""
    if out.is_dir() and any(out.iterdir()) and not state_file.is_file():
        raise ValueError(f"{out} exists and is not a resumable checkpoint of this trainer (no {state_file.relative_to(out)}); "
                         "use another --out")


def processor() -> str:
    """The processor's model name (results of CPU training and simulation depend on it)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def budget(args: argparse.Namespace, step: int, wall: float, cpu: float, device: str) -> dict[str, Any]:
    """The training budget, as written into a checkpoint's config (equal budgets make fair comparisons)."""
    import torch

    return {"steps": step, "batch": args.batch_size, "examples": step * args.batch_size,
            "wall_seconds": round(wall, 1), "cpu_seconds": round(cpu, 1), "device": device,
            "threads": args.threads, "seed": args.seed, "torch": torch.__version__, "processor": processor()}


def write_log(out: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """``train_log.jsonl``: one JSON object per logged step (``kind`` train or val), rewritten whole."""
    path = out / LOG_FILE
    tmp = path.with_suffix(".tmp")
    tmp.write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))
    os.replace(tmp, path)
    return path


def plot_losses(rows: Sequence[dict[str, Any]], path: Path, keys: Sequence[str], title: str) -> bool:
    """Train and validation curves of ``keys`` against the step (log scale); False without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no loss-curve PNG (pip install matplotlib)", file=sys.stderr)
        return False
    tr = [h for h in rows if h["kind"] == "train"]
    va = [h for h in rows if h["kind"] == "val"]
    fig, axes = plt.subplots(1, len(keys), figsize=(5 * len(keys), 3.6), squeeze=False)
    for ax, key in zip(axes[0], keys):
        if tr:
            ax.plot([h["step"] for h in tr], [h[key] for h in tr], lw=0.8, alpha=0.8, label="train")
        if va:
            ax.plot([h["step"] for h in va], [h[key] for h in va], "o-", ms=3, label="val (test split)")
        ax.set_title(key)
        ax.set_xlabel("step")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
        if tr or va:
            ax.legend()
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True
