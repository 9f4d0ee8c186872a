"""VIMA-Bench object library as 2-D outlines: dragged shapes (extruded slabs) and base objects.

Why outlines: like the letters (``peria_envs.letters.glyphs``), one shapely outline drives the
visual mesh, the exact convex collision split, the footprint used for placement and the grasp
analysis, so no downloaded meshes are needed.  Names follow VIMA's ``ObjPedia``
(``vima_bench/tasks/components/encyclopedia/objects.py``); sizes are scaled to the Panda's parallel
gripper (8 cm opening): dragged shapes have a 5.5-7 cm footprint and are 3 cm thick.

Frames: the object frame has its origin at the centre of the footprint's bounding box on the
bottom face (an object resting on the table has its origin at z = 0), x forward, y left, like the
letter frame.  Letters reuse the glyph footprints unchanged (same size, same measured grasps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
from shapely import affinity
from shapely.geometry import Point, Polygon, box
from shapely.geometry.base import BaseGeometry

from peria_envs.letters import glyphs, grasping
from peria_envs.letters.grasping import Grasp

#: Slab thickness of every dragged shape (same as the letters: the pads need >= 1.8 cm to hold).
THICKNESS = glyphs.THICKNESS
TWO_PI = 2 * math.pi

PROFILES = ("square_like", "circle_like", "other")


@dataclass(frozen=True)
class ShapeSpec:
    """A dragged (pickable) shape.

    ``symmetry`` is the rotational symmetry period in radians (2*pi: none; 0: any rotation, as in
    VIMA for round objects); ``outline`` is the footprint in the object frame, metres (visual mesh,
    placement, grasps).  ``collision``, when given, is a coarser outline for the physics only
    (round shapes: a :data:`COLLISION_SEGMENTS`-gon instead of the smooth circle, see
    :attr:`collision_outline`).
    """

    name: str
    display: str
    profile: str
    symmetry: float
    outline: BaseGeometry
    collision: BaseGeometry | None = None

    @property
    def collision_outline(self) -> BaseGeometry:
        """The outline whose exact convex split is the collision (``collision`` or ``outline``)."""
        return self.outline if self.collision is None else self.collision


@dataclass(frozen=True)
class BaseSpec:
    """A base object (kinematic) that things are put into or onto.

    ``inner`` is the half-extent (metres) of the square (or, for round bases, the radius of the
    disc) counted as "inside"; ``extent`` is the full (x, y, z) bounding box; ``outline`` the
    footprint in the object frame.
    """

    name: str
    display: str
    profile: str
    symmetry: float
    inner: float
    extent: tuple[float, float, float]
    outline: BaseGeometry


#: Segments of the collision polygon of round outlines (ring, round).  Why coarse: the smooth
#: 192-segment ring split into 192 sliver prisms (~1 mm wide at the rim); the gripper pads sank
#: between them while squeezing and the ring was shot off the table when released, and ring-on-ring
#: contact took ~1 min of simulation per step.  20 segments (a multiple of 4, so the bounding box
#: is the circle's) give 20 trapezoid prisms, within 0.4 mm of the circle.
COLLISION_SEGMENTS = 20


def _disc(r: float, segments: int) -> Polygon:
    """A circle of radius ``r`` as a ``segments``-gon with vertices on the x and y axes."""
    return Point(0, 0).buffer(r, segments // 4)


def _regular(n: int, r: float, phase: float = 0.0) -> Polygon:
    return Polygon([(r * math.cos(phase + TWO_PI * k / n), r * math.sin(phase + TWO_PI * k / n)) for k in range(n)])


def _centred(shape: BaseGeometry) -> BaseGeometry:
    """Translate so the bounding-box centre is the origin (the object-frame convention)."""
    x0, y0, x1, y1 = shape.bounds
    return affinity.translate(shape, -(x0 + x1) / 2, -(y0 + y1) / 2).simplify(0.0001, preserve_topology=True)


def _star(r_out: float = 0.034, r_in: float = 0.015) -> Polygon:
    pts = []
    for k in range(10):
        r = r_out if k % 2 == 0 else r_in
        a = math.pi * k / 5
        pts.append((r * math.cos(a), r * math.sin(a)))
    return Polygon(pts)


def _heart(w: float = 0.062) -> Polygon:
    # classic parametric heart, point towards -x (the image's bottom), scaled to width w
    t = np.linspace(0, TWO_PI, 121)[:-1]
    hx = 16 * np.sin(t) ** 3
    hy = 13 * np.cos(t) - 5 * np.cos(2 * t) - 2 * np.cos(3 * t) - np.cos(4 * t)
    s = w / (hx.max() - hx.min())
    # heart "up" (hy) -> object +x, heart "right" (hx) -> object -y
    return Polygon(np.column_stack([hy * s, -hx * s]))


def _flower(petal_r: float = 0.0145, dist: float = 0.018) -> BaseGeometry:
    petals = [Point(dist * math.cos(a), dist * math.sin(a)).buffer(petal_r, 24) for a in np.arange(4) * math.pi / 2]
    shape = Point(0, 0).buffer(dist, 24)
    for p in petals:
        shape = shape.union(p)
    return shape


def _letter(glyph: str) -> BaseGeometry:
    return _centred(glyphs.footprint(glyph))


def _shape_table() -> dict[str, ShapeSpec]:
    arm, bar = 0.066, 0.024
    specs = [
        ShapeSpec("block", "block", "square_like", math.pi / 2, box(-0.029, -0.029, 0.029, 0.029)),
        ShapeSpec(
            "l_shape",
            "L-shaped block",
            "other",
            TWO_PI,
            _centred(box(0, 0, arm, bar).union(box(0, 0, bar, arm))),
        ),
        ShapeSpec(
            "cross",
            "cross",
            "other",
            math.pi / 2,
            box(-arm / 2, -bar / 2, arm / 2, bar / 2).union(box(-bar / 2, -arm / 2, bar / 2, arm / 2)),
        ),
        ShapeSpec("star", "star", "other", TWO_PI / 5, _centred(_star())),
        ShapeSpec("heart", "heart", "other", TWO_PI, _centred(_heart())),
        ShapeSpec("hexagon", "hexagon", "other", math.pi / 3, _centred(_regular(6, 0.033))),
        ShapeSpec("pentagon", "pentagon", "other", TWO_PI / 5, _centred(_regular(5, 0.034))),
        ShapeSpec("triangle", "triangle", "other", TWO_PI / 3, _centred(_regular(3, 0.036))),
        ShapeSpec(
            "ring", "ring", "circle_like", 0.0, _disc(0.031, 192).difference(_disc(0.017, 192)),
            collision=_disc(0.031, COLLISION_SEGMENTS).difference(_disc(0.017, COLLISION_SEGMENTS)),
        ),
        ShapeSpec("diamond", "diamond", "other", math.pi, Polygon([(0.036, 0), (0, 0.023), (-0.036, 0), (0, -0.023)])),
        ShapeSpec("round", "round", "circle_like", 0.0, _disc(0.03, 192), collision=_disc(0.03, COLLISION_SEGMENTS)),
        ShapeSpec("flower", "flower", "other", math.pi / 2, _centred(_flower())),
    ]
    for glyph in "AEGMRTV":
        specs.append(ShapeSpec(f"letter_{glyph}", f"letter {glyph}", "other", TWO_PI, _letter(glyph)))
    return {s.name: s for s in specs}


#: Base geometry constants (metres).
BASE_SIZE = 0.21
CONTAINER_WALL = 0.008
CONTAINER_HEIGHT = 0.03
CONTAINER_FLOOR = 0.004
FRAME_BORDER = 0.012
FRAME_HEIGHT = 0.01
PALLET_THICKNESS = 0.01
PAN_HEIGHT = 0.02
PAN_WALL = 0.006
PAN_FLOOR = 0.004
PAN_HANDLE = (0.07, 0.02)  # length along -x, width
BOWL_DIAMETER = 0.21


def _base_table() -> dict[str, BaseSpec]:
    from peria_envs import assets

    h = BASE_SIZE / 2
    sq = box(-h, -h, h, h)
    r = BASE_SIZE / 2
    pan_outline = Point(0, 0).buffer(r, 48).union(box(-r - PAN_HANDLE[0], -PAN_HANDLE[1] / 2, 0, PAN_HANDLE[1] / 2))
    specs = [
        BaseSpec(
            "container",
            "container",
            "square_like",
            math.pi / 2,
            h - CONTAINER_WALL,
            (BASE_SIZE, BASE_SIZE, CONTAINER_HEIGHT),
            sq,
        ),
        BaseSpec(
            "frame", "frame", "square_like", math.pi / 2, h - FRAME_BORDER, (BASE_SIZE, BASE_SIZE, FRAME_HEIGHT), sq
        ),
        BaseSpec(
            "pan",
            "pan",
            "circle_like",
            TWO_PI,
            r - PAN_WALL,
            (BASE_SIZE + PAN_HANDLE[0], BASE_SIZE, PAN_HEIGHT),
            pan_outline,
        ),
        BaseSpec("pallet", "pallet", "square_like", math.pi / 2, h, (BASE_SIZE, BASE_SIZE, PALLET_THICKNESS), sq),
        BaseSpec(
            "bowl",
            "bowl",
            "circle_like",
            0.0,
            BOWL_DIAMETER / 2 - 0.014 - assets.BOWL_WALL,
            (BOWL_DIAMETER, BOWL_DIAMETER, assets.BOWL_HEIGHT),
            Point(0, 0).buffer(BOWL_DIAMETER / 2, 48),
        ),
    ]
    return {s.name: s for s in specs}


DRAGGED_SHAPES: dict[str, ShapeSpec] = _shape_table()
BASE_SHAPES: dict[str, BaseSpec] = _base_table()
ROUND_BASES = frozenset({"pan", "bowl"})


def _unknown(name: str) -> ValueError:
    known = ", ".join([*DRAGGED_SHAPES, *BASE_SHAPES])
    return ValueError(f"unknown VIMA shape {name!r}; known shapes: {known}")


def spec(name: str) -> ShapeSpec | BaseSpec:
    """The ShapeSpec or BaseSpec of ``name``; ValueError listing the known names otherwise."""
    if name in DRAGGED_SHAPES:
        return DRAGGED_SHAPES[name]
    if name in BASE_SHAPES:
        return BASE_SHAPES[name]
    raise _unknown(name)


def is_base(name: str) -> bool:
    spec(name)
    return name in BASE_SHAPES


def object_extent(name: str) -> tuple[float, float, float]:
    """Full (x, y, z) size of the object's bounding box in its own frame (at scale 1)."""
    s = spec(name)
    if isinstance(s, BaseSpec):
        return s.extent
    x0, y0, x1, y1 = s.outline.bounds
    return (x1 - x0, y1 - y0, THICKNESS)


