"""The training loop the shared components' trainers share (``components/trainers.py``).

The contract of ``docs/agents.md``: refuse before writing (options, device, ``--out``, the
dataset's fields: the component's ``make`` reads its data before anything is saved); deterministic
for a seed (the model is initialised from ``--seed``; batch ``s`` is a function of (seed, s) only,
:func:`batch_indices`; a component's noise comes from :func:`step_generator`); resumable from the
last ``--save-every`` step with the same settings, bitwise equal to an uninterrupted run;
``train_log.jsonl``, ``loss_curves.png`` and the budget in ``config.json``'s ``extras.training``.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from peria_agents.training import (  # noqa: F401  (batch_indices, lr_at: the loop's public helpers)
    STATE_DIR,
    add_common_arguments,
    batch_indices,
    budget,
    check_args,
    load_optimizer,
    load_state,
    lr_at,
    plot_losses,
    resolve_device,
    save_optimizer,
    save_state,
    write_json,
    write_log,
)


def add_loop_arguments(p: argparse.ArgumentParser, steps: int, batch: int, lr: float) -> argparse.ArgumentParser:
    add_common_arguments(p, steps=steps, batch=batch)
    p.add_argument("--lr", type=float, default=lr, help="AdamW peak learning rate")
    p.add_argument("--warmup", type=int, default=100, help="linear warmup steps, then cosine decay to 10%% at --steps")
    p.add_argument("--weight-decay", type=float, default=0.01)
    p.add_argument("--size", choices=("default", "tiny"), default="default", help="tiny: a test-sized network")
    p.add_argument("--tokenizer", default=None,
                   help="a tokenizer checkpoint (folder or name; peria-bench train --agent tokenizer); default: train one on --data")
    p.add_argument("--limit-episodes", type=int, default=None, help="use only the first N training episodes")
    p.add_argument("--val-every", type=int, default=250)
    p.add_argument("--save-every", type=int, default=250)
    p.add_argument("--log-every", type=int, default=10)
    return p


def step_generator(seed: int, step: int) -> torch.Generator:
    """The CPU generator of one step's noise (diffusion timesteps, drops)."""
    return torch.Generator().manual_seed(seed * 7_919 + 17 * step + 1)


@dataclass
class Task:
    """What a component hands the loop: its model (``save``, ``cfg.extras``), a step's losses, validation."""

    model: torch.nn.Module
    losses: Callable[[int, int, int], dict[str, torch.Tensor]]  # (step, rank, world) -> this rank's share
    validate: Callable[[], dict[str, float]] | None
    describe: str
    curve_keys: Sequence[str] = ("loss",)


def _save(out: Path, task: Task, opt: torch.optim.Optimizer, state: dict[str, Any], args: argparse.Namespace,
          device: str, title: str) -> None:
    task.model.cfg.extras["training"] = budget(args, state["step"], state["wall_seconds"], state["cpu_seconds"], device)
    meta = {"step": str(state["step"])}

    def write(folder: Path) -> None:
        task.model.save(folder, metadata=meta)
        save_optimizer(opt, folder / "optimizer.safetensors")
        write_json(folder / "state.json", state)

    save_state(out, write)
    task.model.save(out, metadata=meta)
    write_log(out, state["history"])
    plot_losses(state["history"], out / "loss_curves.png", task.curve_keys, title)


def _log_row(state: dict[str, Any], acc: dict[str, float], k_n: int, lr: float) -> dict[str, Any]:
    return {"kind": "train", "step": state["step"], "lr": lr, **{k: v / k_n for k, v in acc.items()},
            "wall_seconds": round(state["wall_seconds"], 1), "cpu_seconds": round(state["cpu_seconds"], 1)}


