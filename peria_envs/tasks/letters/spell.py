"""Letters, Spell family: spell a word of a shipped list (long words, CS conference names,
transportation names) as one row; the oracle is ``oracles/letters.py``'s ``SpellOracle``.
"""

from __future__ import annotations

from peria_envs.letters import words
from peria_envs.oracles import letters as oracle
from peria_envs.registration import peria_env
from peria_envs.tasks.common import LayoutError, sample_count
from peria_envs.tasks.letters.base import _RowEnv


class _SpellEnv(_RowEnv):
    """Spell one word of a shipped list (any case) as a row; the other letters are distractors."""

    FAMILY = "spell"
    ORACLE = oracle.SpellOracle
    WORD_LIST = ""
    LETTER_COPIES = 2
    N_DISTRACTORS = (2, 3)
    HORIZON = (4, 8)

    def accepted(self, text: str) -> bool:
        return text in words.word_set(self.WORD_LIST) and len(text) >= self.min_len()

    def min_len(self) -> int:
        return 1

    def candidates(self) -> list[str]:
        """Words the letters on the table can spell that this task accepts."""
        found = words.spellable_words((self.glyph(o) for o in self.letters()), self.WORD_LIST)
        return [w for w in found if self.accepted(w)]

    def _check_success(self):
        best = 0.0
        for chain in self.rows():
            text = self.row_text(chain)
            if self.accepted(text) and self.row_aligned(chain):
                return True, 1.0
            # partial credit: the longest prefix of an acceptable word this row starts
            for w in self._progress_words():
                k = 0
                while k < min(len(text), len(w)) and text[k] == w[k]:
                    k += 1
                if k == len(text):
                    best = max(best, k / len(w))
        return False, float(best)

    def _progress_words(self) -> list[str]:
        return [self.word]

    # sampling ---------------------------------------------------------------------
    def word_choices(self) -> list[str]:
        lo, hi = self.HORIZON
        # L3: the held-out target words of splits.yaml (accepted but never the target in training)
        return self.slot_values("word", [w for w in words.load(self.WORD_LIST) if lo <= len(w) <= hi])

    def _glyphs_for(self, rng, word: str) -> list[str] | None:
        """A glyph (either case) per letter of ``word``.  L2: one letter whose held-out case
        exists (drawn among them) takes that case, e.g. the ``k`` of KDD-like words."""
        held = set(self.heldout_glyphs())
        plant = [i for i, c in enumerate(word) if held & {c.upper(), c}]
        forced = int(rng.choice(plant)) if plant else -1  # no draw outside L2: training unchanged
        out: list[str] = []
        for i, c in enumerate(word):
            opts = [g for g in (c.upper(), c) if g in self.glyph_set()]
            if i == forced:
                opts = [g for g in opts if g in held]
            opts = [g for g in dict.fromkeys(opts) if out.count(g) < self.LETTER_COPIES]
            if not opts:
                return None
            out.append(str(rng.choice(opts)))
        return out

    def _sample(self, rng):
        self.slots = {}
        choices = self.word_choices()
        for _ in range(50):
            word = str(rng.choice(choices))
            chosen = self._glyphs_for(rng, word)
            if chosen is None or not self._fits(chosen):
                continue
            n_d = sample_count(rng, *self.N_DISTRACTORS)
            pool = [g for g in self.glyph_set() if chosen.count(g) < self.LETTER_COPIES]
            # L2, a word without a letter of held-out case: a held-out distractor instead
            extra = self.choose_glyphs(rng, pool, n_d, plant=not set(chosen) & set(self.heldout_glyphs()))
            if self._scene_ok(word, [*chosen, *extra]):
                break
        else:
            raise LayoutError("no word scene")
        self.word = word
        self.slots = {"word": word}
        self.horizon = len(word)
        self._spawn_row_scene(rng, [*chosen, *extra])

    def _scene_ok(self, word: str, letters: list[str]) -> bool:
        """No shorter accepted word is spellable (so spelling ``word`` is the oracle's shortest)."""
        found = [w for w in words.spellable_words(letters, self.WORD_LIST) if self.accepted(w)]
        return all(len(w) >= len(word) for w in found)


