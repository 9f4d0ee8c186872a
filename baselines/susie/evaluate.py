"""Held-out edit quality of SuSIE checkpoints: ``python -m baselines.susie.evaluate CKPT[,CKPT...] --data DIR``.

For every test-split primitive: the subgoal sampled from (keyframe_t, oracle sub-instruction_t)
against the ground-truth keyframe_t+1 (SSIM, PSNR, and with ``--encoder`` the Fréchet distance in
the vision encoder's feature space), beside "copy the input" (keyframe_t itself), and the seconds
one plan step takes (one subgoal from one 128x96 keyframe, batch 1, as the agent does it).
Writes a JSON report (``--out``) and, with ``--figure``, a PNG of keyframe / ground truth / subgoal.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from baselines.susie.model import SuSIEPlanner
from baselines.susie.train import load_encoder, resolve_component
from peria_agents.components import corpora, defaults
from peria_agents.components.image_editor import evaluate_edits


def spread(n: int, limit: int | None) -> list[int]:
    """``limit`` indices spread evenly over ``range(n)`` (all of them without a limit)."""
    if limit is None or limit >= n:
        return list(range(n))
    return sorted(set(np.linspace(0, n - 1, limit).round().astype(int).tolist()))


def plan_step_seconds(planner: SuSIEPlanner, before: torch.Tensor, texts: list[str], n: int = 10) -> float:
    """Mean wall seconds of one subgoal from one full-size keyframe (after one warm-up call)."""
    imgs = [before[i].permute(1, 2, 0).numpy() for i in range(min(n + 1, len(texts)))]
    planner.subgoal(imgs[0], texts[0])
    t0 = time.perf_counter()
    for i in range(1, len(imgs)):
        planner.subgoal(imgs[i], texts[i], seed=i)
    return (time.perf_counter() - t0) / max(1, len(imgs) - 1)


def save_figure(path: Path, before: torch.Tensor, after: torch.Tensor, pred: torch.Tensor, texts: list[str], title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = before.shape[0]
    fig, axes = plt.subplots(3, n, figsize=(1.9 * n, 5.0), squeeze=False)
    for j in range(n):
        for i, (img, label) in enumerate(((before, "keyframe t"), (after, "ground truth t+1"), (pred, "SuSIE subgoal"))):
            ax = axes[i][j]
            ax.imshow(np.clip(img[j].permute(1, 2, 0).float().numpy(), 0, 1))
            ax.set_xticks([])
            ax.set_yticks([])
            if j == 0:
                ax.set_ylabel(label, fontsize=7)
        axes[0][j].set_title(texts[j][:40] + ("…" if len(texts[j]) > 40 else ""), fontsize=5)
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def evaluate(ref: str, data: str, limit: int | None, encoder_ref: str | None, batch: int = 32,
             guidance: dict[str, float | str] | None = None, split: str = "test") -> dict:
    planner = SuSIEPlanner.load(resolve_component(ref, "checkpoint"))
    for k, v in (guidance or {}).items():
        setattr(planner.sampling, k, v)
    before, after, texts = corpora.edits(data, split, (128, 96))
    pick = spread(len(texts), limit)
    before, after, texts = before[pick], after[pick], [texts[i] for i in pick]
    s = planner.sampling
    ev = evaluate_edits(planner.editor, before, texts, after, steps=s.steps, batch=batch, encoder=load_encoder(encoder_ref, "cpu"),
                        text_scale=s.text_scale, image_scale=s.image_scale, mask_threshold=s.mask_threshold,
                        mask_reference=s.mask_reference, ensemble=int(s.ensemble))
    ev["seconds_per_plan_step"] = plan_step_seconds(planner, before, texts)
    return {"checkpoint": ref, "sampling": planner.settings(), "split": split, **ev}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.susie.evaluate", description=__doc__.split("\n")[0])
    p.add_argument("checkpoints", help="SuSIE (or image-editor) checkpoints, comma-separated (folders or names)")
    p.add_argument("--data", required=True, help="a PERIA dataset folder (its test split is used)")
    p.add_argument("--encoder", default=None,
                   help="vision encoder for the Fréchet distance ('' for none; default: the committed one of --data's domain)")
    p.add_argument("--limit", type=int, default=None, help="only N test primitives, spread evenly over the split")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--text-scale", type=float, default=None, help="override the checkpoint's CFG text scale")
    p.add_argument("--image-scale", type=float, default=None, help="override the checkpoint's CFG image scale")
    p.add_argument("--mask-threshold", type=float, default=None,
                   help="keep the keyframe outside DiffEdit's automatic mask cut at this level (0-1; default: the checkpoint's)")
    p.add_argument("--mask-reference", choices=("text", "unchanged"), default=None,
                   help="the mask's contrast: 'text' (DiffEdit: with against without the words), 'unchanged'")
    p.add_argument("--ensemble", type=int, default=None,
                   help="the mean of N draws per edit (Marigold's test-time ensemble; default: the checkpoint's, 1)")
    p.add_argument("--split", default="test", help="the split whose primitives are edited (default test)")
    p.add_argument("--out", default=None, help="write the report as JSON here")
    p.add_argument("--figure", default=None, help="write a PNG of 8 test edits (first checkpoint)")
    args = p.parse_args(argv)
    defaults.fill(args, encoder="vision")
    torch.set_num_threads(max(1, args.threads))
    try:
        guidance = {k: v for k, v in (("text_scale", args.text_scale), ("image_scale", args.image_scale),
                                      ("mask_threshold", args.mask_threshold),
                                      ("mask_reference", args.mask_reference), ("ensemble", args.ensemble)) if v is not None}
        reports = [evaluate(c, args.data, args.limit, args.encoder or None, guidance=guidance, split=args.split)
                   for c in args.checkpoints.split(",") if c]
        if args.figure:
            planner = SuSIEPlanner.load(resolve_component(args.checkpoints.split(",")[0], "checkpoint"))
            for k, v in guidance.items():
                setattr(planner.sampling, k, v)
            b, a, t = corpora.edits(args.data, args.split, (128, 96))
            pick = np.linspace(0, len(t) - 1, 8).round().astype(int).tolist()
            pred = planner.edit(b[pick], [t[i] for i in pick], seed=0)
            save_figure(Path(args.figure), b[pick].float() / 255, a[pick].float() / 255, pred, [t[i] for i in pick],
                        f"SuSIE ({args.checkpoints.split(',')[0]}) on test-split primitives")
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    for r in reports:
        print(json.dumps(r, indent=1))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(reports, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
