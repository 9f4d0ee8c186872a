"""VIMA-BENCH "same texture" / "same shape" tasks: put every object that matches a base into it.

``PutSameTextfromGoal`` follows VIMA's ``same_texture`` (``SameColor``): the referenced base has a
base texture T and the matching dragged objects wear T (any shape); distractors wear other dragged
textures.  ``PutSameShapefromGoal`` follows VIMA's ``same_profile`` (``SameProfile``): "the same
shape as {base}" means the same *profile class* (``ShapeSpec.profile``: a container, frame or
pallet is ``square_like``, a bowl or pan ``circle_like``), so the matching objects are the dragged
shapes of the base's profile (block / ring / round) and distractors have any other profile.  This
is VIMA's rule; a base and a dragged object never share a shape name, so matching names is not an
option.

Both: 1-2 bases (the second has another texture and, for the shape task, preferably the other
profile), 2-8 matching objects with one base and 2-3 with two (two 21 cm bases leave too little
table for more), 1-3 distractors, at most 9 dragged objects, nothing starts inside a base (VIMA
rejects such layouts).  Success iff exactly the matching objects have their centre inside the
referenced base (VIMA's containment test, ``VimaEnv.inside``); a distractor inside fails it, and
the oracle takes it out again.  The oracle packs objects flat inside the base where they fit with
the open fingers clear of walls and neighbours, and piles them (3 high at most, 2 in a bowl) on a
matching object already inside where nothing fits flat; the episode sampler packs the same shapes
beforehand and lowers the count to what the base holds, so every sampled
episode is solvable.  Horizon = number of matching objects: 2-8, the catalog's range (a 21 cm
container or frame holds 8 of most shapes, 3 flat with piles on them; a bowl far fewer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from shapely import affinity, prepared
from shapely.geometry import Point, Polygon, box
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from peria_envs import assets, planning, workspace
from peria_envs.base_env import SceneObject
from peria_envs.letters import glyphs
from peria_envs.planning import PLACE_GAP, ZONE_MARGIN
from peria_envs.registration import peria_env
from peria_envs.tasks.common import LayoutError, OracleStep
from peria_envs.tasks.vima_common import VimaEnv, VimaObjectSpec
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
#: Matching objects an episode samples before the base's capacity lowers the count.
MATCH_RANGE = (2, 8)
DISTRACTOR_RANGE = (1, 3)
#: At most this many dragged objects on the table (the layout keeps 3 cm between footprints).
MAX_DRAGGED = 9
#: With a second base on the table (two 21 cm bases cover half of it) the scene keeps at most
#: TWO_BASES_MATCH matching and TWO_BASES_DRAGGED dragged objects, so that a layout exists.
TWO_BASES_MATCH = 3
TWO_BASES_DRAGGED = 4
#: Grid step (metres) and yaw steps of the in-base placement search.
SPOT_STEP = 0.01
SPOT_YAWS = tuple(k * math.pi / 4 for k in range(8))
#: An object counts as resting on the base floor below this height above it (else it is stacked).
FLAT_Z = 0.015
#: An object whose bottom is higher than this lies on something (a base floor is lower): the open
#: fingers pass above the table-level neighbours where it lies.
RAISED_Z = 0.02
#: Footprints keep this far inside the walls.
WALL_GAP = 0.006
#: The live oracle keeps a planned spot (``pack``) if its footprint keeps PLACE_GAP less this
#: from the objects already put: they settle a few millimetres off their planned spots.
PLAN_SETTLE = 0.004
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
    w = glyphs.PAD_HALF_WIDTH
    zones = []
    for sign, inner in ((1.0, grasp.hi), (-1.0, -grasp.lo)):
        outer = inner + RELEASE_OPEN + glyphs.PAD_THICKNESS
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
                zones = glyphs.world_zones(g, wx, wy, yaw, ZONE_MARGIN)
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
                zones = glyphs.world_zones(g, sx, sy, yaw, ZONE_MARGIN)
            if fingers is not None and not all(fingers.contains(z) for z in zones):
                continue
            if beside is not None and any(beside.intersects(z) for z in glyphs.world_zones(g, sx, sy, yaw, ZONE_MARGIN)):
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
    (``_PutSameEnv.planned_spot``).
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


class _PutSameEnv(VimaEnv):
    """Shared sampling, success check and oracle of the two tasks; subclasses pick the attribute."""

    ATTRIBUTE = ""  # "texture" or "shape"
    HORIZON = MATCH_RANGE
    VIMA_NAMES = {"base": "base_obj"}

    # ------------------------------------------------------------------ sampling
    def _sample_objects(self, rng: np.random.Generator) -> list[VimaObjectSpec]:
        attrs = self.vima_attributes()
        for _ in range(100):
            specs = self._draw_specs(rng, attrs)
            if specs is not None:
                return specs
        raise RuntimeError(f"{type(self).__name__}: no packable object set at level {self.level}")  # pragma: no cover

    def _draw_specs(self, rng: np.random.Generator, attrs: dict) -> list[VimaObjectSpec] | None:
        raise NotImplementedError

    @staticmethod
    def _fit(base_shape: str, match_shapes: list[str]) -> list[str] | None:
        """The longest packable prefix of ``match_shapes`` if it has 2 or more objects."""
        n = capacity(base_shape, match_shapes)
        return match_shapes[:n] if n >= MATCH_RANGE[0] else None

    def packing(self) -> list[Spot | None]:
        """The dry-run plan of the matching objects in the target base (in its frame, by index)."""
        return pack(self.target_base().attrs["shape"], [o.attrs["shape"] for o in self.matching()])

    def _sample(self, rng: np.random.Generator) -> None:
        order = sorted(range(len(self.object_specs)), key=lambda i: (not self.object_specs[i].is_base, i))
        for i in order:
            spec = self.object_specs[i]
            if spec.is_base:
                x, y, yaw = self.sample_pose(rng, spec.shape, gap=0.03)
            else:
                x, y, yaw = self.sample_pose(rng, spec.shape)
            self.put(i, x, y, yaw)
            if spec.shape not in shapes.BASE_SHAPES and any(self.inside(self._obj(i), b) for b in self.bases()):
                raise LayoutError("a dragged object starts inside a base")  # pragma: no cover
        if not all(self.graspable(o) for o in self.matching()):
            raise LayoutError("a matching object starts where no grasp clears its neighbours and the base walls")
        base = self.target_base()
        self.prompt_assets["base"] = self.object_asset(base)
        match = self.matching()
        self.horizon = len(match)
        self.slots = {
            "base_id": base.id,
            "base_texture": base.attrs["texture"],
            "base_shape": base.attrs["shape"],
            "matching": ", ".join(o.id for o in match),
        }

    def _obj(self, index: int) -> SceneObject:
        return next(o for o in self.objects if o.attrs["index"] == index)

    # ------------------------------------------------------------------ roles
    def target_base(self) -> SceneObject:
        """The base the prompt shows (role "base")."""
        return next(o for o in self.objects if o.attrs["role"] == "base")

    def matching(self) -> list[SceneObject]:
        """The dragged objects that belong in the target base (role "dragged"), by index."""
        return [o for o in self.objects if o.attrs["role"] == "dragged"]

    # ------------------------------------------------------------------ success
    def _check_success(self) -> tuple[bool, float]:
        base = self.target_base()
        want = {o.id for o in self.matching()}
        inside = {o.id for o in self.dragged() if self.inside(o, base)}
        success = inside == want
        good, bad = len(inside & want), len(inside - want)
        progress = 1.0 if success else max(0.0, min(0.99, (good - bad) / max(len(want), 1)))
        return success, progress

    # ------------------------------------------------------------------ oracle
    def name_of(self, obj: SceneObject) -> str:
        """``describe`` plus the quadrant when another object has the same texture and shape."""
        text = self.describe(obj)
        twins = [o for o in self.objects if o is not obj and self.describe(o) == text]
        if twins:
            quad = next((q for q in workspace.QUADRANTS if workspace.AREAS[q].contains(*obj.xy())), None)
            if quad is not None and not any(workspace.AREAS[quad].contains(*o.xy()) for o in twins):
                text += f" in the {quad}"
        return text

    def describe_ref(self, obj: SceneObject) -> str:
        return self.name_of(obj)

    def _floor_z(self, base: SceneObject) -> float:
        return float(base.z()) + _FLOOR.get(base.attrs["shape"], 0.0)

    def _above(self, obj: SceneObject) -> list[SceneObject]:
        """Dragged objects resting on ``obj`` (higher, footprints overlapping)."""
        fp = self.footprint(obj)
        return [o for o in self.dragged() if o is not obj and o.z() > obj.z() + FLAT_Z and self.footprint(o).intersects(fp)]

    def _pick_ok(self, obj: SceneObject):
        """A predicate on grasps: the open fingers clear the neighbours where ``obj`` lies now,
        and the walls of the bases it lies outside of, where some grasp does.

        Why the walls: the fingers come down to the table, and a base's wall or rim stops the
        outer one (a letter V 5 cm from a container's wall, whose three grasps all close along
        one axis, missed all three in a row, and then none was left to try;
        ``tests/test_env_regressions.py``).
        """
        if obj.z() > RAISED_Z:  # on top of something: the fingers are above the neighbours
            return lambda g: not self.grasp_missed(obj, g)
        usable, off_walls = self._pick_grasps(obj)
        allowed = off_walls or usable
        return lambda g: g in allowed

    def _pick_grasps(self, obj: SceneObject) -> tuple[list, list]:
        """``obj``'s grasps (less those that missed it here) whose open fingers clear the
        neighbours where it lies, and those of them that also clear the walls of the bases it
        lies outside of."""
        ox, oy, oyaw = float(obj.xy()[0]), float(obj.xy()[1]), obj.yaw()
        here, walls = self._obstacle_union((obj,)), self.walls_at(ox, oy)
        here_p = prepared.prep(here) if here is not None else None
        walls_p = prepared.prep(walls) if walls is not None else None

        def clear(g, of) -> bool:
            return of is None or not any(of.intersects(z) for z in glyphs.world_zones(g, ox, oy, oyaw, ZONE_MARGIN))

        usable = [g for g in shapes.grasps(obj.attrs["shape"]) if not self.grasp_missed(obj, g) and clear(g, here_p)]
        return usable, [g for g in usable if clear(g, walls_p)]

    def layer(self, obj: SceneObject, base: SceneObject) -> int:
        """1 for an object on the base floor, 2 on top of one, ... (from its height)."""
        return 1 + max(0, int(round((obj.z() - self._floor_z(base)) / shapes.THICKNESS)))

    def walls_at(self, x: float, y: float):
        """The footprints of the bases that (x, y) is not inside (None if none): a finger coming
        down there must miss them (see ``_pick_ok``)."""
        walls = [self.footprint(b) for b in self.bases()
                 if not shapes.contains(b.attrs["shape"], tuple(float(v) for v in b.xy()), b.yaw(), (x, y))]
        return unary_union(walls) if walls else None

    def grasp_for(self, obj: SceneObject, x: float, y: float, yaw: float, exclude: tuple[SceneObject, ...] = ()):
        """``VimaEnv.grasp_for`` with the base walls as obstacles: the fingers clear the bases
        at the pick (unless ``obj`` lies inside one) and at (x, y) (unless that is inside one).
        A raised object's pick side is free (``RAISED_Z``).

        Why: this chooses the free spots of ``step_away`` (and the recovery benchmark's
        perturbations), and a spot beside a wall where no grasp's fingers miss it cannot be left
        again (see ``_pick_ok``).
        """
        ox, oy = (float(v) for v in obj.xy())
        here = None if obj.z() > RAISED_Z else self._obstacle_union((obj, *exclude))
        there = self._obstacle_union((obj, *exclude))
        pick_walls, place_walls = self.walls_at(ox, oy), self.walls_at(x, y)
        if obj.z() <= RAISED_Z and pick_walls is not None:
            here = pick_walls if here is None else here.union(pick_walls)
        if place_walls is not None:
            there = place_walls if there is None else there.union(place_walls)
        fits = [
            g for g in self.grasps_of(obj)
            if (here is None or not any(z.intersects(here) for z in glyphs.world_zones(g, ox, oy, obj.yaw(), ZONE_MARGIN)))
            and (there is None or not any(z.intersects(there) for z in glyphs.world_zones(g, x, y, yaw, ZONE_MARGIN)))
        ]
        return self.prefer_hand_clear(fits, obj, x, y, yaw, exclude)

    def graspable(self, obj: SceneObject) -> bool:
        """Whether some grasp of ``obj`` clears its neighbours and the base walls where it lies."""
        return bool(self._pick_grasps(obj)[1])

    def spot_in(self, obj: SceneObject, base: SceneObject) -> Spot | None:
        """Where the oracle puts ``obj`` in ``base`` now: flat if it fits, else on a matching pile."""
        bx, by = (float(v) for v in base.xy())
        pose = (bx, by, base.yaw())
        occupied = [self.footprint(o) for o in self.dragged() if o is not obj]
        pick_ok = self._pick_ok(obj)
        # as VimaEnv.prefer_hand_clear: across a long carry an object can pivot between the pads,
        # in a bowl then landing on the sloped wall (an L-shape did)
        prefer = self.closes_across_carry(obj, bx, by)
        # spots with the hand's body clear of tall neighbours at both ends first (VimaEnv.hand_clear:
        # a hand coming down beside a 2-high pile sweeps its top object out)
        spot = self.planned_spot(obj, base, pick_ok, prefer)
        if spot is not None:
            return spot
        spot = flat_spot(obj.attrs["shape"], base.attrs["shape"], pose, occupied, pick_ok, prefer,
                         lambda g, x, y, yaw: self.hand_clear(g, obj, x, y, yaw))
        if spot is not None or max_layers(base.attrs["shape"]) < 2 or obj.attrs["shape"] in NO_STACK:
            return spot
        want = {o.id for o in self.matching()}
        tops = [
            o for o in self.dragged()
            if o is not obj and o.id in want and self.inside(o, base) and not self._above(o)
            and self.layer(o, base) < max_layers(base.attrs["shape"]) and o.attrs["shape"] not in NO_STACK
        ]
        tops.sort(key=lambda o: (self.layer(o, base), o.attrs["index"]))
        for sup in tops:
            spot = stacked_spot(obj.attrs["shape"], base.attrs["shape"], pose, sup.xy(), sup.yaw(), pick_ok, prefer,
                                lambda g, x, y, yaw, sup=sup: self.hand_clear(g, obj, x, y, yaw, (sup,)),
                                self._beside(obj, sup, base))
            if spot is not None:
                return spot
        return None

    def _beside(self, obj: SceneObject, sup: SceneObject, base: SceneObject) -> list[BaseGeometry]:
        """Footprints of the objects in ``base`` beside ``sup``'s pile (not ``obj``)."""
        pile = self.footprint(sup)
        return [fp for o in self.dragged() if o is not obj and o is not sup
                and self.inside(o, base) and not (fp := self.footprint(o)).intersects(pile)]

    def planned_spot(self, obj: SceneObject, base: SceneObject, pick_ok=None, prefer=None) -> Spot | None:
        """``obj``'s spot in the dry-run plan (:func:`pack`), if it still fits where things lie now.

        Why: the greedy scan is on a knife's edge (a neighbour 1 mm and 2 degrees off its planned
        spot can send the next object to another spot, after which the last one fits nowhere:
        ``test_vima_same.py::test_the_oracle_follows_the_dry_run_plan``); following the plan
        keeps the sampler's promise that every matching object has a place.  None when the plan
        no longer holds (an off-plan state): the caller then searches.
        """
        match = self.matching()
        plan = self.packing()
        k = next((i for i, o in enumerate(match) if o is obj), None)
        sp = plan[k] if k is not None and k < len(plan) else None
        if sp is None:
            return None
        bx, by = (float(v) for v in base.xy())
        pose = (bx, by, base.yaw())
        shape, base_shape = obj.attrs["shape"], base.attrs["shape"]
        if sp.support is None:
            occupied = [self.footprint(o) for o in self.dragged() if o is not obj]
            return flat_spot(shape, base_shape, pose, occupied, pick_ok, prefer,
                             lambda g, x, y, yaw: self.hand_clear(g, obj, x, y, yaw),
                             at=(sp.x, sp.y, sp.yaw), gap=PLACE_GAP - PLAN_SETTLE)
        root = match[sp.support]
        if not self.inside(root, base) or self.layer(root, base) != 1:
            return None
        top = root
        while (above := self._above(top)):
            top = above[0]
        if top is obj or self.layer(top, base) >= max_layers(base_shape) or top.attrs["shape"] in NO_STACK:
            return None
        if float(np.linalg.norm(top.xy() - root.xy())) > shapes.THICKNESS:
            return None  # the pile leans: do not build on it
        return stacked_spot(shape, base_shape, pose, top.xy(), top.yaw(), pick_ok, prefer,
                            lambda g, x, y, yaw: self.hand_clear(g, obj, x, y, yaw, (top,)),
                            self._beside(obj, top, base))

    def _plan(self) -> OracleStep | None:
        base = self.target_base()
        want = {o.id for o in self.matching()}
        # 1. wrong objects out of the target base (whatever lies on them first)
        for o in self.dragged():
            if o.id not in want and self.inside(o, base):
                top = o
                while (above := self._above(top)):
                    top = above[0]
                step = self.step_away(top)
                if step is not None:
                    return step
        # 2. the missing matching objects in
        missing = [o for o in self.matching() if not self.inside(o, base)]
        for o in missing:
            if self._above(o):
                step = self.step_away(self._above(o)[0])
                if step is not None:
                    return step
                continue
            spot = self.spot_in(o, base)
            if spot is None:
                continue
            step = self._move_with(o, spot, f"into {self.name_of(base)}", base.id)
            if step is not None:
                return step
        # 3. no spot: neighbours block the fingers at the pick; move one of the grasp with the
        #    fewest blockers away (a distractor first)
        for o in missing:
            blocker = self._blocker(o)
            if blocker is not None and not self.inside(blocker, base):
                step = self.step_away(blocker)
                if step is not None:
                    return step
        return None

    def _blocker(self, obj: SceneObject) -> SceneObject | None:
        """A neighbour in the way of ``obj``'s open fingers, for the grasp with the fewest of them."""
        want = {o.id for o in self.matching()}
        others = [o for o in self.dragged() if o is not obj]
        ox, oy = (float(v) for v in obj.xy())
        best: list[SceneObject] | None = None
        for g in shapes.grasps(obj.attrs["shape"]):
            zones = glyphs.world_zones(g, ox, oy, obj.yaw(), ZONE_MARGIN)
            hit = [o for o in others if any(z.intersects(self.footprint(o)) for z in zones)]
            if hit and (best is None or len(hit) < len(best)):
                best = hit
        if not best:
            return None
        best.sort(key=lambda o: (o.id in want, o.attrs["index"]))
        return best[0]

    def _move_with(self, obj: SceneObject, spot: Spot, phrase: str, target: str) -> OracleStep | None:
        ox, oy = (float(v) for v in obj.xy())
        px, py, pyaw = glyphs.tcp_pose(spot.grasp, ox, oy, obj.yaw())
        qx, qy, qyaw = glyphs.tcp_pose(spot.grasp, spot.x, spot.y, spot.yaw)
        action = planning.pick_place_action((px, py), planning.wrap_angle(pyaw), (qx, qy), planning.wrap_angle(qyaw))
        return OracleStep(action, f"put {self.name_of(obj)} {phrase}", obj.id, target)


