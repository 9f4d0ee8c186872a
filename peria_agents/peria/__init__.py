"""PERIA (Ni et al., NeurIPS 2024): perceive, reason, imagine, act, at CPU scale (docs/peria.md).

* :mod:`.model`: the MLLM (frozen vision encoder -> trained input projector -> the shared GPT-2,
  K ``[IMG]`` tokens -> output projector -> the shared image editor's condition);
* :mod:`.data`: the two stages' examples from a PERIA dataset folder;
* :mod:`.train`: ``python -m peria_agents.peria.train`` (both stages, ablations as options);
* :mod:`.agent`: :class:`~peria_agents.peria.agent.PERIAAgent` (``peria-bench run --agent peria``).
"""