def footprint(name: str, x: float, y: float, yaw: float) -> BaseGeometry:
    """The object's footprint on the table at pose (x, y, yaw), for placement and overlap tests."""
    outline = spec(name).outline
    return affinity.translate(affinity.rotate(outline, yaw, origin=(0, 0), use_radians=True), x, y)


#: Closing directions tried for the non-letter shapes (0-165 degrees, every 15).
GRASP_YAWS = tuple(math.radians(d) for d in range(0, 180, 15))
GRASP_SCORE_GAP = 0.5
MAX_GRASPS = 6


@cache
def grasp_candidates(name: str) -> tuple[Grasp, ...]:
    """Every geometric top-down grasp of a non-letter shape (object frame), best score first.

    The letters' pad-band analysis (``grasping.outline_grasp_candidates``) over 12 closing
    directions, two bands each, without pads that straddle a notch.
    """
    s = spec(name)
    if isinstance(s, BaseSpec) or name.startswith("letter_"):
        raise ValueError(f"{name!r} has no geometric candidates (bases are not grasped; letters use grasping.grasps)")
    cands = grasping.outline_grasp_candidates(s.outline, yaws=GRASP_YAWS, per_family=2)
    good = [g for g in cands if not grasping.outline_straddles_notch(s.outline, g)] or list(cands)
    if not good:
        raise ValueError(f"no grasp fits shape {name!r}")
    return tuple(sorted(good, key=lambda g: -g.score))


