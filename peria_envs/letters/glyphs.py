"""Letter objects generated from a font's glyph outlines: geometry, meshes, grasps, symmetry table.

Why generated: the paper's Letters domain needs 3-D letters of both cases; building them from the
DejaVu Sans Bold outlines bundled with matplotlib needs no downloaded assets, and the same outline
drives the visual mesh, the collision shapes, the grasp choice and the symmetry test.

Frames.  The *glyph frame* is the font's: x to the right, y up, metres, origin at the centre of the
glyph's ink bounding box.  The *letter frame* (the actor's) lies flat on the table and is rotated
so that at yaw 0 the glyph reads upright in the top-down image: letter +x = glyph up, letter +y =
glyph left (the image's up is the table's +x, the image's left is +y).  The slab spans
z in [0, THICKNESS] (origin on the bottom face, like the bowls'), so a letter resting on the table
has its origin at z = 0.

Collision shapes are an *exact* convex decomposition of the outline (constrained Delaunay
triangulation merged into convex pieces, Hertel-Mehlhorn), each piece extruded to a prism: faithful
(holes stay holes, so the depth image and the physics agree), deterministic and fast (no coacd run).
"""

from __future__ import annotations

import hashlib
import math
import os
import string
from dataclasses import dataclass
from functools import cache, lru_cache
from pathlib import Path

import numpy as np
import shapely
import trimesh
from shapely import affinity
from shapely.geometry import LineString, MultiPolygon, Polygon

#: The font: DejaVu Sans Bold (bold strokes, ~1.4 cm, stay readable at 128x96 pixels).
FONT_FILE = "DejaVuSans-Bold.ttf"
FONT_NAME = "DejaVu Sans Bold"
#: Height of the capitals (H) in metres; the font's proportions give every other size.
CAP_HEIGHT = 0.055
#: Extrusion depth: the fingertip pads (1.85 cm tall) close 1.2-2 cm above the table, so 3 cm
#: gives them at least 1.8 cm of letter to hold.
THICKNESS = 0.03
#: Outline simplification tolerance (metres): fewer vertices, invisible at image resolution.
SIMPLIFY_TOL = 0.0002
MESH_VERSION = "letter-v1"

#: Glyphs the letter pools use.  Lower-case "l" is left out: in DejaVu Sans it is a plain bar,
#: indistinguishable from upper-case "I" in the top-down image.
UPPER = tuple(string.ascii_uppercase)
LOWER = tuple(c for c in string.ascii_lowercase if c != "l")
GLYPHS: tuple[str, ...] = UPPER + LOWER
EXCLUDED_GLYPHS = {"l": "indistinguishable from upper-case I in DejaVu Sans Bold"}

# ---------------------------------------------------------------------------------- symmetry
#: Symmetry classes, per glyph of ``GLYPHS``.  Upper case from the task catalog; lower case decided
#: from the rendered DejaVu Sans Bold glyphs (IoU of the rasterized glyph with its mirror image /
#: half-turn, see ``symmetry_iou``), with the per-class thresholds below.  ``tests/test_letters.py``
#: checks that membership is exactly "IoU >= threshold" for every glyph.
#:   vertical   = mirror axis from top to bottom (left-right mirror image unchanged)
#:   horizontal = mirror axis from left to right (top-bottom mirror image unchanged)
#:   central    = unchanged by a half turn (point symmetry)
SYMMETRY: dict[str, frozenset[str]] = {
    "vertical": frozenset("AHIMOTUVWXY" + "iovwx"),
    "horizontal": frozenset("BCDEHIKOX" + "cox"),
    "central": frozenset("HINOSXZ" + "osxz"),
}
#: IoU thresholds separating members from non-members in DejaVu Sans Bold.  Lowest member /
#: highest non-member: vertical W 0.989 / u 0.895; horizontal B 0.860 / i 0.833; central S 0.897 /
#: i 0.833 (the dotted i is the closest call: its stem alone would be symmetric).
SYMMETRY_IOU_THRESHOLD: dict[str, float] = {"vertical": 0.94, "horizontal": 0.85, "central": 0.86}
VOWELS = frozenset("aeiou")


