"""Letter meshes and actors: the extruded glyph (visual), its exact convex pieces (collision).

Collision shapes are an *exact* convex decomposition of the outline (constrained Delaunay
triangulation merged into convex pieces, Hertel-Mehlhorn), each piece extruded to a prism: faithful
(holes stay holes, so the depth image and the physics agree), deterministic and fast (no coacd run).
Both meshes are cached as .obj files keyed by font, size and ``MESH_VERSION``.  The VIMA objects
(``peria_envs/vima/objects.py``) reuse the triangulation, the decomposition and the prisms.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import shapely
import trimesh
from shapely.geometry import Polygon

from peria_envs.letters.glyphs import CAP_HEIGHT, FONT_FILE, SIMPLIFY_TOL, THICKNESS, footprint, polygons

MESH_VERSION = "letter-v1"


# ---------------------------------------------------------------------------------- convex pieces
def triangulate(poly: Polygon) -> tuple[np.ndarray, list[list[int]]]:
    """Constrained Delaunay triangles of ``poly``: (vertices, counter-clockwise vertex-index faces)."""
    tris = shapely.constrained_delaunay_triangles(poly)
    verts: list[tuple[float, float]] = []
    index: dict[tuple[float, float], int] = {}
    faces = []
    for tri in tris.geoms:
        if tri.area < 1e-12:
            continue
        ring = list(tri.exterior.coords)[:3]
        face = []
        for x, y in ring:
            key = (round(x, 9), round(y, 9))
            if key not in index:
                index[key] = len(verts)
                verts.append(key)
            face.append(index[key])
        v = np.array([verts[i] for i in face])
        if np.cross(v[1] - v[0], v[2] - v[0]) < 0:  # counter-clockwise
            face = face[::-1]
        faces.append(face)
    return np.array(verts, dtype=np.float64), faces


def _is_convex(pts: np.ndarray) -> bool:
    n = len(pts)
    for k in range(n):
        a, b, c = pts[k - 1], pts[k], pts[(k + 1) % n]
        if np.cross(b - a, c - b) < -1e-12:
            return False
    return True


def convex_pieces(shape) -> list[np.ndarray]:
    """Exact convex decomposition (Hertel-Mehlhorn: merge triangles while the union stays convex)."""
    out: list[np.ndarray] = []
    for poly in polygons(shape):
        verts, faces = triangulate(poly)
        pieces: dict[int, list[int]] = {k: list(f) for k, f in enumerate(faces)}
        edges: dict[tuple[int, int], set[int]] = {}
        for k, f in pieces.items():
            for i in range(len(f)):
                e = tuple(sorted((f[i], f[(i + 1) % len(f)])))
                edges.setdefault(e, set()).add(k)
        diagonals = sorted(
            (e for e, owners in edges.items() if len(owners) == 2),
            key=lambda e: -float(np.linalg.norm(verts[e[0]] - verts[e[1]])),
        )
        for e in diagonals:
            owners = edges.get(e, set())
            if len(owners) != 2:
                continue
            ka, kb = sorted(owners)
            merged = _merge(pieces[ka], pieces[kb], e)
            if merged is None or not _is_convex(verts[merged]):
                continue
            # drop the diagonal, re-own B's edges by A
            del edges[e]
            for i in range(len(pieces[kb])):
                ed = tuple(sorted((pieces[kb][i], pieces[kb][(i + 1) % len(pieces[kb])])))
                if ed in edges:
                    edges[ed].discard(kb)
                    edges[ed].add(ka)
            pieces[ka] = merged
            del pieces[kb]
        out.extend(verts[p] for p in pieces.values())
    return out


def _merge(a: list[int], b: list[int], edge: tuple[int, int]) -> list[int] | None:
    """Union of two CCW polygons sharing ``edge``, as one CCW vertex loop."""
    i, j = edge
    ia, ja = a.index(i), a.index(j)
    if (ia + 1) % len(a) == ja:  # a runs i -> j; b runs j -> i
        start, end = j, i
    elif (ja + 1) % len(a) == ia:
        start, end = i, j
    else:
        return None
    # walk a from `start` to `end` the long way round, then b from `end` to `start`
    loop = []
    k = a.index(start)
    while True:
        loop.append(a[k])
        if a[k] == end:
            break
        k = (k + 1) % len(a)
    k = (b.index(end) + 1) % len(b)
    while b[k] != start:
        loop.append(b[k])
        k = (k + 1) % len(b)
    return loop


# ---------------------------------------------------------------------------------- meshes
def cache_dir() -> Path:
    from peria_envs import assets

    return assets.cache_dir()


def _glyph_key(glyph: str) -> str:
    tag = f"{MESH_VERSION}-{FONT_FILE}-{CAP_HEIGHT:.4f}-{THICKNESS:.4f}-{SIMPLIFY_TOL:.5f}-{ord(glyph)}"
    return hashlib.sha1(tag.encode()).hexdigest()[:10]


def _file_stem(glyph: str) -> str:
    # case-insensitive file systems: name upper and lower case apart explicitly
    return f"letter-{'U' if glyph.isupper() else 'L'}{glyph.lower()}-{_glyph_key(glyph)}"


def prism(pts2d: np.ndarray) -> trimesh.Trimesh:
    """The convex prism of a convex 2-D piece, from z = 0 to ``THICKNESS``."""
    n = len(pts2d)
    lo = np.column_stack([pts2d, np.zeros(n)])
    hi = np.column_stack([pts2d, np.full(n, THICKNESS)])
    return trimesh.convex.convex_hull(np.vstack([lo, hi]))


def visual_mesh(glyph: str) -> trimesh.Trimesh:
    meshes = []
    for poly in polygons(footprint(glyph)):
        verts, faces = triangulate(poly)
        meshes.append(trimesh.creation.extrude_triangulation(verts, np.array(faces), THICKNESS))
    return trimesh.util.concatenate(meshes)


def _write_atomic(path: Path, writer) -> None:
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp{path.suffix}")
    writer(tmp)
    os.replace(tmp, path)


def visual_mesh_path(glyph: str) -> str:
    """Cached .obj of the extruded glyph (visual), keyed by font, size and version."""
    path = cache_dir() / f"{_file_stem(glyph)}.obj"
    if not path.exists():
        _write_atomic(path, lambda p: visual_mesh(glyph).export(p))
    return str(path)


def collision_mesh_path(glyph: str) -> str:
    """Cached .obj holding one convex prism per decomposition piece (one object each)."""
    path = cache_dir() / f"{_file_stem(glyph)}-collision.obj"
    if not path.exists():
        scene = trimesh.Scene()
        for k, piece in enumerate(convex_pieces(footprint(glyph))):
            scene.add_geometry(prism(piece), geom_name=f"piece{k}")
        _write_atomic(path, lambda p: scene.export(p))
    return str(path)


LETTER_FRICTION = 0.8
LETTER_DENSITY = 600.0


def build_letter(scene, name: str, glyph: str, color: str = "gray"):
    """A dynamic letter actor: extruded-glyph visual, convex-prism collision, palette color."""
    import sapien

    from peria_envs.palette import rgba

    builder = scene.create_actor_builder()
    mat = sapien.pysapien.physx.PhysxMaterial(
        static_friction=LETTER_FRICTION, dynamic_friction=LETTER_FRICTION, restitution=0.0
    )
    builder.add_multiple_convex_collisions_from_file(collision_mesh_path(glyph), material=mat, density=LETTER_DENSITY)
    builder.add_visual_from_file(
        visual_mesh_path(glyph),
        material=sapien.render.RenderMaterial(base_color=rgba(color), roughness=0.6, metallic=0.0),
    )
    builder.set_initial_pose(sapien.Pose(p=[0, 0, 1.0]))
    return builder.build(name=name)


__all__ = [
    "LETTER_DENSITY",
    "LETTER_FRICTION",
    "MESH_VERSION",
    "build_letter",
    "collision_mesh_path",
    "convex_pieces",
    "prism",
    "triangulate",
    "visual_mesh",
    "visual_mesh_path",
]
