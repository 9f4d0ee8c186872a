"""Build VIMA-style objects as SAPIEN actors: extruded shapes (dynamic) and base objects (kinematic).

Why one builder for both scene kinds: tasks build into a ManiSkill scene, prompt images are
rendered from a bare ``sapien.Scene``; both expose ``create_actor_builder()`` with the same
builder methods.  Visual meshes carry planar top-down UVs (UV = xy / ``textures.TILE``) so the
procedural patterns show at the same physical scale on every object; meshes are cached under
``assets.cache_dir()`` keyed by their geometry, like the letters'.
"""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path

import numpy as np
import sapien
import trimesh

from peria_envs import assets
from peria_envs.letters import glyphs, meshes
from peria_envs.vima import shapes, textures
from peria_envs.vima.shapes import DRAGGED_SHAPES

MESH_VERSION = "vima-v1"
#: Same physics as the letters (they are picked by the same gripper).
DRAGGED_FRICTION = meshes.LETTER_FRICTION
DRAGGED_DENSITY = meshes.LETTER_DENSITY
BASE_FRICTION = 0.6
PAN_WALL_SEGMENTS = 24


# ---------------------------------------------------------------------------------- meshes
def _slab(outline, z0: float, z1: float) -> trimesh.Trimesh:
    """The outline extruded from z0 to z1 (holes kept)."""
    parts = []
    for poly in glyphs.polygons(outline):
        verts, faces = meshes.triangulate(poly)
        m = trimesh.creation.extrude_triangulation(verts, np.array(faces), z1 - z0)
        m.apply_translation([0, 0, z0])
        parts.append(m)
    return trimesh.util.concatenate(parts)


