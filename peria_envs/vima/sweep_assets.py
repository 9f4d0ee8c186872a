"""Objects of the VIMA sweep tasks: small blocks, the three-sided rectangle bound, constraint lines.

All built in code (boxes only), textured with ``peria_envs.vima.textures`` (a box's UVs show
patterns too).  The spatula itself lives with its primitive in ``peria_envs/executors/push.py``.

- small block: a dynamic 3 cm cube (VIMA's ``SMALL_BLOCK``), light and grippy like the letters.
- three-sided rectangle: kinematic (never moves; PhysX generates no contact between a kinematic
  body and the table), low walls on three sides, open towards local +x.
- line: a flat 2 mm kinematic strip.  It has collision (VIMA's lines do) but is low enough for the
  spatula's blade, travelling 4 mm above the table, to pass over it; a block pushed onto it would
  ride over its edge, which the tasks count as a violation anyway.
"""

from __future__ import annotations

from dataclasses import dataclass

import sapien

SMALL_BLOCK_EDGE = 0.03
SMALL_BLOCK_DENSITY = 600.0
SMALL_BLOCK_FRICTION = 0.8


@dataclass(frozen=True)
class BoundGeometry:
    """Inner size of the three-sided rectangle (x = depth from the open side, y = width)."""

    depth: float
    width: float
    wall_height: float = 0.02
    wall_thickness: float = 0.01

    @property
    def outer(self) -> tuple[float, float]:
        return (self.depth + self.wall_thickness, self.width + 2 * self.wall_thickness)


@dataclass(frozen=True)
class LineGeometry:
    """A flat strip: length along its local y, width along local x."""

    length: float
    width: float = 0.015
    thickness: float = 0.002


def _physx_material(friction: float):
    return sapien.pysapien.physx.PhysxMaterial(static_friction=friction, dynamic_friction=friction, restitution=0.0)


def _render_material(texture: str):
    from peria_envs.vima import textures

    return textures.render_material(texture)


def build_small_block(scene, name: str, texture: str, edge: float = SMALL_BLOCK_EDGE):
    """A dynamic cube, the object the sweep tasks push."""
    builder = scene.create_actor_builder()
    half = [edge / 2] * 3
    builder.add_box_collision(
        half_size=half, material=_physx_material(SMALL_BLOCK_FRICTION), density=SMALL_BLOCK_DENSITY
    )
    builder.add_box_visual(half_size=half, material=_render_material(texture))
    builder.set_initial_pose(sapien.Pose(p=[0, 0, 1.0]))
    return builder.build(name=name)


def build_three_sided_rectangle(scene, name: str, texture: str, geometry: BoundGeometry):
    """Back wall at local -x, side walls at +-y, open at +x; origin at the inner rectangle's centre.

    Built with its base at z = 0 (callers set the pose with z = 0).
    """
    g = geometry
    builder = scene.create_actor_builder()
    mat = _physx_material(0.5)
    look = _render_material(texture)
    h, t = g.wall_height, g.wall_thickness
    walls = [
        ([-g.depth / 2 - t / 2, 0.0, h / 2], [t / 2, g.width / 2 + t, h / 2]),  # back
        ([0.0, g.width / 2 + t / 2, h / 2], [g.depth / 2, t / 2, h / 2]),  # left side
        ([0.0, -g.width / 2 - t / 2, h / 2], [g.depth / 2, t / 2, h / 2]),  # right side
    ]
    for p, half in walls:
        builder.add_box_collision(pose=sapien.Pose(p=p), half_size=half, material=mat)
        builder.add_box_visual(pose=sapien.Pose(p=p), half_size=half, material=look)
    builder.set_initial_pose(sapien.Pose(p=[0, 0, 2.0]))
    return builder.build_kinematic(name=name)


def build_line(scene, name: str, texture: str, geometry: LineGeometry):
    """The constraint line: origin at the strip's centre on the table (z = 0 is its bottom face)."""
    g = geometry
    builder = scene.create_actor_builder()
    half = [g.width / 2, g.length / 2, g.thickness / 2]
    pose = sapien.Pose(p=[0, 0, g.thickness / 2])
    builder.add_box_collision(pose=pose, half_size=half, material=_physx_material(0.5))
    builder.add_box_visual(pose=pose, half_size=half, material=_render_material(texture))
    builder.set_initial_pose(sapien.Pose(p=[0, 0, 2.0]))
    return builder.build_kinematic(name=name)


__all__ = [
    "SMALL_BLOCK_EDGE",
    "BoundGeometry",
    "LineGeometry",
    "build_line",
    "build_small_block",
    "build_three_sided_rectangle",
]
