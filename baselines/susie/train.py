"""Fine-tune the shared image editor into SuSIE: ``python -m baselines.susie.train --data DIR --out CKPT``.

SuSIE's recipe (``kvablack/susie``, methods.md §5) at this benchmark's scale: start from the
pretrained editor (``--editor``, the InstructPix2Pix stand-in; SuSIE starts from IP2P), train the
epsilon MSE on (keyframe_t, sub-instruction_t) -> keyframe_t+1 (goal horizon one primitive),
AdamW ``lr 1e-4``, weight decay ``1e-2``, gradient clip 1.0, and SuSIE's base drop rates
(``curr_drop_rate = prompt_drop_rate = 0``: classifier-free guidance relies on the pretrained
editor's drops, as SuSIE relies on IP2P's).  Validation samples with SuSIE's guidance (prompt 7.5,
context 2.5).  Not kept: EMA 0.999 (its time constant, 1000 steps, exceeds this budget), 40k steps
of batch 128 at 256 px, SD's latent space.  The loop, resume and logs are the shared components'
(``peria_agents.components.train_loop``): deterministic for a seed, resumable, ``train_log.jsonl``,
``loss_curves.png``, the budget in ``config.json``.  ``peria-bench train --agent susie`` once
registered (:data:`TRAINER`).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import torch

from baselines.susie.model import EXTRAS_KEY, SuSIESampling
from peria_agents import checkpoints
from peria_agents.components import corpora, defaults
from peria_agents.components import train_loop as loop
from peria_agents.training import Trainer, add_common_arguments


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    add_common_arguments(p, steps=600, batch=16)
    p.add_argument("--editor", default=None, help="the pretrained image editor to fine-tune (folder or name) (default: the committed one of --data's domain)")
    p.add_argument("--lr", type=float, default=1e-4, help="AdamW peak learning rate (SuSIE: 1e-4)")
    p.add_argument("--warmup", type=int, default=50, help="linear warmup steps, then cosine decay to 10%% at --steps")
    p.add_argument("--weight-decay", type=float, default=1e-2, help="AdamW weight decay (SuSIE: 1e-2)")
    p.add_argument("--drop", type=float, default=0.0, help="IP2P conditioning drop u while fine-tuning (SuSIE's base config: 0)")
    p.add_argument("--text-scale", type=float, default=7.5, help="CFG prompt scale (SuSIE prompt_w 7.5)")
    p.add_argument("--image-scale", type=float, default=2.5, help="CFG context scale (SuSIE context_w 2.5)")
    p.add_argument("--sample-steps", type=int, default=20, help="DDIM steps when sampling (SuSIE: 50)")
    p.add_argument("--limit-episodes", type=int, default=None, help="use only the first N training episodes")
    p.add_argument("--val-limit", type=int, default=16, help="test-split edits sampled when validating")
    p.add_argument("--encoder", default=None, help="a vision-encoder checkpoint: validation also reports its Fréchet distance")
    p.add_argument("--val-every", type=int, default=200)
    p.add_argument("--save-every", type=int, default=100)
    p.add_argument("--log-every", type=int, default=10)
    return p


def resolve_component(ref: str, what: str) -> Path:
    try:
        return checkpoints.resolve(ref, prefix="components")
    except checkpoints.CheckpointNotFound as exc:
        raise ValueError(f"--{what}: {exc}") from None


def settings(args: argparse.Namespace) -> dict:
    keys = ("seed", "batch_size", "lr", "warmup", "weight_decay", "drop", "text_scale", "image_scale", "sample_steps",
            "limit_episodes", "steps")
    s = {k: getattr(args, k) for k in keys}
    s["data"] = ",".join(str(Path(d).resolve()) for d in args.data.split(",") if d)
    s["editor"] = str(resolve_component(args.editor, "editor").resolve())
    return s


def load_encoder(ref: str | None, device: str):
    if not ref:
        return None
    from peria_agents.components.vision import VisionEncoder

    return VisionEncoder.load(resolve_component(ref, "encoder"), device).freeze()


def _task(args: argparse.Namespace, resume: Path | None, device: str) -> loop.Task:
    from peria_agents.components.image_editor import ImageEditor, evaluate_edits

    if not 0.0 <= args.drop < 1 / 3:
        raise ValueError(f"--drop must be in [0, 1/3), got {args.drop}")
    sampling = SuSIESampling(args.text_scale, args.image_scale, args.sample_steps)
    if resume is not None:
        model = ImageEditor.load(resume, device)
    else:
        src = resolve_component(args.editor, "editor")
        try:
            model = ImageEditor.load(src, device)
        except ValueError as exc:
            raise ValueError(f"--editor: {exc}") from None
        model.cfg.extras["pretrained"] = {"checkpoint": str(args.editor),
                                          "training": model.cfg.extras.get("training", {})}
        model.cfg.extras["method"] = "susie"
    model.cfg.drop = args.drop
    model.cfg.extras[EXTRAS_KEY] = dataclasses.asdict(sampling)
    size = model.cfg.image_size
    before, after, texts = corpora.edits(args.data, "train", size, args.limit_episodes)
    if not texts:
        raise ValueError(f"--data {args.data}: no training-split primitives to edit")
    try:
        vb, va, vt = corpora.edits(args.data, "test", size)
    except ValueError:
        vt = []
    n_val = min(len(vt), args.val_limit)
    encoder = load_encoder(args.encoder, device)
    guidance = {"text_scale": sampling.text_scale, "image_scale": sampling.image_scale}

    def losses(step: int, rank: int = 0, world: int = 1) -> dict[str, torch.Tensor]:
        b = loop.batch_indices(step, args.batch_size, len(texts), args.seed)
        draws = {k: v[rank::world] for k, v in model.draws(len(b), loop.step_generator(args.seed, step)).items()}
        b = b[rank::world]
        return {"loss": model.loss(before[b], [texts[i] for i in b], after[b], draws=draws)["loss"]}

    def validate() -> dict[str, float]:
        with torch.no_grad():
            loss = float(model.loss(vb[:64], vt[:64], va[:64], torch.Generator().manual_seed(args.seed))["loss"])
        ev = evaluate_edits(model, vb[:n_val], vt[:n_val], va[:n_val], steps=sampling.steps, encoder=encoder, **guidance)
        return {"loss": loss, **{k: v for k, v in ev.items() if k != "n"}}

    n_params = sum(p.numel() for p in model.parameters())
    return loop.Task(model, losses, validate if n_val else None,
                     f"SuSIE editor {size[0]}x{size[1]} on {device}: {n_params / 1e6:.2f}M parameters, {len(texts)} train edits, "
                     f"{len(vt)} val edits, drop {args.drop}")


def train(args: argparse.Namespace) -> Path:
    """Fine-tune (or resume) into ``--out``; bad options or data raise ``ValueError`` before anything is written."""
    defaults.fill(args, editor="editor")
    s = settings(args)
    return loop.run(args, s, lambda r, d: _task(args, r, d), f"susie · seed {args.seed} · DDPM epsilon MSE")


TRAINER = Trainer("susie", "SuSIE: the shared image editor fine-tuned on (keyframe, sub-instruction) -> next keyframe",
                  add_arguments, train)


def main(argv: list[str] | None = None) -> int:
    return TRAINER.main(argv, prog="python -m baselines.susie.train", description=__doc__.split("\n")[0])


if __name__ == "__main__":
    raise SystemExit(main())
