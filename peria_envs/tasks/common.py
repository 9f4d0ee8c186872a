"""The base of every task (``TabletopTask``: levels, the reset's retry loop and its hooks) and the
Blocks&Bowls base (``BlocksBowlsEnv``: block layouts and state queries).

The oracles live in ``peria_envs/oracles/`` (the Blocks&Bowls ones in ``oracles/blocks_bowls.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import sapien

from peria_envs import relations, splits, workspace
from peria_envs.base_env import PeriaTabletopEnv, SceneObject
from peria_envs.oracles.base import OracleStep
from peria_envs.palette import BLOCK_SIZES
from peria_envs.workspace import Area, LayoutError

#: Initial layouts keep this much more room between objects than the oracle needs later.
LAYOUT_CLEARANCE = 0.05


class TabletopTask(PeriaTabletopEnv):
    """Base of every PERIA task (Blocks&Bowls, Letters, VIMA): levels and the one reset loop.

    ``_reset_task`` draws a layout up to ``LAYOUT_ATTEMPTS`` times, each attempt from an empty
    table (``_start_layout`` first, then the task's ``_sample``, which raises ``LayoutError`` to
    retry), until ``_layout_accepted`` (at L2: the scene holds a held-out object); then
    ``_finish_reset`` writes the instruction (and prompt) and the start poses are recorded.  The
    task names its oracle with ``ORACLE`` (``PeriaTabletopEnv.oracle``).
    """

    DOMAIN = ""
    #: Instruction template; slots in braces.
    TEMPLATE = ""
    #: Layout attempts per reset before it gives up.
    LAYOUT_ATTEMPTS = 50

    # ------------------------------------------------------------------ levels
    @classmethod
    def task_name(cls) -> str:
        """The bare task name (``StackAllBlocks``), the key of ``peria_envs/data/splits.yaml``."""
        return cls.__name__

    def palette(self) -> tuple[str, ...]:
        """Colors of this level (``splits.yaml``): the training colors, or the held-out ones at L2."""
        return splits.attributes(self.DOMAIN, self.level)["colors"]

    def _uses_heldout_object(self) -> bool:
        held = set(splits.heldout_attributes(self.DOMAIN).get("colors", ()))
        return any(o.color in held for o in self.objects)

    def slot_values(self, slot: str, values: Sequence[str]) -> list[str]:
        """Values an instruction slot may take at this level.

        ``values`` are the training values; a held-out L3 pairing of this task and slot
        (``splits.heldout_pairs``) replaces them at L3 and is removed from them at other levels.
        """
        held = splits.heldout_pairs(self.task_name(), "L3").get(slot)
        if not held:
            return list(values)
        if self.level == "L3":
            return list(held)
        return [v for v in values if v not in held]

    # ------------------------------------------------------------------ the reset and its hooks
    def _reset_task(self, rng: np.random.Generator, options: dict) -> None:
        for _attempt in range(self.LAYOUT_ATTEMPTS):
            self.objects = []
            self._park_all()
            self._start_layout()
            try:
                self._sample(rng)
            except LayoutError:
                continue
            if self._layout_accepted():
                break
        else:
            raise RuntimeError(self._no_layout_message())
        self._finish_reset(rng)
        self.start_xy = {o.id: o.xy().copy() for o in self.objects}
        self.start_areas = {o.id: set(workspace.areas_containing(*o.xy())) for o in self.objects}

    def _start_layout(self) -> None:
        """Hook: state a layout attempt starts from (the table is already empty)."""

    def _sample(self, rng: np.random.Generator) -> None:
        """Hook: draw the slots and the layout (raise ``LayoutError`` to retry)."""
        raise NotImplementedError

    def _layout_accepted(self) -> bool:
        """Hook: keep this layout?  An L2 scene must hold a novel object (its palette mixes in
        training colors)."""
        return self.level != "L2" or self._uses_heldout_object()

    def _no_layout_message(self) -> str:
        return f"{type(self).__name__}: could not sample a layout"

    def _finish_reset(self, rng: np.random.Generator) -> None:
        """Hook: the instruction of the drawn layout.  train/L1/L2: the TEMPLATE (the first
        training phrasing, drawing nothing from rng); L3: a held-out paraphrase drawn after the layout."""
        self.template = splits.instruction_template(
            self.task_name(), self.level, rng if self.level == "L3" else None, default=self.TEMPLATE
        )
        self.instruction = self.template.format(**self.slots)

    def _dry_task_pools(self, make: Callable[[], Any]) -> None:
        """Hook of :func:`sample_episode`: stand-ins (``make()``) for the task's own actor pools."""

    # ------------------------------------------------------------------ state queries
    @staticmethod
    def in_region(obj: SceneObject, region: Area) -> bool:
        return region.contains(*obj.xy())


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



def sample_count(rng: np.random.Generator, lo: int, hi: int) -> int:
    return int(rng.integers(lo, hi + 1))


# ---------------------------------------------------------------------- sampling without physics
class _DryActor:
    """Stands in for a pool actor: keeps a pose, takes colors and gravity flags, renders nothing."""

    render_shapes: tuple = ()

    def __init__(self) -> None:
        self._objs = [self]
        self.pose = sapien.Pose()
        self.disable_gravity = False

    def set_pose(self, pose: sapien.Pose) -> None:
        self.pose = pose

    def find_component_by_type(self, _type: Any) -> _DryActor:
        return self


def sample_episode(cls: type[TabletopTask], level: str = "train", seed: int = 0) -> dict[str, Any]:
    """Sample the episode ``cls(level=level).reset(seed=seed)`` would give, without a physics scene.

    Runs the task's own sampling code (same rng stream, same objects, slots and instruction) on
    stand-in actors, in milliseconds.  Returns ``instruction``, ``template``, ``slots``,
    ``horizon`` and ``objects`` (kind, color, size and attributes of each object).
    """
    env = cls.__new__(cls)
    env.level = splits.check_level(level)
    env.primitive_mode = False
    env.objects, env.slots, env.horizon, env.instruction = [], {}, 1, ""
    env.pool = {
        "small": [_DryActor() for _ in range(cls.MAX_SMALL_BLOCKS)],
        "big": [_DryActor() for _ in range(cls.MAX_BIG_BLOCKS)],
        "bowl": [_DryActor() for _ in range(cls.MAX_BOWLS)],
        "zone": [_DryActor() for _ in range(cls.MAX_ZONES)],
    }
    env._dry_task_pools(_DryActor)
    env._park_all = lambda: None
    env._reset_task(np.random.default_rng(splits.layout_seed(level, seed)), {})
    return {
        "instruction": env.instruction,
        "template": env.template,
        "slots": dict(env.slots),
        "horizon": env.horizon,
        "objects": [{"kind": o.kind, "color": o.color, "size": o.size, **o.attrs} for o in env.objects],
    }


__all__ = ["TabletopTask", "BlocksBowlsEnv", "OracleStep", "LayoutError", "sample_count", "sample_episode", "splits"]
