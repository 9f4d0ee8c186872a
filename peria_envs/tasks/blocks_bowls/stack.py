"""Blocks&Bowls, Stack family: build standing towers of the blocks a prompt names (in an area).

Five tasks (PERIA Appendix A.1 + Table 4); the oracles are ``oracles/blocks_bowls.py``'s.  The
family base :class:`_GroupStackEnv` checks success: each group of blocks forms exactly one standing
tower (in the task's region); ``StackBlocksInAlternateColors`` checks its color order itself.
"""

from __future__ import annotations

from peria_envs import relations, workspace
from peria_envs.oracles import blocks_bowls as oracle
from peria_envs.palette import COLOR_CATEGORIES
from peria_envs.registration import peria_env
from peria_envs.tasks.blocks_bowls.base import BlocksBowlsEnv
from peria_envs.tasks.common import sample_count
from peria_envs.workspace import Area


class _GroupStackEnv(BlocksBowlsEnv):
    """Tasks whose goal is: each group of blocks forms exactly one standing tower (in a region)."""

    FAMILY = "stack"
    MAX_SMALL_BLOCKS = 9
    MAX_BIG_BLOCKS = 5
    ORACLE = oracle.GroupStackOracle
    region: Area | None = None

    def groups(self) -> list[list]:
        raise NotImplementedError

    def pure_towers(self, group) -> list[list]:
        ids = {b.id for b in group}
        out = []
        for t in self.towers():
            if all(b.id in ids for b in t) and relations.tower_is_standing(t):
                if self.region is None or self.in_region(t[0], self.region):
                    out.append(t)
        return out

    def _check_success(self):
        done = 0
        need = 0
        ok = True
        for group in self.groups():
            towers = self.pure_towers(group)
            best = max((len(t) for t in towers), default=0)
            if self.region is None:
                done += max(best - 1, 0)
                need += len(group) - 1
            else:
                done += best
                need += len(group)
            ok = ok and best == len(group)
        return ok, (done / need if need else 1.0)


@peria_env("StackAllBlocks")
class StackAllBlocks(_GroupStackEnv):
    """Stack every block into one tower.

    **Task Description:**
    "Stack all the blocks together.": one standing tower of all the blocks.  Horizon: the blocks
    less one (4-6).

    **Randomizations:**
    - 5-7 blocks anywhere on the workspace, 0-2 of them big, of palette colors
    - layout, yaws and each level's palette: :class:`~peria_envs.tasks.common.BlocksBowlsEnv`

    **Success Conditions:**
    - one standing tower holds every block: the bottom block rests on the table (within
      ``relations.TABLE_Z_TOL``), every block is tilted less than ``relations.MAX_TILT`` and lies on
      the one below (``relations.is_on``: centre within ``ON_XY_FRACTION`` of the lower block's edge
      horizontally, height the sum of the half edges within ``ON_Z_TOL``)
    - progress: (blocks in the tallest standing tower - 1) / (blocks - 1)
    """

    TEMPLATE = "Stack all the blocks together."
    HORIZON = (4, 6)

    def _sample(self, rng):
        self.slots = {}
        n = sample_count(rng, *self.HORIZON) + 1
        n_big = sample_count(rng, 0, 2)
        colors = self.palette()
        for i in range(n):
            self.place_block(rng, str(rng.choice(colors)), "big" if i < n_big else "small")
        self.horizon = n - 1

    def groups(self):
        return [self.blocks()]


@peria_env("StackBlocksOfSameSize")
class StackBlocksOfSameSize(_GroupStackEnv):
    """Stack the small blocks into one tower and the big blocks into another.

    **Task Description:**
    "Stack all the blocks of the same size.": one standing tower per size, each of exactly the blocks
    of that size.  Horizon: the blocks less two (4-7).

    **Randomizations:**
    - 3-5 small and 2-4 big blocks (redrawn until the horizon is 4-7), anywhere on the workspace, of
      palette colors
    - layout, yaws and each level's palette: :class:`~peria_envs.tasks.common.BlocksBowlsEnv`

    **Success Conditions:**
    - for each size, one standing tower (as in :class:`StackAllBlocks`) is made of all the blocks of
      that size and of no other block
    - progress: the sum over sizes of (blocks in its tallest such tower - 1), over the blocks less two
    """

    TEMPLATE = "Stack all the blocks of the same size."
    HORIZON = (4, 7)

    def _sample(self, rng):
        self.slots = {}
        while True:
            n_small, n_big = sample_count(rng, 3, 5), sample_count(rng, 2, 4)
            if self.HORIZON[0] <= n_small + n_big - 2 <= self.HORIZON[1]:
                break
        colors = self.palette()
        for _ in range(n_big):
            self.place_block(rng, str(rng.choice(colors)), "big")
        for _ in range(n_small):
            self.place_block(rng, str(rng.choice(colors)), "small")
        self.horizon = n_small + n_big - 2

    def groups(self):
        return [[b for b in self.blocks() if b.size == s] for s in ("big", "small")]


