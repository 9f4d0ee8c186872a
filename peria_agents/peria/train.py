"""``python -m peria_agents.peria.train --data DIR --out OUT`` (``peria-bench train --agent peria``).

Two stages, each resumable under ``OUT/stages/`` with the shared loop (``components/train_loop.py``:
deterministic for a seed, ``train_log.jsonl``, loss curves, budget in the config), then the final
checkpoint is exported to ``OUT`` (config, weights, tokenizer, both stages' logs, no train state):

1. ``OUT/stages/perceive``: captions + VQA of the training split with the image prefix; only the
   input projector trains (the LM is frozen, as in the paper's stage 1); ``--perceive-steps``.
2. ``OUT/stages/plan``: next sub-instruction + K ``[IMG]`` tokens; the LM (fully), the input and
   output projectors train; losses in :meth:`PERIA.plan_loss`; ``--steps`` (default 600 x 16,
   AdamW 3e-4: the stage-2 budget every LM planner of this project shares).

Ablations are options: ``--no-perception`` (skip stage 1), ``--no-vision`` (K = 0: language only, no
imagination), ``--no-consistency`` (consistency weight 0), ``--img-tokens K`` (K in 1, 2, 4).
"""

from __future__ import annotations

import argparse
import copy
import json
import shutil
from pathlib import Path

import torch

from peria_agents.components import defaults
from peria_agents.components import train_loop as loop
from peria_agents.peria import data as pdata
from peria_agents.peria import evaluate
from peria_agents.peria.model import MAX_IMG_TOKENS, PERIA, PERIAConfig, describe
from peria_agents.training import Trainer, add_common_arguments, check_args, plot_losses, write_log

EXPORT = ("config.json", "model.safetensors", "tokenizer.json")


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    add_common_arguments(p, steps=600, batch=16)
    p.add_argument("--lr", type=float, default=3e-4, help="stage-2 AdamW peak learning rate")
    p.add_argument("--perceive-steps", type=int, default=300, help="stage-1 optimizer steps (0: no perception stage)")
    p.add_argument("--perceive-lr", type=float, default=1e-3, help="stage-1 peak learning rate (only the projector trains)")
    p.add_argument("--perceive-lm", action="store_true",
                   help="stage 1 trains the LM too (the paper freezes it; a 3M LM may not learn to read W's tokens otherwise)")
    p.add_argument("--warmup", type=int, default=50, help="linear warmup steps of each stage, then cosine to 10%%")
    p.add_argument("--weight-decay", type=float, default=0.01)
    p.add_argument("--lm", default=None, help="the pretrained language model (name or folder) (default: the committed one of --data's domain)")
    p.add_argument("--vision", default=None, help="the frozen vision encoder (name or folder) (default: the committed one of --data's domain)")
    p.add_argument("--editor", default=None, help="the frozen image editor (name or folder) (default: the committed one of --data's domain)")
    p.add_argument("--img-tokens", type=int, default=4, help="K [IMG] tokens (the paper ablates 1, 2, 4, 8); past the shared tokenizer's [IMG0..3] "
                   "PERIA appends [IMG4..K-1] to its own tokenizer and grows the LM's embeddings")
    p.add_argument("--no-perception", action="store_true", help="ablation: no stage 1 (the projector starts untrained)")
    p.add_argument("--no-vision", action="store_true", help="ablation: language only (no [IMG] tokens, no subgoal image)")
    p.add_argument("--no-consistency", action="store_true", help="ablation: no consistency loss")
    p.add_argument("--no-align", action="store_true", help="no GILL alignment MSE to the editor's text states")
    p.add_argument("--visual-split", action="store_true",
                   help="W reads each patch token as its residual from the image mean and that mean, each layer-normed")
    p.add_argument("--plan-room", type=int, default=36,
                   help="positions kept for a planned step (the longest is 31 tokens, VIMA) + [IMG]: older history is left out")
    p.add_argument("--perceive-len", type=int, default=160, help="stage-1 sequences are cut to this many tokens")
    p.add_argument("--stage", choices=("all", "perceive"), default="all", help="perceive: run (or resume) stage 1 only")
    p.add_argument("--vqa-per-frame", type=int, default=2, help="VQA pairs per keyframe in stage 1")
    p.add_argument("--limit-episodes", type=int, default=None, help="use only the first N training episodes")
    p.add_argument("--val-limit", type=int, default=64, help="test-split examples per measure when validating")
    p.add_argument("--val-every", type=int, default=300)
    p.add_argument("--save-every", type=int, default=50)
    p.add_argument("--log-every", type=int, default=10)
    return p


