"""The base of the Blocks&Bowls tasks (``BlocksBowlsEnv``: block layouts and state queries).

The oracles live in ``peria_envs/oracles/blocks_bowls.py``; the tasks in this package's
``move``, ``stack`` and ``matching`` modules.
"""

from __future__ import annotations

import math

import numpy as np

from peria_envs import relations, workspace
from peria_envs.palette import BLOCK_SIZES
from peria_envs.scene_objects import SceneObject
from peria_envs.tasks.common import TabletopTask
from peria_envs.workspace import Area, LayoutError

#: Initial layouts keep this much more room between objects than the oracle needs later.
LAYOUT_CLEARANCE = 0.05


def random_size(rng: np.random.Generator, p_big: float = 0.3) -> str:
    """``"big"`` with probability ``p_big``, else ``"small"``."""
    return "big" if rng.random() < p_big else "small"


class BlocksBowlsEnv(TabletopTask):
    """Base of the Blocks&Bowls tasks: block layouts and the block state queries.

    What every Blocks&Bowls reset shares (each task's docstring says what it draws itself):

    - blocks are 4 cm (small) or 6 cm (big) cubes (``palette.BLOCK_SIZES``); a block is placed at a
      uniform position of its region (the workspace unless the task names one) with its footprint
      5 mm inside, at least half the two objects' extents + ``LAYOUT_CLEARANCE`` from every other
      object's centre, outside the task's ``avoid`` area and never on a zone; yaw uniform in
      [-pi/4, pi/4]
    - colors come from the level's palette (``splits.yaml``): blue, red, green, yellow, brown, gray,
      cyan at train, L1 and L3; orange, purple, pink, white, blue, red, green at L2, where a scene is
      redrawn until it shows a held-out color (orange, purple, pink or white)
    - L1 draws from the training distribution with other layout seeds; L3 draws the instruction
      from held-out paraphrases and fills the slots of ``splits.yaml``'s ``L3_pairs`` with their
      held-out values (:meth:`slot_values`), which training never uses
    - the step limit is the horizon + 2
    """

    DOMAIN = "blocks_bowls"

    # ------------------------------------------------------------------ sampling helpers
    def sample_xy(
        self, rng: np.random.Generator, extent: float, region: Area = workspace.WORKSPACE, avoid: Area | None = None
    ) -> np.ndarray:
        """A random free position for an object of footprint ``extent`` inside ``region``."""
        half = extent / 2 + 0.005
        for _ in range(300):
            xy = np.array(
                [rng.uniform(region.x_min + half, region.x_max - half), rng.uniform(region.y_min + half, region.y_max - half)]
            )
            if avoid is not None and avoid.contains(xy[0], xy[1], margin=-half):
                continue
            ok = True
            for o in self.objects:
                if o.kind == "zone" and extent < 0.1:
                    # blocks may not start inside zones (they would count as already sorted)
                    if np.all(np.abs(o.xy() - xy) < o.extent[0] / 2 + extent / 2):
                        ok = False
                        break
                    continue
                need = (extent + max(o.extent[0], o.extent[1])) / 2 + LAYOUT_CLEARANCE
                if np.linalg.norm(o.xy() - xy) < need:
                    ok = False
                    break
            if ok:
                return xy
        raise LayoutError("no free position")

    def place_block(self, rng, color: str, size: str, region: Area = workspace.WORKSPACE, avoid: Area | None = None):
        xy = self.sample_xy(rng, BLOCK_SIZES[size] * math.sqrt(2), region, avoid)
        return self.add_block(color, size, xy, yaw=float(rng.uniform(-math.pi / 4, math.pi / 4)))

    # ------------------------------------------------------------------ state queries
    def blocks(self) -> list[SceneObject]:
        return [o for o in self.objects if o.kind == "block"]

    def bowls(self) -> list[SceneObject]:
        return [o for o in self.objects if o.kind == "bowl"]

    def zones(self) -> list[SceneObject]:
        return [o for o in self.objects if o.kind == "zone"]

    def towers(self, blocks=None) -> list[list[SceneObject]]:
        return relations.stacks(self.blocks() if blocks is None else blocks)

    def is_clear(self, block: SceneObject) -> bool:
        return not any(relations.is_on(o, block) for o in self.blocks())

    def block_above(self, block: SceneObject) -> SceneObject | None:
        for o in self.blocks():
            if relations.is_on(o, block):
                return o
        return None

    def topmost_above(self, block: SceneObject) -> SceneObject:
        top = block
        while (nxt := self.block_above(top)) is not None:
            top = nxt
        return top

