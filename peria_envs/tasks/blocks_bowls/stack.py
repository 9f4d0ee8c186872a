"""The 12 Blocks&Bowls tasks (PERIA Appendix A.1 + Table 4), LoHoRavens-style, text prompts.

Each class: ``_sample`` draws instruction slots and a layout, ``_check_success`` returns
(success, partial-credit progress in [0, 1]), ``ORACLE`` names its oracle
(``peria_envs/oracles/blocks_bowls.py``), which plans from the current state.
Horizons sampled here lie inside the paper's ranges (``task-catalog.md``); the upper ends are
capped where the physical scene cannot hold more (see ``docs/tasks.md``).
"""

from __future__ import annotations

import numpy as np

from peria_envs import relations, workspace
from peria_envs.oracles import blocks_bowls as oracle
from peria_envs.palette import BLOCK_SIZES, COLOR_CATEGORIES, ZONE_SIZE
from peria_envs.registration import peria_env
from peria_envs.tasks.common import BlocksBowlsEnv, OracleStep, sample_count
from peria_envs.workspace import Area

#: Blocks not asked to move must stay within this of where they started ("not moved out of place").
IN_PLACE_TOL = 0.03


def _random_size(rng, p_big: float = 0.3) -> str:
    return "big" if rng.random() < p_big else "small"


# ====================================================================== Move family
class _MoveEnv(BlocksBowlsEnv):
    FAMILY = "move"
    ORACLE = oracle.MoveOracle
    MAX_SMALL_BLOCKS = 10
    MAX_BIG_BLOCKS = 6

    def targets(self) -> list:
        """Blocks that must end in ``self.region``."""
        raise NotImplementedError

    def others_in_place(self) -> bool:
        return True

    def _check_success(self):
        targets = self.targets()
        inside = [self.in_region(b, self.region) for b in targets]
        ok = all(inside) and self.others_in_place()
        return ok, float(np.mean(inside)) if inside else 1.0



@peria_env("MoveBlocktoArea")
class MoveBlocktoArea(_MoveEnv):
    """Move every block on the table into one named area.

    **Task Description:**
    "Move all the blocks to the {area}.": pick and place the blocks until every one of them lies in
    the area.  Horizon: the blocks that start outside it (4-7).

    **Randomizations:**
    - the area: one of the four quadrants (``workspace.QUADRANTS``); at L3 one of the four sides
      (``splits.yaml`` ``L3_pairs``)
    - 4-7 blocks outside the area, each big with probability 0.2, of palette colors
    - with probability 0.5 one more small block, already inside the area
    - layout, yaws and each level's palette: :class:`~peria_envs.tasks.common.BlocksBowlsEnv`

    **Success Conditions:**
    - every block's footprint centre lies in the area (``Area.contains``, borders included)
    - progress: the fraction of blocks inside
    """

    TEMPLATE = "Move all the blocks to the {area}."
    HORIZON = (4, 7)

    def _sample(self, rng):
        area = str(rng.choice(self.slot_values("area", workspace.QUADRANTS)))
        self.slots = {"area": area}
        self.region = workspace.AREAS[area]
        n_out = sample_count(rng, *self.HORIZON)
        colors = self.palette()
        for _ in range(n_out):
            self.place_block(rng, str(rng.choice(colors)), _random_size(rng, 0.2), avoid=self.region)
        if rng.random() < 0.5:
            self.place_block(rng, str(rng.choice(colors)), "small", region=self.region)
        self.horizon = n_out

    def targets(self):
        return self.blocks()