def make_config(args: argparse.Namespace) -> PERIAConfig:
    k = 0 if args.no_vision else args.img_tokens
    if not 0 < args.img_tokens <= MAX_IMG_TOKENS:
        raise ValueError(f"--img-tokens must be 1 .. {MAX_IMG_TOKENS} (--no-vision for none), got {args.img_tokens}")
    return PERIAConfig(vision=args.vision, editor="" if k == 0 else args.editor, img_tokens=k,
                       consistency_weight=0.0 if args.no_consistency else 1.0, align_weight=0.0 if args.no_align else 1.0,
                       plan_room=args.plan_room, visual_split=args.visual_split)


def settings(args: argparse.Namespace, stage: str) -> dict:
    keys = ("seed", "batch_size", "warmup", "weight_decay", "lm", "vision", "img_tokens", "no_perception",
            "no_vision", "no_consistency", "no_align", "vqa_per_frame", "limit_episodes", "perceive_len", "visual_split", "perceive_lm")
    s = {k: getattr(args, k) for k in keys}
    if stage == "plan":  # stage 1 never uses the editor: it may be trained before the final editor exists
        s["editor"] = args.editor
    s["data"] = ",".join(str(Path(d).resolve()) for d in args.data.split(",") if d)
    s["stage"] = stage
    s["steps"], s["lr"] = (args.perceive_steps, args.perceive_lr) if stage == "perceive" else (args.steps, args.lr)
    return s


def _visual_cache(model: PERIA, images: torch.Tensor) -> torch.Tensor:
    return torch.cat([model.visual(images[s:s + 256]) for s in range(0, len(images), 256)]) if len(images) else images


class Data:
    """Train and test examples and their frozen visual tokens, read once for both stages."""

    def __init__(self, args: argparse.Namespace):
        self.train = pdata.load(args.data, "train", args.limit_episodes, args.vqa_per_frame, args.seed)
        try:
            self.test = pdata.load(args.data, "test", None, args.vqa_per_frame, args.seed)
        except ValueError:
            self.test = None
        self.visual: dict[str, torch.Tensor] = {}

    def tokens(self, model: PERIA) -> None:
        if not self.visual:
            self.visual["train"] = _visual_cache(model, self.train.images)
            if self.test is not None:
                self.visual["test"] = _visual_cache(model, self.test.images)


def perceive_task(args: argparse.Namespace, d: Data, resume: Path | None, device: str) -> loop.Task:
    if resume is not None:  # stage 1 never uses the editor: take --editor's (the one stage 2 will use)
        model = PERIA.load(resume, device, editor=args.editor)
    else:
        torch.manual_seed(args.seed)
        model = PERIA.build(make_config(args), args.lm, device)
    model.requires_grad_(False)
    model.in_proj.requires_grad_(True)
    if args.perceive_lm:
        model.lm.requires_grad_(True)
    d.tokens(model)
    ex, vis = d.train.perceive, d.visual["train"]
    if not ex:
        raise ValueError(f"--data {args.data}: no captions or VQA to perceive")

    def losses(step: int, rank: int = 0, world: int = 1) -> dict[str, torch.Tensor]:
        b = evaluate.perceive_batch(model, [ex[i] for i in loop.batch_indices(step, args.batch_size, len(ex), args.seed)], vis,
                                    args.perceive_len)
        logits, _, _ = model.forward_tokens(b["ids"], b["mask"], b["visual"])
        ce, acc = model.text_loss(logits, b["labels"])
        return {"loss": ce, "token_acc": acc}

    def validate() -> dict[str, float]:
        return evaluate.perception(model, d.test.perceive, d.visual["test"], args.val_limit, args.val_limit,
                                   max_len=args.perceive_len)

    return loop.Task(model, losses, validate if d.test is not None and d.test.perceive else None,
                     f"PERIA stage 1 (perceive) on {device}: {describe(model)}; {len(ex)} captions + VQA")


def plan_task(args: argparse.Namespace, d: Data, resume: Path | None, device: str, start: Path | None) -> loop.Task:
    if resume is not None or start is not None:
        model = PERIA.load(resume, device) if resume is not None else PERIA.load(start, device, editor=args.editor)
    else:
        torch.manual_seed(args.seed)
        model = PERIA.build(make_config(args), args.lm, device)
    model.requires_grad_(True)
    d.tokens(model)
    ex, vis, imgs = d.train.plan, d.visual["train"], d.train.images

    def losses(step: int, rank: int = 0, world: int = 1) -> dict[str, torch.Tensor]:
        b = evaluate.plan_batch(model, [ex[i] for i in loop.batch_indices(step, args.batch_size, len(ex), args.seed)], imgs, vis)
        draws = model.editor.draws(len(b["subs"]), loop.step_generator(args.seed, step)) if model.cfg.img_tokens else None
        return model.plan_loss(b, b["visual"], b["before"], b["after"], b["subs"], draws)

    def validate() -> dict[str, float]:
        return evaluate.planning(model, d.test.plan, d.test.images, d.visual["test"], args.val_limit, 8, args.seed)

    keys = ("loss", "ce", "image", "consistency", "align") if model.cfg.img_tokens else ("loss", "ce")
    return loop.Task(model, losses, validate if d.test is not None else None,
                     f"PERIA stage 2 (reason + imagine, K={model.cfg.img_tokens}) on {device}: {describe(model)}; "
                     f"{len(ex)} primitives", curve_keys=keys)


