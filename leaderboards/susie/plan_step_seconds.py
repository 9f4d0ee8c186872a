# ruff: noqa: E402, E701, E702  (kept as it was run)
import json
import time

import torch

torch.set_num_threads(1)
from baselines.cotdiffusion.model import CoTDiffusion
from baselines.susie.model import SuSIEPlanner
from peria_agents import checkpoints
from peria_agents.components import corpora

b, a, t = corpora.edits("runs/data/blocks_bowls", "test", (128, 96), limit_episodes=2)
imgs = [b[i].permute(1, 2, 0).numpy() for i in range(6)]
out = {}
p = SuSIEPlanner.load(checkpoints.resolve("susie/blocks_bowls"))
c = CoTDiffusion.load(checkpoints.resolve("cotdiffusion/blocks_bowls")).eval()
for name, fn in (("susie", lambda i: p.subgoal(imgs[i], t[i], seed=i)),
                 ("cotdiffusion", lambda i: c.subgoal(imgs[0], imgs[i], "Move all blocks in the top right area to the bottom right area.", seed=i))):
    fn(0)
    w, cpu = time.perf_counter(), time.process_time()
    for i in range(1, 6):
        fn(i)
    out[name] = {"wall_s": (time.perf_counter() - w) / 5, "cpu_s": (time.process_time() - cpu) / 5}
import os

out["loadavg"] = os.getloadavg()
print(json.dumps(out))
