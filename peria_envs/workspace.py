"""Table coordinates of the workspace and its named areas, as seen in the top-down image.

Frame: the table top is z = 0, the Panda's base stands at x = ``ROBOT_BASE_X`` facing +x.  In the
top-down image the far edge (+x) is at the top and the robot's left (+y) is on the left, so "top
left area" means far-left from the robot, as a person standing behind the robot would say.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ROBOT_BASE_X = -0.615

#: Workspace bounds in table coordinates (metres).
X_MIN, X_MAX = -0.32, 0.10
Y_MIN, Y_MAX = -0.28, 0.28
CENTER = ((X_MIN + X_MAX) / 2, (Y_MIN + Y_MAX) / 2)

#: Width of the side strips ("left side" ...) and corner squares.
SIDE_DEPTH = 0.14
CORNER_SIZE = 0.20


class LayoutError(RuntimeError):
    """Raised when a layout cannot be sampled; the env retries with the next sub-seed."""


@dataclass(frozen=True)
class Area:
    """An axis-aligned rectangle of the table; ``contains`` tests footprint centres."""

    name: str
    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        return (
            self.x_min + margin <= x <= self.x_max - margin
            and self.y_min + margin <= y <= self.y_max - margin
        )

    @property
    def center(self) -> tuple[float, float]:
        return ((self.x_min + self.x_max) / 2, (self.y_min + self.y_max) / 2)

    @property
    def size(self) -> tuple[float, float]:
        return (self.x_max - self.x_min, self.y_max - self.y_min)


def _areas() -> dict[str, Area]:
    cx, cy = CENTER
    a = {
        # quadrants
        "top left area": Area("top left area", cx, X_MAX, cy, Y_MAX),
        "top right area": Area("top right area", cx, X_MAX, Y_MIN, cy),
        "bottom left area": Area("bottom left area", X_MIN, cx, cy, Y_MAX),
        "bottom right area": Area("bottom right area", X_MIN, cx, Y_MIN, cy),
        # sides
        "left side": Area("left side", X_MIN, X_MAX, Y_MAX - SIDE_DEPTH, Y_MAX),
        "right side": Area("right side", X_MIN, X_MAX, Y_MIN, Y_MIN + SIDE_DEPTH),
        "top side": Area("top side", X_MAX - SIDE_DEPTH, X_MAX, Y_MIN, Y_MAX),
        "bottom side": Area("bottom side", X_MIN, X_MIN + SIDE_DEPTH, Y_MIN, Y_MAX),
        # corners
        "top left corner": Area("top left corner", X_MAX - CORNER_SIZE, X_MAX, Y_MAX - CORNER_SIZE, Y_MAX),
        "top right corner": Area("top right corner", X_MAX - CORNER_SIZE, X_MAX, Y_MIN, Y_MIN + CORNER_SIZE),
        "bottom left corner": Area("bottom left corner", X_MIN, X_MIN + CORNER_SIZE, Y_MAX - CORNER_SIZE, Y_MAX),
        "bottom right corner": Area("bottom right corner", X_MIN, X_MIN + CORNER_SIZE, Y_MIN, Y_MIN + CORNER_SIZE),
    }
    return a


AREAS: dict[str, Area] = _areas()
#: The four directions that name the quadrants ("top left area") and the corners ("top left corner").
DIRECTIONS = ("top left", "top right", "bottom left", "bottom right")
QUADRANTS = tuple(f"{d} area" for d in DIRECTIONS)
SIDES = ("left side", "right side", "top side", "bottom side")
CORNERS = tuple(f"{d} corner" for d in DIRECTIONS)
WORKSPACE = Area("workspace", X_MIN, X_MAX, Y_MIN, Y_MAX)
#: Where primitive actions may point: the workspace plus a margin, so that a block pushed just
#: past the edge can still be fetched.  Objects are only ever spawned inside ``WORKSPACE``.
REACH_MARGIN = 0.04
REACH = Area("reach", X_MIN - REACH_MARGIN, X_MAX + REACH_MARGIN, Y_MIN - REACH_MARGIN, Y_MAX + REACH_MARGIN)


def area(name: str) -> Area:
    if name not in AREAS:
        raise ValueError(f"unknown area {name!r}; known areas: {', '.join(AREAS)}")
    return AREAS[name]


def areas_containing(x: float, y: float) -> list[str]:
    return [n for n, a in AREAS.items() if a.contains(x, y)]


def quadrant_containing(x: float, y: float) -> str | None:
    """The first of ``QUADRANTS`` that contains (x, y) (a point on a border belongs to the earlier
    one), or None off the workspace."""
    return next((q for q in QUADRANTS if AREAS[q].contains(x, y)), None)


def quadrant_of(x: float, y: float) -> str:
    """The quadrant a table point is named by: :func:`quadrant_containing`, and off the workspace
    the quadrant on the point's side of the centre."""
    cx, cy = CENTER
    return quadrant_containing(x, y) or f"{'top' if x >= cx else 'bottom'} {'left' if y >= cy else 'right'} area"


def grid_words(x: float, y: float, band: float = 0.07) -> str:
    """Where a point is on a 3x3 grid around the centre: 'the top left', 'the middle right' ...

    Why not quadrants: two consecutive positions of a walk may share a quadrant, but never a
    grid cell (the ellipse points fall in the 8 outer cells).
    """
    cx, cy = CENTER
    row = "top" if x > cx + band else "bottom" if x < cx - band else "middle"
    col = "left" if y > cy + band else "right" if y < cy - band else "center"
    if row == "middle" and col == "center":
        return "the center"
    if col == "center":
        return f"the {row} center"
    return f"the {row} {col}"


def in_workspace(xy: np.ndarray) -> bool:
    return bool(WORKSPACE.contains(float(xy[0]), float(xy[1])))


def validate_pose_pair(action, mode: str, names: tuple[str, str], prefix: str = "") -> np.ndarray:
    """Check an action read as two table poses (x, y, yaw) of primitive ``mode``: shape (6,) or
    (1, 6), finite, both points reachable, yaws in [-pi, pi]; return it as a float64 (6,) array."""
    a = np.asarray(action.cpu() if hasattr(action, "cpu") else action, dtype=np.float64)  # torch or numpy
    if a.shape == (1, 6):
        a = a[0]
    first, second = names
    if a.shape != (6,):
        raise ValueError(f"{mode} action must have shape (6,) = ({first} x, y, yaw, {second} x, y, yaw); got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{mode} action has non-finite values: {a.tolist()}")
    r = REACH
    for name, (x, y) in ((first, a[0:2]), (second, a[3:5])):
        if not r.contains(x, y):
            raise ValueError(
                f"{prefix}{name} point ({x:.3f}, {y:.3f}) is outside the reachable table region "
                f"x in [{r.x_min}, {r.x_max}], y in [{r.y_min}, {r.y_max}]"
            )
    for name, yaw in ((first, a[2]), (second, a[5])):
        if abs(yaw) > math.pi + 1e-6:
            raise ValueError(f"{prefix}{name} yaw {yaw:.3f} is outside [-pi, pi]")
    return a
