"""The objects of a PERIA scene: ``SceneObject`` records and the pools of actors they come from.

Every actor an episode may use is built once per scene (``ObjectPoolsMixin._load_pools``, from the
``MAX_*`` pool sizes a task sets), waits parked on the floor far outside every camera, and is
colored and placed by the task's ``_reset_task`` through ``add_block`` / ``add_bowl`` /
``add_zone``.  Each placed actor becomes a ``SceneObject`` of ``env.objects``: what the success
checks, the oracles and the annotations read.  ``set_color`` and ``yaw_quat`` serve the task
families that place their own actors (letters, VIMA objects).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sapien
import torch

from peria_envs import assets
from peria_envs.palette import BLOCK_SIZES, rgba

PARK_X = 4.0  # unused pool objects wait here, on the floor, far outside every camera
FLOOR_Z = -0.75


@dataclass
class SceneObject:
    """One object of the episode: what it is (attributes) and which actor carries it."""

    id: str
    kind: str  # "block", "bowl", "zone"
    color: str
    size: str | None = None  # "small" / "big" for blocks
    actor: Any = field(default=None, repr=False)
    extent: tuple[float, float, float] = (0.0, 0.0, 0.0)  # full x, y, z extent in metres
    attrs: dict[str, Any] = field(default_factory=dict)

    @property
    def edge(self) -> float:
        return self.extent[0]

    def pose(self) -> sapien.Pose:
        return self.actor._objs[0].pose

    def xy(self) -> np.ndarray:
        return np.asarray(self.pose().p[:2], dtype=np.float64)

    def z(self) -> float:
        return float(self.pose().p[2])

    def yaw(self) -> float:
        q = self.pose().q  # wxyz
        return float(math.atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2)))


class ObjectPoolsMixin:
    """The pools of blocks, bowls and zones of a ``PeriaTabletopEnv``, and placing them per episode."""

    #: Pool sizes; tasks override.
    MAX_SMALL_BLOCKS = 0
    MAX_BIG_BLOCKS = 0
    MAX_BOWLS = 0
    MAX_ZONES = 0

    scene: Any
    objects: list[SceneObject]
    pool: dict[str, list[Any]]

    def _load_pools(self) -> None:
        """Build every pool actor (gray, at the origin) once per scene, in a fixed order."""
        self.pool = {"small": [], "big": [], "bowl": [], "zone": []}
        for i in range(self.MAX_SMALL_BLOCKS):
            self.pool["small"].append(assets.build_block(self.scene, f"small_block_{i}", BLOCK_SIZES["small"], "gray"))
        for i in range(self.MAX_BIG_BLOCKS):
            self.pool["big"].append(assets.build_block(self.scene, f"big_block_{i}", BLOCK_SIZES["big"], "gray"))
        for i in range(self.MAX_BOWLS):
            self.pool["bowl"].append(assets.build_bowl(self.scene, f"bowl_{i}", "gray"))
        for i in range(self.MAX_ZONES):
            self.pool["zone"].append(assets.build_zone(self.scene, f"zone_{i}", "gray"))

    def _park_all(self) -> None:
        """Every pool actor to its parking spot on the floor, at rest."""
        k = 0
        for actors in self.pool.values():
            for actor in actors:
                actor.set_pose(sapien.Pose(p=[PARK_X + 0.15 * (k % 20), 0.15 * (k // 20), FLOOR_Z + 0.3]))
                k += 1
                if (
                    hasattr(actor, "set_linear_velocity")
                    and actor._objs[0].find_component_by_type(sapien.physx.PhysxRigidDynamicComponent) is not None
                    and not actor._objs[0].find_component_by_type(sapien.physx.PhysxRigidDynamicComponent).kinematic
                ):
                    actor.set_linear_velocity(torch.zeros((1, 3)))
                    actor.set_angular_velocity(torch.zeros((1, 3)))

    # ------------------------------------------------------------------ placing, for the tasks
    def add_block(self, color: str, size: str, xy: np.ndarray, yaw: float = 0.0, z: float | None = None) -> SceneObject:
        """The next free ``size`` ("small" / "big") block, colored ``color``, at ``xy`` (resting on the
        table unless ``z`` gives its centre height)."""
        pool = self.pool[size]
        used = sum(1 for o in self.objects if o.kind == "block" and o.size == size)
        if used >= len(pool):
            raise RuntimeError(f"{type(self).__name__}: pool of {size} blocks exhausted ({len(pool)})")
        actor = pool[used]
        edge = BLOCK_SIZES[size]
        set_color(actor, color)
        zc = edge / 2 if z is None else z
        actor.set_pose(sapien.Pose(p=[float(xy[0]), float(xy[1]), zc], q=yaw_quat(yaw)))
        obj = SceneObject(f"{color}_{size}_block_{used}", "block", color, size, actor, (edge, edge, edge))
        self.objects.append(obj)
        return obj

    def add_bowl(self, color: str, xy: np.ndarray) -> SceneObject:
        """The next free bowl, colored ``color``, standing on the table at ``xy``."""
        used = sum(1 for o in self.objects if o.kind == "bowl")
        actor = self.pool["bowl"][used]
        set_color(actor, color)
        actor.set_pose(sapien.Pose(p=[float(xy[0]), float(xy[1]), 0.0]))
        d = assets.BOWL_DIAMETER
        obj = SceneObject(f"{color}_bowl_{used}", "bowl", color, None, actor, (d, d, assets.BOWL_HEIGHT))
        self.objects.append(obj)
        return obj

    def add_zone(self, color: str, xy: np.ndarray) -> SceneObject:
        """The next free zone (a flat square), colored ``color``, lying on the table at ``xy``."""
        used = sum(1 for o in self.objects if o.kind == "zone")
        actor = self.pool["zone"][used]
        set_color(actor, color)
        actor.set_pose(sapien.Pose(p=[float(xy[0]), float(xy[1]), 0.0005]))
        s = assets.ZONE_SIZE
        obj = SceneObject(f"{color}_zone_{used}", "zone", color, None, actor, (s, s, 0.001))
        self.objects.append(obj)
        return obj


def yaw_quat(yaw: float) -> list[float]:
    """The wxyz quaternion of a rotation by ``yaw`` radians about the table's z axis."""
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def set_color(actor: Any, color: str) -> None:
    """Re-color every render shape of ``actor`` with the palette color ``color``."""
    for obj in actor._objs:
        rb = obj.find_component_by_type(sapien.render.RenderBodyComponent)
        for shape in rb.render_shapes:
            for part in shape.parts if hasattr(shape, "parts") else [shape]:
                part.material.set_base_color(rgba(color))
