"""The base of every task (``TabletopTask``: levels, the reset's retry loop and its hooks), the
layout helpers the families share and :func:`sample_episode` (a reset without physics).

Each family's base lives in its package: ``BlocksBowlsEnv`` in ``blocks_bowls/base.py``,
``LettersEnv`` in ``letters/base.py``, ``VimaEnv`` in ``vima/base.py``.  The oracles live in
``peria_envs/oracles/``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import sapien

from peria_envs import splits, workspace
from peria_envs.base_env import PeriaTabletopEnv
from peria_envs.oracles.base import OracleStep
from peria_envs.scene_objects import SceneObject
from peria_envs.workspace import Area, LayoutError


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


__all__ = ["TabletopTask", "OracleStep", "LayoutError", "sample_count", "sample_episode", "splits"]