def has_symmetry(glyph: str, kind: str) -> bool:
    """Whether ``glyph`` belongs to symmetry class ``kind`` ("vertical", "horizontal", "central")."""
    if kind not in SYMMETRY:
        raise ValueError(f"unknown symmetry {kind!r}; choose from {sorted(SYMMETRY)}")
    return glyph in SYMMETRY[kind]


def case_of(glyph: str) -> str:
    return "upper" if glyph.isupper() else "lower"


# ---------------------------------------------------------------------------------- outlines
def font_path() -> str:
    import matplotlib

    return os.path.join(matplotlib.get_data_path(), "fonts", "ttf", FONT_FILE)


@cache
def _raw_outline(glyph: str) -> Polygon | MultiPolygon:
    """The glyph outline in font units (em = 1), holes resolved with the even-odd rule."""
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import TextPath

    if len(glyph) != 1:
        raise ValueError(f"a glyph is one character, got {glyph!r}")
    path = TextPath((0, 0), glyph, size=1.0, prop=FontProperties(fname=font_path()))
    shape = None
    for ring in path.to_polygons():
        if len(ring) < 3:
            continue
        poly = Polygon(ring).buffer(0)
        shape = poly if shape is None else shape.symmetric_difference(poly)
    if shape is None or shape.is_empty:
        raise ValueError(f"the font has no outline for {glyph!r}")
    return shape


@lru_cache(maxsize=1)
def em_size() -> float:
    """Metres per em, so that a capital H is ``CAP_HEIGHT`` tall."""
    x0, y0, x1, y1 = _raw_outline("H").bounds
    return CAP_HEIGHT / (y1 - y0)


@cache
def glyph_outline(glyph: str) -> Polygon | MultiPolygon:
    """The glyph in the glyph frame: metres, font axes, origin at the ink bounding-box centre."""
    s = em_size()
    shape = affinity.scale(_raw_outline(glyph), s, s, origin=(0, 0))
    x0, y0, x1, y1 = shape.bounds
    shape = affinity.translate(shape, -(x0 + x1) / 2, -(y0 + y1) / 2)
    return shape.simplify(SIMPLIFY_TOL, preserve_topology=True)


@cache
def footprint(glyph: str) -> Polygon | MultiPolygon:
    """The glyph in the letter (actor) frame: letter +x = glyph up, letter +y = glyph left."""
    # (gx, gy) -> (x, y) = (gy, -gx): a rotation by -90 degrees
    return affinity.rotate(glyph_outline(glyph), -90, origin=(0, 0))


@cache
def baseline(glyph: str) -> float:
    """Letter-frame x of the font baseline (where the glyph would sit on a line of text)."""
    s = em_size()
    y0, y1 = _raw_outline(glyph).bounds[1], _raw_outline(glyph).bounds[3]
    return -(y0 + y1) / 2 * s


def extent(glyph: str) -> tuple[float, float, float]:
    """Full (x, y, z) size of the letter's bounding box in its own frame (x = glyph height)."""
    x0, y0, x1, y1 = footprint(glyph).bounds
    return (x1 - x0, y1 - y0, THICKNESS)


def polygons(shape) -> list[Polygon]:
    return list(shape.geoms) if isinstance(shape, MultiPolygon) else [shape]


# ---------------------------------------------------------------------------------- rasters / symmetry
def rasterize(glyph: str, pixel: float = 0.0008, frame: str = "glyph") -> np.ndarray:
    """Boolean image of the glyph (row 0 at the top), pixel size in metres, centred on the ink box."""
    shape = glyph_outline(glyph) if frame == "glyph" else footprint(glyph)
    x0, y0, x1, y1 = shape.bounds
    half = max(-x0, x1, -y0, y1) + 2 * pixel
    n = int(math.ceil(half / pixel))
    cs = (np.arange(-n, n) + 0.5) * pixel
    xx, yy = np.meshgrid(cs, cs[::-1])
    return shapely.contains_xy(shape, xx, yy)


