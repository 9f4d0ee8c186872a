"""SuSIE (Black et al., ICLR 2024): subgoal synthesis by image editing, as PERIA's baseline.

The shared image editor (the InstructPix2Pix stand-in) fine-tuned with SuSIE's settings on
(keyframe_t, sub-instruction_t) -> keyframe_t+1 (goal horizon: one primitive), sampled with
two-way classifier-free guidance at SuSIE's scales (prompt 7.5, context 2.5).  At test time it is
given the oracle sub-instruction of each step (the relaxed privilege the PERIA paper grants it:
run it with ``--planner oracle-language``); the shared ``goal`` actor executes the subgoal image.

Modules: ``model`` (the planner: editor + sampling settings), ``train`` (``python -m
baselines.susie.train``), ``agent`` (``--agent baselines.susie.agent:SuSIEAgent``), ``evaluate``
(held-out SSIM / PSNR / encoder Fréchet beside copy-the-input).  See docs/susie.md.
"""
