"""VIMA, Sweep family (VIMA-Bench's ``sweep_without_exceeding`` / ``sweep_without_touching``):
push a number of blocks into a three-sided bound with the spatula, never crossing or touching a
line.  The scene, the rules and the push stepping are the base's (``sweep_base.py``); the two
tasks here draw their fixtures and define the goal and constraint zones.
"""

from __future__ import annotations

import math

import numpy as np
from shapely.geometry import Polygon

from peria_envs.oracles import sweep as oracle
from peria_envs.registration import peria_env
from peria_envs.tasks.vima.sweep_base import _SweepEnv
from peria_envs.vima.sweep_assets import BoundGeometry, LineGeometry
from peria_envs.vima.sweep_geometry import rect


@peria_env("SweepNoExceedCons")
class SweepNoExceedCons(_SweepEnv):
    """Sweep blocks into the part of a bound in front of a line that crosses it, never past the line.

    **Task Description:**
    "Sweep {quantity} {object} into {bounds} without exceeding {constraint}." (VIMA-Bench
    ``sweep_without_exceeding``), with the spatula's push primitive: exactly the asked number of
    swept blocks must end in the goal zone, the part of the three-sided bound between the line and
    its opening.  Horizon: 2 pushes per block asked (2, 4 or 6).

    **Randomizations:**
    - N = 1, 2 or 3 swept small blocks (probabilities ``SWEPT_COUNT_PROBS``: 0.5, 0.25, 0.25) of one
      dragged texture (at L2 a held-out one) and N distractor blocks of another; the bound and the
      line in two different base textures
    - the quantity: any, one, two or three (at most N) or all, equally likely (``DET_TO_INTEGER``;
      "all" asks for N)
    - the bound (``BOUND``, 16 x 20 cm) centred at ``BOUND_CENTER``, open away from the robot; the
      line (``LINE``, 26 cm) across it at a fraction of its depth from the back wall uniform in
      ``LINE_RANGE`` (0.15-0.32)
    - mirrored left/right with probability 0.5; at the table's far end the swept blocks on one
      side, the distractors on the other, centres 5.5 cm apart, yaw uniform in [-pi, pi]
    - a layout is drawn again until the oracle's plan, simulated on ideal block motions, has a free
      corridor for every push and reaches the goal in horizon pushes
    - textures and levels: :class:`~peria_envs.tasks.vima.base.VimaEnv`

    **Success Conditions:**
    - exactly the asked number of swept blocks lie entirely in the goal zone (the hull of each
      block's 8 corners), and nothing failed
    - fails (``info["failure"]``): any part of a block on or beyond the line, checked every
      ``CHECK_EVERY`` physics steps during a push and on the settled state, and latched; a
      distractor touching the zone; more swept blocks in the zone than asked; a block fallen off
      the table (below z = -2 cm)
    - progress: min(swept blocks in the zone, asked) / asked, 0 after a failure
    """

    ORACLE = oracle.NoExceedOracle

    TEMPLATE = "Sweep {quantity} {object} into {bounds} without exceeding {constraint}."
    VERB = "exceeded"
    HORIZON = (2, 6)
    PUSHES_PER_BLOCK = 2
    BOUND = BoundGeometry(depth=0.16, width=0.20)
    LINE = LineGeometry(length=0.26)
    BOUND_CENTER = (-0.22, 0.0)
    #: VIMA's constraint_range: the line's position as a fraction of the bound's depth (from the back)
    LINE_RANGE = (0.15, 0.32)
    STAGE_X = -0.085
    LANE = 0.045

    def _sample_fixtures(self, rng):
        bx, by = self.BOUND_CENTER
        self.bound_xy, self.bound_yaw = np.array([bx, by]), 0.0
        r = float(rng.uniform(*self.LINE_RANGE))
        self.line_x = bx + (r - 0.5) * self.BOUND.depth
        self.line_xy = np.array([self.line_x, by])
        self.open_x = bx + self.BOUND.depth / 2
        deep = self.line_x + self.LINE.width / 2 + 0.035
        s = self.side
        self.slots_xy = [np.array([deep, s * self.LANE]), np.array([deep, -s * self.LANE]),
                         np.array([deep + 0.045, s * self.LANE])]

    def _pile_regions(self):
        s = self.side
        pile = (-0.04, 0.07, *sorted((s * 0.03, s * 0.25)))
        dpile = (-0.04, 0.07, *sorted((-s * 0.11, -s * 0.26)))
        return pile, dpile

    def zone(self) -> Polygon:
        bx, by = self.BOUND_CENTER
        return rect(self.line_x + self.LINE.width / 2, self.open_x, by - self.BOUND.width / 2, by + self.BOUND.width / 2)

    def constraint_zone(self) -> Polygon:
        by = self.BOUND_CENTER[1]
        return rect(-1.0, self.line_x + self.LINE.width / 2, by - self.LINE.length / 2, by + self.LINE.length / 2)


