# ruff: noqa: E402, E701, E702  (kept as it was run)
"""Run on 2026-12-17 ~23:36 UTC against /tmp/ed_snap (the step-700 save): guidance scales."""
import time

import torch

torch.set_num_threads(1)
from peria_agents.components import corpora
from peria_agents.components.image_editor import ImageEditor, evaluate_edits

ed = ImageEditor.load("/tmp/ed_snap").eval()
b,a,t = corpora.edits("runs/data/blocks_bowls","test",(32,24), limit_episodes=6)
print(len(t))
for ts, is_ in ((7.5,2.5),(5.0,1.5),(2.5,1.0),(1.0,1.0)):
    t0=time.time()
    ev = evaluate_edits(ed, b[:16], t[:16], a[:16], steps=20, text_scale=ts, image_scale=is_)
    print(ts, is_, {k: round(v,3) for k,v in ev.items()}, round(time.time()-t0,1))