@peria_env("SpellLongWords")
class SpellLongWords(_SpellEnv):
    """Spell, in one row, a word as long as the letters on the table allow.

    **Task Description:**
    "Spell a word that is as long as possible.": any word of ``data/words/english.txt`` of the
    longest length that the letters on the table can spell counts.  Horizon: that length (4-8).

    **Randomizations:**
    - a word of the list with 4-8 letters; each of its letters as a glyph of either case that the
      level has (at L2 one letter with a held-out case takes it), at most ``LETTER_COPIES`` of a glyph
    - 2-3 different distractor glyphs (at L2 a held-out one if the word has none)
    - redrawn (50 tries) until the word's letters fit in one row and the longest listed word all
      the letters spell has the word's length (``max_len``)
    - every letter starts outside ``ROW_STRIP``; layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - one row (as in :class:`PutLettersAlphabeticalOrder`) reads, case-insensitively, a listed word
      of ``max_len`` letters, all centres within ``ROW_X_TOL`` of its median x
    - progress: the longest row that reads the start of the planted word / its length
    """

    TEMPLATE = "Spell a word that is as long as possible."
    WORD_LIST = "english"

    def _reset_task(self, rng, options):
        self.max_len = 0
        super()._reset_task(rng, options)

    def min_len(self) -> int:
        return self.max_len

    def accepted(self, text: str) -> bool:
        return text in words.word_set(self.WORD_LIST) and len(text) == self.max_len

    def _scene_ok(self, word: str, letters: list[str]) -> bool:
        if words.longest_spellable(letters, self.WORD_LIST) != len(word):
            return False
        self.max_len = len(word)
        return True

    def _progress_words(self) -> list[str]:
        return [self.word]


@peria_env("SpellCSConfName")
class SpellCSConfName(_SpellEnv):
    """Spell, in one row, the name of a top CS conference.

    **Task Description:**
    "Spell out the name of a top CS conference.": any name of ``data/words/cs_conferences.txt``
    counts.  Horizon: the planted name's length (4-8; 3 at L3).

    **Randomizations:**
    - a name of the list with 4-8 letters; at L3 one of the held-out three-letter names of
      ``splits.yaml`` (``L3_pairs``; www never, as the pool outside L2 has two W's); its letters and
      2-3 distractors drawn as in :class:`SpellLongWords`
    - redrawn (50 tries) until the name's letters fit in one row and no shorter listed name is
      spellable
    - every letter starts outside ``ROW_STRIP``; layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - one row (as in :class:`PutLettersAlphabeticalOrder`) reads, case-insensitively, a listed name,
      all centres within ``ROW_X_TOL`` of its median x
    - progress: the longest row that reads the start of the planted name / its length
    """

    TEMPLATE = "Spell out the name of a top CS conference."
    WORD_LIST = "cs_conferences"
    HORIZON = (4, 8)


@peria_env("SpellTransName")
class SpellTransName(_SpellEnv):
    """Spell, in one row, the name of a common means of transportation.

    **Task Description:**
    "Spell out the name of a common transportation.": any word of
    ``data/words/transportation.txt`` counts.  Horizon: the planted word's length (4-8; 3 at L3).

    **Randomizations:**
    - a word of the list with 4-8 letters; at L3 one of the held-out three-letter words of
      ``splits.yaml`` (car, bus, van, cab, jet); its letters and 2-3 distractors drawn as in
      :class:`SpellLongWords`
    - redrawn (50 tries) until the word's letters fit in one row and no shorter listed word is
      spellable
    - every letter starts outside ``ROW_STRIP``; layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - one row (as in :class:`PutLettersAlphabeticalOrder`) reads, case-insensitively, a listed word,
      all centres within ``ROW_X_TOL`` of its median x
    - progress: the longest row that reads the start of the planted word / its length
    """

    TEMPLATE = "Spell out the name of a common transportation."
    WORD_LIST = "transportation"
    HORIZON = (4, 8)

