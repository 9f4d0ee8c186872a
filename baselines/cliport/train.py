"""Train CLIPort on a PERIA dataset folder: ``python -m baselines.cliport.train --variant e2e --data DIR --out CKPT``.

* **Deterministic.** The model is initialised from ``--seed``; sample ``p`` of the stream (step
  ``p // batch``) is item ``perm_e[p % n]`` of epoch ``e = p // n`` with ``perm_e`` drawn from
  (seed, e), and its augmentation shift from (seed, p).  Nothing depends on wall-clock, worker
  count or on having been interrupted.
* **Resumable.** Every ``--save-every`` steps the training state (``train_state/``: the model,
  ``optimizer.safetensors``, ``state.json`` with step, losses and timings) is written to a new
  folder and swapped in, then the checkpoint itself (``model.safetensors`` + ``config.json`` +
  ``tokenizer.json``) is updated; rerunning the same command continues from the last saved step
  and gives bitwise the same weights as an uninterrupted run (tested).
* **Reports.** A tqdm progress bar (losses, ETA), ``train_log.jsonl`` (train losses every
  ``--log-every`` steps, validation on the test split every ``--val-every``), ``loss_curves.png``,
  and the budget (steps x batch, wall and CPU seconds, device) in ``config.json``'s
  ``extras.training``.
* ``peria-bench train --agent cliport`` runs the same (:data:`TRAINER`, entry point group
  ``peria_bench.trainers``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import torch

from baselines.cliport.data import CLIPortSteps
from peria_agents.components.actor.config import TEXT_FUSIONS, VARIANTS, CLIPortConfig
from peria_agents.components.actor.model import CONFIG_FILE, CLIPort
from peria_agents.components.actor.transforms import rotate_batch, shift_batch, table_rotation_sign
from peria_agents.components.tokenizer import WordTokenizer
from peria_agents.training import (
    STATE_DIR,
    Trainer,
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
from peria_data.format import DatasetError
from peria_envs.camera import TopCamera

SETTINGS_KEYS = ("variant", "data", "seed", "batch_size", "lr", "warmup", "weight_decay", "shift", "tasks", "limit",
                 "backbone", "depth", "size", "steps_schedule", "rotate", "encoder",
                 "text_fusion", "role_split", "object_fields", "object_weight", "object_level", "text_attn_stages", "object_prior")

#: options added after runs were saved, with their defaults: a setting at its default is left out
LATER_OPTIONS: dict[str, Any] = {"role_split": (), "text_attn_stages": 2, "object_prior": False, "object_level": 0}


def add_train_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The training options: the common ones of every trainer, then CLIPort's own."""
    add_common_arguments(p, steps=3000, batch=8)
    p.add_argument("--variant", choices=tuple(VARIANTS), required=True,
                   help="e2e: general instruction; language: sub-instruction; goal: subgoal image; both: cross-attention fusion")
    p.add_argument("--lr", type=float, default=3e-4, help="AdamW peak learning rate (PERIA App. E: AdamW, warmup, wd 0.01)")
    p.add_argument("--warmup", type=int, default=100, help="linear warmup steps, then cosine decay to 10%% at --steps")
    p.add_argument("--weight-decay", type=float, default=0.01)
    p.add_argument("--shift", type=int, default=4, help="random translation augmentation, pixels at network resolution")
    p.add_argument("--tasks", default=None, help="comma-separated task names (default: every task in --data)")
    p.add_argument("--limit", type=int, default=None, help="use only the first N training steps of the dataset")
    p.add_argument("--val-limit", type=int, default=256, help="test-split steps used for validation")
    p.add_argument("--val-every", type=int, default=250)
    p.add_argument("--save-every", type=int, default=250)
    p.add_argument("--log-every", type=int, default=10)
    p.add_argument("--rotate", type=int, default=0,
                   help="SE(2) augmentation: random turns of up to N pick-yaw bins (N * 180/pick_rotations degrees) each way")
    p.add_argument("--encoder", default=None,
                   help="shared backbone: the frozen vision-encoder checkpoint (e.g. components/blocks_bowls/vision)")
    p.add_argument("--backbone", choices=("tiny", "shared", "clip_rn50"), default="tiny",
                   help="tiny: CPU default, encoders trained here; shared: the project's frozen vision encoder and text tower (--encoder); clip_rn50: the published frozen CLIP RN50 (local weights)")
    p.add_argument("--text-fusion", choices=TEXT_FUSIONS, default="mult",
                   help="mult: CLIPort's sentence vector multiplied into the decoders; xattn: also pixel-to-word "
                   "cross-attention at the two deepest decoder stages (see CLIPortConfig.text_fusion)")
    p.add_argument("--text-attn-stages", type=int, default=2,
                   help="xattn: how many decoder stages, deepest first, attend to the words (2: strides 8 and 4; "
                   "3 adds stride 2, where the stride-2 encoder map joins as a skip)")
    p.add_argument("--role-split", action="append", default=[], metavar="PHRASE",
                   help="xattn: the phrase that ends a sub-instruction's pick phrase (e.g. 'and place'); the pick "
                   "head then reads only the words before it, the place head only the words from it on "
                   "(CLIPortConfig.role_split; repeatable)")
    p.add_argument("--object-fields", default="",
                   help="training only: auxiliary heads on the trainable image encoder name each object by these "
                   "annotation fields, comma-separated (e.g. 'color,letter'; see object_heads.py)")
    p.add_argument("--object-weight", type=float, default=1.0, help="the object heads' loss weight")
    p.add_argument("--object-prior", action="store_true",
                   help="the heads, applied at every pixel, mark the object each phrase names, as an extra input "
                   "of the pick and place-key nets (needs --object-fields, a text variant, --backbone shared)")
    p.add_argument("--object-level", type=int, default=0,
                   help="the image-encoder map the object heads read: 0 = stride 2, 1 = stride 4, 2 = stride 8")
    p.add_argument("--clip-weights", default=None, help="local open_clip RN50 weights (clip_rn50 backbone)")
    p.add_argument("--size", choices=("default", "tiny"), default="default", help="tiny: a test-sized network")
    p.add_argument("--no-depth", dest="depth", action="store_false", help="RGB only (datasets collected without depth)")
    return p


