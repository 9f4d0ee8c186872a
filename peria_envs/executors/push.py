"""The SE(2) push primitive (VIMA-Bench's ``Push`` with a spatula), executed by the real Panda.

Action ``Box(6)`` = (start x, start y, start yaw, end x, end y, end yaw), table metres/radians:
the spatula blade is lowered at the start point, pushed in a straight line to the end point at a
constant height just above the table, lifted, and the arm retracts home.  The blade is always
perpendicular to the push direction (its face looks along ``end - start``); the two yaw entries
are *ignored* (they exist so that the action space is the pick-place ``Box(6)``; they must still
be finite and inside [-pi, pi]).  The start / end points are the blade's centre line.

The spatula (``SpatulaGeometry``) is held between the closed fingers: a short vertical shaft whose
top sits at the TCP and a thin blade at its bottom, the blade's width along the fingers' closing
axis.  Attachment: a *kinematic* rigid body whose kinematic target is set before every physics
step to the pose the hand's TCP link will have at the end of that step (current pose + measured
link velocity x dt).  So the arm really moves (joint drive targets + Pinocchio IK, exactly like
``PandaExecutor``) and the blade moves objects only through contact; the blade's reaction force
is not fed back into the arm (the blocks weigh ~16 g, far below what the Panda's drives notice).
Why not a PhysX joint to the hand link: a dynamic spatula on a joint is a second, softer spring
between hand and blade (it sags and lags under load and needs its own collision filtering
against the fingers it is squeezed between), and a kinematic body pressed into the table has no
contact with static geometry, so the blade can never drive the arm into the table either.
The measured tracking error of the attachment is in ``docs/tasks.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sapien

from peria_envs import workspace
from peria_envs.executors.panda import HOME_TCP, PandaExecutor, PrimitiveResult


@dataclass(frozen=True)
class SpatulaGeometry:
    """Spatula sizes (metres): blade width along the fingers' closing axis, tiny thickness."""

    blade_width: float = 0.10
    blade_height: float = 0.010
    blade_thickness: float = 0.005
    shaft_length: float = 0.045
    shaft_width: float = 0.010


SPATULA = SpatulaGeometry()
#: Height of the blade's lower edge above the table while pushing (clears 2 mm lines).
BLADE_CLEARANCE = 0.004
#: Height of the blade's lower edge while travelling above the scene.
TRAVEL_CLEARANCE = 0.06
#: Push speed along the line (m/s) and spacing of the IK waypoints (m).
PUSH_SPEED = 0.12
WAYPOINT_SPACING = 0.01
DESCENT_SPEED = 0.15
#: Limits on the pushed distance.
MIN_PUSH = 0.01
MAX_PUSH = 0.85  # covers the whole reachable region (its diagonal is 0.81 m)
#: Fingers hold the shaft: per-finger opening slightly under half the shaft width (they squeeze).
FINGER_HOLD = SPATULA.shaft_width / 2 - 0.001


def push_tcp_z(geometry: SpatulaGeometry = SPATULA, clearance: float = BLADE_CLEARANCE) -> float:
    """TCP height that puts the blade's lower edge ``clearance`` above the table."""
    return clearance + geometry.blade_height + geometry.shaft_length


def validate_push(action) -> np.ndarray:
    """Check a push action; raise ValueError (never touching the simulation) when it is bad."""
    a = workspace.validate_pose_pair(action, "push", ("start", "end"), prefix="push ")
    length = float(np.hypot(a[3] - a[0], a[4] - a[1]))
    if not MIN_PUSH <= length <= MAX_PUSH:
        raise ValueError(f"push length {length:.3f} m is outside [{MIN_PUSH}, {MAX_PUSH}] m")
    return a


def push_yaw(start: np.ndarray, end: np.ndarray) -> float:
    """TCP yaw of a push: the blade (along the closing axis) ends up perpendicular to the motion."""
    d = np.asarray(end[:2], dtype=np.float64) - np.asarray(start[:2], dtype=np.float64)
    return float(math.atan2(d[1], d[0]))


