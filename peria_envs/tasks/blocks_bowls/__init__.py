"""The 12 Blocks&Bowls tasks (PERIA Appendix A.1 + Table 4), LoHoRavens-style, text prompts.

- ``base``: ``BlocksBowlsEnv``, block layouts and the block state queries
- ``move``: MoveBlocktoArea, MoveColorBlocktoArea, MoveBlockinAreatoArea, MoveSizeBlocktoCorner
- ``stack``: StackAllBlocks, StackBlocksOfSameSize, StackBlocksOfSameColor,
  StackBlocksInAlternateColors, StackColorBlockstoArea
- ``matching``: PutBlockInMatchingBowl, PutBlockInMismatchingBowl, PutBlockinZonewithMatchingColor

Each class: ``_sample`` draws instruction slots and a layout, ``_check_success`` returns
(success, partial-credit progress in [0, 1]), ``ORACLE`` names its oracle
(``peria_envs/oracles/blocks_bowls.py``), which plans from the current state.  Horizons sampled
here lie inside the paper's ranges (``task-catalog.md``); the upper ends are capped where the
physical scene cannot hold more (see ``docs/tasks.md``).

``peria_envs.tasks.blocks_bowls.<Task>`` and ``.ALL_TASKS`` import only the family modules needed.
"""

from peria_envs.registration import package_getattr

__getattr__ = package_getattr(__name__)