@peria_env("StackBlocksOfSameColor")
class StackBlocksOfSameColor(_GroupStackEnv):
    """Stack the blocks of each color into a tower of their own.

    **Task Description:**
    "Stack all the blocks of the same color.": one standing tower per color, each of exactly the
    blocks of that color.  Horizon: the blocks less the colors (2-9; ``HORIZON`` says 2-8, but
    three colors of four blocks each give 9).

    **Randomizations:**
    - 2-3 different palette colors, 2-4 blocks of each; the first block of a color is big with
      probability 0.3, the others small; anywhere on the workspace
    - layout, yaws and each level's palette: :class:`~peria_envs.tasks.common.BlocksBowlsEnv`

    **Success Conditions:**
    - for each color, one standing tower (as in :class:`StackAllBlocks`) is made of all the blocks of
      that color and of no other block
    - progress: the sum over colors of (blocks in its tallest such tower - 1), over the blocks less
      the colors
    """

    TEMPLATE = "Stack all the blocks of the same color."
    HORIZON = (2, 8)
    MAX_SMALL_BLOCKS = 12
    MAX_BIG_BLOCKS = 3

    def _sample(self, rng):
        self.slots = {}
        k = sample_count(rng, 2, 3)
        colors = [str(c) for c in rng.choice(self.palette(), size=k, replace=False)]
        counts = [sample_count(rng, 2, 4) for _ in colors]
        for color, n in zip(colors, counts):
            for i in range(n):
                self.place_block(rng, color, "big" if (i == 0 and rng.random() < 0.3) else "small")
        self.horizon = sum(counts) - k

    def groups(self):
        colors = sorted({b.color for b in self.blocks()})
        return [[b for b in self.blocks() if b.color == c] for c in colors]


@peria_env("StackBlocksInAlternateColors")
class StackBlocksInAlternateColors(BlocksBowlsEnv):
    """Stack the blocks in one tower whose colors alternate, starting with a named color.

    **Task Description:**
    "Stack the blocks in alternate colors, starting with {color}.": one standing tower of every block,
    the bottom one of the named color, the colors alternating upwards.  Horizon: the blocks less one
    (2-6).

    **Randomizations:**
    - two different palette colors, the first one named; 3-7 small blocks, of the two colors in
      turn (first, second, first ...), anywhere on the workspace
    - layout, yaws and each level's palette: :class:`~peria_envs.tasks.common.BlocksBowlsEnv`

    **Success Conditions:**
    - one standing tower (as in :class:`StackAllBlocks`) holds every block, the bottom one of the
      named color and every block of the other color than the one below it
    - progress: (blocks in the tallest standing tower that alternates from the bottom up - 1) /
      (blocks - 1)
    """

    TEMPLATE = "Stack the blocks in alternate colors, starting with {color}."
    FAMILY = "stack"
    ORACLE = oracle.AlternateColorsOracle
    HORIZON = (2, 6)
    MAX_SMALL_BLOCKS = 7

    def _sample(self, rng):
        first, second = (str(c) for c in rng.choice(self.palette(), size=2, replace=False))
        self.slots = {"color": first}
        self.colors = (first, second)
        n = sample_count(rng, self.HORIZON[0] + 1, self.HORIZON[1] + 1)
        for i in range(n):
            self.place_block(rng, self.colors[i % 2], "small")
        self.horizon = n - 1

    def valid_prefix(self, tower) -> int:
        k = 0
        for i, b in enumerate(tower):
            if b.color != self.colors[i % 2]:
                break
            k += 1
        return k

    def _check_success(self):
        n = len(self.blocks())
        best = 0
        for t in self.towers():
            if relations.tower_is_standing(t):
                best = max(best, self.valid_prefix(t) if self.valid_prefix(t) == len(t) else 0)
        return best == n, (max(best - 1, 0) / (n - 1) if n > 1 else 1.0)


@peria_env("StackColorBlockstoArea")
class StackColorBlockstoArea(_GroupStackEnv):
    """Stack the blocks of a color category into one tower on a side of the table.

    **Task Description:**
    "Stack all blocks of {category} color on the {side}.": one standing tower of exactly the blocks
    whose color belongs to the category (``palette.COLOR_CATEGORIES``), standing in the side strip.
    Horizon: those blocks (2-5).

    **Randomizations:**
    - the category: warm, cool or primary (the categories with two or more colors in the palette;
      secondary is held out for L3, where it is always secondary, whose only palette color is green);
      the side: one of the four ``workspace.SIDES``
    - 2-5 blocks of the category's palette colors (the first big with probability 0.3, the others
      small) and 2-3 small blocks of the palette's other colors, all outside the side strip
    - layout, yaws and each level's palette: :class:`~peria_envs.tasks.common.BlocksBowlsEnv`

    **Success Conditions:**
    - one standing tower (as in :class:`StackAllBlocks`) is made of all the category's blocks and no
      other, its bottom block's footprint centre in the side strip
    - progress: the blocks of the tallest such tower in the strip / the category's blocks
    """

    TEMPLATE = "Stack all blocks of {category} color on the {side}."
    HORIZON = (2, 5)

    def _sample(self, rng):
        palette = self.palette()
        cats = [c for c, cols in COLOR_CATEGORIES.items() if len(set(cols) & set(palette)) >= 2]
        # L3: a category training never asks for (it has a single training color)
        cats = self.slot_values("category", cats)
        category = str(rng.choice(cats))
        side = str(rng.choice(workspace.SIDES))
        self.slots = {"category": category, "side": side}
        self.region = workspace.AREAS[side]
        inside = [c for c in palette if c in COLOR_CATEGORIES[category]]
        outside = [c for c in palette if c not in COLOR_CATEGORIES[category]]
        n = sample_count(rng, *self.HORIZON)
        for i in range(n):
            self.place_block(rng, str(rng.choice(inside)), "big" if (i == 0 and rng.random() < 0.3) else "small", avoid=self.region)
        for _ in range(sample_count(rng, 2, 3)):
            self.place_block(rng, str(rng.choice(outside)), "small", avoid=self.region)
        self.horizon = n

    def groups(self):
        return [[b for b in self.blocks() if b.color in COLOR_CATEGORIES[self.slots["category"]]]]

