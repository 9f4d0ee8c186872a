"""Are an editor's subgoal images worth acting on?  The goal-conditioned actor's offline pick / place
accuracy on held-out steps when its goal is the editor's subgoal (made from the step's oracle
sub-instruction, as SuSIE plans), beside two references on the same steps: the true next keyframe
brought to the editor's resolution and back (the most any editor of that size can give), and the
current keyframe itself (an editor that copies its input).

    python scripts/subgoal_usefulness.py checkpoints/components/blocks_bowls/editor \\
        --actor checkpoints/cliport/goal --data runs/data/blocks_bowls --n 160 --out runs/eval/usefulness.json

An editor whose row is no better than ``copy`` has not learned to move anything, whatever its SSIM
(which copying the input already maximises on a mostly unchanged scene).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from torch.nn import functional as F

from baselines.cliport.data import CLIPortSteps
from baselines.cliport.offline_eval import evaluate
from peria_agents.components.actor.model import CLIPort
from peria_agents.components.image_editor import ImageEditor


def to_actor(img01: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """An image in [0, 1] at any size -> uint8 at the actor's ``size`` (H, W), as the pipeline does it:
    bilinear up to the 2x observation, quantized, then the actor's 2x2 area pool."""
    h, w = size
    up = F.interpolate((img01 * 255).round().clamp(0, 255), size=(2 * h, 2 * w), mode="bilinear", align_corners=False)
    return F.avg_pool2d(up.round().clamp(0, 255), 2).round().clamp(0, 255).to(torch.uint8)


def select(ds: CLIPortSteps, n: int) -> list[str]:
    """Keep ``n`` steps spread evenly over the split (in place); returns their sub-instructions."""
    idx = torch.linspace(0, len(ds.env_ids) - 1, min(n, len(ds.env_ids))).round().long().unique()
    for k in ("rgb", "goal", "height", "labels"):
        setattr(ds, k, getattr(ds, k)[idx])
    ds.env_ids = [ds.env_ids[i] for i in idx]
    return [ds.subinstructions[i] for i in idx]


@torch.no_grad()
def usefulness(editor: ImageEditor, actor: CLIPort, ds: CLIPortSteps, texts: list[str], steps: int = 20,
               batch: int = 16, **guidance: float | str | None) -> dict[str, dict[str, float]]:
    """Offline accuracy of ``actor`` with three goals: the true one at the editor's size, a copy of the
    current keyframe, and the editor's subgoal (``ds.goal`` is restored afterwards)."""
    true, size = ds.goal.clone(), tuple(ds.goal.shape[-2:])
    w, h = editor.cfg.image_size
    out: dict[str, dict[str, float]] = {}
    try:
        ds.goal = to_actor(F.interpolate(true.float() / 255, size=(h, w), mode="area"), size)
        out["true_at_editor_size"] = evaluate(actor, ds)["all"]
        ds.goal = ds.rgb.clone()
        out["copy"] = evaluate(actor, ds)["all"]
        pred = torch.cat([editor.edit(ds.rgb[s:s + batch], texts[s:s + batch], steps=steps, seed=s, **guidance)
                          for s in range(0, len(texts), batch)])
        ds.goal = to_actor(pred, size)
        out["editor"] = evaluate(actor, ds)["all"]
    finally:
        ds.goal = true
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python scripts/subgoal_usefulness.py", description=__doc__.split("\n")[0])
    p.add_argument("editor", help="an image-editor checkpoint folder (or a SuSIE / CoTDiffusion editor)")
    p.add_argument("--actor", default="checkpoints/cliport/goal", help="a goal-conditioned CLIPort checkpoint")
    p.add_argument("--data", required=True, help="dataset folder(s), comma-separated")
    p.add_argument("--split", default="test")
    p.add_argument("--n", type=int, default=160, help="steps, spread evenly over the split")
    p.add_argument("--steps", type=int, default=20, help="DDIM steps")
    p.add_argument("--text-scale", type=float, default=5.0)
    p.add_argument("--image-scale", type=float, default=1.5)
    p.add_argument("--mask-threshold", type=float, default=None,
                   help="keep the keyframe outside DiffEdit's automatic mask cut at this level (ImageEditor.edit_mask)")
    p.add_argument("--mask-reference", choices=("text", "unchanged"), default="unchanged",
                   help="the mask's contrast: 'text' (DiffEdit: with against without the words) or 'unchanged'")
    p.add_argument("--ensemble", type=int, default=1, help="the mean of N draws per subgoal (ImageEditor.edit)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default=None, help="write the table as JSON here")
    a = p.parse_args(argv)
    if a.n < 1:
        p.error("--n must be at least 1")
    torch.set_num_threads(a.threads)
    actor = CLIPort.load(a.actor)
    if not actor.cfg.uses_goal:
        p.error(f"{a.actor} is a {actor.cfg.variant!r} actor: it reads no goal image")
    editor = ImageEditor.load(a.editor).eval()
    ds = CLIPortSteps([d for d in a.data.split(",") if d], actor.cfg, split=a.split)
    texts = select(ds, a.n)
    res = usefulness(editor, actor, ds, texts, a.steps, text_scale=a.text_scale, image_scale=a.image_scale,
                     mask_threshold=a.mask_threshold, mask_reference=a.mask_reference, ensemble=a.ensemble)
    for k, r in res.items():
        print(f"{k:22s} pick {r['pick']:.3f}  place {r['place']:.3f}  both {r['pick_and_place']:.3f}  (n={r['steps']})")
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps({"editor": a.editor, "settings": vars(a), "results": res}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
