"""Train CoTDiffusion on keyframe chains: ``python -m baselines.cotdiffusion.train --data DIR --out CKPT``.

Coarse to fine, as the original's two stages (methods.md §6.1, §6.4):

1. **semantic alignment** (``--align-steps`` of ``--align-batch``, into ``OUT.stage1`` beside ``OUT``): only the
   alignment module S learns (the editor and V frozen): InfoNCE between the align tokens of
   (P, x_0, x_i-1) and V's feature of the true next keyframe x_i, plus the step-index progress
   cross-entropy.  No UNet runs, so this stage is cheap;
2. **diffusion** (``--steps`` of ``--batch``, the budget that equals SuSIE's): S and the editor
   (the shared one, ``--editor``) fine-tune on the epsilon MSE with the condition
   ``[instruction states; align tokens]``, forward x_i-1 -> x_i and backward x_i -> x_i-1 with the
   same tokens (``--backward-weight`` on the first ``--backward-batch`` items), plus
   ``--progress-weight`` x the progress loss.  IP2P's 5/5/5 % drops stay on (``--drop``): the
   condition is new, so its null branch must be trained for classifier-free guidance.

Each stage is the shared components' loop (deterministic for a seed, resumable from its last save,
``train_log.jsonl`` and ``loss_curves.png`` in its folder, the budget in ``config.json``: stage 2's
as ``extras.training``, stage 1's as ``extras.alignment_training``).  Multimodal (VIMA) data: the model
gets as many prompt-picture slots as the training prompt with the most pictures (``prompt_pictures``;
0 for text data), V's tokens of every prompt picture are computed once, and validation skips the
test transitions whose prompt has more pictures than that.  ``peria-bench train --agent
cotdiffusion`` once registered (:data:`TRAINER`).
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import torch

from baselines.cotdiffusion.data import Chains, chains
from baselines.cotdiffusion.evaluate import evaluate_transitions, load_encoder, resolve
from baselines.cotdiffusion.model import CoTDiffusion
from peria_agents.components import defaults
from peria_agents.components import train_loop as loop
from peria_agents.training import STATE_DIR, Trainer, add_common_arguments, check_out_folder

STAGE1_SUFFIX = ".stage1"


def stage1_folder(out: str | Path) -> Path:
    """Where stage 1 trains: a folder beside ``--out`` (the stage-2 folder holds one run only)."""
    return Path(str(out).rstrip("/") + STAGE1_SUFFIX)


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    add_common_arguments(p, steps=600, batch=16)
    p.add_argument("--editor", default=None, help="the pretrained image editor (folder or name) (default: the committed one of --data's domain)")
    p.add_argument("--vision", default=None, help="the pretrained vision encoder V (frozen) (default: the committed one of --data's domain)")
    p.add_argument("--lr", type=float, default=1e-4, help="stage 2 AdamW peak learning rate (as SuSIE's)")
    p.add_argument("--warmup", type=int, default=50, help="stage 2 warmup steps, then cosine decay to 10%% at --steps")
    p.add_argument("--weight-decay", type=float, default=1e-2)
    p.add_argument("--align-steps", type=int, default=300, help="stage 1 (semantic alignment) optimizer steps")
    p.add_argument("--align-batch", type=int, default=64, help="stage 1 batch (InfoNCE negatives come from it)")
    p.add_argument("--align-lr", type=float, default=1e-3, help="stage 1 AdamW peak learning rate")
    p.add_argument("--n-align", type=int, default=8, help="align tokens")
    p.add_argument("--backward-weight", type=float, default=0.5, help="weight of the backward (x_i -> x_i-1) diffusion term")
    p.add_argument("--backward-batch", type=int, default=8, help="items of each batch that also get the backward term")
    p.add_argument("--progress-weight", type=float, default=0.1, help="weight of the progress loss in stage 2")
    p.add_argument("--drop", type=float, default=0.05, help="IP2P conditioning drop u in stage 2")
    p.add_argument("--text-scale", type=float, default=5.0, help="CFG scale of the condition when sampling")
    p.add_argument("--image-scale", type=float, default=1.5, help="CFG scale of the image when sampling")
    p.add_argument("--sample-steps", type=int, default=20, help="DDIM steps when sampling")
    p.add_argument("--limit-episodes", type=int, default=None, help="use only the first N training episodes")
    p.add_argument("--val-limit", type=int, default=16, help="test-split transitions sampled when validating")
    p.add_argument("--encoder", default=None, help="a vision-encoder checkpoint: validation also reports its Fréchet distance")
    p.add_argument("--val-every", type=int, default=200)
    p.add_argument("--save-every", type=int, default=100)
    p.add_argument("--log-every", type=int, default=10)
    return p


def _settings(args: argparse.Namespace, keys: tuple[str, ...]) -> dict:
    s = {k: getattr(args, k) for k in keys}
    s["data"] = ",".join(str(Path(d).resolve()) for d in args.data.split(",") if d)
    return s


def _chains(cache: dict, args: argparse.Namespace, editor_size: tuple[int, int], vision_size: tuple[int, int]
            ) -> tuple[Chains, Chains | None]:
    """One read of the train / test chains (the test split: ``None`` where there is none)."""
    if "chains" not in cache:
        train = chains(args.data, "train", editor_size, vision_size, args.limit_episodes)
        try:
            test = chains(args.data, "test", editor_size, vision_size)
        except ValueError:
            test = None
        cache["chains"] = (train, test)
    return cache["chains"]


class _Data:
    """Train / test chains and V's frozen features of every keyframe and prompt picture (computed once)."""

    def __init__(self, cache: dict, args: argparse.Namespace, model: CoTDiffusion):
        ecfg, vcfg = model.cfg.editor_config(), model.cfg.vision_config()
        self.train, self.test = _chains(cache, args, ecfg.image_size, vcfg.image_size)
        self.tok, self.pooled = model.features(self.train.vision_images)
        self.ptok = model.picture_tokens(self.train.pictures)
        self.ids = model.instruction_ids(self.train.instructions)
        if self.test is not None:
            te = self.test
            self.vtok, self.vpooled = model.features(te.vision_images)
            self.vptok = model.picture_tokens(te.pictures)
            self.vids = model.instruction_ids(te.instructions)
            fits = te.picture_count[te.episode] <= model.cfg.prompt_pictures
            self.fit = [int(i) for i in torch.nonzero(fits).flatten()]  # validated: prompts within the slots
            if not self.fit:
                self.test = None

    def pictures(self, model: CoTDiffusion, b: list[int] | torch.Tensor, test: bool = False
                 ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """``condition``'s (pictures, picture_pad) of items ``b`` of the train (or test) chains."""
        ch, tok = (self.test, self.vptok) if test else (self.train, self.ptok)
        return model.picture_slots(tok, *ch.picture_rows(b))


def _data(cache: dict, args: argparse.Namespace, model: CoTDiffusion) -> _Data:
    """One read of the data for both stages (V is frozen, so its features are the same)."""
    if "data" not in cache:
        cache["data"] = _Data(cache, args, model)
    return cache["data"]


def _stage1_task(args: argparse.Namespace, resume: Path | None, device: str, cache: dict) -> loop.Task:
    from peria_agents.components.image_editor import ImageEditor
    from peria_agents.components.vision import VisionEncoder

    if resume is not None:
        model = CoTDiffusion.load(resume, device)
    else:
        try:
            editor = ImageEditor.load(resolve(args.editor, "editor", "components"), device)
            vision = VisionEncoder.load(resolve(args.vision, "vision", "components"), device)
        except ValueError as exc:
            raise ValueError(f"--editor/--vision: {exc}") from None
        editor.cfg.drop = args.drop
        pre = {"editor": {"checkpoint": args.editor, "training": editor.cfg.extras.get("training", {})},
               "vision": {"checkpoint": args.vision, "training": vision.cfg.extras.get("training", {})}}
        train_chains, _ = _chains(cache, args, editor.cfg.image_size, vision.cfg.image_size)
        torch.manual_seed(args.seed)
        model = CoTDiffusion.from_pretrained(editor, vision, n_align=args.n_align, text_scale=args.text_scale,
                                             image_scale=args.image_scale, sample_steps=args.sample_steps,
                                             prompt_pictures=train_chains.max_pictures,
                                             extras={"pretrained": pre, "method": "cotdiffusion"}).to(device)
    model.editor.requires_grad_(False)
    d = _data(cache, args, model)
    tr = d.train

    def losses(step: int, rank: int = 0, world: int = 1) -> dict[str, torch.Tensor]:
        b = loop.batch_indices(step, args.batch_size, len(tr), args.seed)[rank::world]
        out = model.condition(d.ids[b], d.tok[tr.first[b]], d.tok[tr.current[b]], *d.pictures(model, b))
        ls = model.alignment_losses(out, d.pooled[tr.next[b]], tr.step[b], tr.next[b])
        return {"loss": ls["nce"] + ls["progress"], **ls}

    def validate() -> dict[str, float]:
        te = d.test
        b = d.fit[:256]
        with torch.no_grad():
            out = model.condition(d.vids[b], d.vtok[te.first[b]], d.vtok[te.current[b]], *d.pictures(model, b, test=True))
            ls = model.alignment_losses(out, d.vpooled[te.next[b]], te.step[b], te.next[b])
        return {"loss": float(ls["nce"] + ls["progress"]), **{k: float(v) for k, v in ls.items()}}

    n = sum(p.numel() for p in model.align.parameters())
    pics = f", {model.cfg.prompt_pictures} prompt-picture slots" if model.cfg.prompt_pictures else ""
    return loop.Task(model, losses, validate if d.test is not None else None,
                     f"CoTDiffusion stage 1 (alignment) on {device}: S {n / 1e6:.2f}M parameters, {len(tr)} train transitions{pics}",
                     curve_keys=("loss", "nce", "progress"))


def _stage2_task(args: argparse.Namespace, resume: Path | None, device: str, stage1: Path, cache: dict) -> loop.Task:
    model = CoTDiffusion.load(resume if resume is not None else stage1, device)
    model.editor.cfg.drop = args.drop
    if resume is None:
        s1 = json.loads((stage1 / "config.json").read_text())["extras"]["training"]
        model.cfg.extras["alignment_training"] = s1
    d = _data(cache, args, model)
    tr, ed = d.train, model.editor
    encoder = load_encoder(args.encoder, device)

    def losses(step: int, rank: int = 0, world: int = 1) -> dict[str, torch.Tensor]:
        if world > 1:
            raise ValueError("CoTDiffusion's trainer runs on one process")
        b = loop.batch_indices(step, args.batch_size, len(tr), args.seed)
        g = loop.step_generator(args.seed, step)
        out = model.condition(d.ids[b], d.tok[tr.first[b]], d.tok[tr.current[b]], *d.pictures(model, b))
        cur, nxt = tr.editor_images[tr.current[b]], tr.editor_images[tr.next[b]]
        fwd = ed.loss(cur, None, nxt, draws=ed.draws(len(b), g), states=out["states"])["loss"]
        k = min(args.backward_batch, len(b))
        total, parts = fwd, {"forward": fwd}
        if k and args.backward_weight:
            bwd = ed.loss(nxt[:k], None, cur[:k], draws=ed.draws(k, g), states=out["states"][:k])["loss"]
            total, parts["backward"] = total + args.backward_weight * bwd, bwd
        prog = torch.nn.functional.cross_entropy(out["progress"], tr.step[b].clamp(max=model.cfg.max_steps - 1).to(model.device))
        return {"loss": total + args.progress_weight * prog, **parts, "progress": prog}

    def validate() -> dict[str, float]:
        te = d.test
        b = d.fit[:64]
        with torch.no_grad():
            out = model.condition(d.vids[b], d.vtok[te.first[b]], d.vtok[te.current[b]], *d.pictures(model, b, test=True))
            loss = ed.loss(te.editor_images[te.current[b]], None, te.editor_images[te.next[b]],
                           torch.Generator().manual_seed(args.seed), states=out["states"])["loss"]
        ev = evaluate_transitions(model, te, d.fit[:args.val_limit], encoder)
        return {"loss": float(loss), **{k: v for k, v in ev.items() if k != "n"}}

    n = sum(p.numel() for p in model.parameters() if p.requires_grad)
    return loop.Task(model, losses, validate if d.test is not None else None,
                     f"CoTDiffusion stage 2 (diffusion) on {device}: {n / 1e6:.2f}M trainable parameters, "
                     f"{len(tr)} train transitions, backward term on {args.backward_batch} of {args.batch_size}")


def train(args: argparse.Namespace) -> Path:
    """Both stages (each resumable) into ``--out``; bad options or data raise ``ValueError`` before writing."""
    defaults.fill(args, editor="editor", vision="vision")
    for name in ("align_steps", "align_batch", "backward_batch"):
        if getattr(args, name) < (1 if name != "backward_batch" else 0):
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if not 0.0 <= args.drop < 1 / 3:
        raise ValueError(f"--drop must be in [0, 1/3), got {args.drop}")
    editor, vision = (str(resolve(r, w, "components").resolve()) for r, w in ((args.editor, "editor"), (args.vision, "vision")))
    out = Path(args.out)
    check_out_folder(out, out / STATE_DIR / "state.json")
    a1 = copy.copy(args)
    a1.out, a1.steps, a1.batch_size, a1.lr = str(stage1_folder(out)), args.align_steps, args.align_batch, args.align_lr
    s1 = {**_settings(a1, ("seed", "steps", "batch_size", "lr", "warmup", "weight_decay", "n_align", "limit_episodes",
                           "drop", "text_scale", "image_scale", "sample_steps")), "editor": editor, "vision": vision}
    cache: dict = {}
    loop.run(a1, s1, lambda r, d: _stage1_task(a1, r, d, cache), f"cotdiffusion-align · seed {args.seed} · InfoNCE + progress")
    s2 = {**s1, **_settings(args, ("steps", "batch_size", "lr", "backward_weight", "backward_batch", "progress_weight")),
          "stage1": s1}
    return loop.run(args, s2, lambda r, d: _stage2_task(args, r, d, stage1_folder(out), cache),
                    f"cotdiffusion · seed {args.seed} · forward + backward DDPM epsilon MSE")


TRAINER = Trainer("cotdiffusion", "CoTDiffusion: the shared image editor conditioned on the instruction + learned "
                  "alignment / progress tokens, trained on keyframe chains (alignment, then diffusion)", add_arguments, train)


def main(argv: list[str] | None = None) -> int:
    return TRAINER.main(argv, prog="python -m baselines.cotdiffusion.train", description=__doc__.split("\n")[0])


if __name__ == "__main__":
    raise SystemExit(main())