@cache
def grasps(name: str) -> tuple[Grasp, ...]:
    """Top-down parallel-gripper grasps in the object frame, best first.

    Letters reuse the letters' measured grasps.  Other shapes use the candidates that passed
    ``GRASP_TRIAL_PASS`` of their simulated trials (``GRASP_TRIALS``, measured by ``benchmarks/vima_grasp_trials.py``), best
    geometric score first, up to ``MAX_GRASPS``; a shape whose candidates never all passed falls
    back to the best-scored candidates (within ``GRASP_SCORE_GAP``).  Bases are not grasped.
    """
    s = spec(name)
    if isinstance(s, BaseSpec):
        return ()
    if name.startswith("letter_"):
        glyph = name[-1]
        # the letter outline was re-centred on its bounding box; shift the grasps accordingly
        x0, y0, x1, y1 = glyphs.footprint(glyph).bounds
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        return tuple(
            Grasp((g.offset[0] - cx, g.offset[1] - cy), g.yaw, g.lo, g.hi, g.score) for g in grasping.grasps(glyph)
        )
    good = list(grasp_candidates(name))
    trials = GRASP_TRIALS.get(name, {})
    passed = [g for g in good if trials.get(grasping.grasp_key(g), 0) >= GRASP_TRIAL_PASS]
    if passed:
        return tuple(passed[:MAX_GRASPS])
    # drop oblique closings that only pinch corners: keep scores within GRASP_SCORE_GAP of the best
    best = good[0].score
    return tuple(g for g in good if g.score >= best - GRASP_SCORE_GAP)[:MAX_GRASPS]


