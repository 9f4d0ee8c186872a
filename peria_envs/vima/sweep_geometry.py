"""Footprints of the sweep tasks: blocks (ideal and as simulated), the blade's swept area, rectangles.

Pure shapely geometry shared by the sweep tasks (``tasks/vima/sweep.py``: zones, success) and
their oracle (``oracles/sweep.py``: corridors, clearing pushes).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from shapely import affinity
from shapely.geometry import Polygon, box

from peria_envs.executors.push import SPATULA
from peria_envs.vima.sweep_assets import SMALL_BLOCK_EDGE

EDGE = SMALL_BLOCK_EDGE
#: Conservative radius of a block's footprint (half diagonal); the blade's half width and half thickness.
RADIUS = EDGE * math.sqrt(2) / 2
BLADE_HALF = SPATULA.blade_width / 2
BLADE_T2 = SPATULA.blade_thickness / 2


def rect(x0: float, x1: float, y0: float, y1: float) -> Polygon:
    return box(min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))


def block_footprint(xy, yaw: float, edge: float = EDGE) -> Polygon:
    """A block's footprint as a rotated square (blocks on the table stay face-up when pushed)."""
    c, s = math.cos(yaw), math.sin(yaw)
    h = edge / 2
    pts = [(xy[0] + c * dx - s * dy, xy[1] + s * dx + c * dy) for dx, dy in ((-h, -h), (h, -h), (h, h), (-h, h))]
    return Polygon(pts)


def blade_sweep(start: np.ndarray, end: np.ndarray) -> Polygon:
    """The table area the blade covers from its start to its end (2 mm wider, 5 mm deeper)."""
    d = (end - start) / max(float(np.linalg.norm(end - start)), 1e-9)
    n = np.array([-d[1], d[0]]) * (BLADE_HALF + 0.002)  # the lanes keep 5 mm from the side walls
    back = d * (BLADE_T2 + 0.005)
    return Polygon([tuple(start - back + n), tuple(end + back + n), tuple(end + back - n), tuple(start - back - n)])


def swept_hull(fp: Polygon, shift: np.ndarray) -> Polygon:
    """The area a footprint covers while translated by ``shift``."""
    return fp.union(affinity.translate(fp, float(shift[0]), float(shift[1]))).convex_hull


def mover_path(fp: Polygon, shift: np.ndarray, margin: float) -> Polygon:
    """Where a footprint goes, translated by ``shift``, beyond itself and ``margin`` around it:
    a neighbour touching the block is in its way only if the block moves into it, not when it
    slides away along their shared face."""
    return swept_hull(fp, shift).difference(fp.buffer(margin))


def actor_footprint(obj: Any) -> Polygon:
    """The convex hull of a block's 8 corners projected on the table (tilted blocks too)."""
    pose = obj.pose()
    rot = pose.to_transformation_matrix()[:3, :3]
    h = obj.extent[0] / 2
    corners = [np.asarray(pose.p) + rot @ np.array([sx, sy, sz]) * h for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    return Polygon([(float(c[0]), float(c[1])) for c in corners]).convex_hull


__all__ = [
    "BLADE_HALF", "BLADE_T2", "EDGE", "RADIUS", "actor_footprint", "blade_sweep", "block_footprint", "mover_path", "rect",
    "swept_hull",
]
