"""The 9 Letters tasks (PERIA Appendix A.2 + Table 4): Shape, Orders and Spell, text prompts.

- ``base``: ``LettersEnv`` (the letter pool, layouts, rows) and ``_RowEnv`` (one row of letters)
- ``shape``: SortVerticalSymmBlockstoArea, SortHorizontalSymmBlockstoArea, SortCentralSymmBlockstoArea
- ``orders``: PutLettersAlphabeticalOrder, PutLettersRevAlphabeticalOrder, SortConsLettersOrder
- ``spell``: SpellLongWords, SpellCSConfName, SpellTransName

Letters are extruded DejaVu Sans Bold glyphs of both cases (``peria_envs/letters/glyphs.py``, ``meshes.py``), one
actor per glyph in a pool built once per env, colored per episode.  Every task follows the
contract of ``tasks/common.py``: ``_sample`` draws slots and a layout, ``_check_success`` returns
(success, progress in [0, 1]) from simulator poses, and ``ORACLE`` names the oracle
(``peria_envs/oracles/letters.py``), which plans from the current state.  Geometry (footprints,
finger zones) is exact shapely geometry of the glyph outline.

``peria_envs.tasks.letters.<Task>`` and ``.ALL_TASKS`` import only the family modules needed.
"""

from peria_envs.registration import package_getattr

__getattr__ = package_getattr(__name__)
