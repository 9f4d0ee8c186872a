"""How fast is a PERIA pick-and-place, and a PERIA keyframe, against plain SAPIEN and ManiSkill?

One file, top to bottom (CleanRL style).  For the same pick-and-place (a small block picked and
stacked on another block, the layout of ``--task`` at seeds ``--seed ... --seed + repeats - 1``):

  (a) SAPIEN physics floor: the time spent inside ``px.step()`` during the sim steps our primitive
      executes.  The executor's ``px`` is wrapped by a proxy that accumulates the time of each
      ``step()`` call (measured during run (b), so (a) and (b) are the very same motion).  Every
      reset builds a fresh scene and executor, so the proxy is put back in after each reset.
  (b) PERIA primitive: one ``env.step(action)`` of the env in its default ``pick_place`` control
      mode, minus the time of the observation render (``_render_top`` called by ``get_obs``).
  (c) ManiSkill ``env.step`` with ``control_mode="pd_ee_pose"`` (same env class, sim 100 Hz,
      control 20 Hz, ``obs_mode="state"``), driven through the same waypoints: above pick, down,
      close, up, above place, down, open, up.  Timed over the whole loop of ``env.step`` calls
      (actions precomputed), and also scaled to the sim steps of (b) ("equal motion").

Per keyframe image (128x96):

  (d) PERIA top-down render ``env.unwrapped._render_top()``: arm hidden; rgb + depth capture and
      the heightmap the executor senses (deprojection) included.
  (e) ManiSkill's standard observation path with the arm drawn: ``env.unwrapped.get_obs()`` of the
      same env class created with ``obs_mode="rgb", control_mode="pd_joint_pos"`` (ManiSkill's own
      ``get_obs``: ``update_render`` + ``capture_sensor_data`` + sensor ``get_obs`` + state part).
  (e2) for reference: PERIA's front sensor with the arm drawn (``_render_front()``, 128x96).

Oracle throughput: ``step = env.unwrapped.plan_next(); env.step(step.action)`` until the oracle is
done or the episode terminates/truncates, on a few tasks; reset and keyframe renders included.

Run:  .venv/bin/python benchmarks/env_speed.py --repeats 5 --out docs/performance.md
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import shlex
import statistics
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import torch

import peria_envs  # noqa: F401  (configures Vulkan, registers PERIA/... ids)
from peria_envs.executors.panda import (
    CARRY_CLEARANCE,
    FAST_DESCENT,
    GRASP_DEPTH,
    MIN_HOVER_Z,
    SLOW_DESCENT,
    PandaExecutor,
)

ORACLE_TASKS = ("PERIA/StackAllBlocks-v0", "PERIA/PutBlockInMatchingBowl-v0", "PERIA/MoveColorBlocktoArea-v0")


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeats", type=int, default=5, help="pick-and-places per measurement (seeds seed..seed+N-1)")
    p.add_argument("--frames", type=int, default=50, help="renders per image measurement")
    p.add_argument("--oracle-episodes", type=int, default=3, help="oracle episodes per task")
    p.add_argument("--oracle-tasks", nargs="*", default=list(ORACLE_TASKS))
    p.add_argument("--task", default="PERIA/StackAllBlocks-v0", help="task whose layouts the pick-and-place uses")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="docs/performance.md", help="markdown report ('' to skip)")
    return p.parse_args()


def med(xs):
    return statistics.median(xs)


class TimedPhysics:
    """Proxy of a PhysX system that accumulates the wall time spent inside ``step()``."""

    def __init__(self, px):
        self._px = px
        self.seconds = 0.0
        self.steps = 0

    def step(self):
        t = time.perf_counter()
        self._px.step()
        self.seconds += time.perf_counter() - t
        self.steps += 1

    def __getattr__(self, name):
        return getattr(self._px, name)

    def install(self, executor) -> None:
        """Route ``executor.px`` through this proxy (the executor calls ``px.step()`` and nothing else on it).

        Called after every reset: the default ``reconfiguration_freq=1`` rebuilds the scene and the
        executor at each reset, so a proxy installed once would time only the first episode.
        """
        if executor.px is not self:
            self._px = executor.px
            executor.px = self


def timed_method(obj, name):
    """Replace ``obj.name`` by a wrapper that accumulates its wall time into ``wrapper.seconds``."""
    inner = getattr(obj, name)

    def wrapper(*a, **kw):
        t = time.perf_counter()
        try:
            return inner(*a, **kw)
        finally:
            wrapper.seconds += time.perf_counter() - t

    wrapper.seconds = 0.0
    wrapper.restore = lambda: setattr(obj, name, inner)
    setattr(obj, name, wrapper)
    return wrapper


def choose_pair(u):
    """The pick-and-place of a layout: the first small block onto the first other block."""
    blocks = u.blocks()
    pick = next(b for b in blocks if b.size == "small")
    target = next(b for b in blocks if b is not pick)
    return pick, target


def stacked(pick, target) -> bool:
    """The picked block rests on the target: centred within half an edge, at the right height."""
    dxy = float(np.linalg.norm(pick.xy() - target.xy()))
    want_z = target.z() + target.extent[2] / 2 + pick.extent[2] / 2
    return dxy < target.edge / 2 and abs(pick.z() - want_z) < 0.01


if __name__ == "__main__":
    args = parse_args()
    torch.set_num_threads(1)
    load_before = os.getloadavg()
    seeds = [args.seed + i for i in range(args.repeats)]

    # ------------------------------------------------------------------ (a) + (b) PERIA primitive
    env = gym.make(args.task)
    u = env.unwrapped
    env.reset(seed=seeds[0])
    physics = TimedPhysics(u._executor.px)
    render = timed_method(u, "_render_top")  # the env object outlives its scenes
    executor_call = timed_method(PandaExecutor, "pick_place")  # the class: executors are rebuilt per reset
    prim = {"a": [], "b": [], "step": [], "executor": [], "sim_steps": [], "ok": [], "actions": [], "ids": []}
    for seed in seeds:
        env.reset(seed=seed)
        physics.install(u._executor)
        pick, target = choose_pair(u)
        action = u.oracle.step_stack(pick, target).action
        physics.seconds, physics.steps, render.seconds, executor_call.seconds = 0.0, 0, 0.0, 0.0
        t = time.perf_counter()
        env.step(action)
        dt = time.perf_counter() - t
        prim["a"].append(physics.seconds)
        prim["b"].append(dt - render.seconds)
        prim["step"].append(dt)
        prim["executor"].append(executor_call.seconds)
        prim["sim_steps"].append(physics.steps)
        prim["ok"].append(stacked(pick, target))
        prim["actions"].append(action)
        prim["ids"].append((pick.id, target.id))
        assert physics.steps == u.last_primitive.sim_steps, "some sim steps bypassed the timed px"
    executor_call.restore()  # the oracle throughput below runs the executor untimed

    # ------------------------------------------------------------------ (d) PERIA top-down keyframe
    env.reset(seed=seeds[0])
    u._render_top()  # warm-up
    top_frames = []
    for _ in range(args.frames):
        t = time.perf_counter()
        u._render_top()
        top_frames.append(time.perf_counter() - t)
    env.close()

    # ------------------------------------------------------------------ (c) ManiSkill pd_ee_pose
    from mani_skill.utils.geometry.rotation_conversions import matrix_to_euler_angles

    env = gym.make(args.task, control_mode="pd_ee_pose", obs_mode="state")
    u = env.unwrapped
    dt_ctrl = 1.0 / u.control_freq
    base = u.agent.robot.pose.sp  # robot root pose (world); pd_ee_pose targets are in this frame
    ms = {"c": [], "physics": [], "sim_steps": [], "ok": [], "ctrl_steps": [], "actions": []}
    # ManiSkillScene.step() == px.step(); patched on the class, since every reset builds a new scene
    from mani_skill.envs.scene import ManiSkillScene

    scene_step = timed_method(ManiSkillScene, "step")

    def ee_action(x, y, z, yaw, grip):
        """pd_ee_pose action: xyz + XYZ Euler angles of the TCP in the root frame, gripper in [-1, 1]."""
        pose = base.inv() * PandaExecutor.topdown_pose(x, y, z, yaw)
        euler = matrix_to_euler_angles(torch.as_tensor(pose.to_transformation_matrix()[:3, :3])[None], "XYZ")[0]
        return np.array([*pose.p, *euler.numpy(), grip], dtype=np.float32)

    def nearest_branch(yaw, ref):
        """A parallel gripper is symmetric under a half turn: the equivalent yaw nearest ``ref``."""
        return min((yaw, yaw + math.pi, yaw - math.pi), key=lambda c: abs(c - ref))

    for seed, action, (pick_id, target_id) in zip(seeds, prim["actions"], prim["ids"]):
        env.reset(seed=seed)
        objs = {o.id: o for o in u.objects}
        pick, target = objs[pick_id], objs[target_id]
        px_, py_, pyaw, qx, qy, qyaw = (float(v) for v in action)
        # the same heights the executor uses, read from poses instead of the depth image
        grasp_z = pick.z() + pick.extent[2] / 2 - GRASP_DEPTH
        tallest = max(o.z() + o.extent[2] / 2 for o in u.blocks())
        hover = max(MIN_HOVER_Z, tallest + CARRY_CLEARANCE)
        release_z = target.z() + target.extent[2] / 2 + pick.extent[2] - GRASP_DEPTH + 0.005
        tcp = u.agent.tcp.pose.sp  # world frame, like the waypoints
        rot = tcp.to_transformation_matrix()[:3, :3]
        yaw0 = math.atan2(-rot[0, 1], rot[1, 1])  # closing axis = (-sin yaw, cos yaw)
        pyaw = nearest_branch(pyaw, yaw0)
        qyaw = nearest_branch(qyaw, pyaw)
        start = (*tcp.p, yaw0)
        # (x, y, z, yaw, gripper, seconds): waypoints at the executor's speeds (executors/panda.py)
        open_, closed = 1.0, -1.0
        above_pick = (px_, py_, hover, pyaw)
        above_place = (qx, qy, hover, qyaw)
        carry_s = lambda a, b: max(math.dist(a[:2], b[:2]) / 0.5, 0.3)  # noqa: E731
        plan = [
            (*above_pick, open_, carry_s(start, above_pick)),
            (px_, py_, grasp_z + 0.05, pyaw, open_, (hover - grasp_z - 0.05) / FAST_DESCENT),
            (px_, py_, grasp_z, pyaw, open_, 0.05 / (2 * SLOW_DESCENT)),
            (px_, py_, grasp_z, pyaw, closed, 0.35),
            (*above_pick, closed, (hover - grasp_z) / FAST_DESCENT),
            (*above_place, closed, carry_s(above_pick, above_place)),
            (qx, qy, release_z + 0.035, qyaw, closed, (hover - release_z - 0.035) / FAST_DESCENT),
            (qx, qy, release_z, qyaw, closed, 0.035 / SLOW_DESCENT),
            (qx, qy, release_z, qyaw, open_, 0.25),
            (*above_place, open_, (hover - release_z) / FAST_DESCENT),
            (*above_place, open_, 0.1),
        ]
        actions, prev = [], start
        for *pose, grip, seconds in plan:
            n = max(int(round(seconds / dt_ctrl)), 1)
            for k in range(1, n + 1):
                s = k / n
                s = 10 * s**3 - 15 * s**4 + 6 * s**5  # min-jerk, as the executor
                x, y, z, yaw = (p0 + (p1 - p0) * s for p0, p1 in zip(prev, pose))
                actions.append(ee_action(x, y, z, yaw, grip))
            prev = pose
        scene_step.seconds = 0.0
        t = time.perf_counter()
        for a in actions:
            env.step(a)
        ms["c"].append(time.perf_counter() - t)
        ms["physics"].append(scene_step.seconds)
        ms["ctrl_steps"].append(len(actions))
        ms["sim_steps"].append(len(actions) * u._sim_steps_per_control)
        ms["ok"].append(stacked(pick, target))
        ms["actions"].append(actions)
    scene_step.restore()
    env.close()

    # (c') reference, not a goal input: the same actions with an rgb observation rendered every control step
    env = gym.make(args.task, control_mode="pd_ee_pose", obs_mode="rgb")
    ms["c_rgb"] = []
    for seed, actions in zip(seeds, ms["actions"]):
        env.reset(seed=seed)
        t = time.perf_counter()
        for a in actions:
            env.step(a)
        ms["c_rgb"].append(time.perf_counter() - t)
    env.close()

    # ------------------------------------------------------------------ (e) ManiSkill rgb get_obs, arm drawn
    env = gym.make(args.task, obs_mode="rgb", control_mode="pd_joint_pos")
    u = env.unwrapped
    env.reset(seed=seeds[0])
    u.get_obs()  # warm-up
    ms_frames = []
    for _ in range(args.frames):
        t = time.perf_counter()
        obs = u.get_obs()
        ms_frames.append(time.perf_counter() - t)
    ms_shape = tuple(obs["sensor_data"]["top"]["rgb"].shape)
    env.close()

    # (e2) PERIA's front sensor, arm drawn
    env = gym.make(args.task, views=("top", "front"))
    u = env.unwrapped
    env.reset(seed=seeds[0])
    u._render_front()
    front_frames = []
    for _ in range(args.frames):
        t = time.perf_counter()
        u._render_front()
        front_frames.append(time.perf_counter() - t)
    env.close()

    # ------------------------------------------------------------------ oracle throughput
    oracle_rows = []
    for task in args.oracle_tasks:
        env = gym.make(task)
        u = env.unwrapped
        n_steps, n_success, wall, cpu = 0, 0, 0.0, 0.0
        for ep in range(args.oracle_episodes):
            t, c = time.perf_counter(), time.process_time()
            env.reset(seed=args.seed + ep)
            info, done = {}, False
            while not done:
                step = u.plan_next()
                if step is None:
                    break
                _, _, terminated, truncated, info = env.step(step.action)
                n_steps += 1
                done = terminated or truncated
            wall += time.perf_counter() - t
            cpu += time.process_time() - c
            n_success += bool(u.evaluate()["success"][0])
        oracle_rows.append((task, args.oracle_episodes, n_steps, n_success, wall, cpu))
        env.close()
    load_after = os.getloadavg()

    # ------------------------------------------------------------------ report
    a, b, c = med(prim["a"]), med(prim["b"]), med(ms["c"])
    b_steps, c_steps = med(prim["sim_steps"]), med(ms["sim_steps"])
    c_equal = med([t / n for t, n in zip(ms["c"], ms["sim_steps"])]) * b_steps
    d, e, e2 = med(top_frames), med(ms_frames), med(front_frames)
    total_eps = sum(r[1] for r in oracle_rows)
    total_wall = sum(r[4] for r in oracle_rows)
    total_cpu = sum(r[5] for r in oracle_rows)

    def ms_(x):
        return f"{1e3 * x:.1f}"

    rows = [
        ("(a) SAPIEN physics of the primitive's sim steps", ms_(a), f"{b_steps:.0f} sim steps",
         f"{1e6 * a / b_steps:.0f} us/sim step"),
        ("(b) PERIA `env.step` (pick_place), render excluded", ms_(b), f"{b_steps:.0f} sim steps",
         f"stacked {sum(prim['ok'])}/{len(seeds)}; executor alone {ms_(med(prim['executor']))} ms"),
        ("(c) ManiSkill `env.step` x N (pd_ee_pose)", ms_(c), f"{c_steps:.0f} sim steps ({med(ms['ctrl_steps']):.0f} env.steps)",
         f"stacked {sum(ms['ok'])}/{len(seeds)}; physics {ms_(med(ms['physics']))} ms"),
        ("(c) scaled to the sim steps of (b)", ms_(c_equal), f"{b_steps:.0f} sim steps", "equal motion"),
        ("(c') as (c) with `obs_mode=\"rgb\"` (reference)", ms_(med(ms["c_rgb"])), f"{c_steps:.0f} sim steps",
         "renders every control step"),
        ("(d) PERIA top-down keyframe `_render_top()`, arm hidden", ms_(d), "per frame", "rgb+depth+heightmap"),
        ("(e) ManiSkill `get_obs()` obs_mode=rgb, arm drawn", ms_(e), "per frame", f"rgb {ms_shape}"),
        ("(e2) PERIA front sensor `_render_front()`, arm drawn", ms_(e2), "per frame", "reference"),
    ]
    goals = [
        ("(b) at least 10x faster than (c), equal motion", c_equal / b, 10.0, c_equal / b >= 10.0),
        ("(b) at least 10x faster than (c), as run", c / b, 10.0, c / b >= 10.0),
        ("(b) within 1.5x of (a)", b / a, 1.5, b / a <= 1.5),
        ("(d) at least 5x cheaper than (e)", e / d, 5.0, e / d >= 5.0),
    ]

    header = "| measurement | median ms | amount | notes |\n|---|---:|---|---|\n"
    table = header + "".join(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} |\n" for r in rows)
    goal_table = "| goal | measured ratio | wanted | met |\n|---|---:|---:|---|\n" + "".join(
        f"| {g} | {r:.2f}x | {'<=' if 'within' in g else '>='} {w:g}x | {'yes' if ok else 'NO'} |\n"
        for g, r, w, ok in goals
    )
    oracle_table = (
        "| task | episodes | primitives | success | wall s/episode | episodes/min (wall) | episodes/CPU-min | CPU/wall |\n"
        "|---|---:|---:|---:|---:|---:|---:|---:|\n"
    )
    for task, n, steps, succ, wall, cpu in oracle_rows:
        oracle_table += (
            f"| `{task}` | {n} | {steps} | {succ}/{n} | {wall / n:.2f} | {60 * n / wall:.1f} | {60 * n / cpu:.1f} "
            f"| {cpu / wall:.2f} |\n"
        )
    oracle_table += (
        f"| **all** | {total_eps} | {sum(r[2] for r in oracle_rows)} | {sum(r[3] for r in oracle_rows)}/{total_eps} "
        f"| {total_wall / total_eps:.2f} | **{60 * total_eps / total_wall:.1f}** | **{60 * total_eps / total_cpu:.1f}** "
        f"| {total_cpu / total_wall:.2f} |\n"
    )
    ceiling = (
        f"(b) can never be cheaper than its own physics (a), so on this machine the largest (c)/(b) ratio any "
        f"executor could reach at equal motion is (c)/(a) = {c_equal / a:.2f}x; one `env.step` in pd_ee_pose mode "
        f"costs {1e3 * (c - med(ms['physics'])) / med(ms['ctrl_steps']):.2f} ms of non-physics work per control step "
        f"here (ManiSkill's controller and IK, state observation, and this env class's `evaluate`)."
    )
    print(table)
    print(goal_table)
    print(ceiling + "\n")
    print(oracle_table)

    if args.out:
        import mani_skill
        import sapien

        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        model = next((ln.split(":", 1)[1].strip() for ln in lscpu.splitlines() if ln.startswith("Model name")), platform.processor())
        command = " ".join([".venv/bin/python", "benchmarks/env_speed.py", *map(shlex.quote, sys.argv[1:])])
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
        dirty = bool(subprocess.run(["git", "status", "--porcelain"], capture_output=True, text=True).stdout.strip())
        shared = max(load_before[0], load_after[0]) > 0.5
        doc = f"""# Performance

