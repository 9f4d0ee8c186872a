"""The SE(2) pick-and-place (and push) primitive, executed by the real Panda under physics.

Why not ``env.step`` with ``pd_ee_pose``: every ManiSkill control step pays ~5 ms of Python/torch
bookkeeping for 5 sim steps, so a pick-and-place costs ~1 s.  Here the arm's joint drive targets
(and velocity targets, so a free arm tracks without lag) are set directly on the PhysX
articulation and the physics is stepped at the env's sim frequency; inverse kinematics comes from
SAPIEN's Pinocchio model at a handful of Cartesian waypoints.  Nothing is teleported: objects move
only through contact with the fingers.

What the executor may know is what a real robot senses:
- the height under the pick point comes from the top-down depth image (a heightmap), and
- the place height is found by lowering slowly until the wrist stops following its command
  (proprioceptive contact detection), as a compliant arm would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import sapien

#: Panda finger joint targets (metres per finger).
FINGER_OPEN = 0.04
FINGER_CLOSED = -0.01
#: Depth below the sensed top surface at which the fingers close.
GRASP_DEPTH = 0.02
#: Minimal TCP height above the table (fingertips must not dig into it).
MIN_TCP_Z = 0.02
#: Clearance above the tallest thing on the table while carrying.
CARRY_CLEARANCE = 0.10
MIN_HOVER_Z = 0.20
#: Retracted TCP position (table frame) between primitives: above the near edge, out of the way.
HOME_TCP = (-0.615 + 0.27, 0.0, 0.30)
#: A lag between commanded and measured TCP height above this means contact.
CONTACT_LAG = 0.003
#: ...while over the last STALL_WINDOW sim steps it moved down less than this fraction of the command.
STALL_WINDOW = 3
STALL_FRACTION = 0.5
#: A lag this large is contact whatever the wrist is doing (something is sliding or giving way).
CONTACT_LAG_MAX = 0.006
#: Joint speed limit used to time free-space motions (rad/s) and Cartesian descent speeds (m/s).
JOINT_SPEED = 2.0
FAST_DESCENT = 0.25
SLOW_DESCENT = 0.04


@dataclass
class PrimitiveResult:
    """What happened during one primitive, as the robot itself can tell."""

    sim_steps: int = 0
    grasped: bool = False
    ik_failed: bool = False
    pick_contact: bool = False
    place_contact_z: float | None = None
    events: list[str] = field(default_factory=list)


class Heightmap:
    """World-frame points seen by the top-down depth camera, queried by xy neighbourhood."""

    def __init__(self, points: np.ndarray):
        pts = points.reshape(-1, 3)
        self.points = pts[np.isfinite(pts).all(axis=1)]

    def max_height(self, x: float, y: float, radius: float) -> float:
        d2 = (self.points[:, 0] - x) ** 2 + (self.points[:, 1] - y) ** 2
        sel = self.points[d2 <= radius * radius, 2]
        return float(max(sel.max(), 0.0)) if sel.size else 0.0

    def global_max(self) -> float:
        return float(max(self.points[:, 2].max(), 0.0)) if self.points.size else 0.0


def _min_jerk(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position and derivative of the min-jerk profile 10s^3 - 15s^4 + 6s^5 on [0, 1]."""
    pos = 10 * s**3 - 15 * s**4 + 6 * s**5
    vel = 30 * s**2 - 60 * s**3 + 30 * s**4
    return pos, vel