def make_config(args: argparse.Namespace) -> CLIPortConfig:
    if args.backbone == "clip_rn50":
        return CLIPortConfig.published(args.variant, clip_weights=args.clip_weights, depth=args.depth,
                                       text_fusion=getattr(args, "text_fusion", "mult"))
    shared = {"backbone": "shared", "encoder": args.encoder} if args.backbone == "shared" else {}
    shared["text_fusion"] = getattr(args, "text_fusion", "mult")
    shared["role_split"] = tuple(getattr(args, "role_split", None) or ())
    shared["text_attn_stages"] = getattr(args, "text_attn_stages", 2)
    fields = tuple(f for f in (getattr(args, "object_fields", "") or "").split(",") if f)
    if fields:
        shared.update(object_fields=fields, object_weight=args.object_weight, object_level=getattr(args, "object_level", 0),
                      object_prior=bool(getattr(args, "object_prior", False)))
    if args.backbone == "shared" and not args.encoder:
        raise ValueError("--backbone shared needs --encoder (a vision-encoder checkpoint, e.g. components/blocks_bowls/vision)")
    if args.size == "tiny":
        return CLIPortConfig.tiny(args.variant, depth=args.depth, **shared)
    return CLIPortConfig(variant=args.variant, depth=args.depth, **shared)


def batch_shifts(step: int, bs: int, shift: int, seed: int) -> torch.Tensor:
    if shift <= 0:
        return torch.zeros(bs, 2, dtype=torch.long)
    rows = [torch.randint(-shift, shift + 1, (2,), generator=torch.Generator().manual_seed(seed * 7_919 + 1 + p))
            for p in range(step * bs, step * bs + bs)]
    return torch.stack(rows)


def batch_turns(step: int, bs: int, rotate: int, seed: int) -> torch.Tensor:
    if rotate <= 0:
        return torch.zeros(bs, dtype=torch.long)
    rows = [torch.randint(-rotate, rotate + 1, (1,), generator=torch.Generator().manual_seed(seed * 104_729 + 3 + p))
            for p in range(step * bs, step * bs + bs)]
    return torch.cat(rows)


def _batch(ds: CLIPortSteps, texts: list[str], idx: list[int], model: CLIPort, shifts: torch.Tensor | None = None,
           device: str = "cpu", turns: torch.Tensor | None = None):
    rgb, height, goal, labels = ds.rgb[idx], ds.height[idx], ds.goal[idx], ds.labels[idx]
    maps = [ds.objects[idx]] if model.cfg.object_fields else []
    if turns is not None and bool(turns.any()):
        sign = table_rotation_sign(TopCamera(*model.cfg.image_size))
        rgb, height, goal, labels, *maps = rotate_batch(rgb, height, goal, labels, turns, model.cfg.pick_rotations, sign, maps)
    if shifts is not None:
        rgb, height, goal, labels, *maps = shift_batch(rgb, height, goal, labels, shifts, maps)
    ids = model.tokenize([texts[i] for i in idx]) if model.cfg.uses_text else None
    out = (rgb, (height if model.cfg.depth else None), ids, (goal if model.cfg.uses_goal else None), labels)
    objects = (maps[0].to(device), ds.object_table[idx].to(device)) if maps else None
    return (*(t.to(device) if t is not None else None for t in out), objects)


