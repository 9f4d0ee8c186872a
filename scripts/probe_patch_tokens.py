"""A linear probe on a frozen vision encoder's patch tokens: does each token say which object covers
its patch?  The labels are the privileged pixel boxes of the dataset (``corpora.patch_labels``).

    python scripts/probe_patch_tokens.py components/blocks_bowls/vision components/blocks_bowls/vision_dense \\
        --data runs/data/blocks_bowls --out leaderboards/peria/perception/patch_probe.json

For each encoder: a fresh ``Linear(dim, classes)`` trained on the training split's keyframes (AdamW,
``--steps`` x ``--batch`` keyframes, seed 0), then its accuracy on the test split's patches that an
object covers (the table is most of every image), beside the majority-class rate on those patches.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from torch.nn import functional as F


def tokens(encoder, images: torch.Tensor, batch: int = 256) -> torch.Tensor:
    with torch.no_grad():
        return torch.cat([encoder.encode_image(images[s:s + batch])[0] for s in range(0, len(images), batch)])


def probe(train_x: torch.Tensor, train_y: torch.Tensor, test_x: torch.Tensor, test_y: torch.Tensor, classes: int,
          steps: int = 600, batch: int = 64, lr: float = 3e-3, seed: int = 0) -> dict[str, float]:
    """Accuracy of a linear read-out (tokens [N, P, d] -> labels [N, P]) on the test patches an object covers."""
    g = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    head = torch.nn.Linear(train_x.shape[-1], classes)
    opt = torch.optim.AdamW(head.parameters(), lr=lr)
    for _ in range(steps):
        b = torch.randint(0, len(train_x), (batch,), generator=g)
        loss = F.cross_entropy(head(train_x[b]).reshape(-1, classes), train_y[b].reshape(-1), ignore_index=-100)
        opt.zero_grad()
        loss.backward()
        opt.step()
    obj = test_y > 0
    with torch.no_grad():
        pred = head(test_x).argmax(-1)
    majority = torch.bincount(test_y[obj], minlength=classes).max() / obj.sum()
    return {"object_patch_acc": float((pred[obj] == test_y[obj]).float().mean()), "majority": float(majority),
            "object_patches": int(obj.sum()), "train_loss": float(loss.detach())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("encoders", nargs="+", help="vision-encoder checkpoints (names or folders)")
    ap.add_argument("--data", required=True)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--out", default=None, help="write the figures here (JSON)")
    ap.add_argument("--fields", default="size,color,letter,kind", help="the object fields of a patch's class")
    a = ap.parse_args(argv)
    from peria_agents import checkpoints
    from peria_agents.components import corpora
    from peria_agents.components.vision import VisionEncoder

    torch.set_num_threads(1)
    results = {}
    for name in a.encoders:
        enc = VisionEncoder.load(checkpoints.resolve(name, prefix="components")).freeze()
        grid = (enc.cfg.image_size[0] // enc.cfg.patch, enc.cfg.image_size[1] // enc.cfg.patch)
        tr = corpora.keyframes(a.data, "train", enc.cfg.image_size)
        te = corpora.keyframes(a.data, "test", enc.cfg.image_size)
        fields = a.fields.split(",")
        ytr, classes = corpora.patch_labels(tr, grid, fields=fields)
        yte, _ = corpora.patch_labels(te, grid, classes, fields=fields)
        results[name] = probe(tokens(enc, tr.images), ytr, tokens(enc, te.images), yte, len(classes), a.steps)
        print(name, json.dumps({k: round(v, 4) for k, v in results[name].items()}))
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps({"data": a.data, "steps": a.steps, "fields": a.fields, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
