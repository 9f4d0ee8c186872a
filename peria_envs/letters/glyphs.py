"""The letters' glyphs: which glyphs, their outlines in the letter frame, their symmetry classes.

Why generated: the paper's Letters domain needs 3-D letters of both cases; building them from the
DejaVu Sans Bold outlines bundled with matplotlib needs no downloaded assets, and the same outline
drives the visual mesh and the collision shapes (``meshes.py``), the grasp choice
(``grasping.py``) and the symmetry test (here).

Frames.  The *glyph frame* is the font's: x to the right, y up, metres, origin at the centre of the
glyph's ink bounding box.  The *letter frame* (the actor's) lies flat on the table and is rotated
so that at yaw 0 the glyph reads upright in the top-down image: letter +x = glyph up, letter +y =
glyph left (the image's up is the table's +x, the image's left is +y).  The slab spans
z in [0, THICKNESS] (origin on the bottom face, like the bowls'), so a letter resting on the table
has its origin at z = 0.
"""

from __future__ import annotations

import math
import os
import string
from functools import cache, lru_cache

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import MultiPolygon, Polygon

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


def letter_polygon(glyph: str, x: float, y: float, yaw: float) -> Polygon | MultiPolygon:
    """The letter's footprint on the table at pose (x, y, yaw)."""
    return affinity.translate(affinity.rotate(footprint(glyph), yaw, origin=(0, 0), use_radians=True), x, y)


__all__ = [
    "CAP_HEIGHT",
    "EXCLUDED_GLYPHS",
    "GLYPHS",
    "LOWER",
    "SYMMETRY",
    "SYMMETRY_IOU_THRESHOLD",
    "THICKNESS",
    "UPPER",
    "VOWELS",
    "baseline",
    "case_of",
    "extent",
    "font_path",
    "footprint",
    "glyph_outline",
    "has_symmetry",
    "letter_polygon",
    "polygons",
    "rasterize",
    "symmetry_iou",
]