@peria_env("MoveColorBlocktoArea")
class MoveColorBlocktoArea(_MoveEnv):
    """Move the blocks of one color into a named area and leave the others where they are.

    **Task Description:**
    "Move all the {color} blocks to the {area}.": the blocks of the named color go into the area,
    the other blocks stay in place.  Horizon: the blocks of that color (2-6).

    **Randomizations:**
    - the color: one of the level's palette; the area: one of the four quadrants, at L3 one of the
      four sides (``splits.yaml`` ``L3_pairs``)
    - 2-6 blocks of that color (each big with probability 0.2) and 2-3 blocks of the palette's other
      colors (each big with probability 0.3), all outside the area
    - layout, yaws and each level's palette: :class:`~peria_envs.tasks.common.BlocksBowlsEnv`

    **Success Conditions:**
    - every block of the color has its footprint centre in the area
    - every other block is within ``IN_PLACE_TOL`` (3 cm) of where it started (xy)
    - progress: (blocks of the color inside + other blocks in place) / all blocks
    """

    TEMPLATE = "Move all the {color} blocks to the {area}."
    HORIZON = (2, 6)
    ORACLE = oracle.MoveColorOracle

    def _sample(self, rng):
        colors = list(self.palette())
        color = str(rng.choice(colors))
        area = str(rng.choice(self.slot_values("area", workspace.QUADRANTS)))
        self.slots = {"color": color, "area": area}
        self.region = workspace.AREAS[area]
        n = sample_count(rng, *self.HORIZON)
        for _ in range(n):
            self.place_block(rng, color, _random_size(rng, 0.2), avoid=self.region)
        others = [c for c in colors if c != color]
        for _ in range(sample_count(rng, 2, 3)):
            self.place_block(rng, str(rng.choice(others)), _random_size(rng, 0.3), avoid=self.region)
        self.horizon = n

    def targets(self):
        return [b for b in self.blocks() if b.color == self.slots["color"]]

    def distractors_out_of_place(self):
        return [
            b
            for b in self.blocks()
            if b.color != self.slots["color"] and np.linalg.norm(b.xy() - self.start_xy[b.id]) > IN_PLACE_TOL
        ]

    def others_in_place(self) -> bool:
        return not self.distractors_out_of_place()

    def _check_success(self):
        targets = self.targets()
        inside = [self.in_region(b, self.region) for b in targets]
        moved = self.distractors_out_of_place()
        n_other = len(self.blocks()) - len(targets)
        score = (sum(inside) + (n_other - len(moved))) / max(len(self.blocks()), 1)
        return all(inside) and not moved, float(score)



@peria_env("MoveBlockinAreatoArea")
class MoveBlockinAreatoArea(_MoveEnv):
    """Move the blocks that start in one quadrant into another quadrant.

    **Task Description:**
    "Move all blocks in the {source} to the {target}.": every block that lies in the source quadrant
    at the start goes to the target quadrant.  Horizon: those blocks (2-5).

    **Randomizations:**
    - source and target: two different quadrants (at every level)
    - 2-5 blocks in the source (each big with probability 0.2), 1-3 blocks (each big with
      probability 0.3) each in one of the two other quadrants, of palette colors
    - layout, yaws and each level's palette: :class:`~peria_envs.tasks.common.BlocksBowlsEnv`

    **Success Conditions:**
    - every block that started in the source has its footprint centre in the target quadrant (the
      other blocks may move)
    - progress: the fraction of those blocks in the target
    """

    TEMPLATE = "Move all blocks in the {source} to the {target}."
    HORIZON = (2, 5)

    def _sample(self, rng):
        source, target = (str(s) for s in rng.choice(workspace.QUADRANTS, size=2, replace=False))
        self.slots = {"source": source, "target": target}
        self.region = workspace.AREAS[target]
        src = workspace.AREAS[source]
        n = sample_count(rng, *self.HORIZON)
        colors = self.palette()
        self.movers = []
        for _ in range(n):
            self.movers.append(self.place_block(rng, str(rng.choice(colors)), _random_size(rng, 0.2), region=src))
        rest = [q for q in workspace.QUADRANTS if q not in (source, target)]
        for _ in range(sample_count(rng, 1, 3)):
            self.place_block(rng, str(rng.choice(colors)), _random_size(rng, 0.3), region=workspace.AREAS[str(rng.choice(rest))])
        self.horizon = n

    def targets(self):
        return self.movers