#: Height of each base's floor above its origin (where a flat object's bottom rests).
_FLOOR: dict[str, float] = {
    "container": shapes.CONTAINER_FLOOR,
    "frame": 0.0,
    "pallet": shapes.PALLET_THICKNESS,
    "pan": shapes.PAN_FLOOR,
    "bowl": assets.BOWL_BOTTOM,
}


def _match_count(rng: np.random.Generator, n_bases: int) -> int:
    """Matching objects to draw (before the base's capacity lowers the count)."""
    hi = MATCH_RANGE[1] if n_bases == 1 else TWO_BASES_MATCH
    return int(rng.integers(MATCH_RANGE[0], hi + 1))


def _distractor_count(rng: np.random.Generator, n_bases: int, n_match: int) -> int:
    """Distractors to draw: 1-3, fewer where the table would be too full."""
    room = (MAX_DRAGGED if n_bases == 1 else TWO_BASES_DRAGGED) - n_match
    return int(rng.integers(DISTRACTOR_RANGE[0], max(DISTRACTOR_RANGE[0], min(DISTRACTOR_RANGE[1], room)) + 1))


def _choice(rng: np.random.Generator, values, n: int | None = None, replace: bool = True):
    vals = list(values)
    if n is None:
        return vals[int(rng.integers(len(vals)))]
    idx = rng.choice(len(vals), size=n, replace=replace)
    return [vals[int(i)] for i in idx]


