"""The pick-and-place executor of shaped objects: the Panda executor keeping the commanded wrist turn.

Beside ``panda.py`` (``PandaExecutor``, cubes) and ``push.py`` (the spatula); the
Letters and VIMA pick-and-place tasks choose it in their ``_make_executor`` hook.
"""

from __future__ import annotations

import math

import numpy as np

from peria_envs.executors.panda import PandaExecutor
from peria_envs.oracles import geometry


class LetterExecutor(PandaExecutor):
    """The Panda executor, turning the wrist by exactly (place yaw - pick yaw).

    Why: the base executor treats a TCP yaw modulo a half turn (a parallel gripper is symmetric)
    and picks the IK branch nearest the arm's configuration independently at the pick and at the
    place; when the wrist would run into its limit on the way, the carried object arrives turned
    by an extra half turn.  A cube does not care; a letter does (d becomes p).  Here the pick
    branch is chosen so that the place branch "pick branch + commanded rotation" is reachable, and
    both are kept; the base behaviour remains the fallback where neither pair is reachable.
    """

    _ctx: dict | None = None
    HOVER_Z = 0.2
    LOW_Z = 0.02

    def __init__(self, *args, retract: bool = True, **kwargs):
        super().__init__(*args, **kwargs)
        #: whether a primitive ends with the arm back at the home pose (``PandaExecutor._finish``)
        self.retract = retract

    def home_qpos(self, rest: np.ndarray) -> np.ndarray:
        q = super().home_qpos(rest)
        if not self.retract:
            self._home = None  # the home pose is where an episode starts, never where a primitive ends
        return q

    def pick_place(self, pick, place, heightmap):
        delta = geometry.wrap_angle(float(place[2]) - float(pick[2]))
        px, py, pyaw = (float(v) for v in pick)
        qx, qy = float(place[0]), float(place[1])
        seed = np.asarray(self.robot.get_qpos(), dtype=np.float64)
        branch, best = None, None
        for b in (pyaw, geometry.wrap_angle(pyaw + math.pi)):
            cost = self._path_cost(seed, [(px, py, b), (qx, qy, b + delta)])
            if cost is not None and (best is None or cost < best):
                branch, best = b, cost
        self._ctx = {"pick": (px, py), "place": (qx, qy), "delta": delta, "branch": branch}
        try:
            return super().pick_place(pick, place, heightmap)
        finally:
            self._ctx = None

    def _path_cost(self, seed: np.ndarray, stops: list[tuple[float, float, float]]) -> float | None:
        """Joint travel over above/at each stop (x, y, yaw) in turn, or None if one is unreachable."""
        cost, q = 0.0, seed
        for x, y, yaw in stops:
            above = self._solve(x, y, self.HOVER_Z, yaw, q)
            if above is None:
                return None
            low = self._solve(x, y, self.LOW_Z, yaw, above[1])
            if low is None:
                return None
            cost += above[0]
            q = above[1]
        return cost

    def _solve(self, x: float, y: float, z: float, yaw: float, seed: np.ndarray) -> tuple[float, np.ndarray] | None:
        target = self.robot.get_root_pose().inv() * self.topdown_pose(x, y, z, yaw)
        q, ok, _ = self.pin.compute_inverse_kinematics(
            self.tcp_index, target, initial_qpos=seed, active_qmask=self.mask, max_iterations=200
        )
        if not ok:
            return None
        q = np.array(q, dtype=np.float64)
        lo, hi = self.robot.get_qlimit()[:7].T
        # the last joint is a revolute wrist: a solution a full turn outside its range is the same pose
        if q[6] > hi[6] + 1e-3 and q[6] - 2 * math.pi >= lo[6] - 1e-3:
            q[6] -= 2 * math.pi
        elif q[6] < lo[6] - 1e-3 and q[6] + 2 * math.pi <= hi[6] + 1e-3:
            q[6] += 2 * math.pi
        if np.any(q[:7] < lo - 1e-3) or np.any(q[:7] > hi + 1e-3):
            return None
        return float(np.abs(q[:7] - seed[:7]).sum()), q

    def _ik(self, x, y, z, yaw, seed):
        ctx = self._ctx
        if ctx is None or ctx["branch"] is None:
            return super()._ik(x, y, z, yaw, seed)
        at_pick = math.hypot(x - ctx["pick"][0], y - ctx["pick"][1]) < 1e-6
        at_place = math.hypot(x - ctx["place"][0], y - ctx["place"][1]) < 1e-6
        if at_pick == at_place:  # pick and place at one point, or elsewhere: base behaviour
            return super()._ik(x, y, z, yaw, seed)
        want = ctx["branch"] + (ctx["delta"] if at_place else 0.0)
        keep = min((yaw, yaw + math.pi, yaw - math.pi), key=lambda c: abs(geometry.wrap_angle(c - want)))
        sol = self._solve(x, y, z, keep, seed)
        return sol[1] if sol is not None else super()._ik(x, y, z, yaw, seed)


__all__ = ["LetterExecutor"]