class PandaExecutor:
    """Drives one Panda (CPU PhysX) through SE(2) primitives by joint drive targets."""

    def __init__(self, robot: sapien.physx.PhysxArticulation, physx_system, sim_freq: int, step_callback=None):
        self.robot = robot
        self.px = physx_system
        self.dt = 1.0 / sim_freq
        self.step_callback = step_callback
        self.joints = robot.get_active_joints()
        self.arm = self.joints[:7]
        self.fingers = self.joints[7:9]
        self.pin = robot.create_pinocchio_model()
        links = robot.get_links()
        self.tcp = next(link for link in links if link.get_name().endswith("panda_hand_tcp"))
        self.tcp_index = links.index(self.tcp)
        self.mask = np.array([1] * 7 + [0, 0], dtype=np.int32)
        self.finger_target = FINGER_OPEN
        self.q_cmd = np.asarray(robot.get_qpos()[:7], dtype=np.float64)
        self.rest_qpos: np.ndarray | None = None
        self._home: np.ndarray | None = None
        self.steps = 0

    def home_qpos(self, rest: np.ndarray) -> np.ndarray:
        """Joint positions of the retracted pose: gripper open, pointing down, behind the workspace."""
        if self._home is None:
            q = self._ik(*HOME_TCP, 0.0, np.asarray(rest, dtype=np.float64))
            if q is None:  # pragma: no cover - the home pose is well inside the Panda's reach
                raise RuntimeError("no IK solution for the home pose")
            q = np.asarray(q, dtype=np.float64).copy()
            q[7:9] = FINGER_OPEN
            self._home = q
        return self._home.copy()

    def sync(self) -> None:
        """Take the current joint positions as the commanded ones (after a reset)."""
        q = self.robot.get_qpos()
        self.q_cmd = np.asarray(q[:7], dtype=np.float64)
        self.finger_target = float(q[7])
        if self.rest_qpos is None:
            self.rest_qpos = np.asarray(q, dtype=np.float64).copy()

    # ------------------------------------------------------------------ kinematics
    @staticmethod
    def topdown_pose(x: float, y: float, z: float, yaw: float) -> sapien.Pose:
        """TCP pose pointing straight down; fingers close along (-sin yaw, cos yaw)."""
        approaching = np.array([0.0, 0.0, -1.0])
        closing = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        ortho = np.cross(closing, approaching)
        mat = np.eye(4)
        mat[:3, :3] = np.stack([ortho, closing, approaching], axis=1)
        mat[:3, 3] = [x, y, z]
        return sapien.Pose(mat)

    def ik(self, x: float, y: float, z: float, yaw: float, seed: np.ndarray) -> np.ndarray | None:
        """Top-down IK near ``seed``; falls back to the rest pose as a seed when that fails."""
        q = self._ik(x, y, z, yaw, seed)
        if q is None and self.rest_qpos is not None:
            q = self._ik(x, y, z, yaw, self.rest_qpos)
        return q

    def _ik(self, x: float, y: float, z: float, yaw: float, seed: np.ndarray) -> np.ndarray | None:
        base = self.robot.get_root_pose()
        best = None
        # a parallel gripper is symmetric under a half turn; take the branch nearest the seed
        for cand_yaw in (yaw, yaw + math.pi, yaw - math.pi):
            target = base.inv() * self.topdown_pose(x, y, z, cand_yaw)
            q, ok, _ = self.pin.compute_inverse_kinematics(
                self.tcp_index, target, initial_qpos=seed, active_qmask=self.mask, max_iterations=200
            )
            if not ok:
                continue
            lo, hi = self.robot.get_qlimit()[:7].T
            if np.any(q[:7] < lo - 1e-3) or np.any(q[:7] > hi + 1e-3):
                continue
            cost = float(np.abs(q[:7] - seed[:7]).sum())
            if best is None or cost < best[0]:
                best = (cost, q)
        return None if best is None else best[1]

    def qpos(self) -> np.ndarray:
        return self.robot.get_qpos()

    def tcp_z(self) -> float:
        return float(self.tcp.get_entity_pose().p[2])

    # ------------------------------------------------------------------ low-level motion
    def _set_targets(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        self.q_cmd = np.asarray(q[:7], dtype=np.float64)
        for i, j in enumerate(self.arm):
            j.set_drive_target(float(q[i]))
            j.set_drive_velocity_target(0.0 if qd is None else float(qd[i]))
        for j in self.fingers:
            j.set_drive_target(self.finger_target)

    def _step(self, n: int = 1) -> None:
        for _ in range(n):
            self.px.step()
            if self.step_callback is not None:
                self.step_callback()
        self.steps += n

    def move_joints(self, q_goal: np.ndarray, duration: float | None = None) -> None:
        q0 = self.q_cmd.copy()
        q_goal = np.asarray(q_goal[:7])
        if duration is None:
            duration = max(float(np.abs(q_goal - q0).max()) / JOINT_SPEED, 0.15)
        n = max(int(round(duration / self.dt)), 1)
        s = (np.arange(1, n + 1)) / n
        pos, vel = _min_jerk(s)
        for k in range(n):
            q = q0 + (q_goal - q0) * pos[k]
            qd = (q_goal - q0) * vel[k] / duration
            self._set_targets(q, qd)
            self._step()
        self._set_targets(q_goal)

    def settle(self, n: int) -> None:
        self._set_targets(self.q_cmd)
        self._step(n)

    def set_fingers(self, target: float, duration: float) -> None:
        self.finger_target = target
        for j in self.fingers:
            j.set_drive_target(target)
        self._step(max(int(round(duration / self.dt)), 1))

    def descend(self, x: float, y: float, yaw: float, z_from: float, z_to: float, speed: float,
                seed: np.ndarray, detect: bool) -> tuple[float | None, np.ndarray] | None:
        """Lower the TCP vertically; stop at the first contact if ``detect``.

        Returns (contact height or None, last commanded qpos), or None when IK fails.
        """
        n_way = max(int(math.ceil((z_from - z_to) / 0.02)), 1)
        zs = np.linspace(z_from, z_to, n_way + 1)
        qs = [seed]
        for z in zs[1:]:
            q = self.ik(x, y, float(z), yaw, qs[-1])
            if q is None:
                return None
            qs.append(q)
        seg_steps = max(int(round((zs[0] - zs[1]) / speed / self.dt)), 1)
        history: list[float] = []
        stall = STALL_FRACTION * speed * self.dt * STALL_WINDOW
        for w in range(n_way):
            qa, qb = np.asarray(qs[w][:7]), np.asarray(qs[w + 1][:7])
            qd = (qb - qa) / (seg_steps * self.dt)
            for k in range(1, seg_steps + 1):
                frac = k / seg_steps
                self._set_targets(qa + (qb - qa) * frac, qd)
                self._step()
                if detect:
                    z_cmd = zs[w] + (zs[w + 1] - zs[w]) * frac
                    z_meas = self.tcp_z()
                    history.append(z_meas)
                    # contact = the wrist lags its command *and* has stopped moving down (a stall),
                    # which tells a touch apart from the ordinary tracking lag of a moving arm
                    stalled = len(history) > STALL_WINDOW and history[-STALL_WINDOW - 1] - z_meas < stall
                    lag = z_meas - z_cmd
                    if (lag > CONTACT_LAG and stalled) or lag > CONTACT_LAG_MAX:
                        q_now = self.robot.get_qpos()
                        self._set_targets(q_now)
                        return z_meas, q_now
        return (None, qs[-1])

    def fingers_gap(self) -> float:
        q = self.robot.get_qpos()
        return float(q[7] + q[8])

    # ------------------------------------------------------------------ primitives
    def pick_place(self, pick: np.ndarray, place: np.ndarray, heightmap: Heightmap) -> PrimitiveResult:
        """Approach, descend, close, lift, carry, lower until contact, open, retract."""
        res = PrimitiveResult()
        start = self.steps
        px, py, pyaw = (float(v) for v in pick)
        qx, qy, qyaw = (float(v) for v in place)
        top = heightmap.max_height(px, py, 0.012)
        grasp_z = max(top - GRASP_DEPTH, MIN_TCP_Z)
        seed = self.robot.get_qpos()
        # carry high enough to clear everything; lower (down to a minimal margin) where the arm
        # cannot reach that high at both ends
        tallest = heightmap.global_max()
        hover = None
        for clearance in (CARRY_CLEARANCE, 0.08, 0.065):
            h = max(MIN_HOVER_Z, tallest + clearance)
            if self.ik(px, py, h, pyaw, seed) is not None and self.ik(qx, qy, h, qyaw, seed) is not None:
                hover = h
                break
        if hover is None:
            res.ik_failed = True
            res.events.append("no reachable carry height")
            return self._finish(res, start)

        q_above = self.ik(px, py, hover, pyaw, seed)
        if q_above is None:
            res.ik_failed = True
            res.events.append("no IK solution above the pick point")
            return self._finish(res, start)
        if self.finger_target != FINGER_OPEN:
            self.set_fingers(FINGER_OPEN, 0.1)
        self.move_joints(q_above)
        q_pre = self.ik(px, py, grasp_z + 0.05, pyaw, q_above)
        if q_pre is None:
            res.ik_failed = True
            return self._finish(res, start)
        self.move_joints(q_pre, duration=max((hover - grasp_z - 0.05) / FAST_DESCENT, 0.15))
        out = self.descend(px, py, pyaw, grasp_z + 0.05, grasp_z, SLOW_DESCENT * 2, q_pre, detect=True)
        if out is None:
            res.ik_failed = True
            return self._finish(res, start)
        res.pick_contact = out[0] is not None
        self.set_fingers(FINGER_CLOSED, 0.35)
        res.grasped = self.fingers_gap() > 0.004
        res.events.append("grasped" if res.grasped else "grasp missed")

        q_lift = self.ik(px, py, hover, pyaw, self.robot.get_qpos())
        if q_lift is None:
            res.ik_failed = True
            return self._finish(res, start)
        self.move_joints(q_lift, duration=max((hover - grasp_z) / FAST_DESCENT, 0.2))
        q_carry = self.ik(qx, qy, hover, qyaw, q_lift)
        if q_carry is None:
            res.ik_failed = True
            res.events.append("no IK solution above the place point")
            return self._finish(res, start)
        self.move_joints(q_carry)
        # fast down to just above the highest thing under the place footprint, then feel for contact
        place_top = heightmap.max_height(qx, qy, 0.035)
        z_slow = min(hover, place_top + 0.075)
        q_slow = self.ik(qx, qy, z_slow, qyaw, q_carry)
        if q_slow is None:
            res.ik_failed = True
            return self._finish(res, start)
        self.move_joints(q_slow, duration=max((hover - z_slow) / FAST_DESCENT, 0.15))
        out = self.descend(qx, qy, qyaw, z_slow, MIN_TCP_Z, SLOW_DESCENT, q_slow, detect=True)
        if out is None:
            res.ik_failed = True
            return self._finish(res, start)
        res.place_contact_z = out[0]
        if out[0] is not None:
            # stop pressing: command the height where contact was felt, let the stack settle
            q_rest = self.ik(qx, qy, out[0] + 0.001, qyaw, self.robot.get_qpos())
            if q_rest is not None:
                self.move_joints(q_rest, duration=0.08)
            self.settle(5)
        self.set_fingers(FINGER_OPEN, 0.25)
        q_up = self.ik(qx, qy, hover, qyaw, self.robot.get_qpos())
        if q_up is not None:
            self.move_joints(q_up, duration=max((hover - (out[0] or MIN_TCP_Z)) / FAST_DESCENT, 0.2))
        return self._finish(res, start)

    def _finish(self, res: PrimitiveResult, start: int) -> PrimitiveResult:
        if self.finger_target != FINGER_OPEN:
            self.set_fingers(FINGER_OPEN, 0.2)
        if self._home is not None:  # retract out of the workspace, as Ravens' primitives do
            self.move_joints(self._home)
        self.settle(10)
        res.sim_steps = self.steps - start
        return res