@peria_env("PutSameTextfromGoal")
class PutSameTextfromGoal(_PutSameEnv):
    """Put every object that wears the texture of the shown base into that base.

    **Task Description:**
    "Put all objects with the same texture as {base} into it." (VIMA-Bench ``same_texture``):
    ``{base}`` shows the referenced base alone; the dragged objects wearing its texture go into it,
    the others stay out.  Horizon: the matching objects (2-8).

    **Randomizations:**
    - 1 or 2 bases (equally likely) of different base shapes where the level has enough, with
      different base textures; the first is the referenced one
    - matching objects: 2-8 with one base, 2-``TWO_BASES_MATCH`` (3) with two, of any dragged shapes
      (drawn with replacement), all in the referenced base's texture, cut to the longest prefix the
      base holds (:func:`capacity`; fewer than 2: the objects are drawn again)
    - 1-3 distractors of any dragged shapes in dragged textures (never the referenced base's),
      fewer where the table would hold more than ``MAX_DRAGGED`` (9) dragged objects,
      ``TWO_BASES_DRAGGED`` (4) with two bases; with two bases, in half the episodes one distractor
      wears the other base's texture
    - bases placed first, then the dragged objects (:meth:`~VimaEnv.sample_pose`), none inside a
      base, and the layout is drawn again until every matching object has a grasp whose fingers clear
      its neighbours and the base walls (:meth:`graspable`)
    - shapes, textures and levels: :class:`~peria_envs.tasks.vima_common.VimaEnv`

    **Success Conditions:**
    - the dragged objects whose centre lies in the referenced base's inner region
      (:meth:`~VimaEnv.inside`) are exactly the matching ones
    - progress: (matching inside - others inside) / matching, within [0, 0.99] until success
    """

    ATTRIBUTE = "texture"
    TEMPLATE = "Put all objects with the same texture as {base} into it."

    def _draw_specs(self, rng: np.random.Generator, attrs: dict) -> list[VimaObjectSpec] | None:
        n_bases = int(rng.integers(1, 3))
        base_shapes = _choice(rng, attrs["base_shapes"], n_bases, replace=len(attrs["base_shapes"]) < n_bases)
        base_tex = _choice(rng, attrs["base_textures"], n_bases, replace=False)
        n_match = _match_count(rng, n_bases)
        match_shapes = self._fit(base_shapes[0], _choice(rng, attrs["dragged_shapes"], n_match))
        if match_shapes is None:
            return None
        n_dis = _distractor_count(rng, n_bases, len(match_shapes))
        others = [t for t in attrs["dragged_textures"] if t != base_tex[0]]
        dis_tex = _choice(rng, others, n_dis)
        if n_bases == 2 and rng.random() < 0.5:
            dis_tex[0] = base_tex[1]  # a distractor matching the other base: the image decides
        dis_shapes = _choice(rng, attrs["dragged_shapes"], n_dis)
        specs = [VimaObjectSpec("base", base_shapes[0], base_tex[0])]
        if n_bases == 2:
            specs.append(VimaObjectSpec("other_base", base_shapes[1], base_tex[1]))
        specs += [VimaObjectSpec("dragged", s, base_tex[0]) for s in match_shapes]
        specs += [VimaObjectSpec("distractor", s, t) for s, t in zip(dis_shapes, dis_tex)]
        return specs