def distributed(device: str) -> tuple[int, int, str]:
    """(rank, world size, device) under ``torchrun`` (``WORLD_SIZE`` > 1: gloo on CPU, NCCL on CUDA), else (0, 1, device)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return 0, 1, device
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group("nccl" if device.startswith("cuda") else "gloo")
    if device.startswith("cuda"):
        device = f"cuda:{int(os.environ.get('LOCAL_RANK', '0'))}"
        torch.cuda.set_device(device)
    return dist.get_rank(), dist.get_world_size(), device


def _average(tensors: Sequence[torch.Tensor], world: int) -> None:
    """Mean over ranks, in place (what DistributedDataParallel does to gradients)."""
    if world > 1:
        import torch.distributed as dist

        flat = torch.cat([t.reshape(-1) for t in tensors])
        dist.all_reduce(flat)
        flat /= world
        o = 0
        for t in tensors:
            t.copy_(flat[o:o + t.numel()].view_as(t))
            o += t.numel()


def run(args: argparse.Namespace, settings: dict[str, Any], make: Callable[[Path | None, str], Task],
        title: str) -> Path:
    """Train or resume ``make``'s task into ``--out``; ``make(resume_folder_or_None, device)`` builds it
    (loading the model from the folder when resuming) and raises ``ValueError`` on unusable data.

    Under ``torchrun --nproc-per-node N`` every rank computes its rows of the same global batch
    (``--batch`` stays the global batch), gradients are averaged over ranks before the step, and
    only rank 0 validates and writes: the loss curve is the single-process one to float tolerance."""
    check_args(args)
    rank, world, device = distributed(resolve_device(args.device))
    if args.batch_size % world:
        raise ValueError(f"--batch {args.batch_size} is not a multiple of the {world} processes")
    torch.set_num_threads(max(1, args.threads))
    torch.use_deterministic_algorithms(True, warn_only=True)
    out = Path(args.out)
    state = load_state(out, settings)
    task = make(out / STATE_DIR if state else None, device)
    if state is None:
        state = {"settings": settings, "step": 0, "history": [], "wall_seconds": 0.0, "cpu_seconds": 0.0}
    params = [p for p in task.model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=args.lr, weight_decay=args.weight_decay)
    if state["step"]:
        load_optimizer(opt, out / STATE_DIR / "optimizer.safetensors")
    if rank:
        args.quiet = True
    if rank == 0:
        print(f"{task.describe}; {'resuming at step ' + str(state['step']) if state['step'] else 'from scratch'}", flush=True)
    from tqdm import tqdm

    bar = tqdm(total=args.steps, initial=state["step"], desc=title.split(" ")[0], unit="step", disable=args.quiet)
    t0, c0, base_wall, base_cpu = time.perf_counter(), time.process_time(), state["wall_seconds"], state["cpu_seconds"]
    acc: dict[str, float] = {}
    while state["step"] < args.steps:
        step = state["step"]
        for g in opt.param_groups:
            g["lr"] = lr_at(step, args)
        losses = task.losses(step, rank, world)
        opt.zero_grad(set_to_none=True)
        losses["loss"].backward()
        if world > 1:
            for p in params:
                p.grad = torch.zeros_like(p) if p.grad is None else p.grad
        _average([p.grad for p in params if p.grad is not None], world)
        losses = {k: v.detach().clone() for k, v in losses.items()}
        _average(list(losses.values()), world)
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        opt.step()
        for k, v in losses.items():
            acc[k] = acc.get(k, 0.0) + float(v.detach())
        state["step"] = step + 1
        state["wall_seconds"] = base_wall + time.perf_counter() - t0
        state["cpu_seconds"] = base_cpu + time.process_time() - c0
        bar.update(1)
        if state["step"] % args.log_every == 0 or state["step"] == args.steps:
            k_n = args.log_every if state["step"] % args.log_every == 0 else state["step"] % args.log_every
            state["history"].append(_log_row(state, acc, k_n, lr_at(step, args)))
            bar.set_postfix(loss=f"{state['history'][-1]['loss']:.4f}")
            acc = {}
        if rank == 0 and task.validate is not None and (state["step"] % args.val_every == 0 or state["step"] == args.steps):
            task.model.eval()
            v = task.validate()
            task.model.train()
            state["history"].append({"kind": "val", "step": state["step"], **v})
            bar.write(f"step {state['step']}: " + " ".join(f"{k} {x:.4g}" for k, x in v.items()))
        if rank == 0 and (state["step"] % args.save_every == 0 or state["step"] == args.steps):
            _save(out, task, opt, state, args, device, title)
    bar.close()
    if rank == 0 and not (out / "config.json").is_file():
        _save(out, task, opt, state, args, device, title)
    if rank == 0:
        print(f"checkpoint: {out}  ({state['step']} steps, {state['wall_seconds']:.0f} s wall, {state['cpu_seconds']:.0f} s CPU)")
    return out