@peria_env("MoveSizeBlocktoCorner")
class MoveSizeBlocktoCorner(_MoveEnv):
    """Move the blocks of one size into a corner square.

    **Task Description:**
    "Move all the {size} blocks to the {corner} corner.": the blocks of the named size go into the
    ``CORNER_SIZE`` (20 cm) square of that corner.  Horizon: the blocks of that size (4-6 small, 4 big).

    **Randomizations:**
    - the size: small (probability 0.7) or big (0.3); the corner: one of the four (at every level)
    - 4-6 small or exactly 4 big blocks of that size, 2-3 blocks of the other size, of palette
      colors, all outside the corner square
    - layout, yaws and each level's palette: :class:`~peria_envs.tasks.common.BlocksBowlsEnv`

    **Success Conditions:**
    - every block of the size has its footprint centre in the corner square
    - progress: the fraction of those blocks inside
    """

    TEMPLATE = "Move all the {size} blocks to the {corner} corner."
    HORIZON = (4, 6)

    def _sample(self, rng):
        size = str(rng.choice(["small", "big"], p=[0.7, 0.3]))
        corner = str(rng.choice(workspace.DIRECTIONS))
        self.slots = {"size": size, "corner": corner}
        self.region = workspace.AREAS[f"{corner} corner"]
        n = sample_count(rng, 4, 6) if size == "small" else 4
        colors = self.palette()
        for _ in range(n):
            self.place_block(rng, str(rng.choice(colors)), size, avoid=self.region)
        other = "big" if size == "small" else "small"
        for _ in range(sample_count(rng, 2, 3)):
            self.place_block(rng, str(rng.choice(colors)), other, avoid=self.region)
        self.horizon = n

    def targets(self):
        return [b for b in self.blocks() if b.size == self.slots["size"]]


# ====================================================================== Stack family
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


# ====================================================================== Matching family
class _BowlEnv(BlocksBowlsEnv):
    FAMILY = "matching"
    ORACLE = oracle.BowlOracle
    MAX_SMALL_BLOCKS = 5
    MAX_BIG_BLOCKS = 5
    MAX_BOWLS = 5

    def occupant(self, bowl):
        return next((b for b in self.blocks() if relations.in_bowl(b, bowl)), None)

    def bowl_of(self, block):
        return next((w for w in self.bowls() if relations.in_bowl(block, w)), None)

    def good(self, block, bowl) -> bool:
        raise NotImplementedError

    def _check_success(self):
        oks = []
        for b in self.blocks():
            w = self.bowl_of(b)
            oks.append(w is not None and self.good(b, w))
        return all(oks), float(np.mean(oks))

    def _sample_bowls_and_blocks(self, rng, bowl_colors, block_colors):
        for c in bowl_colors:
            self.add_bowl(c, self.sample_xy(rng, 0.13))
        for c in block_colors:
            self.place_block(rng, c, _random_size(rng, 0.3))


@peria_env("PutBlockInMatchingBowl")
class PutBlockInMatchingBowl(_BowlEnv):
    """Put every block into the bowl of its own color.

    **Task Description:**
    "Put the blocks in the bowls with matching colors.": one block per color, one bowl per block
    color and sometimes a spare bowl.  Horizon: the blocks (2-4).

    **Randomizations:**
    - 2-4 blocks of different palette colors, each big with probability 0.3, and a bowl of each
      block's color; with probability 0.5 one more bowl, of a color no block has
    - the bowls are placed first, then the blocks, anywhere on the workspace
    - layout, yaws and each level's palette: :class:`~peria_envs.tasks.common.BlocksBowlsEnv`

    **Success Conditions:**
    - every block is in a bowl of its color (``relations.in_bowl``: centre within
      ``BOWL_INNER_RADIUS`` of the bowl's axis, bottom below ``BOWL_RIM``)
    - progress: the fraction of blocks in such a bowl
    """

    TEMPLATE = "Put the blocks in the bowls with matching colors."
    HORIZON = (2, 4)

    def _sample(self, rng):
        self.slots = {}
        n = sample_count(rng, *self.HORIZON)
        colors = [str(c) for c in rng.choice(self.palette(), size=n + 1, replace=False)]
        bowls = colors[:n] + (colors[n:] if rng.random() < 0.5 else [])
        self._sample_bowls_and_blocks(rng, bowls, colors[:n])
        self.horizon = n

    def good(self, block, bowl):
        return block.color == bowl.color


