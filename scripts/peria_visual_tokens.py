"""What PERIA's LM is given at the ``<img>`` slots: the scale and the spread of the frozen encoder's
patch tokens and of their projection W, against the LM's own word embeddings.

    python scripts/peria_visual_tokens.py --checkpoint checkpoints/peria/blocks_bowls --data runs/data/blocks_bowls

Prints, on the first ``--images`` keyframes of ``--split``: the mean norm of the raw patch tokens, of W's
output and of the word embeddings; the mean cosine between two patches of one keyframe and between
the same patch of two keyframes (near 1: the tokens carry little that differs across the image).
"""

from __future__ import annotations

import argparse

import torch
from torch.nn import functional as F


def spread(x: torch.Tensor) -> dict[str, float]:
    """x [B, N, d]: mean norm, cosine patch 0 vs the others (one image), image 0 vs image 1 (same patch)."""
    return {"norm": float(x.norm(dim=-1).mean()),
            "cos_patches": float(F.cosine_similarity(x[:, :1], x[:, 1:], dim=-1).mean()),
            "cos_images": float(F.cosine_similarity(x[:-1], x[1:], dim=-1).mean())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--images", type=int, default=32)
    ap.add_argument("--split", default="test")
    a = ap.parse_args(argv)
    from peria_agents import checkpoints
    from peria_agents.components import corpora
    from peria_agents.peria.model import PERIA

    torch.set_num_threads(1)
    model = PERIA.load(checkpoints.resolve(a.checkpoint)).eval()
    images = corpora.keyframes(a.data, a.split, model.vision.cfg.image_size).images[: a.images]
    with torch.no_grad():
        raw = model.vision.encode_image(images)[0]
        proj = model.in_proj(model.visual(images))
        words = model.lm.lm.get_input_embeddings().weight.detach()
    for name, x in (("raw patch tokens", raw), ("after W", proj)):
        print(name, {k: round(v, 4) for k, v in spread(x).items()})
    print("word embeddings", {"norm": round(float(words.norm(dim=-1).mean()), 4)})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