def _with_uv(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Flat-shaded copy with planar top-down UVs (u, v) = (x, y) / TILE."""
    mesh = mesh.copy()
    mesh.unmerge_vertices()
    uv = mesh.vertices[:, :2] / textures.TILE
    mesh.visual = trimesh.visual.TextureVisuals(uv=uv)
    return mesh


def _key(name: str, outline) -> str:
    tag = f"{MESH_VERSION}-{name}-{glyphs.THICKNESS:.4f}-{textures.TILE:.4f}-{outline.wkt}"
    return hashlib.sha1(tag.encode()).hexdigest()[:10]


def _cached(path: Path, make) -> str:
    if not path.exists():
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp{path.suffix}")
        make(tmp)
        os.replace(tmp, path)
    return str(path)


def _bowl_mesh() -> trimesh.Trimesh:
    d = shapes.BOWL_DIAMETER
    return trimesh.creation.revolve(assets.bowl_profile(d, assets.BOWL_HEIGHT), sections=48)


def _base_visual(name: str) -> trimesh.Trimesh:
    from shapely.geometry import Point, box

    h = shapes.BASE_SIZE / 2
    if name == "container":
        inner = h - shapes.CONTAINER_WALL
        walls = box(-h, -h, h, h).difference(box(-inner, -inner, inner, inner))
        return trimesh.util.concatenate(
            [
                _slab(box(-inner, -inner, inner, inner), 0, shapes.CONTAINER_FLOOR),
                _slab(walls, 0, shapes.CONTAINER_HEIGHT),
            ]
        )
    if name == "frame":
        inner = h - shapes.FRAME_BORDER
        return _slab(box(-h, -h, h, h).difference(box(-inner, -inner, inner, inner)), 0, shapes.FRAME_HEIGHT)
    if name == "pallet":
        return _slab(box(-h, -h, h, h), 0, shapes.PALLET_THICKNESS)
    if name == "pan":
        r = shapes.BASE_SIZE / 2
        wall = Point(0, 0).buffer(r, 48).difference(Point(0, 0).buffer(r - shapes.PAN_WALL, 48))
        ln, w = shapes.PAN_HANDLE
        handle = box(-r - ln, -w / 2, -r + shapes.PAN_WALL / 2, w / 2)
        return trimesh.util.concatenate(
            [
                _slab(Point(0, 0).buffer(r - shapes.PAN_WALL / 2, 48), 0, shapes.PAN_FLOOR),
                _slab(wall, 0, shapes.PAN_HEIGHT),
                _slab(handle, shapes.PAN_HEIGHT - 0.008, shapes.PAN_HEIGHT),
            ]
        )
    if name == "bowl":
        return _bowl_mesh()
    raise shapes._unknown(name)


def visual_mesh_path(name: str) -> str:
    """Cached .obj (with UVs) of the object's visual mesh at scale 1."""
    spec = shapes.spec(name)
    path = assets.cache_dir() / f"vima-{name}-{_key(name, spec.outline)}.obj"

    def make(p: Path) -> None:
        mesh = _slab(spec.outline, 0, glyphs.THICKNESS) if name in DRAGGED_SHAPES else _base_visual(name)
        _with_uv(mesh).export(p, include_normals=True)

    return _cached(path, make)


def collision_mesh_path(name: str) -> str:
    """Cached .obj with one convex prism per exact convex piece of a dragged shape's outline."""
    spec = DRAGGED_SHAPES[name]
    outline = spec.collision_outline  # coarser than the visual outline for round shapes
    path = assets.cache_dir() / f"vima-{name}-{_key(name, outline)}-collision.obj"

    def make(p: Path) -> None:
        scene = trimesh.Scene()
        for k, piece in enumerate(meshes.convex_pieces(outline)):
            scene.add_geometry(meshes.prism(piece), geom_name=f"piece{k}")
        scene.export(p)

    return _cached(path, make)


# ---------------------------------------------------------------------------------- builders
def _physx_material(friction: float):
    return sapien.pysapien.physx.PhysxMaterial(static_friction=friction, dynamic_friction=friction, restitution=0.0)


def _box(builder, mat, s: float, center, half, q=(1.0, 0.0, 0.0, 0.0)) -> None:
    builder.add_box_collision(
        pose=sapien.Pose(p=[c * s for c in center], q=list(q)), half_size=[v * s for v in half], material=mat
    )


def _square_walls(builder, mat, s: float, h: float, t: float, height: float) -> None:
    m = h - t / 2
    for cx, cy, hx, hy in ((m, 0, t / 2, h), (-m, 0, t / 2, h), (0, m, h, t / 2), (0, -m, h, t / 2)):
        _box(builder, mat, s, (cx, cy, height / 2), (hx, hy, height / 2))


def _ring_walls(builder, mat, s: float, r_in: float, r_out: float, height: float, n: int) -> None:
    r_mid = (r_in + r_out) / 2
    half_w = math.pi * r_out / n + 0.002
    for k in range(n):
        phi = 2 * math.pi * k / n
        q = [math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2)]
        _box(
            builder,
            mat,
            s,
            (r_mid * math.cos(phi), r_mid * math.sin(phi), height / 2),
            ((r_out - r_in) / 2, half_w, height / 2),
            q,
        )


def _base_collision(builder, name: str, s: float) -> None:
    mat = _physx_material(BASE_FRICTION)
    h = shapes.BASE_SIZE / 2
    if name == "container":
        _box(builder, mat, s, (0, 0, shapes.CONTAINER_FLOOR / 2), (h, h, shapes.CONTAINER_FLOOR / 2))
        _square_walls(builder, mat, s, h, shapes.CONTAINER_WALL, shapes.CONTAINER_HEIGHT)
    elif name == "frame":
        _square_walls(builder, mat, s, h, shapes.FRAME_BORDER, shapes.FRAME_HEIGHT)
    elif name == "pallet":
        _box(builder, mat, s, (0, 0, shapes.PALLET_THICKNESS / 2), (h, h, shapes.PALLET_THICKNESS / 2))
    elif name == "pan":
        r = shapes.BASE_SIZE / 2
        builder.add_cylinder_collision(
            pose=sapien.Pose(p=[0, 0, shapes.PAN_FLOOR / 2 * s], q=[0.7071068, 0, 0.7071068, 0]),
            radius=(r - shapes.PAN_WALL / 2) * s,
            half_length=shapes.PAN_FLOOR / 2 * s,
            material=mat,
        )
        _ring_walls(builder, mat, s, r - shapes.PAN_WALL, r, shapes.PAN_HEIGHT, PAN_WALL_SEGMENTS)
        ln, w = shapes.PAN_HANDLE
        _box(builder, mat, s, (-r - ln / 2, 0, shapes.PAN_HEIGHT - 0.004), (ln / 2, w / 2, 0.004))
    elif name == "bowl":
        _bowl_collision(builder, mat, s)
    else:
        raise shapes._unknown(name)


