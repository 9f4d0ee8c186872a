"""Where a Letters row is, and where the oracle builds one: the ``ROW_*`` and ``FLAT_*`` constants.

Shared by the Letters tasks (``LettersEnv.rows``, the samplers) and their oracle
(``peria_envs/oracles/letters.py``); ``docs/letters.md`` explains the tolerances.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from peria_envs import workspace
from peria_envs.workspace import Area

#: A row: letters whose centres lie within ROW_X_TOL of the row's median line (table x = image
#: rows), each within ROW_MAX_YAW of upright, resting flat, neighbours' bounding boxes (along y)
#: at most ROW_MAX_GAP apart and overlapping by at most -ROW_MIN_GAP.  Read in decreasing y
#: (left to right in the top-down image).
ROW_X_TOL = 0.03
ROW_MAX_GAP = 0.05
ROW_MIN_GAP = -0.01
ROW_MAX_YAW = 0.5
#: Resting flat: origin (bottom face) within FLAT_Z of the table and tilt below FLAT_TILT (rad).
FLAT_Z = 0.008
FLAT_TILT = 0.25

#: Where the oracle builds rows: the baseline (font baseline of every glyph) near the bottom edge,
#: letters ROW_GAP apart, the row centred on the workspace.  Spawned letters keep out of ROW_STRIP.
ROW_BASELINE_X = workspace.X_MIN + 0.02
ROW_GAP = 0.015
ROW_Y_MARGIN = 0.01
ROW_STRIP = Area("row strip", workspace.X_MIN, workspace.X_MIN + 0.125, workspace.Y_MIN, workspace.Y_MAX)
ROW_LENGTH = workspace.Y_MAX - workspace.Y_MIN - 2 * ROW_Y_MARGIN


@dataclass
class LetterGeom:
    """Current footprint of one letter (``LettersEnv.geom``), and its bounding box."""

    obj: Any
    poly: Any
    x_min: float
    y_min: float
    x_max: float
    y_max: float


__all__ = [
    "FLAT_TILT", "LetterGeom", "FLAT_Z", "ROW_BASELINE_X", "ROW_GAP", "ROW_LENGTH", "ROW_MAX_GAP", "ROW_MAX_YAW", "ROW_MIN_GAP",
    "ROW_STRIP", "ROW_X_TOL", "ROW_Y_MARGIN",
]
