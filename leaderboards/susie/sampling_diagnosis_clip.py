# ruff: noqa: E402, E701, E702  (kept as it was run)
"""Run on 2026-12-17 ~23:42 UTC against /tmp/ed_snap (the step-700 save): DDIM x0-clip range and late start."""
import torch

torch.set_num_threads(1)
from diffusers import DDIMScheduler

from peria_agents.components import corpora
from peria_agents.components.image_editor import ImageEditor

ed = ImageEditor.load("/tmp/ed_snap").eval()
b,a,t = corpora.edits("runs/data/blocks_bowls","test",(32,24), limit_episodes=2)
b,a,t=b[:6],a[:6],t[:6]
cond = ed.images(b); x0 = ed.to_target(ed.images(a), cond)
st = ed.condition(t)
print("copy mse", (x0**2).mean().item())
def run(S=20, clip=1.0, start=None):
    ddim = DDIMScheduler.from_config(ed.scheduler.config, clip_sample_range=clip); ddim.set_timesteps(S)
    ts = ddim.timesteps if start is None else ddim.timesteps[ddim.timesteps <= start]
    g = torch.Generator().manual_seed(0)
    x = torch.randn(x0.shape, generator=g)
    if start is not None:
        x = x * (1 - ed.scheduler.alphas_cumprod[ts[0]]).sqrt()
    first=None
    for tt in ts:
        with torch.no_grad(): e = ed.unet(torch.cat([x,cond],1), tt, encoder_hidden_states=st).sample
        out = ddim.step(e, tt, x, eta=0.0)
        if first is None: first = out.pred_original_sample.abs().mean().item()
        x = out.prev_sample
    return round(((x-x0)**2).mean().item(),5), round(first,3)
for kw in ({}, {"clip":0.5}, {"clip":0.25}, {"start":600}, {"start":400}, {"start":200}, {"start":600,"clip":0.5}):
    print(kw, run(**kw))
