"""Packing VIMA objects into a base: placement regions, flat and stacked spots, the dry-run plan.

Pure geometry of ``peria_envs.vima.shapes`` (no scene): the "same texture / shape" oracle
(``oracles/vima_same.py``) searches spots with :func:`flat_spot` and :func:`stacked_spot`, and the
episode sampler (``tasks/vima/same.py``) packs the drawn shapes with :func:`pack` beforehand and
lowers the count to what the base holds (:func:`capacity`), so every episode is solvable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from shapely import affinity, prepared
from shapely.geometry import Point, Polygon, box
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from peria_envs import assets
from peria_envs.letters import grasping
from peria_envs.oracles.geometry import PLACE_GAP, ZONE_MARGIN
from peria_envs.vima import shapes

#: Objects the oracle may pile up inside a base (a flat one and two on top); in a bowl two: on
#: its sloped floor a third object tilts on its pile or takes the spot another one needs
#: (``tests/test_env_regressions.py``).
MAX_LAYERS = 3
MAX_LAYERS_BOWL = 2


def max_layers(base_shape: str) -> int:
    """How many objects a pile in ``base_shape`` may hold."""
    return MAX_LAYERS_BOWL if base_shape == "bowl" else MAX_LAYERS


#: Shapes never stacked, nor stacked on: a ring's 192 convex collision pieces make ring-on-ring
#: contact slow (about a minute of simulation per primitive) and slippery (measured: the lower
#: ring was knocked out of the bowl).
NO_STACK = frozenset({"ring"})
#: Grid step (metres) and yaw steps of the in-base placement search.
SPOT_STEP = 0.01
SPOT_YAWS = tuple(k * math.pi / 4 for k in range(8))
#: Footprints keep this far inside the walls.
WALL_GAP = 0.006
#: Grasps within this distance (metres) of the object's centre count as centred (bowls, piles).
CENTRED_GRASP = 0.012
#: How far past the contacts the pads must open to let an object go (bowl floors, see release_zones).
RELEASE_OPEN = 0.008


@dataclass(frozen=True)
class BaseRegions:
    """Where a base accepts objects, in its own frame.

    ``floor``: the region a flat object's footprint must lie in; ``fingers``: the region the open
    fingers must stay in when placing flat (None: no walls to hit); ``fingers_stacked``: the same
    for an object put on top of another (the fingers are then above low walls).
    """

    floor: BaseGeometry
    fingers: BaseGeometry | None
    fingers_stacked: BaseGeometry | None
    release_only: bool = False  # flat: only the fingers' release opening must clear the walls


def base_regions(base_shape: str) -> BaseRegions:
    """The placement regions of a base (``peria_envs.vima.shapes`` geometry)."""
    h = shapes.BASE_SIZE / 2
    if base_shape == "container":
        r = h - shapes.CONTAINER_WALL - WALL_GAP
        sq = box(-r, -r, r, r)
        return BaseRegions(sq, sq, None)
    if base_shape == "frame":
        r = h - shapes.FRAME_BORDER - WALL_GAP
        sq = box(-r, -r, r, r)
        return BaseRegions(sq, sq, None)
    if base_shape == "pallet":
        return BaseRegions(box(-h + WALL_GAP, -h + WALL_GAP, h - WALL_GAP, h - WALL_GAP), None, None)
    if base_shape == "pan":
        disc = Point(0, 0).buffer(h - shapes.PAN_WALL - WALL_GAP, 48)
        return BaseRegions(disc, disc, None)
    if base_shape == "bowl":
        # floor radius at the bottom, the sloped wall a little wider at finger height, wider still
        # one layer up (below the rim)
        floor = shapes.BASE_SHAPES["bowl"].inner
        rim = shapes.BOWL_DIAMETER / 2 - assets.BOWL_WALL - WALL_GAP / 3
        return BaseRegions(Point(0, 0).buffer(floor, 48), Point(0, 0).buffer(floor + 0.005, 48),
                           Point(0, 0).buffer(rim, 48), release_only=True)
    raise ValueError(f"{base_shape!r} is not a base")


def centred_grasps(shape: str, prefer=None) -> list:
    """The shape's grasps, those holding it within ``CENTRED_GRASP`` of its centre first.

    Why: an object held far from its centre (a cross by one arm) swings in the fingers and lands
    off target; on the table that is harmless, on a bowl's sloped floor or a pile it is not
    (measured: a cross ended on the bowl wall).  ``prefer(g)`` (False first) orders within each group.
    """
    return sorted(shapes.grasps(shape), key=lambda g: (math.hypot(*g.offset) > CENTRED_GRASP, prefer(g) if prefer else 0))


def release_zones(grasp, x: float, y: float, yaw: float) -> list[BaseGeometry]:
    """World regions the pads sweep opening ``RELEASE_OPEN`` past the contacts (enough to let go).

    Why: a bowl's sloped wall leaves no room for the fully open fingers at its floor, but the
    executor only needs the pads off the object to release it; the wall stops them beyond that.
    """
    a, n = grasp.axes()
    o = np.asarray(grasp.offset)
    w = grasping.PAD_HALF_WIDTH
    zones = []
    for sign, inner in ((1.0, grasp.hi), (-1.0, -grasp.lo)):
        outer = inner + RELEASE_OPEN + grasping.PAD_THICKNESS
        pts = [o + sign * a * s_ + n * t for s_, t in ((inner, -w), (outer, -w), (outer, w), (inner, w))]
        zones.append(_to_world(Polygon(pts), x, y, yaw))
    return zones


def _to_world(geom: BaseGeometry | None, x: float, y: float, yaw: float) -> BaseGeometry | None:
    if geom is None:
        return None
    return affinity.translate(affinity.rotate(geom, yaw, origin=(0, 0), use_radians=True), x, y)


@dataclass(frozen=True)
class Spot:
    """A placement found in a base: object pose, the grasp to use, and the object it rests on."""

    x: float
    y: float
    yaw: float
    grasp: object
    support: int | None = None  # index (caller's numbering) of the object it is stacked on


def flat_spot(
    shape: str, base_shape: str, base_pose: tuple[float, float, float], occupied: list[BaseGeometry],
    pick_ok=None, prefer=None, place_ok=None, at: tuple[float, float, float] | None = None,
    gap: float = PLACE_GAP,
) -> Spot | None:
    """A pose for ``shape`` resting on the base floor, clear of ``occupied`` footprints.

    Candidates are scanned from the walls inwards (so later objects still fit), yaw in 45-degree
    steps; a candidate needs a grasp whose open fingers stay inside the walls and clear of the
    others, and that ``pick_ok(grasp)`` accepts (the pick side, checked by the caller); grasps for
    which ``prefer(grasp)`` is False are tried first.  Placements that ``place_ok(grasp, x, y,
    yaw)`` accepts come first: the first of them is returned, else the first placement that
    passed every other test (one scan for both).  ``at`` = (u, v, yaw) in the base's frame
    tests that one placement only; ``gap`` is the room kept to ``occupied``.
    """
    bx, by, byaw = base_pose
    regions = base_regions(base_shape)
    floor_w = prepared.prep(_to_world(regions.floor, bx, by, byaw))
    fingers_w = _to_world(regions.fingers, bx, by, byaw)
    fingers_p = prepared.prep(fingers_w) if fingers_w is not None else None
    occ = unary_union(occupied) if occupied else None
    occ_buf = prepared.prep(occ.buffer(gap)) if occ is not None else None
    occ_p = prepared.prep(occ) if occ is not None else None
    x0, y0, x1, y1 = regions.floor.bounds
    n = int(max(x1, y1, -x0, -y0) / SPOT_STEP)
    ticks = [round(k * SPOT_STEP, 6) for k in range(-n, n + 1)]  # symmetric, through the centre
    pts = [(u, v) for u in ticks for v in ticks if regions.floor.contains(Point(u, v))]
    # walls inwards, so that later objects still fit; a bowl holds one flat object: centre first,
    # which leaves the fingers room to stack the next one on it
    sign = 1.0 if regions.release_only else -1.0
    pts.sort(key=lambda p: (sign * round(math.hypot(*p), 4), p))
    yaws = SPOT_YAWS
    if at is not None:
        pts, yaws = [(at[0], at[1])], (at[2],)
    occ_core = occ_p
    outline = shapes.spec(shape).outline
    order = centred_grasps(shape, prefer) if regions.release_only else sorted(
        shapes.grasps(shape), key=lambda g: prefer(g) if prefer else 0)
    fallback = None
    rotated = [affinity.rotate(outline, byaw + a, origin=(0, 0), use_radians=True) for a in yaws]
    c, s = math.cos(byaw), math.sin(byaw)
    for u, v in pts:
        wx, wy = bx + c * u - s * v, by + s * u + c * v
        if not shapes.contains(base_shape, (bx, by), byaw, (wx, wy)):
            continue
        if occ_core is not None and occ_core.contains(Point(wx, wy)):
            continue  # centred on another object: no shape clears it (cheap pre-test)
        for k, rot in enumerate(rotated):
            fp = affinity.translate(rot, wx, wy)
            if not floor_w.contains(fp) or (occ_buf is not None and occ_buf.intersects(fp)):
                continue
            yaw = byaw + yaws[k]
            for g in order:
                zones = grasping.world_zones(g, wx, wy, yaw, ZONE_MARGIN)
                walls = release_zones(g, wx, wy, yaw) if regions.release_only else zones
                if fingers_p is not None and not all(fingers_p.contains(z) for z in walls):
                    continue
                if occ_p is not None and any(occ_p.intersects(z) for z in zones):
                    continue
                if pick_ok is not None and not pick_ok(g):
                    continue
                if place_ok is not None and not place_ok(g, wx, wy, yaw):
                    fallback = fallback or Spot(wx, wy, yaw, g)
                    continue
                return Spot(wx, wy, yaw, g)
    return fallback


def stacked_spot(
    shape: str, base_shape: str, base_pose: tuple[float, float, float], support_xy, support_yaw: float,
    pick_ok=None, prefer=None, place_ok=None, neighbours: list[BaseGeometry] = (),
) -> Spot | None:
    """A pose for ``shape`` on top of an object lying at ``support_xy`` in the base
    (``pick_ok``, ``prefer``, ``place_ok`` as in :func:`flat_spot`).

    The object (with ``PLACE_GAP``) and the open fingers must also clear ``neighbours``, the
    footprints of the objects beside the pile: both come down to the top of the pile, level with
    a flat neighbour's top or below a piled one's (an object put, turned, on one pile in a bowl
    knocked the top off the pile beside it; ``tests/test_env_regressions.py``).
    """
    bx, by, byaw = base_pose
    regions = base_regions(base_shape)
    fingers = _to_world(regions.fingers_stacked, bx, by, byaw)
    sx, sy = float(support_xy[0]), float(support_xy[1])
    order = centred_grasps(shape, prefer)
    others = unary_union(list(neighbours)) if len(neighbours) else None
    beside = prepared.prep(others) if others is not None else None
    near = prepared.prep(others.buffer(PLACE_GAP)) if others is not None else None
    fallback = None
    for a in SPOT_YAWS:
        yaw = support_yaw + a
        if near is not None and near.intersects(shapes.footprint(shape, sx, sy, yaw)):
            continue
        for g in order:
            if regions.release_only:
                zones = release_zones(g, sx, sy, yaw)
            else:
                zones = grasping.world_zones(g, sx, sy, yaw, ZONE_MARGIN)
            if fingers is not None and not all(fingers.contains(z) for z in zones):
                continue
            if beside is not None and any(beside.intersects(z) for z in grasping.world_zones(g, sx, sy, yaw, ZONE_MARGIN)):
                continue
            if pick_ok is not None and not pick_ok(g):
                continue
            if place_ok is not None and not place_ok(g, sx, sy, yaw):
                fallback = fallback or Spot(sx, sy, yaw, g)
                continue
            return Spot(sx, sy, yaw, g)
    return fallback


def pack(base_shape: str, shapes_in_order: list[str]) -> list[Spot | None]:
    """Dry run of the oracle's packing: where each shape would go in an empty base at the origin.

    Flat while anything fits, then stacked on the flat ones, lowest pile first, up to
    ``max_layers(base_shape)``; None once full.  A stacked spot's ``support`` is the index of
    its pile's flat object.  The live oracle follows this plan where it still fits
    (``PutSameOracle.planned_spot``).
    """
    return list(_pack(base_shape, tuple(shapes_in_order)))


#: pack() results by (base, shapes); every prefix of a packed list is stored too, since the
#: packing is sequential (the sampler packs the drawn list and the oracle then asks for its prefix)
_PACKS: dict[tuple[str, tuple[str, ...]], tuple[Spot | None, ...]] = {}


def _pack(base_shape: str, shapes_in_order: tuple[str, ...]) -> tuple[Spot | None, ...]:
    key = (base_shape, shapes_in_order)
    if key not in _PACKS:
        out = _pack_uncached(base_shape, shapes_in_order)
        for n in range(1, len(out) + 1):
            _PACKS.setdefault((base_shape, shapes_in_order[:n]), out[:n])
    return _PACKS[key]


def _pack_uncached(base_shape: str, shapes_in_order: tuple[str, ...]) -> tuple[Spot | None, ...]:
    out: list[Spot | None] = []
    flat: list[tuple[int, Spot]] = []
    layers: dict[int, int] = {}
    for i, shape in enumerate(shapes_in_order):
        # every object put so far, piled ones too: the oracle's live check (spot_in) counts an
        # object overhanging its pile as well, and an L-shape overhanging the triangle it lies on
        # takes room a letter's fingers need (test_vima_same.py::test_packing_capacity_and_regions)
        occupied = [shapes.footprint(shapes_in_order[j], sp.x, sp.y, sp.yaw) for j, sp in enumerate(out) if sp is not None]
        spot = flat_spot(shape, base_shape, (0.0, 0.0, 0.0), occupied)
        if spot is not None:
            flat.append((i, spot))
            layers[i] = 1
            out.append(spot)
            continue
        spot = None
        for j, sp in sorted(flat, key=lambda f: (layers[f[0]], f[0])):
            if layers[j] >= max_layers(base_shape) or shape in NO_STACK or shapes_in_order[j] in NO_STACK:
                continue
            beside = [shapes.footprint(shapes_in_order[k], o.x, o.y, o.yaw) for k, o in enumerate(out)
                      if o is not None and k != j and o.support != j]
            spot = stacked_spot(shape, base_shape, (0.0, 0.0, 0.0), (sp.x, sp.y), sp.yaw, neighbours=beside)
            if spot is not None:
                layers[j] += 1
                spot = Spot(spot.x, spot.y, spot.yaw, spot.grasp, j)
                break
        out.append(spot)
    return tuple(out)


def capacity(base_shape: str, shapes_in_order: list[str]) -> int:
    """How many of ``shapes_in_order`` (a prefix) the oracle can pack into an empty base."""
    return _capacity(base_shape, tuple(shapes_in_order))


def _capacity(base_shape: str, shapes_in_order: tuple[str, ...]) -> int:
    n = 0
    for spot in _pack(base_shape, shapes_in_order):
        if spot is None:
            break
        n += 1
    return n


__all__ = [
    "BaseRegions", "CENTRED_GRASP", "MAX_LAYERS", "MAX_LAYERS_BOWL", "NO_STACK", "RELEASE_OPEN", "SPOT_STEP", "SPOT_YAWS",
    "Spot", "WALL_GAP", "base_regions", "capacity", "centred_grasps", "flat_spot", "max_layers", "pack", "release_zones",
    "stacked_spot",
]