def _best_iou(a: np.ndarray, b: np.ndarray, shift: int = 2) -> float:
    best = 0.0
    for dx in range(-shift, shift + 1):
        for dy in range(-shift, shift + 1):
            bb = np.roll(np.roll(b, dx, axis=1), dy, axis=0)
            union = np.logical_or(a, bb).sum()
            best = max(best, float(np.logical_and(a, bb).sum() / union) if union else 0.0)
    return best


def symmetry_iou(glyph: str, kind: str, pixel: float = 0.0008) -> float:
    """IoU of the rasterized glyph with its mirror image / half turn (best over +-2 pixel shifts).

    Why shifts: the ink box of a symmetric glyph can be off-centre by a pixel of rounding.
    """
    img = rasterize(glyph, pixel)
    if kind == "vertical":
        other = img[:, ::-1]
    elif kind == "horizontal":
        other = img[::-1, :]
    elif kind == "central":
        other = img[::-1, ::-1]
    else:
        raise ValueError(f"unknown symmetry {kind!r}")
    return _best_iou(img, other)


# ---------------------------------------------------------------------------------- convex pieces
def _triangles(poly: Polygon) -> tuple[np.ndarray, list[list[int]]]:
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
        verts, faces = _triangles(poly)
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


def _prism(pts2d: np.ndarray) -> trimesh.Trimesh:
    n = len(pts2d)
    lo = np.column_stack([pts2d, np.zeros(n)])
    hi = np.column_stack([pts2d, np.full(n, THICKNESS)])
    return trimesh.convex.convex_hull(np.vstack([lo, hi]))


def visual_mesh(glyph: str) -> trimesh.Trimesh:
    meshes = []
    for poly in polygons(footprint(glyph)):
        verts, faces = _triangles(poly)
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
            scene.add_geometry(_prism(piece), geom_name=f"piece{k}")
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


# ---------------------------------------------------------------------------------- grasps
#: Panda fingertip pad: 17.5 mm wide across the closing axis, 15.2 mm thick along it; the inner
#: faces open to 40 mm from the TCP (``panda_v2.urdf``).
PAD_HALF_WIDTH = 0.00875
PAD_THICKNESS = 0.0152
FINGER_OPEN_HALF = 0.040
#: Lateral safety margin of the pad band and the most material the fingers may span, leaving
#: 8 mm between each open fingertip and the letter for placement errors.
BAND_MARGIN = 0.0025
MAX_SPAN = 0.064
#: Sub-lines across the pad band sampled for the contact analysis.
BAND_SAMPLES = 9
FLAT_TOL = 0.002


@dataclass(frozen=True)
class Grasp:
    """A top-down grasp of a letter, in the letter frame.

    ``offset`` is the TCP position and ``yaw`` the TCP yaw relative to the letter; the fingers close
    along (-sin yaw, cos yaw) and touch the letter at ``lo`` and ``hi`` along that axis (relative to
    the TCP).  ``score`` orders grasps (higher is better).
    """

    offset: tuple[float, float]
    yaw: float
    lo: float
    hi: float
    score: float

    @property
    def span(self) -> float:
        return self.hi - self.lo

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """(closing axis, perpendicular) unit vectors in the letter frame."""
        a = np.array([-math.sin(self.yaw), math.cos(self.yaw)])
        return a, np.array([a[1], -a[0]])

    def finger_zones(self, margin: float = 0.0) -> list[Polygon]:
        """The two regions (letter frame) the fingertips sweep, from the contacts to wide open."""
        a, n = self.axes()
        o = np.asarray(self.offset)
        outer = FINGER_OPEN_HALF + PAD_THICKNESS + margin
        w = PAD_HALF_WIDTH + margin
        zones = []
        for sign, inner in ((1.0, self.hi), (-1.0, -self.lo)):
            pts = [o + sign * a * s + n * t for s, t in ((inner, -w), (outer, -w), (outer, w), (inner, w))]
            zones.append(Polygon(pts))
        return zones


