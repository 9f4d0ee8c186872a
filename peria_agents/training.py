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

    def main(self, argv: list[str] | None = None, prog: str | None = None, description: str | None = None) -> int:
        """``python -m <module>``: parse, train, and turn a refusal (``ValueError``) into one line."""
        p = self.add_arguments(argparse.ArgumentParser(prog=prog, description=description or self.description))
        args = p.parse_args(argv)
        try:
            self.train(args)
        except ValueError as exc:
            raise SystemExit(f"error: {exc}") from None
        return 0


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


# ---------------------------------------------------------------------- schedule, batches and state, shared by trainers
STATE_DIR = "train_state"


def lr_at(step: int, args: argparse.Namespace) -> float:
    """Linear warmup, then cosine decay to 10% of the peak at ``--steps`` (a function of the step only)."""
    import math

    if step < args.warmup:
        return args.lr * (step + 1) / args.warmup
    t = min(1.0, (step - args.warmup) / max(1, args.steps - args.warmup))
    return args.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * t)))


def batch_indices(step: int, bs: int, n: int, seed: int) -> list[int]:
    """Items of optimizer step ``step``: positions step*bs .. step*bs+bs-1 of per-epoch permutations
    drawn from (seed, epoch), so a batch depends on the step only, never on an interruption."""
    import torch

    out, perms = [], {}
    for p in range(step * bs, step * bs + bs):
        e = p // n
        if e not in perms:
            perms[e] = torch.randperm(n, generator=torch.Generator().manual_seed(seed * 1_000_003 + e)).tolist()
        out.append(perms[e][p % n])
    return out


def write_json(path: Path, obj: Any) -> None:
    """Write JSON through a temp file and a rename (a kill leaves the old file or the new one)."""
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    os.replace(tmp, path)


def save_optimizer(opt: Any, path: Path) -> None:
    """An optimizer's state as safetensors (no pickle), param groups in the metadata."""
    import torch

    from peria_agents.components.component_io import save_weights

    sd = opt.state_dict()
    tensors = {}
    for pid, st in sd["state"].items():
        for k, v in st.items():
            tensors[f"{pid}.{k}"] = (v if torch.is_tensor(v) else torch.tensor(v)).detach().cpu().contiguous()
    save_weights(path, tensors, metadata={"param_groups": json.dumps(sd["param_groups"])})


def load_optimizer(opt: Any, path: Path) -> None:
    """The inverse of :func:`save_optimizer` (tensors move to the parameters' device)."""
    from safetensors import safe_open

    state: dict[int, dict[str, Any]] = {}
    with safe_open(str(path), "pt") as f:
        groups = json.loads(f.metadata()["param_groups"])
        for key in f.keys():
            pid, name = key.split(".", 1)
            state.setdefault(int(pid), {})[name] = f.get_tensor(key)
    opt.load_state_dict({"state": state, "param_groups": groups})


def load_state(out: Path, settings: dict[str, Any]) -> dict[str, Any] | None:
    """The saved training state of ``out`` to resume from (``None``: start afresh).

    Refuses (``ValueError``) an ``out`` that holds something else, or a run with other settings.
    """
    state_dir, old = out / STATE_DIR, out / (STATE_DIR + ".old")
    if not state_dir.exists() and (old / "state.json").is_file():
        os.replace(old, state_dir)  # killed between the two renames of a save
    check_out_folder(out, state_dir / "state.json")
    if not (state_dir / "state.json").is_file():
        return None
    state = json.loads((state_dir / "state.json").read_text())
    if state["settings"] != settings:
        diff = {k: (state["settings"].get(k), v) for k, v in settings.items() if state["settings"].get(k) != v}
        raise ValueError(f"{out} holds a run with other settings {diff}; use another --out")
    return state


def save_state(out: Path, write: Callable[[Path], None]) -> None:
    """Write a training state whole into a new folder (``write(folder)``) and swap it in for
    ``out/train_state``, so a run killed at any moment leaves the previous state or the new one."""
    import shutil

    state_dir, tmp, old = out / STATE_DIR, out / (STATE_DIR + ".tmp"), out / (STATE_DIR + ".old")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    write(tmp)
    if state_dir.exists():
        shutil.rmtree(old, ignore_errors=True)
        os.replace(state_dir, old)
    os.replace(tmp, state_dir)
    shutil.rmtree(old, ignore_errors=True)
