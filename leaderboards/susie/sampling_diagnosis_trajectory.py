# ruff: noqa: E402, E701, E702  (kept as it was run)
"""Run on 2026-12-17 ~23:40 UTC against /tmp/ed_snap: a copy of runs/components/ck/blocks_bowls/editor at its step-700 save."""
import torch

torch.set_num_threads(1)
from diffusers import DDIMScheduler

from peria_agents.components import corpora
from peria_agents.components.image_editor import ImageEditor

ed = ImageEditor.load("/tmp/ed_snap").eval()
b,a,t = corpora.edits("runs/data/blocks_bowls","test",(32,24), limit_episodes=1)
b,a,t=b[:2],a[:2],t[:2]
cond = ed.images(b); x0 = ed.to_target(ed.images(a), cond)
st = ed.condition(t)
print("x0 std", x0.std().item())
for tt in (999, 500, 100, 10):
    n = torch.randn_like(x0); T=torch.tensor([tt,tt])
    xt = ed.scheduler.add_noise(x0, n, T)
    with torch.no_grad(): e = ed.unet(torch.cat([xt,cond],1), T, encoder_hidden_states=st).sample
    print(tt, "eps mse", ((e-n)**2).mean().item())
ddim = DDIMScheduler.from_config(ed.scheduler.config); ddim.set_timesteps(20)
print(ddim.timesteps, ddim.config.clip_sample, ddim.config.prediction_type)
x = torch.randn_like(x0)
for tt in ddim.timesteps:
    with torch.no_grad(): e = ed.unet(torch.cat([x,cond],1), tt, encoder_hidden_states=st).sample
    x = ddim.step(e, tt, x, eta=0.0).prev_sample
    print(int(tt), round(x.std().item(),3), round(((x-x0)**2).mean().item(),4))
print("---- steps scan")
for S in (10, 50, 100):
    ddim = DDIMScheduler.from_config(ed.scheduler.config); ddim.set_timesteps(S)
    x = torch.randn_like(x0, generator=None)
    for tt in ddim.timesteps:
        with torch.no_grad(): e = ed.unet(torch.cat([x,cond],1), tt, encoder_hidden_states=st).sample
        x = ddim.step(e, tt, x, eta=0.0).prev_sample
    print(S, round(x.std().item(),3), round(((x-x0)**2).mean().item(),4))
print("---- eps mse on true noised at small t")
for tt in (50, 30, 20, 5, 1):
    n = torch.randn_like(x0); T=torch.tensor([tt,tt])
    xt = ed.scheduler.add_noise(x0, n, T)
    with torch.no_grad(): e = ed.unet(torch.cat([xt,cond],1), T, encoder_hidden_states=st).sample
    ab = ed.scheduler.alphas_cumprod[tt]
    print(tt, "eps mse", round(((e-n)**2).mean().item(),4), "x0 err", round(((1-ab)*((e-n)**2).mean()/ab).item(),6))
