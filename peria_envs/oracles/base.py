"""What every oracle shares: the step it returns and the loop around a family's planner.

An oracle is bound to one env (``Oracle(env)``, built once per env by
``PeriaTabletopEnv.oracle``) and reads only the env's state: object poses and attributes, the
episode's slots and the task's own state queries (``env.blocks()``, ``env.targets()`` ...).  It
keeps no state of its own, so the same scene always gives the same step.  No oracle module imports
a task module: the task names its oracle (``ORACLE = MoveOracle``), never the other way round.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from peria_envs import workspace


@dataclass
class OracleStep:
    """The oracle's next primitive and what it means in words."""

    action: np.ndarray
    subinstruction: str
    pick_id: str
    target: str  # object id or area name


class Oracle:
    """A scripted solver of one env: :meth:`next_step` from the env's current state.

    Subclasses implement :meth:`plan`; :meth:`next_step` adds what every task shares: nothing to
    do once the task is solved, and no step that leaves the reachable table.
    """

    def __init__(self, env: Any):
        self.env = env

    def next_step(self) -> OracleStep | None:
        """The next oracle step from the current state, or None when nothing is left to do."""
        if bool(self.env.check_success()[0]):
            return None
        step = self.plan()
        if step is None:
            return None
        a = step.action
        if not (workspace.REACH.contains(a[0], a[1]) and workspace.REACH.contains(a[3], a[4])):
            return None  # an object the task needs has left the reachable table: unsolvable
        return step

    def plan(self) -> OracleStep | None:
        """The task's next step, the task not yet solved (None: nothing the oracle can do)."""
        raise NotImplementedError


__all__ = ["Oracle", "OracleStep"]
