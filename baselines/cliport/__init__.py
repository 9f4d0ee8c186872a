"""CLIPort (Shridhar et al., CoRL 2021): the end-to-end baseline, and the training of the shared actor.

The network, its configuration and its policy are the shared actor of
:mod:`peria_agents.components.actor`; this package keeps what is CLIPort the baseline:
``agent`` (``peria-bench run --agent cliport``: the ``e2e`` variant and the planner-fed
``language`` / ``goal`` / ``both`` actors), ``data`` (labelled steps of a dataset folder), ``train``
(``peria-bench train --agent cliport``), ``offline_eval`` and ``reproduce.sh``.  See docs/cliport.md.
"""
