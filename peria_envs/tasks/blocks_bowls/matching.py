"""Blocks&Bowls, Matching family: put blocks into the bowls or zones their color matches (or not).

Three tasks (PERIA Appendix A.1 + Table 4); the oracles are ``oracles/blocks_bowls.py``'s
``BowlOracle`` and ``ZoneOracle``.
"""

from __future__ import annotations

import numpy as np

from peria_envs import relations
from peria_envs.oracles import blocks_bowls as oracle
from peria_envs.palette import ZONE_SIZE
from peria_envs.registration import peria_env
from peria_envs.tasks.blocks_bowls.base import BlocksBowlsEnv, random_size
from peria_envs.tasks.common import sample_count
from peria_envs.workspace import Area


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
            self.place_block(rng, c, random_size(rng, 0.3))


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