def _band_hits(shape, axis: np.ndarray, normal: np.ndarray, t: float) -> list[tuple[float, float] | None]:
    """Material extent along ``axis`` on sub-lines across the pad band at offset ``t`` along ``normal``."""
    half = PAD_HALF_WIDTH + BAND_MARGIN
    out: list[tuple[float, float] | None] = []
    for s in np.linspace(-half, half, BAND_SAMPLES):
        c = normal * (t + s)
        line = LineString([c - axis * 0.2, c + axis * 0.2])
        inter = shape.intersection(line)
        if inter.is_empty:
            out.append(None)
            continue
        pts = np.asarray(shapely.get_coordinates(inter))
        along = pts @ axis
        out.append((float(along.min()), float(along.max())))
    return out


def grasp_key(g: Grasp) -> str:
    """Stable name of a candidate: closing direction (degrees) and TCP offset (0.1 mm); the key of
    the grasp-trial tables (``GRASP_TRIALS`` here and in ``peria_envs.vima.shapes``).

    Why 0.1 mm: whole millimetres put dozens of offsets (multiples of 0.5 mm) on a rounding
    boundary, where float noise picks the name; every candidate's offset lies at least 0.02 um
    from a 0.05 mm boundary (tested).
    """

    def mm(v: float) -> str:
        return f"{round(v * 1000, 1) + 0.0:.1f}"  # + 0.0: no "-0.0"

    return f"{round(math.degrees(g.yaw))}:{mm(g.offset[0])}:{mm(g.offset[1])}"


@cache
def grasp_candidates(glyph: str) -> tuple[Grasp, ...]:
    """Geometric grasp candidates: closing across the glyph's height, or across its width.

    For each band offset the fingers close on the outermost material in the pad band; a band is
    kept when that span fits the opening with margin, and scored by how flat the two contacts are
    (fraction of the pad touching within 2 mm) minus a penalty for passing far from the centroid
    (gravity torque about the finger axis).  Up to ``PER_FAMILY`` local optima, 5 mm apart, per
    closing direction.
    """
    found = outline_grasp_candidates(footprint(glyph))
    if not found:
        raise ValueError(f"no grasp fits glyph {glyph!r}")
    return found


#: Chosen bands of one closing direction lie at least this far apart (metres).  The bands are
#: 1 mm apart, so two of them 5 mm apart sit on the bound: 1 um under it makes "5 mm apart"
#: accepted on every processor (with a bare ``>= 0.005`` float noise decided, and an Intel Xeon
#: and an AMD EPYC chose different L-shape grasps).
BAND_SEPARATION = 0.005 - 1e-6


def outline_grasp_candidates(
    shape, yaws: tuple[float, ...] = (math.pi / 2, 0.0), per_family: int | None = None
) -> tuple[Grasp, ...]:
    """``grasp_candidates`` for any outline (object frame), one family per closing yaw; may be empty.

    Why separate: other flat objects (the VIMA shapes) reuse the letters' pad-band analysis.
    """
    per_family = PER_FAMILY if per_family is None else per_family
    cen = np.array(shape.centroid.coords[0])
    found: list[Grasp] = []
    for yaw in yaws:
        a = np.array([-math.sin(yaw), math.cos(yaw)])
        n = np.array([a[1], -a[0]])
        proj = shapely.get_coordinates(shape) @ n
        family: list[Grasp] = []
        for t in np.arange(proj.min() + 0.003, proj.max() - 0.003 + 1e-9, 0.001):
            hits = _band_hits(shape, a, n, float(t))
            got = [h for h in hits if h is not None]
            if len(got) < BAND_SAMPLES // 2:
                continue
            lo = min(h[0] for h in got)
            hi = max(h[1] for h in got)
            if hi - lo > MAX_SPAN:
                continue
            flat_lo = sum(1 for h in got if h[0] <= lo + FLAT_TOL) / BAND_SAMPLES
            flat_hi = sum(1 for h in got if h[1] >= hi - FLAT_TOL) / BAND_SAMPLES
            c = (lo + hi) / 2
            off = n * t + a * c
            arm = abs(float((cen - off) @ n))
            score = min(flat_lo, flat_hi) + 0.5 * (flat_lo + flat_hi) / 2 - arm / 0.02
            family.append(Grasp((float(off[0]), float(off[1])), yaw, float(lo - c), float(hi - c), float(score)))
        chosen: list[Grasp] = []
        for g in sorted(family, key=lambda g: -g.score):
            t = float(np.asarray(g.offset) @ n)
            if all(abs(t - float(np.asarray(h.offset) @ n)) >= BAND_SEPARATION for h in chosen):
                chosen.append(g)
            if len(chosen) == per_family:
                break
        found.extend(chosen)
    return tuple(found)