def _stage_args(args: argparse.Namespace, stage: str, out: Path) -> argparse.Namespace:
    a = copy.copy(args)
    a.out = str(out)
    if stage == "perceive":
        a.steps, a.lr = args.perceive_steps, args.perceive_lr
    return a


def export(out: Path, stages: Path, ran_perceive: bool) -> Path:
    """The final checkpoint in ``out``: stage 2's files, both stages' logs and budgets."""
    plan = stages / "plan"
    for f in EXPORT:
        shutil.copy2(plan / f, out / f)
    rows = []
    cfg = json.loads((out / "config.json").read_text())
    total = cfg["extras"]["training"]["cpu_seconds"]
    if ran_perceive:
        p_cfg = json.loads((stages / "perceive" / "config.json").read_text())
        p_rows = [json.loads(x) for x in (stages / "perceive" / "train_log.jsonl").read_text().splitlines()]
        rows += [{**r, "stage": "perceive"} for r in p_rows]
        cfg["extras"]["perceive"] = p_cfg["extras"]["training"]
        vals = [r for r in p_rows if r["kind"] == "val"]
        if vals:
            cfg["extras"]["perceive_val"] = vals[-1]
        total += p_cfg["extras"]["training"]["cpu_seconds"]
        plot_losses(p_rows, out / "perceive_curves.png", ["loss"], "PERIA stage 1 (perceive)")
    s_rows = [json.loads(x) for x in (plan / "train_log.jsonl").read_text().splitlines()]
    rows += [{**r, "stage": "plan"} for r in s_rows]
    vals = [r for r in s_rows if r["kind"] == "val"]
    if vals:
        cfg["extras"]["plan_val"] = vals[-1]
    cfg["extras"]["total_cpu_seconds"] = round(total, 1)
    (out / "config.json").write_text(json.dumps(cfg, indent=1))
    write_log(out, rows)
    keys = [k for k in ("loss", "ce", "image", "consistency", "align") if s_rows and k in s_rows[0]]
    plot_losses(s_rows, out / "loss_curves.png", keys, "PERIA stage 2 (reason + imagine)")
    return out


def train(args: argparse.Namespace) -> Path:
    """Both stages (resuming what is done), then the export; bad options raise ``ValueError`` first."""
    defaults.fill(args, lm="lm", vision="vision", editor="editor")
    check_args(args)
    make_config(args)
    if args.perceive_steps < 0:
        raise ValueError(f"--perceive-steps must be >= 0, got {args.perceive_steps}")
    out = Path(args.out)
    stages = out / "stages"
    if out.is_dir() and any(out.iterdir()) and not stages.is_dir():
        raise ValueError(f"{out} exists and is not a PERIA training folder (no stages/); use another --out")
    d = Data(args)
    ran_perceive = not args.no_perception and args.perceive_steps > 0
    if ran_perceive:
        loop.run(_stage_args(args, "perceive", stages / "perceive"), settings(args, "perceive"),
                 lambda r, dev: perceive_task(args, d, r, dev), f"peria-perceive · seed {args.seed}")
    if args.stage == "perceive":
        print(f"PERIA stage 1 done: {stages / 'perceive'}")
        return stages / "perceive"
    start = stages / "perceive" if ran_perceive else None
    loop.run(_stage_args(args, "plan", stages / "plan"), settings(args, "plan"),
             lambda r, dev: plan_task(args, d, r, dev, start), f"peria-plan · seed {args.seed}")
    export(out, stages, ran_perceive)
    print(f"PERIA checkpoint: {out}")
    return out


TRAINER = Trainer("peria", "PERIA: perceive (captions + VQA), then reason + imagine (sub-instruction + [IMG] -> editor)",
                  add_arguments, train)


def main(argv: list[str] | None = None) -> int:
    return TRAINER.main(argv, prog="python -m peria_agents.peria.train", description=__doc__.split("\n")[0])


if __name__ == "__main__":
    raise SystemExit(main())
