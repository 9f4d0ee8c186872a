"""Top-down grasps of a letter: the fingertip pads' band analysis, the measured trial table.

A ``Grasp`` is a TCP offset and yaw in the letter frame (``glyphs.py``) with its two contacts.
The candidates come from the outline alone (``outline_grasp_candidates``, reused by the VIMA
shapes); the oracle's grasps (``grasps``) drop those whose pad would wedge into a notch and keep
those that passed every simulated trial of ``GRASP_TRIALS``.  ``world_zones`` and ``tcp_pose``
place a grasp of a letter at a table pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, Polygon

from peria_envs.letters.glyphs import footprint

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
    "BAND_MARGIN",
    "BAND_SEPARATION",
    "GRASP_TRIALS",
    "GRASP_TRIAL_COUNT",
    "Grasp",
    "MAX_SPAN",
    "PAD_HALF_WIDTH",
    "PAD_THICKNESS",
    "grasp_candidates",
    "grasp_key",
    "grasps",
    "outline_grasp_candidates",
    "outline_straddles_notch",
    "straddles_notch",
    "tcp_pose",
    "world_zones",
]