@peria_env("SweepNoTouchCons")
class SweepNoTouchCons(_SweepEnv):
    """Sweep blocks around the free end of a line into a sideways-open bound, never touching the line.

    **Task Description:**
    "Sweep {quantity} {object} into {bounds} without touching {constraint}." (VIMA-Bench
    ``sweep_without_touching``), with the spatula's push primitive: the line lies between the
    blocks and the bound, so the blocks go around its free end; exactly the asked number of swept
    blocks must end in the bound.  Horizon: 3 pushes per block asked (3, 6 or 9).

    **Randomizations:**
    - blocks, textures and the quantity as in :class:`SweepNoExceedCons`
    - the bound (``BOUND``, 18 cm deep x 14 cm wide) at x = ``LANE_X``, opening sideways; the line
      (``LINE``, 32 cm) along y at x = ``LINE_X``, its free end at a distance from the table's centre
      line uniform in ``LINE_END`` (2-5 cm), on the bound's open side
    - mirrored left/right with probability 0.5; beyond the line (seen from the bound) the swept
      blocks within 15 cm of its free end, the distractors farther along it, centres 5.5 cm apart,
      yaw uniform in [-pi, pi]
    - layouts are drawn again as in :class:`SweepNoExceedCons`
    - textures and levels: :class:`~peria_envs.tasks.vima.base.VimaEnv`

    **Success Conditions:**
    - exactly the asked number of swept blocks lie entirely in the bound's inner rectangle, and
      nothing failed
    - fails (``info["failure"]``): any part of a block inside the line's footprint, checked as in
      :class:`SweepNoExceedCons`; the other failures as there
    - progress: min(swept blocks in the bound, asked) / asked, 0 after a failure
    """

    ORACLE = oracle.NoTouchOracle

    TEMPLATE = "Sweep {quantity} {object} into {bounds} without touching {constraint}."
    VERB = "touched"
    HORIZON = (3, 9)
    PUSHES_PER_BLOCK = 3
    BOUND = BoundGeometry(depth=0.18, width=0.14)
    LINE = LineGeometry(length=0.32)
    LANE_X = -0.23
    LINE_X = -0.10
    LINE_END = (0.02, 0.05)  # the line's free end, |y| (on the bound's open side)
    CORRIDOR = 0.065  # corridor centre past the line's end

    def _sample_fixtures(self, rng):
        s = self.side
        inner_c = -s * 0.07  # bound inner centre y; open side at s * 0.02
        self.bound_xy, self.bound_yaw = np.array([self.LANE_X, inner_c]), s * math.pi / 2
        self.open_y = inner_c + s * self.BOUND.depth / 2
        self.back_y = inner_c - s * self.BOUND.depth / 2
        self.line_end = s * float(rng.uniform(*self.LINE_END))
        self.line_xy = np.array([self.LINE_X, self.line_end - s * self.LINE.length / 2])
        self.corridor_y = self.line_end + s * self.CORRIDOR
        self.slots_xy = [np.array([self.LANE_X, self.back_y + s * d]) for d in (0.03, 0.08, 0.13)]

    def _pile_regions(self):
        s = self.side
        e = s * self.line_end  # >= 0
        pile = (-0.035, 0.075, *sorted((s * (e - 0.15), s * (e - 0.01))))
        dpile = (-0.035, 0.075, *sorted((-s * 0.26, s * (e - 0.175))))
        return pile, dpile

    def zone(self) -> Polygon:
        g = self.BOUND
        return rect(self.LANE_X - g.width / 2, self.LANE_X + g.width / 2, self.back_y, self.open_y)

    def constraint_zone(self) -> Polygon:
        lx, ly = self.line_xy
        w, L = self.LINE.width, self.LINE.length
        return rect(lx - w / 2, lx + w / 2, ly - L / 2, ly + L / 2)


__all__ = ["SweepNoExceedCons", "SweepNoTouchCons"]
