"""Blocks&Bowls, Move family: move the blocks a prompt names (by color, size or area) into an area.

Four tasks (PERIA Appendix A.1 + Table 4); the oracles are ``oracles/blocks_bowls.py``'s
``MoveOracle`` (``MoveColorOracle`` for MoveColorBlocktoArea).  The family base :class:`_MoveEnv`
checks success: every target block in the target region, and the others (where a task says so)
in place.
"""

from __future__ import annotations

import numpy as np

from peria_envs import workspace
from peria_envs.oracles import blocks_bowls as oracle
from peria_envs.registration import peria_env
from peria_envs.tasks.blocks_bowls.base import BlocksBowlsEnv, random_size
from peria_envs.tasks.common import sample_count

#: Blocks not asked to move must stay within this of where they started ("not moved out of place").
IN_PLACE_TOL = 0.03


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
            self.place_block(rng, str(rng.choice(colors)), random_size(rng, 0.2), avoid=self.region)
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
            self.place_block(rng, color, random_size(rng, 0.2), avoid=self.region)
        others = [c for c in colors if c != color]
        for _ in range(sample_count(rng, 2, 3)):
            self.place_block(rng, str(rng.choice(others)), random_size(rng, 0.3), avoid=self.region)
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
            self.movers.append(self.place_block(rng, str(rng.choice(colors)), random_size(rng, 0.2), region=src))
        rest = [q for q in workspace.QUADRANTS if q not in (source, target)]
        for _ in range(sample_count(rng, 1, 3)):
            self.place_block(rng, str(rng.choice(colors)), random_size(rng, 0.3), region=workspace.AREAS[str(rng.choice(rest))])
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

