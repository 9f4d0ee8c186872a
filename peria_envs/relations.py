"""Geometric relations between scene objects, computed from simulator poses.

These are the predicates every success check and every annotation uses, so that what the oracle
says ("the red block is on the blue block") and what the checker accepts agree by construction.
Tolerances (metres) are documented here once.
"""

from __future__ import annotations

import numpy as np

#: A block is on another when its centre is within half the lower block's edge horizontally...
ON_XY_FRACTION = 0.5
#: ...and its centre height is the sum of half edges, within this tolerance.
ON_Z_TOL = 0.012
#: Bowl: centre within this radius of the bowl axis and bottom below the rim.
BOWL_INNER_RADIUS = 0.046
BOWL_RIM = 0.045
#: A block "rests on the table" when its bottom is within this of z = 0.
TABLE_Z_TOL = 0.008
#: A tower counts as standing when each block is tilted less than this (radians).
MAX_TILT = 0.35


def is_on(top, bottom) -> bool:
    """``top`` block rests on ``bottom`` block (footprint centre over the top face, right height)."""
    if top is bottom or top.kind != "block" or bottom.kind != "block":
        return False
    dxy = float(np.linalg.norm(top.xy() - bottom.xy()))
    dz = top.z() - bottom.z()
    return dxy <= ON_XY_FRACTION * bottom.edge and abs(dz - (top.edge + bottom.edge) / 2) <= ON_Z_TOL


def in_bowl(block, bowl) -> bool:
    if block.kind != "block" or bowl.kind != "bowl":
        return False
    dxy = float(np.linalg.norm(block.xy() - bowl.xy()))
    bottom = block.z() - block.edge / 2
    return dxy <= BOWL_INNER_RADIUS and bottom <= BOWL_RIM


def in_zone(block, zone) -> bool:
    if block.kind != "block" or zone.kind != "zone":
        return False
    d = np.abs(block.xy() - zone.xy())
    half = zone.extent[0] / 2
    return bool(d[0] <= half and d[1] <= half)


def on_table(block) -> bool:
    return abs(block.z() - block.edge / 2) <= TABLE_Z_TOL


def tilt(obj) -> float:
    """Angle between the world's up axis and the nearest face normal (a cube may rest on any face)."""
    rot = obj.pose().to_transformation_matrix()[:3, :3]
    return float(np.arccos(np.clip(np.abs(rot[2]).max(), -1.0, 1.0)))


def support_of(block, blocks) -> object | None:
    """The block directly under ``block``, if it rests on one."""
    for other in blocks:
        if is_on(block, other):
            return other
    return None


def stacks(blocks) -> list[list]:
    """Partition blocks into towers, each listed bottom to top (a lone block is a tower of one).

    A block that is neither on the table nor on another block (e.g. in a bowl, tilted, or held)
    forms its own tower of one.
    """
    blocks = list(blocks)
    above: dict[int, object] = {}
    below: dict[int, object] = {}
    for b in blocks:
        s = support_of(b, blocks)
        if s is not None and id(s) not in above:
            above[id(s)] = b
            below[id(b)] = s
    towers = []
    for b in blocks:
        if id(b) in below:
            continue
        tower = [b]
        while id(tower[-1]) in above:
            tower.append(above[id(tower[-1])])
        towers.append(tower)
    return towers


def tower_is_standing(tower) -> bool:
    return on_table(tower[0]) and all(tilt(b) <= MAX_TILT for b in tower)
