"""PAR, Planner-Actor-Reporter (Dasgupta et al. 2022; as PERIA's baseline), at CPU scale.

``model`` (the reporter: a captioner on the frozen vision encoder; the planner: the shared LM,
text only), ``data``, ``train`` (``python -m baselines.par.train``), ``evaluate`` (held-out
figures), ``agent`` (``PARAgent``: the reporter captions each keyframe, the planner reads only the
caption, the shared language actor acts).  See docs/par.md.
"""
