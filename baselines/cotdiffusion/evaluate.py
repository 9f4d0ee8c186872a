"""Held-out subgoal quality of a CoTDiffusion checkpoint: ``python -m baselines.cotdiffusion.evaluate CKPT --data DIR``.

For every test-split transition x_i-1 -> x_i: the subgoal sampled from (instruction, x_0, x_i-1),
with no sub-instruction, against the ground-truth x_i (SSIM, PSNR, and with ``--encoder`` the
Fréchet distance in the vision encoder's feature space), beside "copy the input"; the progress
head's step accuracy; the seconds one plan step takes (one subgoal from 128x96 keyframes, batch 1).
A multimodal (VIMA) prompt is read as the agent reads it: its template and its pictures.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from baselines.cotdiffusion.data import Chains, chains
from baselines.cotdiffusion.model import CoTDiffusion
from peria_agents import checkpoints
from peria_agents.components import defaults, metrics


def resolve(ref: str, what: str, prefix: str = "") -> Path:
    try:
        return checkpoints.resolve(ref, prefix=prefix)
    except checkpoints.CheckpointNotFound as exc:
        raise ValueError(f"--{what}: {exc}") from None


def load_encoder(ref: str | None, device: str = "cpu"):
    if not ref:
        return None
    from peria_agents.components.vision import VisionEncoder

    return VisionEncoder.load(resolve(ref, "encoder", "components"), device).freeze()


@torch.no_grad()
def evaluate_transitions(model: CoTDiffusion, ch: Chains, idx: list[int], encoder=None, batch: int = 32) -> dict[str, float]:
    """SSIM / PSNR (/ Fréchet) of sampled subgoals and of copy-the-input against the true next keyframes."""
    imgs = ch.editor_images
    gt = imgs[ch.next[idx]].float() / 255
    copy = imgs[ch.current[idx]].float() / 255
    t0 = time.perf_counter()
    preds, hits = [], 0
    ptok = model.picture_tokens(ch.pictures)  # V's tokens of every prompt picture of the split, once
    for s in range(0, len(idx), batch):
        b = idx[s:s + batch]
        tok_first = model.features(ch.vision_images[ch.first[b]])[0]
        tok_cur = model.features(ch.vision_images[ch.current[b]])[0]
        c = model.condition(model.instruction_ids([ch.instructions[i] for i in b]), tok_first, tok_cur,
                            *model.picture_slots(ptok, *ch.picture_rows(b)))
        hits += int((c["progress"].argmax(1).cpu() == ch.step[b].clamp(max=model.cfg.max_steps - 1)).sum())
        preds.append(model.editor.edit(imgs[ch.current[b]], steps=model.cfg.sample_steps, text_scale=model.cfg.text_scale,
                                       image_scale=model.cfg.image_scale, seed=s, states=c["states"]))
    sec = (time.perf_counter() - t0) / max(1, len(idx))
    pred = torch.cat(preds)
    out = {"seconds_per_sample": sec, "n": float(len(idx)), "progress_acc": hits / max(1, len(idx))}
    for name, x in (("editor", pred), ("copy", copy)):
        out[f"{name}_ssim"] = float(metrics.ssim(x, gt).mean())
        out[f"{name}_psnr"] = float(metrics.psnr(x, gt).mean())
        if encoder is not None:
            out[f"{name}_frechet"] = metrics.encoder_frechet_distance(encoder, x, gt)
    return out


def spread(n: int, limit: int | None) -> list[int]:
    """``limit`` indices spread evenly over ``range(n)`` (all of them without a limit)."""
    if limit is None or limit >= n:
        return list(range(n))
    return sorted(set(np.linspace(0, n - 1, limit).round().astype(int).tolist()))


def plan_step_seconds(model: CoTDiffusion, ch: Chains, idx: list[int]) -> float:
    """Mean wall seconds of one subgoal from full-size keyframes, as the agent plans (after a warm-up)."""
    full = ch.vision_images  # keyframes as the agent gets them; pooling to V's and the editor's sizes is timed
    up = lambda i: full[i].permute(1, 2, 0).numpy()  # noqa: E731
    pics = lambda i: ch.item_pictures(i) if len(ch.item_pictures(i)) else None  # noqa: E731
    model.subgoal(up(ch.first[idx[0]]), up(ch.current[idx[0]]), ch.instructions[idx[0]], pictures=pics(idx[0]))
    t0 = time.perf_counter()
    for k, i in enumerate(idx[1:]):
        model.subgoal(up(ch.first[i]), up(ch.current[i]), ch.instructions[i], seed=k, pictures=pics(i))
    return (time.perf_counter() - t0) / max(1, len(idx) - 1)


def save_chain_figure(path: Path, model: CoTDiffusion, ch: Chains, episode: int) -> None:
    """One test episode: ground-truth keyframes and the subgoals planned from each true keyframe
    (closed loop), and the chain generated open loop from x_0 alone (each subgoal fed back)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    items = [i for i in range(len(ch)) if int(ch.episode[i]) == episode]
    gt = [ch.editor_images[ch.current[items[0]]]] + [ch.editor_images[ch.next[i]] for i in items]
    pics = [ch.item_pictures(items[0])]
    closed = [None] + [model.edit(ch.vision_images[ch.current[i]][None], ch.vision_images[ch.first[i]][None],
                                  [ch.instructions[i]], seed=k, pictures=pics)[0] for k, i in enumerate(items)]
    x0 = ch.vision_images[ch.first[items[0]]][None]
    cur, opened = x0, [None]
    for k, i in enumerate(items):
        nxt = model.edit(cur, x0, [ch.instructions[i]], seed=k, pictures=pics)[0]
        opened.append(nxt)
        size = tuple(x0.shape[-2:])
        cur = F.interpolate(nxt[None].clamp(0, 1), size=size, mode="nearest").mul(255).round().to(torch.uint8)
    rows = (("ground truth", gt), ("closed loop", closed), ("open loop", opened))
    fig, axes = plt.subplots(3, len(gt), figsize=(1.9 * len(gt), 4.6), squeeze=False)
    for r, (label, row) in enumerate(rows):
        for j, img in enumerate(row):
            ax = axes[r][j]
            ax.set_xticks([])
            ax.set_yticks([])
            if img is not None:
                x = img.float() / 255 if img.dtype == torch.uint8 else img
                ax.imshow(np.clip(x.permute(1, 2, 0).numpy(), 0, 1))
            if j == 0:
                ax.set_ylabel(label, fontsize=7)
            if r == 0:
                ax.set_title(f"x{j}", fontsize=7)
    fig.suptitle(f"CoTDiffusion, test episode: {ch.instructions[items[0]]}", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.cotdiffusion.evaluate", description=__doc__.split("\n")[0])
    p.add_argument("checkpoint", help="a CoTDiffusion checkpoint (folder or name)")
    p.add_argument("--data", required=True, help="a PERIA dataset folder (its test split is used)")
    p.add_argument("--encoder", default=None,
                   help="vision encoder for the Fréchet distance ('' for none; default: the committed one of --data's domain)")
    p.add_argument("--limit", type=int, default=None, help="only N test transitions, spread evenly over the split")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default=None, help="write the report as JSON here")
    p.add_argument("--figure", default=None, help="write a PNG of one test episode's chain")
    p.add_argument("--figure-episode", type=int, default=0, help="which test episode (index in the split) to draw")
    args = p.parse_args(argv)
    defaults.fill(args, encoder="vision")
    torch.set_num_threads(max(1, args.threads))
    try:
        model = CoTDiffusion.load(resolve(args.checkpoint, "checkpoint")).eval()
        ecfg, vcfg = model.cfg.editor_config(), model.cfg.vision_config()
        ch = chains(args.data, "test", ecfg.image_size, vcfg.image_size)
        idx = spread(len(ch), args.limit)
        rep = {"checkpoint": args.checkpoint, "split": "test",
               **evaluate_transitions(model, ch, idx, load_encoder(args.encoder or None))}
        full = chains(args.data, "test", ecfg.image_size, (128, 96), limit_episodes=4)
        rep["seconds_per_plan_step"] = plan_step_seconds(model, full, list(range(min(11, len(full)))))
        if args.figure:
            save_chain_figure(Path(args.figure), model, chains(args.data, "test", ecfg.image_size, vcfg.image_size,
                                                               limit_episodes=args.figure_episode + 1), args.figure_episode)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    print(json.dumps(rep, indent=1))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(rep, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