#: Trials per candidate in ``GRASP_TRIALS``, and the successes a candidate needs to be used.
#: Why 5 of 6, where the letters ask 6 of 6: the VIMA shapes' failures at 5/6 are almost all
#: placements ending 8.1-8.6 mm from the target (just past the 8 mm bar), while the grasps
#: that really fail (pads squeezing the object out, swings) score 0-4.
GRASP_TRIAL_COUNT = 6
GRASP_TRIAL_PASS = 5
#: Measured: successes out of GRASP_TRIAL_COUNT simulated pick-and-place trials per candidate
#: (key = ``grasping.grasp_key``: closing direction in degrees : TCP offset x : y in mm to 0.1 mm,
#: object frame), by ``benchmarks/vima_grasp_trials.py --trials 6 --seed 0``
#: (results/vima_grasp_trials/; the L-shape's row re-run with ``--shapes l_shape``).
GRASP_TRIALS: dict[str, dict[str, int]] = {
    'block': {'90:0.0:0.0': 6, '0:0.0:0.0': 6, '0:-5.0:0.0': 6, '90:0.0:-5.0': 6, '165:-15.7:1.1': 6, '15:15.7:1.1': 6, '105:-1.1:15.7': 5, '75:1.1:15.7': 6, '75:-1.1:-15.8': 6, '165:15.8:-1.1': 5, '15:-15.8:-1.1': 6, '105:1.1:-15.8': 5, '45:14.8:14.8': 4, '135:-14.8:14.8': 6, '45:-14.9:-14.9': 6, '135:14.9:-14.9': 6, '30:22.9:7.1': 0, '60:7.1:22.9': 0, '150:-22.9:7.1': 0, '120:-7.1:22.9': 0, '120:7.4:-23.0': 0, '30:-23.0:-7.4': 0, '60:-7.4:-23.0': 0, '150:23.0:-7.4': 0},
    'l_shape': {'0:3.0:-21.0': 6, '90:-21.0:3.0': 6, '0:8.0:-21.0': 6, '90:-21.0:8.0': 6, '150:-12.1:-15.0': 4, '120:-14.9:-12.2': 5, '165:-6.3:-5.6': 0, '105:-5.9:-6.2': 0, '135:-18.1:-12.0': 4, '15:17.6:-21.0': 5, '75:-21.0:17.6': 6, '45:-18.9:-18.9': 5, '30:-27.0:-11.4': 1, '60:-11.4:-27.0': 0, '15:22.6:-20.3': 6, '75:-20.3:22.6': 6, '45:-22.4:-22.4': 6, '30:-29.9:-16.4': 0, '60:-16.4:-29.9': 0},
    'cross': {'0:-24.0:0.0': 6, '90:0.0:-24.0': 6, '0:24.0:0.0': 5, '90:0.0:24.0': 6, '45:-3.4:-3.4': 4, '135:3.4:-3.4': 4, '15:-16.7:-10.9': 6, '75:-10.9:-16.7': 6, '165:16.7:-10.9': 6, '105:10.9:-16.7': 5, '105:-10.9:16.8': 6, '75:10.9:16.8': 6, '15:16.8:10.9': 5, '165:-16.8:10.9': 6},
    'star': {'165:-2.4:4.0': 5, '15:-2.1:-3.4': 5, '0:-3.8:0.0': 2, '90:0.7:-1.3': 5, '105:-3.4:-1.0': 1, '45:-4.8:0.7': 5, '60:-6.5:1.8': 6, '135:-4.9:-0.7': 4, '30:-2.5:-1.0': 4, '150:-2.3:0.8': 2, '75:-2.8:0.4': 0, '120:-5.3:-2.6': 5, '165:-7.3:4.9': 0, '15:-7.8:-5.0': 0, '90:0.5:3.7': 6, '60:-10.5:-4.0': 0, '105:-2.2:4.5': 1, '30:-7.5:-2.2': 4, '75:-2.4:-4.9': 2, '150:-6.9:2.8': 6},
    'heart': {'45:7.5:-4.4': 6, '135:7.5:4.4': 5, '0:8.0:0.0': 6, '30:8.9:-2.0': 6, '150:9.1:1.9': 6, '165:8.1:1.2': 6, '15:8.5:-1.1': 6, '165:12.9:-0.1': 6, '135:11.0:0.8': 6, '45:11.0:-0.8': 6, '0:14.0:0.0': 6, '60:7.6:-0.5': 5, '120:7.4:0.7': 5, '15:13.3:0.2': 6, '150:13.5:-0.6': 6, '30:13.3:0.5': 6, '75:4.0:-0.2': 5, '105:3.9:0.3': 5, '60:3.8:-4.1': 5, '90:1.6:4.0': 6, '120:3.6:4.3': 5, '105:1.3:7.9': 6, '75:4.4:4.9': 3},
    'hexagon': {'0:0.0:0.0': 5, '60:0.0:0.0': 6, '120:0.0:0.0': 6, '0:-5.0:0.0': 6, '60:-2.5:-4.3': 6, '120:2.5:-4.3': 6, '75:-0.1:-0.9': 6, '165:0.8:-0.4': 6, '15:-0.8:-0.4': 6, '45:-0.7:-0.5': 6, '105:0.1:-0.9': 6, '135:0.7:-0.5': 6, '45:2.9:2.9': 6, '105:-1.0:4.0': 6, '135:-2.9:2.9': 5, '15:4.0:1.1': 6, '75:1.0:4.0': 6, '165:-4.0:1.1': 6, '30:11.6:6.7': 5, '150:-11.6:6.7': 6, '90:0.0:13.4': 6, '90:0.0:-13.6': 6, '150:11.8:-6.8': 6, '30:-11.8:-6.8': 5},
    'pentagon': {'15:-2.4:-2.3': 6, '0:-2.8:0.0': 5, '165:-1.8:2.3': 6, '60:-5.2:1.1': 5, '120:-5.1:-1.4': 6, '45:-4.7:0.6': 6, '135:-4.8:-0.5': 6, '30:-2.6:-0.8': 5, '90:-0.1:-0.3': 6, '150:-2.4:0.6': 6, '165:-6.5:3.9': 6, '75:-2.4:1.3': 6, '105:-2.8:-0.9': 6, '15:-7.1:-3.9': 5, '0:2.2:0.0': 6, '60:-2.3:5.2': 5, '120:-2.3:-5.5': 6, '135:-1.6:-4.5': 6, '45:-1.5:4.5': 6, '90:-0.3:4.7': 5, '30:-7.0:-3.1': 5, '150:-7.6:3.6': 6, '75:-3.2:-3.6': 6, '105:-1.0:-6.6': 6},
    'triangle': {'90:-1.0:-1.2': 6, '30:-14.0:6.3': 6, '150:-12.0:-7.5': 5, '150:-16.4:-5.1': 6, '30:-9.8:8.9': 5, '90:-0.9:3.8': 5, '0:-9.0:0.0': 6, '120:-9.0:0.0': 6, '60:-9.0:0.0': 6, '45:-12.2:4.9': 6, '165:-11.7:-5.2': 5, '75:-3.1:-0.3': 6, '105:-3.5:0.0': 6, '135:-11.7:-4.8': 6, '15:-11.8:4.7': 6, '60:-11.5:-4.3': 6, '120:-6.5:-4.3': 6, '0:-14.0:0.0': 6, '15:-7.2:6.9': 6, '135:-15.9:-1.9': 6, '105:-3.9:5.0': 6, '75:-4.0:-5.2': 5, '165:-6.9:-6.9': 6, '45:-16.0:1.7': 6},
    'ring': {'165:1.0:-0.3': 6, '0:-1.0:0.0': 6, '15:-1.0:-0.3': 5, '60:-0.5:-0.9': 6, '105:0.3:-1.0': 6, '120:0.5:-0.9': 6, '135:0.7:-0.7': 6, '150:0.9:-0.5': 5, '30:-0.9:-0.5': 6, '45:-0.7:-0.7': 6, '75:-0.3:-1.0': 6, '90:0.0:-1.0': 6, '45:2.8:2.8': 6, '75:1.0:3.9': 6, '15:3.9:1.0': 6, '30:3.5:2.0': 6, '90:0.0:4.0': 6, '105:-1.0:3.9': 6, '120:-2.0:3.5': 6, '0:4.0:0.0': 6, '60:2.0:3.5': 6, '135:-2.8:2.8': 6, '150:-3.5:2.0': 5, '165:-3.9:1.0': 6},
    'diamond': {'30:-0.1:-0.1': 6, '150:0.1:-0.1': 6, '30:4.1:2.5': 6, '150:-4.1:2.5': 5, '135:0.4:-0.3': 6, '45:-0.4:-0.3': 6, '15:1.2:0.3': 6, '165:-1.2:0.3': 6, '0:0.0:0.0': 6, '165:3.7:-0.8': 6, '15:-3.7:-0.8': 6, '45:3.9:2.5': 6, '135:-3.9:2.5': 6, '120:-0.1:0.0': 6, '60:0.1:0.0': 2, '0:-7.0:0.0': 6, '60:-4.7:-3.0': 2, '120:4.7:-3.0': 3, '75:-3.3:-6.6': 4, '105:3.3:-6.6': 5, '75:3.9:7.0': 5, '105:-3.9:7.0': 6, '90:0.0:-14.0': 0, '90:0.0:14.0': 0},
    'round': {'0:-1.0:0.0': 6, '60:-0.5:-0.9': 6, '15:-1.0:-0.3': 6, '30:-0.9:-0.5': 6, '45:-0.7:-0.7': 6, '75:-0.3:-1.0': 6, '90:0.0:-1.0': 6, '120:0.5:-0.9': 6, '135:0.7:-0.7': 6, '150:0.9:-0.5': 5, '165:1.0:-0.3': 6, '105:0.3:-1.0': 6, '105:-1.0:3.9': 6, '75:1.0:3.9': 6, '90:0.0:4.0': 5, '120:-2.0:3.5': 6, '15:3.9:1.0': 6, '30:3.5:2.0': 5, '45:2.8:2.8': 6, '135:-2.8:2.8': 6, '150:-3.5:2.0': 6, '165:-3.9:1.0': 6, '0:4.0:0.0': 5, '60:2.0:3.5': 6},
    'flower': {'105:0.0:0.1': 6, '165:-0.1:0.0': 6, '75:0.0:0.1': 6, '15:0.1:0.0': 6, '135:-4.1:4.1': 6, '45:4.1:4.1': 6, '60:0.0:-0.1': 5, '120:0.0:-0.1': 6, '150:0.0:0.0': 6, '30:-0.1:0.0': 6, '75:-1.3:-4.7': 6, '165:4.7:-1.3': 6, '105:1.3:-4.7': 6, '15:-4.7:-1.3': 6, '30:4.2:2.6': 6, '150:-4.2:2.6': 6, '120:-2.6:4.2': 6, '60:2.6:4.2': 6, '90:0.0:-15.5': 4, '0:-15.5:0.0': 3, '0:15.5:0.0': 2, '90:0.0:15.5': 3},
}


def contains(base_name: str, base_xy, base_yaw: float, point_xy) -> bool:
    """Whether the table point ``point_xy`` lies in the "inside" region of a base at (xy, yaw)."""
    s = spec(base_name)
    if not isinstance(s, BaseSpec):
        raise ValueError(f"{base_name!r} is not a base object; bases: {', '.join(BASE_SHAPES)}")
    dx = float(point_xy[0]) - float(base_xy[0])
    dy = float(point_xy[1]) - float(base_xy[1])
    if base_name in ROUND_BASES:
        return math.hypot(dx, dy) <= s.inner
    c, sn = math.cos(base_yaw), math.sin(base_yaw)
    lx, ly = c * dx + sn * dy, -sn * dx + c * dy
    return abs(lx) <= s.inner and abs(ly) <= s.inner


__all__ = [
    "BASE_SHAPES",
    "DRAGGED_SHAPES",
    "BaseSpec",
    "COLLISION_SEGMENTS",
    "Grasp",
    "ShapeSpec",
    "THICKNESS",
    "contains",
    "footprint",
    "GRASP_TRIALS",
    "grasp_candidates",
    "grasps",
    "is_base",
    "object_extent",
    "spec",
]
