"""Offline accuracy of cliport/goal when its true goal image is degraded to an editor's resolution
(area-averaged down, bilinear back up to the 128x96 observation, the actor's 2x2 pool), on the whole
Blocks&Bowls test split: ``python scripts/goal_resolution.py leaderboards/susie/goal_resolution.json``.
What caps an editor of a given size, before it has learned anything."""
import json
import sys

import torch
from torch.nn import functional as F

from baselines.cliport.data import CLIPortSteps
from baselines.cliport.offline_eval import evaluate
from peria_agents.components.actor.model import CLIPort

torch.set_num_threads(1)
model = CLIPort.load("checkpoints/cliport/goal")
ds = CLIPortSteps(["runs/data/blocks_bowls"], model.cfg, split="test")
full = ds.goal.clone()
h, w = full.shape[-2:]
out = {}
for size in [None, (48, 64), (24, 32), (12, 16)]:
    if size is None:
        ds.goal = full
    else:
        x = F.interpolate(full.float(), size=size, mode="area")
        # as the pipeline does: the editor's image -> bilinear to the 128x96 observation (uint8) -> the actor's 2x2 pool
        up = F.interpolate(x.round().clamp(0, 255), size=(2 * h, 2 * w), mode="bilinear", align_corners=False).round().clamp(0, 255)
        ds.goal = F.avg_pool2d(up, 2).round().clamp(0, 255).to(torch.uint8)
    r = evaluate(model, ds)["all"]
    key = "full" if size is None else f"{size[1]}x{size[0]}"
    out[key] = r
    print(key, {k: round(v, 3) for k, v in r.items()}, flush=True)
json.dump(out, open(sys.argv[1] if len(sys.argv) > 1 else "runs/exp/goal_res.json", "w"), indent=1)
