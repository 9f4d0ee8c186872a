"""Letters, Shape family: sort the letters of one symmetry class (vertical, horizontal, central
mirror axis) into a target area; the oracle is ``oracles/letters.py``'s ``SortSymmetryOracle``.
"""

from __future__ import annotations

from peria_envs import workspace
from peria_envs.letters import glyphs
from peria_envs.letters.rows import ROW_LENGTH
from peria_envs.oracles import letters as oracle
from peria_envs.oracles.geometry import PLACE_GAP
from peria_envs.registration import peria_env
from peria_envs.scene_objects import SceneObject
from peria_envs.tasks.common import LayoutError, sample_count
from peria_envs.tasks.letters.base import LettersEnv
from peria_envs.workspace import Area


class _SortSymmetryEnv(LettersEnv):
    """Move exactly the letters of one symmetry class into a target area."""

    FAMILY = "shape"
    ORACLE = oracle.SortSymmetryOracle
    SYMMETRY_KIND = ""
    N_DISTRACTORS = (2, 4)
    region: Area

    def members(self) -> list[SceneObject]:
        return [o for o in self.letters() if glyphs.has_symmetry(self.glyph(o), self.SYMMETRY_KIND)]

    def _check_success(self):
        members = {o.id for o in self.members()}
        inside = [o for o in self.letters() if self.in_region(o, self.region)]
        good = sum(1 for o in inside if o.id in members)
        bad = len(inside) - good
        ok = good == len(members) and bad == 0
        return ok, float(max(good - bad, 0) / max(len(members), 1))

    def _sample_glyphs(self, rng) -> list[str]:
        pool = self.glyph_set()
        members = sorted(g for g in glyphs.SYMMETRY[self.SYMMETRY_KIND] if g in pool)
        others = [g for g in pool if g not in glyphs.SYMMETRY[self.SYMMETRY_KIND]]
        n = sample_count(rng, *self.HORIZON)
        d = sample_count(rng, *self.N_DISTRACTORS)
        # L2: a held-out glyph of this symmetry class among the members (every class has one)
        chosen = self.choose_glyphs(rng, members, n)
        chosen += self.choose_glyphs(rng, others, d, plant=False)
        self.horizon = n
        return chosen

    def area_phrase(self) -> str:
        return f"to the {self.region.name}"


@peria_env("SortVerticalSymmBlockstoArea")
class SortVerticalSymmBlockstoArea(_SortSymmetryEnv):
    """Move exactly the letters with a vertical mirror axis into the bottom side strip.

    **Task Description:**
    "Sort the vertically symmetrical letters to the bottom side.": the letters of the ``vertical``
    class of ``glyphs.SYMMETRY`` go into the bottom side (``workspace.AREAS["bottom side"]``), the
    others stay out.  Horizon: the members (2-7).

    **Randomizations:**
    - 2-7 different member glyphs of the level's set (at L2 the first is a held-out one: X or w) and
      2-4 different non-member glyphs, redrawn until the members fit in one line of the strip
      (their widths + ``PLACE_GAP`` each within ``ROW_LENGTH``)
    - every letter starts outside the strip
    - layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - the letters whose centre lies in the strip are exactly the members
    - progress: max(members inside - other letters inside, 0) / members
    """

    TEMPLATE = "Sort the vertically symmetrical letters to the bottom side."
    SYMMETRY_KIND = "vertical"
    HORIZON = (2, 7)

    def _sample(self, rng):
        self.slots = {"area": "bottom side"}
        self.region = workspace.AREAS["bottom side"]
        chosen = self._sample_glyphs(rng)
        widths = sum(glyphs.extent(g)[1] + PLACE_GAP for g in chosen[: self.horizon])
        if widths > ROW_LENGTH:
            raise LayoutError("members do not fit in one row of the bottom side")
        self.spawn_letters(rng, chosen, avoid=(self.region,))
        self._finish_sample()


@peria_env("SortHorizontalSymmBlockstoArea")
class SortHorizontalSymmBlockstoArea(_SortSymmetryEnv):
    """Move exactly the letters with a horizontal mirror axis into the quadrant that starts empty.

    **Task Description:**
    "Sort the horizontally symmetrical letters to the blank space.": the letters of the
    ``horizontal`` class of ``glyphs.SYMMETRY`` go into the quadrant left blank, the others stay out.
    Horizon: the members (2-6).

    **Randomizations:**
    - the blank quadrant: one of the four (``slots["area"]``; the instruction does not name it)
    - 2-6 different member glyphs of the level's set (at L2 the first is a held-out one: X) and 2-4
      different non-member glyphs, all outside the blank quadrant
    - layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - the letters whose centre lies in the quadrant are exactly the members
    - progress: max(members inside - other letters inside, 0) / members
    """

    TEMPLATE = "Sort the horizontally symmetrical letters to the blank space."
    SYMMETRY_KIND = "horizontal"
    HORIZON = (2, 6)

    def _sample(self, rng):
        blank = str(rng.choice(workspace.QUADRANTS))
        self.slots = {"area": blank}
        self.region = workspace.AREAS[blank]
        chosen = self._sample_glyphs(rng)
        self.spawn_letters(rng, chosen, avoid=(self.region,))
        self._finish_sample()

    def area_phrase(self) -> str:
        return f"to the {self.region.name}"


@peria_env("SortCentralSymmBlockstoArea")
class SortCentralSymmBlockstoArea(_SortSymmetryEnv):
    """Move exactly the point-symmetric letters into a corner square.

    **Task Description:**
    "Sort the centrally symmetrical letters to the {corner} corner.": the letters of the ``central``
    class of ``glyphs.SYMMETRY`` (unchanged by a half turn) go into the corner square, the others
    stay out.  Horizon: the members (2-4).

    **Randomizations:**
    - the corner: one of the four (``workspace.DIRECTIONS``)
    - 2-4 different member glyphs of the level's set (at L2 the first is a held-out one: X or Z) and
      2-4 different non-member glyphs, all outside the corner square
    - layout, colors and levels: :class:`LettersEnv`

    **Success Conditions:**
    - the letters whose centre lies in the corner square are exactly the members
    - progress: max(members inside - other letters inside, 0) / members
    """

    TEMPLATE = "Sort the centrally symmetrical letters to the {corner} corner."
    SYMMETRY_KIND = "central"
    HORIZON = (2, 4)

    def _sample(self, rng):
        corner = str(rng.choice(workspace.DIRECTIONS))
        self.slots = {"corner": corner}
        self.region = workspace.AREAS[f"{corner} corner"]
        chosen = self._sample_glyphs(rng)
        self.spawn_letters(rng, chosen, avoid=(self.region,))
        self._finish_sample()


