"""Letters, Orders family: put letters in one row in alphabetical, reverse-alphabetical or
consonants-first order; the oracle is ``oracles/letters.py``'s ``OrderOracle``.
"""

from __future__ import annotations

from peria_envs.letters import glyphs
from peria_envs.oracles import letters as oracle
from peria_envs.registration import peria_env
from peria_envs.scene_objects import SceneObject
from peria_envs.tasks.common import LayoutError, sample_count
from peria_envs.tasks.letters.base import _RowEnv


class _OrderEnv(_RowEnv):
    FAMILY = "orders"
    ORACLE = oracle.OrderOracle
    REVERSE = False
    HORIZON = (3, 8)

    def row_letters(self) -> list[SceneObject]:
        return self.letters()

    def target_keys(self) -> list[str]:
        return sorted((self.key(o) for o in self.row_letters()), reverse=self.REVERSE)

    def _others_ok(self, chain: list[SceneObject]) -> bool:
        return True

    def _check_success(self):
        keys = self.target_keys()
        ids = {o.id for o in self.row_letters()}
        best = 0
        ok = False
        for chain in self.rows():
            k = self.row_prefix(chain, keys, ids)
            if k == len(chain):
                best = max(best, k)
            if k == len(keys) == len(chain) and self.row_aligned(chain):
                ok = True
        return ok, float(best / max(len(keys), 1))

    def _sample(self, rng):
        self.slots = {}
        for _ in range(20):
            chosen = self._sample_glyphs(rng)
            if self._fits([g for g in chosen if self._in_row(g)]):
                break
        else:
            raise LayoutError("row too long")
        self._spawn_row_scene(rng, chosen)

    def _in_row(self, glyph: str) -> bool:
        return True

    def _sample_glyphs(self, rng) -> list[str]:
        n = sample_count(rng, *self.HORIZON)
        self.horizon = n
        return self.choose_glyphs(rng, self.glyph_set(), n)


@peria_env("PutLettersAlphabeticalOrder")
class PutLettersAlphabeticalOrder(_OrderEnv):
    """Line up every letter in one row, in alphabetical order.

    **Task Description:**
    "Put the letters on the table in alphabetical order.": one row, read left to right in the
    top-down image, of all the letters sorted case-insensitively.  Horizon: the letters (3-8).

    **Randomizations:**
    - 3-8 different glyphs of the level's set (at L2 the first is a held-out one), redrawn (20
      tries) until they fit in one row across the table (``ROW_LENGTH``, ``ROW_GAP`` apart)
    - every letter starts outside ``ROW_STRIP``, the strip along the near edge where the oracle
      builds the row
    - layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - one row (:meth:`LettersEnv.rows`: letters resting flat within ``FLAT_Z`` / ``FLAT_TILT``,
      within ``ROW_MAX_YAW`` of upright, neighbours' centres within ``ROW_X_TOL`` in x and their
      bounding boxes ``ROW_MIN_GAP`` to ``ROW_MAX_GAP`` apart in y) holds every letter in sorted
      order (a letter's two cases in either order), all centres within ``ROW_X_TOL`` of the row's
      median x
    - progress: the longest row that reads the start of the order / the letters
    """

    TEMPLATE = "Put the letters on the table in alphabetical order."


@peria_env("PutLettersRevAlphabeticalOrder")
class PutLettersRevAlphabeticalOrder(_OrderEnv):
    """Line up every letter in one row, in reverse alphabetical order.

    **Task Description:**
    "Put the letters on the table in reverse alphabetical order.": as
    :class:`PutLettersAlphabeticalOrder`, sorted from Z to A.  Horizon: the letters (3-8).

    **Randomizations:**
    - as :class:`PutLettersAlphabeticalOrder`

    **Success Conditions:**
    - as :class:`PutLettersAlphabeticalOrder`, the row reading the letters in reverse order
    """

    TEMPLATE = "Put the letters on the table in reverse alphabetical order."
    REVERSE = True


@peria_env("SortConsLettersOrder")
class SortConsLettersOrder(_OrderEnv):
    """Line up the consonants in one alphabetical row, without the vowels.

    **Task Description:**
    "Sort the consonants from all letters in order.": the consonants (``glyphs.VOWELS`` are a e i o
    u, so y counts as a consonant) form one row in alphabetical order; no vowel is part of that row.
    Horizon: the consonants (2-8).

    **Randomizations:**
    - 2-8 different consonant glyphs of the level's set (at L2 the first is a held-out one; all of
      them are consonants) and 1-3 different vowel glyphs, redrawn (20 tries) until the consonants
      fit in one row across the table
    - every letter starts outside ``ROW_STRIP``
    - layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - one row (as in :class:`PutLettersAlphabeticalOrder`) holds exactly the consonants, in
      alphabetical order, all centres within ``ROW_X_TOL`` of its median x; vowels may lie anywhere
      else
    - progress: the longest row that reads the start of that order / the consonants
    """

    TEMPLATE = "Sort the consonants from all letters in order."
    HORIZON = (2, 8)
    N_VOWELS = (1, 3)

    def row_letters(self) -> list[SceneObject]:
        return [o for o in self.letters() if self.key(o) not in glyphs.VOWELS]

    def _in_row(self, glyph: str) -> bool:
        return glyph.lower() not in glyphs.VOWELS

    def _sample_glyphs(self, rng) -> list[str]:
        n = sample_count(rng, *self.HORIZON)
        v = sample_count(rng, *self.N_VOWELS)
        cons = [g for g in self.glyph_set() if g.lower() not in glyphs.VOWELS]
        vows = [g for g in self.glyph_set() if g.lower() in glyphs.VOWELS]
        self.horizon = n
        # L2: the held-out glyph goes among the consonants (all held-out letters are consonants)
        return self.choose_glyphs(rng, cons, n) + self.choose_glyphs(rng, vows, v, plant=False)

