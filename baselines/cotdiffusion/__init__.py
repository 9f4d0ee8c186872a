"""CoTDiffusion (Ni et al., CVPR 2024): a chain of subgoal keyframes from the general instruction.

No sub-instruction and no language plan: the shared image editor is conditioned on the general
instruction's token states and on learned semantic-alignment / progress tokens, which a small
module computes from (instruction, first keyframe, current keyframe) so that the editor infers
which step of the chain it is at.  Coarse-to-fine training as in the original: stage 1 aligns the
tokens (InfoNCE to the next keyframe's features + step-index progress), stage 2 fine-tunes the
editor and the tokens on the diffusion loss, forward (x_i-1 -> x_i) and backward (x_i -> x_i-1).
The shared ``goal`` actor executes each subgoal image.

Modules: ``model``, ``data`` (keyframe chains), ``train`` (``python -m baselines.cotdiffusion.train``),
``agent`` (``--agent baselines.cotdiffusion.agent:CoTDiffusionAgent``), ``evaluate``.  See
docs/cotdiffusion.md; no public code exists, the design follows methods.md §6 and PERIA's App. C.
"""