def build_spatula(scene, name: str = "spatula", geometry: SpatulaGeometry = SPATULA, color=(0.25, 0.25, 0.28, 1.0)):
    """The kinematic spatula: shaft + blade, origin at the TCP (shaft top), local z pointing down.

    Its collision shapes share the Panda links' self-collision bits (group 2), so the fingers that
    squeeze the shaft never collide with it; everything else (blocks) does.
    """
    builder = scene.create_actor_builder()
    g = geometry
    mat = sapien.pysapien.physx.PhysxMaterial(static_friction=0.5, dynamic_friction=0.5, restitution=0.0)
    render = sapien.render.RenderMaterial(base_color=list(color), roughness=0.4, metallic=0.3)
    shaft_half = [g.shaft_width / 2, g.shaft_width / 2, g.shaft_length / 2]
    shaft_pose = sapien.Pose(p=[0, 0, g.shaft_length / 2])
    blade_half = [g.blade_thickness / 2, g.blade_width / 2, g.blade_height / 2]
    blade_pose = sapien.Pose(p=[0, 0, g.shaft_length + g.blade_height / 2])
    builder.add_box_collision(pose=shaft_pose, half_size=shaft_half, material=mat)
    builder.add_box_collision(pose=blade_pose, half_size=blade_half, material=mat)
    builder.add_box_visual(pose=shaft_pose, half_size=shaft_half, material=render)
    builder.add_box_visual(pose=blade_pose, half_size=blade_half, material=render)
    builder.set_initial_pose(sapien.Pose(p=[0, 0, 1.5]))
    actor = builder.build_kinematic(name=name)
    for comp in _components(actor):
        for shape in comp.get_collision_shapes():
            g0, g1, _g2, g3 = shape.get_collision_groups()
            shape.set_collision_groups([g0, g1, 0x7FFF, g3])
    return actor


def _components(actor) -> list:
    return [o.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent) for o in actor._objs]


@dataclass
class PushResult(PrimitiveResult):
    """A push as the robot can tell it, plus the spatula-tracking error it measured."""

    pushed: float = 0.0  # metres the blade travelled at push height
    max_track_error: float = 0.0  # largest |spatula - hand TCP| position gap after a step (m)