#: A pad touching the letter on both sides of a recess deeper than this straddles a notch.
NOTCH_DEPTH = 0.003
CONTACT_TOL = 0.0015


def straddles_notch(glyph: str, grasp: Grasp) -> bool:
    """Whether a fingertip pad would touch the letter on both sides of a recess (e.g. in the V
    between the arms of a Y), instead of on one face.

    Why: such a pad wedges into the notch; in simulation the letter then hangs on the finger when
    the gripper opens (measured on Y, V, v, x, u).  Checked on the pad-band contact profile: the
    sub-lines that touch (within CONTACT_TOL of the first contact) must be contiguous, or the ones
    between them may recede by no more than NOTCH_DEPTH.
    """
    return outline_straddles_notch(footprint(glyph), grasp)


def outline_straddles_notch(shape, grasp: Grasp) -> bool:
    """``straddles_notch`` for any outline (object frame)."""
    a, n = grasp.axes()
    o = np.asarray(grasp.offset)
    hits = _band_hits(shape, a, n, float(o @ n))
    for side in (0, 1):
        sign = 1.0 if side == 0 else -1.0
        prof = [None if h is None else sign * h[side] for h in hits]  # smaller = touched first
        vals = [v for v in prof if v is not None]
        if not vals:
            continue
        first = min(vals)
        touch = [i for i, v in enumerate(prof) if v is not None and v <= first + CONTACT_TOL]
        for i in range(touch[0] + 1, touch[-1]):
            if prof[i] is None or prof[i] > first + NOTCH_DEPTH:
                return True
    return False


#: Candidates kept per closing direction.
PER_FAMILY = 3


@cache
def grasps(glyph: str) -> tuple[Grasp, ...]:
    """The grasps the oracle uses, best first.

    Candidates whose pad would straddle a notch are dropped (``straddles_notch``); of the rest,
    only candidates that passed every simulated trial (``GRASP_TRIALS``: pick from a random pose,
    place upright elsewhere, end within 8 mm and 0.15 rad of the target, flat) are used when any
    did; closing across the glyph's height comes first (the fingers then stay out of a row's
    neighbours), then the geometric score.
    """
    cands = [g for g in grasp_candidates(glyph) if not straddles_notch(glyph, g)]
    trials = GRASP_TRIALS.get(glyph, {})
    good = [g for g in cands if trials.get(grasp_key(g), 0) >= GRASP_TRIAL_COUNT]
    pool = good or cands or list(grasp_candidates(glyph))
    return tuple(sorted(pool, key=lambda g: (abs(g.yaw - math.pi / 2) > 1e-6, -g.score)))


def letter_polygon(glyph: str, x: float, y: float, yaw: float) -> Polygon | MultiPolygon:
    """The letter's footprint on the table at pose (x, y, yaw)."""
    return affinity.translate(affinity.rotate(footprint(glyph), yaw, origin=(0, 0), use_radians=True), x, y)


def world_zones(grasp: Grasp, x: float, y: float, yaw: float, margin: float = 0.0) -> list[Polygon]:
    return [
        affinity.translate(affinity.rotate(z, yaw, origin=(0, 0), use_radians=True), x, y)
        for z in grasp.finger_zones(margin)
    ]


def tcp_pose(grasp: Grasp, x: float, y: float, yaw: float) -> tuple[float, float, float]:
    """World TCP (x, y, yaw) of ``grasp`` for a letter at (x, y, yaw)."""
    c, s = math.cos(yaw), math.sin(yaw)
    ox, oy = grasp.offset
    return x + c * ox - s * oy, y + s * ox + c * oy, yaw + grasp.yaw