Generated by `benchmarks/env_speed.py`; regenerate with the command below.  Every ratio is
between numbers measured in the same run, on the same machine.

- date: {datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")}
- machine: {model}, {os.cpu_count()} cores{" (shared: other jobs were running on the machine; load average " + f"{load_before[0]:.2f} before, {load_after[0]:.2f} after)" if shared else ""}
- rendering: SAPIEN {sapien.__version__} on the CPU through Mesa lavapipe (`VK_ICD_FILENAMES={os.environ.get("VK_ICD_FILENAMES", "")}`), ManiSkill {mani_skill.__version__}, torch {torch.__version__} with `torch.set_num_threads(1)`
- command: `{command}`
- code: commit {commit}{" with uncommitted changes in the working tree" if dirty else ""}
- pick-and-place: `{args.task}` layouts at seeds {seeds[0]}..{seeds[-1]}, the first small block stacked on the first other block (the oracle's `step_stack` action); medians over {len(seeds)} repeats; images: medians over {args.frames} frames at 128x96

## Pick-and-place and keyframe cost

{table}
## Goals

{goal_table}
{ceiling}

## Oracle throughput

`step = env.unwrapped.plan_next(); env.step(step.action)` until the oracle is done or the episode
terminates or is truncated, seeds {args.seed}..{args.seed + args.oracle_episodes - 1}; `reset` and the keyframe renders are
included, env creation is not.  The process is single-threaded (physics, Python and lavapipe
rendering all run in it; CPU/wall is process CPU time over wall time), so episodes per minute of
one process is episodes per minute per core.  CPU/wall below 1 means the process was waiting for
its core (the machine is shared); episodes per CPU-minute is the rate on a core of its own.

{oracle_table}
## What was timed

- **(a)** the executor's `px` (the PhysX system it calls `step()` on) is replaced, in the benchmark
  only, by a proxy that accumulates `time.perf_counter()` around each `px.step()`; it is measured
  during run (b), so (a) is exactly the physics of the motion (b) executes.  Everything else in
  (b) (IK, setting drive targets, contact checks, `evaluate`, annotations) is overhead over (a).
- **(b)** wall time of one `env.step(action)` of `gym.make("{args.task}")` (default
  `pick_place` mode, gym wrapper included) minus the time spent in `_render_top()` while building
  the observation.
- **(c)** the same env class with `control_mode="pd_ee_pose", obs_mode="state"`: ManiSkill's own
  `env.step`, 5 sim steps per control step at 100 Hz / 20 Hz, one `Box(7)` action per step
  (TCP position and XYZ Euler angles in the robot root frame, not normalised; gripper in [-1, 1]).
  The TCP follows min-jerk segments through above pick, down (fast, then slow), close, up, above
  place, down (fast, then slow), open, up, with the executor's speeds; heights are read from the
  object poses.  The "stacked" column checks that the block ends on the other block.  The row
  "scaled to the sim steps of (b)" is (c)'s time per sim step times (b)'s sim steps, the
  comparison at equal motion.  The physics time inside (c) is timed by wrapping `scene.step`.
- **(c')** reference only (no goal uses it): the actions of (c) replayed in a `pd_ee_pose` env with
  `obs_mode="rgb"`, i.e. what a ManiSkill user pays when the camera observation is rendered every
  control step instead of once per primitive.
- **(d)** `env.unwrapped._render_top()`: hide the arm, `update_render`, capture the top camera,
  read rgb and depth, rebuild the heightmap the executor senses.
- **(e)** `env.unwrapped.get_obs()` of the env created with `obs_mode="rgb",
  control_mode="pd_joint_pos"`: ManiSkill's standard observation path (`update_render`,
  `capture_sensor_data`, sensor `get_obs`, plus the agent/extra state part), rendering the same
  128x96 top camera with the arm drawn.
- **(e2)** for reference, `_render_front()` of a `views=("top", "front")` env: PERIA's 128x96 front
  sensor with the arm drawn.
"""
        # the sections other scripts own (between "<!-- name:begin -->" / "<!-- name:end -->" markers,
        # after this script's part) are kept as they are
        kept = ""
        if os.path.exists(args.out):
            old = open(args.out).read()
            start = old.find("\n<!-- ")
            kept = old[start:] if start >= 0 else ""
        os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
        with open(args.out, "w") as f:
            f.write(doc + kept)
        print(f"wrote {args.out}")