def _bowl_collision(builder, mat, s: float) -> None:
    """assets.build_bowl's compound collision (floor + tilted wall boxes) at the VIMA diameter."""
    assets.add_bowl_collision(builder, mat, shapes.BOWL_DIAMETER, s)


def build_object(
    scene, name: str, shape: str, texture: str, scale: float = 1.0, *, initial_pose: sapien.Pose | None = None
):
    """Build one VIMA object named ``name`` into ``scene`` (ManiSkill scene or bare sapien.Scene).

    Dragged shapes are dynamic (letter density and friction); base shapes are kinematic.  Without
    ``initial_pose`` the actor starts 1 m (dragged) or 2 m (bases) above the origin; give objects
    built together distinct initial poses (or park them before the first physics step): dynamic
    objects spawned inside each other fly apart.
    """
    shapes.spec(shape)
    textures._check(texture)
    if scale <= 0:
        raise ValueError(f"scale must be positive, got {scale}")
    s = float(scale)
    builder = scene.create_actor_builder()
    if shape in DRAGGED_SHAPES:
        builder.add_multiple_convex_collisions_from_file(
            collision_mesh_path(shape),
            scale=(s, s, s),
            material=_physx_material(DRAGGED_FRICTION),
            density=DRAGGED_DENSITY,
        )
    else:
        _base_collision(builder, shape, s)
    builder.add_visual_from_file(visual_mesh_path(shape), scale=(s, s, s), material=textures.render_material(texture))
    dragged = shape in DRAGGED_SHAPES
    if initial_pose is None:
        initial_pose = sapien.Pose(p=[0, 0, 1.0 if dragged else 2.0])
    builder.set_initial_pose(initial_pose)
    return builder.build(name=name) if dragged else builder.build_kinematic(name=name)


def bare_scene(timestep: float = 1 / 240) -> sapien.Scene:
    """A bare SAPIEN scene (CPU physics) whose renderer runs on the device PERIA's envs use.

    Why not ``sapien.Scene()``: that picks SAPIEN's default render device, and SAPIEN 3 renders on
    one device per process, so a later ManiSkill env asking for "cpu" (lavapipe) would fail
    ("only supports single-GPU rendering"), and vice versa.
    """
    import torch

    device = sapien.Device("cuda" if torch.cuda.is_available() else "cpu")
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem(), sapien.render.RenderSystem(device)])
    scene.set_timestep(timestep)
    return scene


def color_picture(camera) -> np.ndarray:
    """A bare-scene camera's ``Color`` picture as H x W x 3 uint8, whatever the picture format.

    Why: SAPIEN's picture format is process-global, and ManiSkill switches it when it builds
    cameras (``r8g8b8a8unorm`` for its minimal shader, float for the default one), so a picture
    taken after an env was made can be uint8 (scaling it by 255 would wrap around).
    """
    img = np.asarray(camera.get_picture("Color"))[..., :3]
    if img.dtype == np.uint8:
        return np.ascontiguousarray(img)
    return (img * 255).clip(0, 255).astype(np.uint8)


def _entities(actor) -> list:
    """The sapien entities behind an actor (ManiSkill Actor holds one per sub-scene)."""
    return list(actor._objs) if hasattr(actor, "_objs") else [actor]


def set_texture(actor, texture: str) -> None:
    """Re-texture an existing actor in place (all its render shapes), like scene_objects.set_color."""
    textures._check(texture)
    for ent in _entities(actor):
        rb = ent.find_component_by_type(sapien.render.RenderBodyComponent)
        if rb is None:
            continue
        for shape in rb.render_shapes:
            for part in shape.parts if hasattr(shape, "parts") else [shape]:
                textures.apply_texture(part.material, texture)


__all__ = ["bare_scene", "build_object", "color_picture", "collision_mesh_path", "set_texture", "visual_mesh_path"]