#: Trials per candidate in the table below.
GRASP_TRIAL_COUNT = 6
#: Measured: successes out of GRASP_TRIAL_COUNT pick-and-place trials per candidate (key = closing
#: direction in degrees : TCP offset x : y in mm to 0.1 mm, letter frame; ``grasp_key``); produced by the grasp-trial
#: procedure in docs/letters.md.
GRASP_TRIALS: dict[str, dict[str, int]] = {
    "A": {"90:4.5:0.2": 6, "90:0.0:-5.8": 5, "90:0.0:6.2": 6, "0:-2.5:0.0": 6, "0:-7.5:0.0": 6, "0:2.5:0.0": 6},
    "B": {"90:0.0:2.4": 6, "90:0.0:7.4": 6, "90:0.0:-2.6": 6, "0:5.5:0.6": 5, "0:-1.5:0.1": 6, "0:-7.5:0.1": 6},
    "C": {"90:0.0:-5.4": 6, "90:0.0:-0.4": 5, "90:0.0:4.6": 6, "0:0.5:14.3": 0, "0:7.5:-0.1": 2, "0:-7.5:-0.1": 5},
    "D": {"90:0.0:3.1": 6, "90:0.0:8.1": 6, "90:0.0:13.1": 6, "0:0.5:0.0": 6, "0:-4.5:0.0": 6, "0:5.5:0.0": 6},
    "E": {"90:0.0:3.5": 6, "90:0.0:-1.5": 6, "90:0.0:8.5": 6, "0:0.5:1.1": 6, "0:8.5:0.4": 6, "0:-5.5:1.1": 6},
    "F": {"90:0.0:7.9": 6, "90:11.7:-7.1": 6, "90:0.0:2.9": 6, "0:8.5:0.0": 6, "0:3.5:0.7": 6, "0:14.5:0.0": 3},
    "G": {"90:0.0:-3.3": 6, "90:0.0:1.7": 6, "90:0.0:-8.3": 6, "0:-0.5:0.0": 6, "0:-5.5:0.0": 5, "0:-10.5:-0.1": 6},
    "H": {"90:0.0:13.4": 6, "90:0.0:0.4": 6, "90:0.0:-10.6": 6, "0:0.5:0.0": 6, "0:-4.5:0.0": 6, "0:5.5:0.0": 6},
    "I": {"90:0.0:-0.1": 6, "0:-0.5:0.0": 6, "0:4.5:0.0": 6, "0:-5.5:0.0": 6},
    "J": {"0:-1.0:-5.6": 6, "0:-6.0:-5.4": 0, "0:4.0:-5.6": 6},
    "K": {"90:0.0:13.1": 6, "90:0.0:8.1": 6, "90:0.0:18.1": 6, "0:0.5:8.5": 1, "0:-4.5:5.9": 6, "0:5.5:6.8": 2},
    "L": {"90:0.0:7.5": 6, "90:-22.1:-6.5": 6, "90:0.0:12.5": 6, "0:-5.5:12.4": 6, "0:-0.5:12.4": 6, "0:4.5:12.4": 6},
    "M": {"90:4.3:0.4": 0, "90:5.3:-4.6": 1, "90:5.3:5.4": 1, "0:1.5:0.0": 6, "0:6.5:0.0": 6, "0:-3.5:0.0": 6},
    "N": {"90:0.0:0.4": 0, "90:0.0:11.4": 6, "90:0.0:-11.6": 6, "0:-0.5:0.0": 6, "0:4.5:0.0": 6, "0:-5.5:0.0": 6},
    "O": {"90:0.0:-0.3": 6, "90:0.0:4.7": 6, "90:0.0:-5.3": 6, "0:0.5:0.0": 6, "0:-4.5:0.0": 6, "0:5.5:0.0": 6},
    "P": {"90:9.5:-3.6": 6, "90:0.0:11.4": 6, "90:0.0:6.4": 6, "0:4.5:0.1": 6, "0:9.5:0.0": 6, "0:14.5:0.1": 6},
    "Q": {"90:4.9:9.7": 6, "90:1.6:3.7": 6, "90:5.1:14.7": 6, "0:5.5:0.0": 6, "0:0.5:0.0": 6, "0:10.5:0.0": 6},
    "R": {"90:0.0:5.2": 5, "90:0.0:11.2": 3, "90:0.0:16.2": 6, "0:-1.5:3.6": 3, "0:4.5:3.6": 6, "0:10.5:3.6": 6},
    "S": {"90:0.0:0.3": 6, "90:0.0:5.3": 6, "90:0.0:-4.7": 6, "0:-1.5:-0.1": 5, "0:-7.5:-0.2": 6, "0:3.5:0.2": 3},
    "T": {"90:0.0:-0.3": 6, "90:0.0:4.7": 6, "90:0.0:-5.3": 6, "0:5.5:0.0": 6, "0:0.5:0.0": 5, "0:-4.5:0.0": 6},
    "U": {"90:0.1:1.3": 0, "90:0.1:-4.7": 6, "90:0.1:7.3": 6, "0:0.0:0.0": 6, "0:5.0:0.0": 6, "0:-5.0:0.0": 6},
    "V": {"90:-4.4:0.2": 3, "90:0.0:-5.8": 0, "90:0.0:6.2": 0, "0:1.5:0.0": 6, "0:-3.5:0.0": 6, "0:6.5:0.0": 6},
    "W": {"90:0.0:-1.3": 0, "90:0.0:6.7": 6, "90:0.0:-7.3": 6, "0:-15.5:0.0": 6, "0:-20.5:0.0": 6},
    "X": {"90:0.5:0.4": 4, "90:0.0:14.4": 6, "90:0.0:-14.6": 6, "0:0.5:0.0": 5, "0:-4.5:0.0": 6, "0:5.5:0.0": 6},
    "Y": {"90:-0.9:-0.1": 6, "90:0.0:5.9": 3, "90:0.0:-6.1": 4, "0:-13.5:0.0": 6, "0:5.5:0.0": 6, "0:-18.5:0.0": 6},
    "Z": {"90:0.0:0.0": 6, "90:0.0:5.0": 6, "90:0.0:-5.0": 6, "0:-0.5:0.8": 2, "0:-14.5:0.0": 6, "0:4.5:-3.3": 0},
    "a": {"90:0.0:-1.9": 5, "90:0.0:3.1": 6, "90:0.1:-6.9": 5, "0:-3.7:-0.1": 6, "0:1.3:-0.1": 5, "0:-9.7:-0.1": 6},
    "b": {"90:-7.5:-3.1": 6, "90:0.0:3.9": 4, "90:0.2:9.9": 6, "0:-6.2:0.1": 6, "0:-1.2:0.1": 4, "0:-11.2:0.1": 6},
    "c": {"90:0.0:-3.2": 4, "90:0.0:1.8": 6, "90:0.0:-8.2": 6, "0:0.3:0.0": 0, "0:6.3:-0.1": 3, "0:-8.7:0.0": 5},
    "d": {"90:-7.5:2.9": 6, "90:0.0:-6.1": 6, "90:0.5:-12.1": 6, "0:-6.2:-0.1": 6, "0:-1.2:-0.1": 6, "0:-11.2:-0.1": 6},
    "e": {"90:-0.1:0.9": 5, "90:0.0:-4.1": 6, "90:0.0:5.9": 6, "0:0.3:0.0": 6, "0:-4.7:-0.1": 6, "0:5.3:0.0": 6},
    "f": {"90:0.0:0.0": 6, "90:0.0:5.0": 6, "90:0.0:-5.0": 6, "0:-8.7:2.9": 6, "0:-13.7:2.9": 6, "0:3.3:0.5": 6},
    "g": {"90:0.0:-1.1": 6, "90:0.0:-6.1": 6, "90:0.0:3.9": 6, "0:3.8:-0.1": 6, "0:9.8:-0.1": 6, "0:-1.2:-0.1": 5},
    "h": {"90:0.0:8.3": 6, "90:0.0:2.3": 6, "90:-7.6:-4.7": 6, "0:-2.7:0.0": 6, "0:-7.7:0.0": 6, "0:-12.7:0.0": 6},
    "i": {"90:0.0:0.4": 6, "0:-1.7:0.0": 6, "0:-6.7:0.0": 6, "0:3.3:0.0": 6},
    "j": {"0:-2.8:-4.4": 6, "0:-7.8:-4.4": 6, "0:2.2:-4.4": 6},
    "k": {"90:0.0:10.4": 6, "90:0.0:5.4": 6, "90:0.0:15.4": 6, "0:-3.7:3.5": 5, "0:-8.7:4.3": 3, "0:1.3:0.8": 6},
    "m": {"90:-0.1:0.8": 6, "90:-0.1:5.8": 6, "90:-0.1:-5.2": 5},
    "n": {"90:0.0:0.3": 4, "90:0.0:5.3": 6, "90:-0.1:-4.7": 6, "0:0.9:0.0": 6, "0:-4.1:0.0": 6, "0:-9.1:0.0": 6},
    "o": {"90:0.0:1.3": 6, "90:0.0:-3.7": 6, "90:0.0:6.3": 5, "0:1.3:0.0": 6, "0:-3.7:0.0": 6, "0:6.3:0.0": 5},
    "p": {"90:7.3:-3.1": 6, "90:0.0:3.9": 4, "90:-0.2:9.9": 6, "0:6.0:0.1": 6, "0:1.0:0.0": 6, "0:11.0:0.1": 6},
    "q": {"90:7.3:2.9": 6, "90:0.0:-6.1": 6, "90:-0.5:-12.1": 6, "0:6.1:-0.1": 6, "0:1.1:0.0": 5, "0:11.1:-0.1": 6},
    "r": {"90:-0.5:5.7": 6, "90:-0.1:0.7": 4, "90:-0.5:10.7": 6, "0:-6.1:7.9": 6, "0:3.9:0.0": 4, "0:-11.1:8.6": 2},
    "s": {"90:0.0:0.3": 4, "90:0.0:-4.7": 6, "90:0.0:5.3": 6, "0:-1.7:0.0": 6, "0:-6.7:-0.2": 6, "0:8.3:0.4": 4},
    "t": {"90:0.0:0.3": 6, "90:0.0:-4.7": 6, "90:0.0:5.3": 6, "0:3.5:0.0": 6, "0:-1.5:0.0": 6, "0:8.5:0.0": 6},
    "u": {"90:0.1:-0.7": 4, "90:0.1:-7.7": 6, "90:0.0:5.3": 5, "0:-1.2:0.0": 6, "0:3.8:0.0": 5, "0:8.8:0.0": 6},
    "v": {"90:0.0:-1.5": 1, "90:0.0:4.5": 5, "90:0.0:-7.5": 6, "0:1.4:0.0": 6, "0:6.4:0.0": 6, "0:-3.6:0.0": 6},
    "w": {"90:0.0:-0.2": 3, "90:0.0:4.8": 6, "90:0.0:-8.2": 5, "0:0.4:0.0": 6, "0:5.4:0.0": 6, "0:-4.6:0.0": 6},
    "x": {"90:0.0:-0.2": 6, "90:0.0:10.8": 5, "90:0.0:-11.2": 6, "0:0.4:0.0": 5, "0:-4.6:0.0": 6, "0:5.4:0.0": 6},
    "y": {"90:0.0:1.6": 0, "90:0.0:9.6": 6, "90:0.2:-4.4": 3, "0:3.2:-0.3": 6, "0:8.2:-0.2": 6, "0:-1.8:-0.4": 0},
    "z": {"90:0.0:-0.5": 5, "90:0.0:4.5": 6, "90:0.0:-5.5": 6, "0:-1.6:0.0": 0, "0:-8.6:0.0": 6, "0:9.4:-0.5": 6},
}

__all__ = [
    "CAP_HEIGHT",
    "EXCLUDED_GLYPHS",
    "GLYPHS",
    "Grasp",
    "LOWER",
    "SYMMETRY",
    "SYMMETRY_IOU_THRESHOLD",
    "THICKNESS",
    "UPPER",
    "VOWELS",
    "build_letter",
    "case_of",
    "collision_mesh_path",
    "convex_pieces",
    "extent",
    "footprint",
    "glyph_outline",
    "grasp_key",
    "grasps",
    "has_symmetry",
    "letter_polygon",
    "outline_grasp_candidates",
    "outline_straddles_notch",
    "rasterize",
    "symmetry_iou",
    "tcp_pose",
    "visual_mesh_path",
    "world_zones",
]