@peria_env("PutBlockInMismatchingBowl")
class PutBlockInMismatchingBowl(_BowlEnv):
    """Put every block into a bowl of another color.

    **Task Description:**
    "Put the blocks in the bowls with mismatching colors.": as many bowls as blocks, of the same
    colors.  Horizon: the blocks (2-4).

    **Randomizations:**
    - 2-4 different palette colors: one bowl of each, and one block of each in a random order
      (each big with probability 0.3); bowls first, then blocks, anywhere on the workspace
    - layout, yaws and each level's palette: :class:`~peria_envs.tasks.common.BlocksBowlsEnv`

    **Success Conditions:**
    - every block is in a bowl (``relations.in_bowl``, as in :class:`PutBlockInMatchingBowl`) whose
      color differs from the block's
    - progress: the fraction of blocks in such a bowl
    """

    TEMPLATE = "Put the blocks in the bowls with mismatching colors."
    HORIZON = (2, 4)

    def _sample(self, rng):
        self.slots = {}
        n = sample_count(rng, *self.HORIZON)
        colors = [str(c) for c in rng.choice(self.palette(), size=n, replace=False)]
        self._sample_bowls_and_blocks(rng, colors, list(rng.permutation(colors)))
        self.horizon = n

    def good(self, block, bowl):
        return block.color != bowl.color


@peria_env("PutBlockinZonewithMatchingColor")
class PutBlockinZonewithMatchingColor(BlocksBowlsEnv):
    """Put the blocks into the flat zone of their color.

    **Task Description:**
    "Put blocks of the same color in the zone with matching color.": every block whose color has a
    zone goes into that zone; blocks of a color without a zone stay out of the check.  Horizon: the
    blocks whose color has a zone (2-6).

    **Randomizations:**
    - 2-3 zones (12 cm squares, ``ZONE_SIZE``) of different palette colors, placed first
    - 1-2 small blocks of each zone's color and 0-2 small blocks of one more palette color, outside
      the zones
    - layout, yaws and each level's palette: :class:`~peria_envs.tasks.common.BlocksBowlsEnv`

    **Success Conditions:**
    - every block whose color has a zone has its footprint centre in that zone's square
      (``relations.in_zone``)
    - progress: the fraction of those blocks in their zone
    """

    TEMPLATE = "Put blocks of the same color in the zone with matching color."
    FAMILY = "matching"
    ORACLE = oracle.ZoneOracle
    HORIZON = (2, 6)
    MAX_SMALL_BLOCKS = 8
    MAX_ZONES = 3

    def _sample(self, rng):
        self.slots = {}
        palette = list(self.palette())
        while True:
            k = sample_count(rng, 2, 3)
            per = [sample_count(rng, 1, 2) for _ in range(k)]
            if self.HORIZON[0] <= sum(per) <= self.HORIZON[1]:
                break
        colors = [str(c) for c in rng.choice(palette, size=k + 1, replace=False)]
        for c in colors[:k]:
            self.add_zone(c, self.sample_xy(rng, ZONE_SIZE * 1.2))
        for c, m in zip(colors[:k], per):
            for _ in range(m):
                self.place_block(rng, c, "small")
        for _ in range(sample_count(rng, 0, 2)):
            self.place_block(rng, colors[k], "small")
        self.horizon = sum(per)

    def zone_area(self, zone) -> Area:
        x, y = zone.xy()
        h = zone.extent[0] / 2
        return Area(f"{zone.color} zone", x - h, x + h, y - h, y + h)

    def zone_of_color(self, color):
        return next((z for z in self.zones() if z.color == color), None)

    def targets(self):
        return [b for b in self.blocks() if self.zone_of_color(b.color) is not None]

    def _check_success(self):
        oks = [relations.in_zone(b, self.zone_of_color(b.color)) for b in self.targets()]
        return all(oks), float(np.mean(oks)) if oks else 1.0


ALL_TASKS = [
    MoveBlocktoArea,
    MoveColorBlocktoArea,
    MoveBlockinAreatoArea,
    MoveSizeBlocktoCorner,
    StackAllBlocks,
    StackBlocksOfSameSize,
    StackBlocksOfSameColor,
    StackBlocksInAlternateColors,
    StackColorBlockstoArea,
    PutBlockInMatchingBowl,
    PutBlockInMismatchingBowl,
    PutBlockinZonewithMatchingColor,
]

__all__ = [t.__name__ for t in ALL_TASKS] + ["ALL_TASKS", "OracleStep", "BLOCK_SIZES"]