class PushExecutor(PandaExecutor):
    """``PandaExecutor`` with a spatula in the hand and the straight-line push primitive.

    ``monitor`` (if set) is called every ``monitor_every`` physics steps during the primitive;
    tasks use it to check constraints *during* the motion, as VIMA-Bench does.
    """

    def __init__(self, robot, physx_system, sim_freq: int, spatula, geometry: SpatulaGeometry = SPATULA,
                 monitor: Callable[[], None] | None = None, monitor_every: int = 5):
        super().__init__(robot, physx_system, sim_freq)
        self.spatula = spatula
        self.spatula_body = _components(spatula)[0]
        self.geometry = geometry
        self.monitor = monitor
        self.monitor_every = int(monitor_every)
        self.finger_target = FINGER_HOLD
        self.track_error = 0.0
        self.predict = True  # predict the TCP pose at the end of the step (else: one-step lag)

    # ------------------------------------------------------------------ spatula attachment
    def tcp_pose_fk(self, qpos: np.ndarray) -> sapien.Pose:
        """World TCP pose of a joint configuration (forward kinematics, no simulation)."""
        self.pin.compute_forward_kinematics(np.asarray(qpos, dtype=np.float64))
        return self.robot.get_root_pose() * self.pin.get_link_pose(self.tcp_index)

    def place_spatula(self, qpos: np.ndarray | None = None) -> None:
        """Teleport the spatula into the hand (episode setup only, before any physics step)."""
        pose = self.tcp_pose_fk(self.robot.get_qpos() if qpos is None else qpos)
        self.spatula_body.set_kinematic_target(pose)
        self.spatula.set_pose(pose)

    def track_spatula(self) -> None:
        """Set the kinematic target to where the TCP will be after the next step."""
        pose = self.tcp.get_entity_pose()
        if self.predict:
            v = np.asarray(self.tcp.get_linear_velocity(), dtype=np.float64)
            pose = sapien.Pose(p=np.asarray(pose.p) + v * self.dt, q=pose.q)
        self.spatula_body.set_kinematic_target(pose)

    def _step(self, n: int = 1) -> None:
        for _ in range(n):
            self.track_spatula()
            self.px.step()
            self.steps += 1
            gap = float(np.linalg.norm(np.asarray(self.spatula_body.get_entity_pose().p)
                                       - np.asarray(self.tcp.get_entity_pose().p)))
            self.track_error = max(self.track_error, gap)
            if self.monitor is not None and self.steps % self.monitor_every == 0:
                self.monitor()

    # ------------------------------------------------------------------ kinematics
    def home_qpos(self, rest: np.ndarray) -> np.ndarray:
        """The retracted pose, fingers closed on the spatula's shaft."""
        q = super().home_qpos(rest)
        q[7:9] = FINGER_HOLD
        self._home[7:9] = FINGER_HOLD
        return q

    def plan_line(self, start: np.ndarray, end: np.ndarray, z: float, yaw: float, seed: np.ndarray) -> list | None:
        """IK solutions at waypoints every ``WAYPOINT_SPACING`` along the segment (None if any fails)."""
        length = float(np.linalg.norm(end - start))
        n = max(int(math.ceil(length / WAYPOINT_SPACING)), 1)
        qs = []
        q = seed
        for k in range(n + 1):
            p = start + (end - start) * k / n
            q = self.ik(float(p[0]), float(p[1]), z, yaw, q)
            if q is None:
                return None
            qs.append(np.asarray(q, dtype=np.float64))
        return qs

    def follow(self, qs: list, length: float, speed: float) -> None:
        """Track joint waypoints (evenly spaced in Cartesian space) at a constant Cartesian speed."""
        if len(qs) < 2:
            return
        seg = length / (len(qs) - 1)
        seg_steps = max(int(round(seg / speed / self.dt)), 1)
        for w in range(len(qs) - 1):
            qa, qb = qs[w][:7], qs[w + 1][:7]
            qd = (qb - qa) / (seg_steps * self.dt)
            for k in range(1, seg_steps + 1):
                self._set_targets(qa + (qb - qa) * k / seg_steps, qd)
                self._step()
        self._set_targets(qs[-1])

    # ------------------------------------------------------------------ primitive
    def push(self, start: np.ndarray, end: np.ndarray) -> PushResult:
        """Hover above start, lower the blade, push straight to end, lift, retract home.

        Every IK solution is computed before the arm moves: an unreachable push leaves the arm
        where it is (``ik_failed``) instead of stopping half-way.
        """
        res = PushResult()
        start_steps = self.steps
        self.track_error = 0.0
        s = np.asarray(start[:2], dtype=np.float64)
        e = np.asarray(end[:2], dtype=np.float64)
        yaw = push_yaw(s, e)
        z_push = push_tcp_z(self.geometry)
        z_travel = push_tcp_z(self.geometry, TRAVEL_CLEARANCE)
        seed = np.asarray(self.robot.get_qpos(), dtype=np.float64)
        q_above = self.ik(float(s[0]), float(s[1]), z_travel, yaw, seed)
        down = None
        if q_above is not None:
            # vertical descent waypoints
            zs = np.linspace(z_travel, z_push, max(int(math.ceil((z_travel - z_push) / 0.02)), 1) + 1)
            down = [q_above]
            for z in zs[1:]:
                q = self.ik(float(s[0]), float(s[1]), float(z), yaw, down[-1])
                if q is None:
                    down = None
                    break
                down.append(np.asarray(q, dtype=np.float64))
        line = None if down is None else self.plan_line(s, e, z_push, yaw, down[-1])
        up = None
        if line is not None:
            q_up = self.ik(float(e[0]), float(e[1]), z_travel, yaw, line[-1])
            up = None if q_up is None else [line[-1], np.asarray(q_up, dtype=np.float64)]
        if up is None:
            res.ik_failed = True
            res.events.append("no IK solution along the push")
            return self._finish(res, start_steps)
        self.move_joints(q_above)
        self.follow(down, z_travel - z_push, DESCENT_SPEED)
        self.settle(3)
        length = float(np.linalg.norm(e - s))
        self.follow(line, length, PUSH_SPEED)
        res.pushed = length
        self.settle(5)
        self.move_joints(up[-1], duration=max((z_travel - z_push) / DESCENT_SPEED, 0.2))
        res.events.append("pushed")
        return self._finish(res, start_steps)

    def _finish(self, res: PrimitiveResult, start: int) -> PrimitiveResult:
        if self._home is not None:
            self.move_joints(self._home)
        self.settle(10)
        res.sim_steps = self.steps - start
        if isinstance(res, PushResult):
            res.max_track_error = self.track_error
        return res


__all__ = [
    "BLADE_CLEARANCE",
    "HOME_TCP",
    "PushExecutor",
    "PushResult",
    "SPATULA",
    "SpatulaGeometry",
    "build_spatula",
    "push_tcp_z",
    "push_yaw",
    "validate_push",
]
