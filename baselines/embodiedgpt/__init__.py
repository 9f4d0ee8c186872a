"""EmbodiedGPT (Mu et al., NeurIPS 2023) at CPU scale, as PERIA's MLLM language-planning baseline.

``model`` (frozen vision encoder -> embodied-former -> prefix into the shared LM, trained on plan
chains), ``train`` (``python -m baselines.embodiedgpt.train``), ``evaluate`` (held-out figures),
``agent`` (``EmbodiedGPTAgent``: re-plans each primitive, the shared language actor acts).
See docs/embodiedgpt.md.
"""
