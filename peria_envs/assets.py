"""Scene objects built in code (no downloads): blocks, concave bowls, flat zones, the table.

Meshes that primitives cannot express (the bowl's visual surface) are generated with trimesh and
cached under ``$PERIA_CACHE`` (default ``~/.cache/peria-bench``), keyed by their parameters.
"""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path

import numpy as np
import sapien
import trimesh

from peria_envs.palette import BOWL_DIAMETER, ZONE_SIZE, rgba

BLOCK_FRICTION = 0.8
BOWL_HEIGHT = 0.045
BOWL_WALL = 0.006
BOWL_BOTTOM = 0.006
BOWL_WALL_SEGMENTS = 16


def cache_dir() -> Path:
    path = Path(os.environ.get("PERIA_CACHE", Path.home() / ".cache" / "peria-bench")) / "meshes"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _material(color: str, roughness: float = 0.7) -> sapien.render.RenderMaterial:
    return sapien.render.RenderMaterial(base_color=rgba(color), roughness=roughness, metallic=0.0)


def _physical_material(scene, friction: float):
    return sapien.pysapien.physx.PhysxMaterial(static_friction=friction, dynamic_friction=friction, restitution=0.0)


def build_block(scene, name: str, edge: float, color: str):
    """A dynamic cube of the given edge length."""
    builder = scene.create_actor_builder()
    half = [edge / 2] * 3
    builder.add_box_collision(half_size=half, material=_physical_material(scene, BLOCK_FRICTION), density=600)
    builder.add_box_visual(half_size=half, material=_material(color))
    builder.set_initial_pose(sapien.Pose(p=[0, 0, edge / 2 + 1.0]))
    return builder.build(name=name)


def bowl_profile(diameter: float = BOWL_DIAMETER, height: float = BOWL_HEIGHT) -> np.ndarray:
    """(radius, z) outline of the bowl wall, outside then inside, for revolving."""
    r_top = diameter / 2
    r_bottom = r_top - 0.014
    t = BOWL_WALL
    return np.array(
        [
            [0.0, 0.0],
            [r_bottom, 0.0],
            [r_top, height],
            [r_top - t, height],
            [r_bottom - t, BOWL_BOTTOM],
            [0.0, BOWL_BOTTOM],
        ]
    )


def bowl_mesh_path(diameter: float = BOWL_DIAMETER, height: float = BOWL_HEIGHT) -> str:
    key = hashlib.sha1(f"bowl-v1-{diameter:.4f}-{height:.4f}".encode()).hexdigest()[:10]
    path = cache_dir() / f"bowl-{key}.obj"
    if not path.exists():
        mesh = trimesh.creation.revolve(bowl_profile(diameter, height), sections=48)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.obj")
        mesh.export(tmp)
        os.replace(tmp, path)
    return str(path)


def add_bowl_collision(builder, mat, diameter: float, scale: float = 1.0) -> None:
    """A bowl's compound collision: floor (box + disc) and a ring of boxes tilted outward.

    Shared by the Blocks&Bowls bowl and the VIMA bowl (which scales it); ``scale`` multiplies
    every length, so ``scale=1`` is exactly the unscaled geometry.
    """
    s = scale
    r_top = diameter / 2
    r_bottom = r_top - 0.014
    floor_half = r_bottom / math.sqrt(2) + 0.004
    builder.add_box_collision(
        pose=sapien.Pose(p=[0, 0, BOWL_BOTTOM / 2 * s]),
        half_size=[floor_half * s, floor_half * s, BOWL_BOTTOM / 2 * s],
        material=mat,
    )
    builder.add_cylinder_collision(
        pose=sapien.Pose(p=[0, 0, BOWL_BOTTOM / 2 * s], q=[0.7071068, 0, 0.7071068, 0]),
        radius=r_bottom * s,
        half_length=BOWL_BOTTOM / 2 * s,
        material=mat,
    )
    slope = math.atan2(r_top - r_bottom, BOWL_HEIGHT)
    wall_len = math.hypot(r_top - r_bottom, BOWL_HEIGHT)
    r_mid = (r_top + r_bottom) / 2 - BOWL_WALL / 2
    seg_half_width = math.pi * (r_top + r_bottom) / 2 / BOWL_WALL_SEGMENTS / 2 + 0.002
    for k in range(BOWL_WALL_SEGMENTS):
        phi = 2 * math.pi * k / BOWL_WALL_SEGMENTS
        # rotate about z by phi, then tilt outward about the local y axis by the wall slope
        qz = trimesh.transformations.quaternion_about_axis(phi, [0, 0, 1])
        qy = trimesh.transformations.quaternion_about_axis(slope, [0, 1, 0])
        q = trimesh.transformations.quaternion_multiply(qz, qy)
        builder.add_box_collision(
            pose=sapien.Pose(p=[r_mid * math.cos(phi) * s, r_mid * math.sin(phi) * s, BOWL_HEIGHT / 2 * s], q=q),
            half_size=[BOWL_WALL / 2 * s, seg_half_width * s, wall_len / 2 * s],
            material=mat,
        )


def build_bowl(scene, name: str, color: str, diameter: float = BOWL_DIAMETER):
    """A kinematic concave bowl: revolved visual mesh, compound convex collision (floor + wall ring).

    The wall is made of tilted boxes so that a block dropped inside rests on the floor, enclosed.
    """
    builder = scene.create_actor_builder()
    mat = _physical_material(scene, 0.6)
    add_bowl_collision(builder, mat, diameter)
    builder.add_visual_from_file(bowl_mesh_path(diameter), material=_material(color, roughness=0.5))
    builder.set_initial_pose(sapien.Pose(p=[0, 0, 2.0]))
    return builder.build_kinematic(name=name)


def build_zone(scene, name: str, color: str, size: float = ZONE_SIZE):
    """A flat colored square on the table; visual only, so blocks rest on the table inside it."""
    builder = scene.create_actor_builder()
    builder.add_box_visual(half_size=[size / 2, size / 2, 0.0005], material=_material(color, roughness=0.9))
    builder.set_initial_pose(sapien.Pose(p=[0, 0, 0.0005]))
    return builder.build_kinematic(name=name)


def build_table(scene, name: str = "table"):
    """A plain wooden-looking table top (static box) whose upper face is z = 0, plus the floor."""
    builder = scene.create_actor_builder()
    half = [0.6, 0.7, 0.02]
    pose = sapien.Pose(p=[-0.1, 0, -half[2]])
    builder.add_box_collision(pose=pose, half_size=half, material=_physical_material(scene, 0.6))
    builder.add_box_visual(
        pose=pose,
        half_size=half,
        material=sapien.render.RenderMaterial(base_color=[0.82, 0.74, 0.62, 1.0], roughness=0.9),
    )
    builder.set_initial_pose(sapien.Pose())
    return builder.build_static(name=name)