@peria_env("PutSameShapefromGoal")
class PutSameShapefromGoal(_PutSameEnv):
    """Put every object of the shown base's profile class into that base.

    **Task Description:**
    "Put all objects with the same shape as {base} into it." (VIMA-Bench ``same_profile``; the
    prompt says "same profile as"): the dragged objects whose profile class
    (``ShapeSpec.profile``: square_like or circle_like) is the referenced base's go into it, the
    others stay out.  Horizon: the matching objects (2-8).

    **Randomizations:**
    - the referenced base: a base shape of the level that has a dragged shape of its profile of
      which it holds two (so no bowl at train, L1 and L3, whose only match, the ring, is never
      piled), in a base texture; with probability 0.5 a second base, of the other profile where the
      level has one, in another base texture
    - matching objects: 2-8 with one base, 2-3 with two, of the dragged shapes of the base's profile
      (with replacement), each in a random dragged texture, cut to what the base holds as in
      :class:`PutSameTextfromGoal`
    - 1-3 distractors (as many as in :class:`PutSameTextfromGoal`) of dragged shapes of other
      profiles, in random dragged textures
    - layout as in :class:`PutSameTextfromGoal`; shapes, textures and levels:
      :class:`~peria_envs.tasks.vima_common.VimaEnv`

    **Success Conditions:**
    - as :class:`PutSameTextfromGoal`: the dragged objects inside the referenced base are exactly
      the matching ones
    """

    ATTRIBUTE = "shape"
    TEMPLATE = "Put all objects with the same shape as {base} into it."
    VIMA_WORDING = (("same shape as", "same profile as"),)  # VIMA-Bench's same_profile prompt

    def _draw_specs(self, rng: np.random.Generator, attrs: dict) -> list[VimaObjectSpec] | None:
        def profile(name: str) -> str:
            return shapes.spec(name).profile

        dragged = list(attrs["dragged_shapes"])
        usable = [
            b for b in attrs["base_shapes"]
            if any(profile(s) == profile(b) and capacity(b, [s, s]) >= MATCH_RANGE[0] for s in dragged)
        ]
        if not usable:
            raise RuntimeError(f"level {self.level}: no base shares a profile with a dragged shape")
        ref = _choice(rng, usable)
        prof = profile(ref)
        n_bases = int(rng.integers(1, 3))
        base_shapes = [ref]
        if n_bases == 2:
            rest = [b for b in attrs["base_shapes"] if b != ref]
            other_profile = [b for b in rest if profile(b) != prof]
            base_shapes.append(_choice(rng, other_profile or rest or [ref]))
        base_tex = _choice(rng, attrs["base_textures"], n_bases, replace=False)
        n_match = _match_count(rng, n_bases)
        match_shapes = self._fit(ref, _choice(rng, [s for s in dragged if profile(s) == prof], n_match))
        if match_shapes is None:
            return None
        n_dis = _distractor_count(rng, n_bases, len(match_shapes))
        dis_shapes = _choice(rng, [s for s in dragged if profile(s) != prof], n_dis)
        specs = [VimaObjectSpec("base", ref, base_tex[0])]
        if n_bases == 2:
            specs.append(VimaObjectSpec("other_base", base_shapes[1], base_tex[1]))
        specs += [VimaObjectSpec("dragged", s, _choice(rng, attrs["dragged_textures"])) for s in match_shapes]
        specs += [VimaObjectSpec("distractor", s, _choice(rng, attrs["dragged_textures"])) for s in dis_shapes]
        return specs


__all__ = [
    "BaseRegions",
    "PutSameShapefromGoal",
    "PutSameTextfromGoal",
    "Spot",
    "base_regions",
    "capacity",
    "flat_spot",
    "pack",
    "stacked_spot",
]
