"""Geometry the oracles share: grasp yaw choice, free-spot search, action assembly (was ``planning.py``).

All functions read only object poses and attributes (what the simulator knows), and are
deterministic, so an oracle replans the same step from the same state.
"""

from __future__ import annotations

import math

import numpy as np
from shapely.geometry import Polygon, box

from peria_envs import workspace
from peria_envs.workspace import Area

#: Centre-to-centre clearance added to half edges so that open fingers (8 cm span) fit between.
FINGER_CLEARANCE = 0.035
GRID_PITCH = 0.005
#: Where the Letters and VIMA oracles put a shaped object down: its footprint PLACE_GAP from the
#: other footprints, and the open fingers' zones (``grasping.world_zones``) ZONE_MARGIN clear of them.
PLACE_GAP = 0.012
ZONE_MARGIN = 0.004


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def area_box(area: Area) -> Polygon:
    """``area`` as a shapely rectangle (for tests against footprints)."""
    return box(area.x_min, area.y_min, area.x_max, area.y_max)


def face_yaw(obj) -> float:
    """Block yaw folded into [-pi/4, pi/4] (a cube looks the same every quarter turn)."""
    return (obj.yaw() + math.pi / 4) % (math.pi / 2) - math.pi / 4


def _closing_clearance(xy: np.ndarray, yaw: float, others, self_obj=None) -> float:
    """Free distance along the finger-closing axis before hitting another object's footprint."""
    axis = np.array([-math.sin(yaw), math.cos(yaw)])
    perp = np.array([math.cos(yaw), math.sin(yaw)])
    best = 1.0
    for o in others:
        if o is self_obj or o.kind == "zone":
            continue
        d = o.xy() - xy
        along, across = abs(float(d @ axis)), abs(float(d @ perp))
        half = max(o.extent[0], o.extent[1]) / 2
        if across < half + 0.015:
            best = min(best, along - half)
    return best


#: Panda hand footprint (half sizes, metres) along and across the finger-closing axis, and the
#: height of the hand's underside above the TCP (the fingers are this long).
HAND_HALF_ALONG = 0.105
HAND_HALF_ACROSS = 0.035
FINGER_LENGTH = 0.045


def top_z(obj) -> float:
    return obj.z() + obj.extent[2] / 2 if obj.kind == "block" else obj.z() + obj.extent[2]


def hand_collides(xy: np.ndarray, yaw: float, tcp_z: float, others, exclude=()) -> bool:
    """Would the hand body (not the fingers) hit an object taller than its underside?"""
    axis = np.array([-math.sin(yaw), math.cos(yaw)])
    perp = np.array([math.cos(yaw), math.sin(yaw)])
    underside = tcp_z + FINGER_LENGTH
    for o in others:
        if o in exclude or o.kind == "zone" or top_z(o) < underside:
            continue
        d = o.xy() - xy
        half = max(o.extent[0], o.extent[1]) / 2 * math.sqrt(2)
        if abs(float(d @ axis)) < HAND_HALF_ALONG + half and abs(float(d @ perp)) < HAND_HALF_ACROSS + half:
            return True
    return False


def grasp_yaw(obj, others) -> float:
    """Of the two face-aligned grasps of a block, the one with room for fingers and hand."""
    base = face_yaw(obj)
    options = [base, wrap_angle(base + math.pi / 2)]
    tcp_z = top_z(obj) - 0.02
    return max(
        options,
        key=lambda y: (not hand_collides(obj.xy(), y, tcp_z, others, (obj,)), _closing_clearance(obj.xy(), y, others, obj), -abs(y)),
    )


def clearance_ok(xy: np.ndarray, edge: float, others, exclude=()) -> bool:
    for o in others:
        if o in exclude or o.kind == "zone":
            continue
        need = (edge + max(o.extent[0], o.extent[1])) / 2 + FINGER_CLEARANCE
        if o.kind == "bowl":
            need = o.extent[0] / 2 + edge / 2 + 0.03
        if float(np.linalg.norm(o.xy() - xy)) < need:
            return False
    return True


#: the gap free_spot keeps between a block's footprint and its region's border (metres)
FREE_SPOT_MARGIN = 0.005


def free_spot(
    region: Area, edge: float, others, exclude=(), margin: float = FREE_SPOT_MARGIN, order: str = "pack"
) -> np.ndarray | None:
    """A deterministic free place for a block of ``edge`` inside ``region``.

    ``order="pack"`` scans a fine grid from the region corner nearest the robot's left, in rows, so
    that successive placements pack the region; ``order="center"`` takes the free spot nearest the
    region's centre (for a tower base: away from edges the arm reaches poorly).
    """
    lo_x, hi_x = region.x_min + edge / 2 + margin, region.x_max - edge / 2 - margin
    lo_y, hi_y = region.y_min + edge / 2 + margin, region.y_max - edge / 2 - margin
    lo_x, hi_x = max(lo_x, workspace.X_MIN + edge / 2), min(hi_x, workspace.X_MAX - edge / 2)
    lo_y, hi_y = max(lo_y, workspace.Y_MIN + edge / 2), min(hi_y, workspace.Y_MAX - edge / 2)
    if lo_x > hi_x or lo_y > hi_y:
        return None
    xs = np.arange(lo_x, hi_x + 1e-9, GRID_PITCH)
    ys = np.arange(hi_y, lo_y - 1e-9, -GRID_PITCH)
    cands = [np.array([x, y]) for x in xs for y in ys]
    if order == "center":
        c = np.array([(lo_x + hi_x) / 2, (lo_y + hi_y) / 2])
        cands.sort(key=lambda p: float(np.linalg.norm(p - c)))
    for p in cands:
        if clearance_ok(p, edge, others, exclude) and not (
            hand_collides(p, 0.0, edge / 2, others, exclude) and hand_collides(p, math.pi / 2, edge / 2, others, exclude)
        ):
            return p
    return None


def place_yaw(xy: np.ndarray, others, exclude=(), tcp_z: float = 0.02, base: float = 0.0) -> float:
    """Place yaw (``base`` or a quarter turn from it) with room for fingers and hand."""
    rest = [o for o in others if o not in exclude]
    options = (wrap_angle(base), wrap_angle(base + math.pi / 2))
    return max(options, key=lambda y: (not hand_collides(xy, y, tcp_z, rest), _closing_clearance(xy, y, rest)))


def pick_place_action(pick_xy, pick_yaw: float, place_xy, place_yaw_: float) -> np.ndarray:
    return np.array(
        [pick_xy[0], pick_xy[1], wrap_angle(pick_yaw), place_xy[0], place_xy[1], wrap_angle(place_yaw_)],
        dtype=np.float32,
    )