# ---------------------------------------------------------------------- evaluation
@torch.no_grad()
def validate(model: CLIPort, ds: CLIPortSteps, bs: int, device: str = "cpu") -> dict[str, float]:
    model.eval()
    texts = ds.texts()
    sums: dict[str, float] = {}
    n = len(ds)
    for s in range(0, n, bs):
        idx = list(range(s, min(n, s + bs)))
        out = model.losses(*_batch(ds, texts, idx, model, device=device))
        for k, v in out.items():
            sums[k] = sums.get(k, 0.0) + float(v) * len(idx)
    model.train()
    return {k: v / max(1, n) for k, v in sums.items()}


# ---------------------------------------------------------------------- training
def _settings(args: argparse.Namespace) -> dict[str, Any]:
    """What a resumed run must share with the saved one."""
    settings = {k: getattr(args, k, None) for k in SETTINGS_KEYS}
    settings["data"] = ",".join(str(Path(d).resolve()) for d in args.data.split(",") if d)
    settings["steps_schedule"] = args.steps
    for key, default in LATER_OPTIONS.items():  # at their defaults, the runs from before them stay resumable
        if not settings.get(key) or settings[key] == default:
            settings.pop(key)
    if not settings.get("object_fields"):
        settings.pop("object_fields")
        settings.pop("object_weight")
    return settings


def _load_state(args: argparse.Namespace, out: Path) -> tuple[dict[str, Any], CLIPort | None]:
    """The saved training state and model to resume from, or a fresh state and ``None``."""
    state = load_state(out, _settings(args))
    if state is None:
        return {"settings": _settings(args), "step": 0, "history": [], "wall_seconds": 0.0, "cpu_seconds": 0.0}, None
    return state, CLIPort.load(out / STATE_DIR, clip_weights=args.clip_weights).train()


def _datasets(args: argparse.Namespace, cfg: CLIPortConfig) -> tuple[CLIPortSteps, CLIPortSteps | None]:
    data = [d for d in args.data.split(",") if d]
    tasks = args.tasks.split(",") if args.tasks else None
    try:
        train_ds = CLIPortSteps(data, cfg, split="train", tasks=tasks, limit=args.limit, progress=not args.quiet)
    except (DatasetError, KeyError) as exc:
        raise ValueError(f"--data {args.data}: not a dataset this trainer can use ({exc})") from None
    if len(train_ds) == 0:
        raise ValueError(f"--data {args.data} has no training steps (is it a dataset folder made by peria-bench collect?)")
    try:
        val_ds = CLIPortSteps(data, cfg, split="test", tasks=tasks, limit=args.val_limit, progress=not args.quiet)
    except Exception:  # a dataset without a test split still trains
        val_ds = None
    return train_ds, val_ds


