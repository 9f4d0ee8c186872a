"""Can a letter's glyph be read at the actor's 64x48, or only at the env's 128x96?

    python scripts/probe_glyph_crops.py --data runs/data/letters --out leaderboards/cliport/letters/perception/glyph_crops.json

For each resolution, a small CNN (two 3x3 convs, a max-pool, a 3x3 conv, 2x2 average pooling, a
linear layer) is trained from scratch on square crops centred on every letter's pixel box in the
training split's keyframes (``--steps`` x 64 crops, AdamW 2e-3, seed 0). It is then scored on the
test split's crops: the share whose glyph it names. The crop side is 12 pixels at 64x48 and 24 at
128x96, the same patch of table. This asks whether the pixels hold the glyph, not whether an actor
finds it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from torch import nn
from torch.nn import functional as F


def crops(data: str, split: str, size: tuple[int, int], half: int, classes: list[str] | None = None):
    """(crops float [N, 3, 2 half, 2 half], glyph ids [N], classes) of every letter in ``split``."""
    from peria_agents.components import corpora

    kf = corpora.keyframes(data, split, size)
    sx, sy = size[0] / kf.frame_size[0], size[1] / kf.frame_size[1]
    img = F.pad(kf.images.float() / 255, (half, half, half, half))
    xs, ys, i = [], [], 0
    for ep in kf.eps:
        for ann in ep.annotations:
            for o in ann["objects"]:
                if o["kind"] == "letter":
                    u0, v0, u1, v1 = o["pixel_box"]
                    cu, cv = int(round((u0 + u1) / 2 * sx)) + half, int(round((v0 + v1) / 2 * sy)) + half
                    xs.append(img[i, :, cv - half:cv + half, cu - half:cu + half])
                    ys.append(str(o["letter"]))
            i += 1
    classes = classes or sorted(set(ys))
    ids = {c: k for k, c in enumerate(classes)}
    keep = [k for k, y in enumerate(ys) if y in ids]
    return torch.stack([xs[k] for k in keep]), torch.tensor([ids[ys[k]] for k in keep]), classes


def probe(data: str, size: tuple[int, int], half: int, steps: int, seed: int = 0) -> dict[str, float]:
    xtr, ytr, classes = crops(data, "train", size, half)
    xte, yte, _ = crops(data, "test", size, half, classes)
    torch.manual_seed(seed)
    net = nn.Sequential(nn.Conv2d(3, 32, 3, padding=1), nn.ReLU(), nn.Conv2d(32, 64, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
                        nn.Conv2d(64, 64, 3, padding=1), nn.ReLU(), nn.AdaptiveAvgPool2d(2), nn.Flatten(),
                        nn.Linear(256, len(classes)))
    opt = torch.optim.AdamW(net.parameters(), 2e-3)
    g = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        b = torch.randint(0, len(xtr), (64,), generator=g)
        loss = F.cross_entropy(net(xtr[b]), ytr[b])
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        acc = float((net(xte).argmax(-1) == yte).float().mean())
    return {"test_glyph_acc": acc, "majority": float(torch.bincount(yte).max() / len(yte)), "classes": len(classes),
            "train_crops": len(xtr), "test_crops": len(xte), "crop": 2 * half, "train_loss": float(loss.detach())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, help="a Letters dataset folder (peria-bench collect)")
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--out", default=None, help="write the figures here (JSON)")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    results = {}
    for name, size, half in (("64x48", (64, 48), 6), ("128x96", (128, 96), 12)):
        results[name] = probe(a.data, size, half, a.steps)
        print(name, json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in results[name].items()}), flush=True)
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps({"data": a.data, "steps": a.steps, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