class _Run:
    """One training invocation: the model, its optimizer, the state, and how they are saved."""

    def __init__(self, args: argparse.Namespace, device: str):
        self.args, self.device, self.out = args, device, Path(args.out)
        self.state, model = _load_state(args, self.out)
        self.resume = model is not None
        cfg = model.cfg if model is not None else make_config(args)
        t_load = time.perf_counter()
        self.train_ds, self.val_ds = _datasets(args, cfg)
        self.load_seconds = time.perf_counter() - t_load
        if model is None:
            torch.manual_seed(args.seed)
            tok = WordTokenizer.build(self.train_ds.all_texts(), max_len=cfg.max_len) if cfg.backbone == "tiny" and cfg.uses_text else None
            model = CLIPort(cfg, tok)
        self.model, self.cfg = model.to(device), model.cfg
        self.params = [p for p in model.parameters() if p.requires_grad]
        self.opt = torch.optim.AdamW(self.params, lr=args.lr, weight_decay=args.weight_decay)
        if self.resume:
            load_optimizer(self.opt, self.out / STATE_DIR / "optimizer.safetensors")

    def describe(self) -> str:
        n_params = sum(p.numel() for p in self.params)
        return (f"CLIPort {self.cfg.variant} ({self.cfg.backbone}) on {self.device}: {n_params / 1e6:.2f}M trainable parameters, "
                f"{len(self.train_ds)} train steps, {0 if self.val_ds is None else len(self.val_ds)} val steps, data loaded in "
                f"{self.load_seconds:.0f} s; {'resuming at step ' + str(self.state['step']) if self.resume else 'from scratch'}")

    def save(self) -> None:
        """The training state is written whole into a new folder and swapped in, so a run killed at
        any moment leaves either the previous state or the new one, never a mix; then the checkpoint."""
        out, state, cfg = self.out, self.state, self.cfg
        cfg.extras["training"] = budget(self.args, state["step"], state["wall_seconds"], state["cpu_seconds"], self.device)
        cfg.extras["training"]["augmentation"] = {"shift": self.args.shift, "rotate": getattr(self.args, "rotate", 0)}
        meta = {"step": str(state["step"]), "variant": cfg.variant}

        def write(folder: Path) -> None:
            self.model.save(folder, metadata=meta)
            save_optimizer(self.opt, folder / "optimizer.safetensors")
            write_json(folder / "state.json", state)

        save_state(out, write)
        self.model.save(out, metadata=meta)
        write_log(out, state["history"])
        data = ", ".join(Path(d).name for d in self.args.data.split(",") if d)
        plot_losses(state["history"], out / "loss_curves.png", ("attention", "transport"),
                    f"CLIPort {cfg.variant} · {data} · seed {self.args.seed} · cross-entropy")

    def step(self, step: int) -> dict[str, torch.Tensor]:
        args = self.args
        for g in self.opt.param_groups:
            g["lr"] = lr_at(step, args)
        idx = batch_indices(step, args.batch_size, len(self.train_ds), args.seed)
        shifts = batch_shifts(step, args.batch_size, args.shift, args.seed)
        turns = batch_turns(step, args.batch_size, getattr(args, "rotate", 0), args.seed)
        losses = self.model.losses(*_batch(self.train_ds, self.texts, idx, self.model, shifts, device=self.device, turns=turns))
        self.opt.zero_grad(set_to_none=True)
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(self.params, 10.0)
        self.opt.step()
        return losses

    def loop(self) -> None:
        from tqdm import tqdm

        args, state = self.args, self.state
        self.texts = self.train_ds.texts()
        bar = tqdm(total=args.steps, initial=state["step"], desc=f"train {self.cfg.variant}", unit="step", disable=args.quiet)
        run_t0, run_c0 = time.perf_counter(), time.process_time()
        base_wall, base_cpu = state["wall_seconds"], state["cpu_seconds"]
        acc: dict[str, float] = {}
        while state["step"] < args.steps:
            step = state["step"]
            for k, v in self.step(step).items():
                acc[k] = acc.get(k, 0.0) + float(v.detach())
            state["step"] = step + 1
            state["wall_seconds"] = base_wall + time.perf_counter() - run_t0
            state["cpu_seconds"] = base_cpu + time.process_time() - run_c0
            bar.update(1)
            if state["step"] % args.log_every == 0 or state["step"] == args.steps:
                k_n = args.log_every if state["step"] % args.log_every == 0 else state["step"] % args.log_every
                row = {"kind": "train", "step": state["step"], "lr": lr_at(step, args), **{k: v / k_n for k, v in acc.items()},
                       "wall_seconds": round(state["wall_seconds"], 1), "cpu_seconds": round(state["cpu_seconds"], 1)}
                state["history"].append(row)
                bar.set_postfix(att=f"{row['attention']:.3f}", trans=f"{row['transport']:.3f}")
                acc = {}
            if self.val_ds is not None and len(self.val_ds) and (state["step"] % args.val_every == 0 or state["step"] == args.steps):
                v = validate(self.model, self.val_ds, args.batch_size, self.device)
                state["history"].append({"kind": "val", "step": state["step"], **v})
                objs = "".join(f" {k[4:-4]} {x:.2f}" for k, x in v.items() if k.startswith("obj_") and k.endswith("_acc"))
                bar.write(f"step {state['step']}: val attention {v['attention']:.3f} transport {v['transport']:.3f} "
                          f"pick@1px {v['pick_acc']:.2f} place@1px {v['place_acc']:.2f}" + (f"; objects:{objs}" if objs else ""))
            if state["step"] % args.save_every == 0 or state["step"] == args.steps:
                self.save()
        bar.close()


def train(args: argparse.Namespace) -> Path:
    """Train (or resume) and return the checkpoint folder; bad options raise ``ValueError`` before
    anything is written."""
    check_args(args)
    device = resolve_device(args.device)
    torch.set_num_threads(max(1, args.threads))
    torch.use_deterministic_algorithms(True)
    run = _Run(args, device)
    print(run.describe(), flush=True)
    run.loop()
    if not (run.out / CONFIG_FILE).is_file():
        run.save()
    st = run.state
    print(f"checkpoint: {run.out}  ({st['step']} steps, {st['wall_seconds']:.0f} s wall, {st['cpu_seconds']:.0f} s CPU)")
    return run.out


TRAINER = Trainer(
    name="cliport",
    description="CLIPort (the e2e baseline and the planner-fed language / goal / both actors) on a dataset folder",
    add_arguments=add_train_arguments,
    train=train,
)


def main(argv: list[str] | None = None) -> int:
    return TRAINER.main(argv, prog="python -m baselines.cliport.train", description=__doc__.split("\n")[0])


if __name__ == "__main__":
    raise SystemExit(main())
