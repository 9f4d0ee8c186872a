"""VIMA-BENCH RearrangeObjtoGoal(thenRestore), FollowMotionObj, StackObjFollow.

Seeded determinism of prompts and layouts, prompt assets that show what the task asks (checked
through segmentation and ``table_to_pixel``), one oracle rollout per task with the real arm, and
the success / failure predicates on teleported states (wrong goal, wrong order, restore not done,
a step that reproduces no frame).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from conftest import run_oracle
from shapely.geometry import Point

from peria_envs import splits, workspace
from peria_envs.tasks.vima import follow as VF
from peria_envs.tasks.vima import rearrange as VR
from peria_envs.vima import shapes

TASKS = ("RearrangeObjtoGoal", "RearrangeObjtoGoalthenRestore", "FollowMotionObj", "StackObjFollow")


@pytest.fixture(scope="module")
def envs():
    made = {t: gym.make(f"PERIA/{t}-v0", level="L1") for t in TASKS}
    yield made
    for env in made.values():
        env.close()


def _poses(u) -> list[tuple]:
    return [(o.id, *np.round(o.xy(), 6), round(o.z(), 6), round(o.yaw(), 6)) for o in u.objects]


def _assets(u) -> dict[str, np.ndarray]:
    return {k: a.rgb["top"].copy() for k, a in u.prompt.assets.items()}


def _next_step(u) -> None:
    """Pretend a primitive ran (teleport tests): the env judges the state once per step."""
    u._elapsed_steps += 1


def _off_table_edge(i: int) -> tuple[float, float, float]:
    """A reachable spot just outside the workspace's near edge: near no goal, start or frame."""
    return workspace.X_MIN - 0.025, workspace.Y_MIN + 0.05 + 0.09 * i, 0.0


def _mask_in_footprint(u, asset, obj, pose, z: float) -> float:
    """Fraction of ``obj``'s pixels in the top view of ``asset`` that fall on its footprint at ``pose``."""
    oid = int(obj.actor._objs[0].per_scene_id)
    vs, us = np.nonzero(asset.segm["top"] == oid)
    assert len(vs) > 20, "object not visible in the asset"
    fp = shapes.footprint(obj.attrs["shape"], *pose).buffer(0.006)
    pts = [u.pixel_to_table(uu + 0.5, vv + 0.5, z) for uu, vv in zip(us, vs)]
    return float(np.mean([fp.contains(Point(p)) for p in pts]))


# ---------------------------------------------------------------------------------- prompts
@pytest.mark.parametrize("task", TASKS)
def test_reset_is_seeded_and_prompt_matches_assets(envs, task):
    env = envs[task]
    env.reset(seed=3)
    u = env.unwrapped
    first = (u.instruction, _poses(u), _assets(u))
    env.reset(seed=4)
    env.reset(seed=3)
    assert u.instruction == first[0]
    assert _poses(u) == first[1]
    again = _assets(u)
    assert again.keys() == first[2].keys() and all(np.array_equal(again[k], first[2][k]) for k in again)
    # placeholders kept as tokens, one asset each; the instruction is the training template at L1
    # in the paper's names, the prompt the same in VIMA-Bench's (frames from {frame_0})
    assert set(u.prompt.placeholders()) == set(u.prompt.assets)
    assert u.HORIZON[0] <= u.horizon <= u.HORIZON[1] and u.FAMILY
    if task in ("FollowMotionObj", "StackObjFollow"):
        frames = [f"frame_{i}" for i in range(u.horizon)]
        assert [p for p in u.prompt.placeholders() if p.startswith("frame_")] == frames
        assert " ".join("{" + f + "}" for f in frames) in u.prompt.template
        assert " ".join(f"{{frame_{i + 1}}}" for i in range(u.horizon)) in u.instruction
        if task == "FollowMotionObj":
            assert u.prompt.template.startswith("Follow this motion for {dragged_obj}: ")
            assert u.instruction.startswith("Follow this motion for {object}: ")
    else:
        assert u.prompt.template == u.instruction
        assert u.prompt.placeholders() == ["scene"] and u.prompt.assets["scene"].placeholder_type == "scene"


def test_l3_paraphrases_list_the_frames():
    env = gym.make("PERIA/FollowMotionObj-v0", level="L3")
    try:
        env.reset(seed=2)
        u = env.unwrapped
        assert any(u.instruction == t.format(object="{object}", frames=u.slots["frames"])
                   for t in splits.phrasings("FollowMotionObj", "L3"))
        assert len([p for p in u.prompt.placeholders() if p.startswith("frame_")]) == u.horizon
        # L3 swaps the texture sets: dragged objects wear base textures
        assert u.object_specs[0].texture in splits.attributes("vima", "train")["base_textures"]
    finally:
        env.close()


def test_goal_scene_shows_the_goal_setup(envs):
    for seed in (1, 5):
        env = envs["RearrangeObjtoGoal"]
        env.reset(seed=seed)
        u = env.unwrapped
        asset = u.prompt.assets["scene"]
        ids = {int(i["obj_id"]) for i in asset.obj_info}
        for o in u.target_objects():
            goal = u.goals[o.id]
            assert _mask_in_footprint(u, asset, o, goal, z=shapes.THICKNESS) > 0.9
            # the object's pixels are centred on the goal footprint's pixel (table_to_pixel)
            c = shapes.footprint(o.attrs["shape"], *goal).centroid
            col, row = u.table_to_pixel(c.x, c.y, shapes.THICKNESS)
            vs, us = np.nonzero(asset.segm["top"] == int(o.actor._objs[0].per_scene_id))
            assert abs(us.mean() + 0.5 - col) < 2.0 and abs(vs.mean() + 0.5 - row) < 2.0
            assert math.dist(o.xy(), goal[:2]) > VR.POS_EPS  # and the object starts elsewhere
            assert int(o.actor._objs[0].per_scene_id) in ids
        for d in u.distractor_objects():  # the goal scene holds the targets only
            assert not np.any(asset.segm["top"] == int(d.actor._objs[0].per_scene_id))


def test_frames_show_the_motion_and_the_stack(envs):
    env = envs["FollowMotionObj"]
    env.reset(seed=6)
    u = env.unwrapped
    obj = u.target
    assert np.any(u.prompt.assets["dragged_obj"].segm["top"] == int(obj.actor._objs[0].per_scene_id))
    assert u.prompt.assets["dragged_obj"].placeholder_type == "object"
    for i, pose in enumerate(u.frames):  # {frame_i}: the scene after step i + 1
        assert _mask_in_footprint(u, u.prompt.assets[f"frame_{i}"], obj, pose, z=shapes.THICKNESS) > 0.9
    for a, b in zip([tuple(obj.xy())] + [f[:2] for f in u.frames], [f[:2] for f in u.frames]):
        assert math.dist(a, b) >= VF.MIN_HOP - 1e-9  # consecutive positions never share a frame
    env = envs["StackObjFollow"]
    env.reset(seed=11)
    u = env.unwrapped
    b = u.bottom
    for i, m in enumerate(u.movers):
        asset = u.prompt.assets[f"frame_{i}"]
        z = (i + 2) * shapes.THICKNESS
        pose = (float(b.xy()[0]), float(b.xy()[1]), m.yaw())
        assert _mask_in_footprint(u, asset, m, pose, z=z) > 0.9
        if i + 1 < len(u.movers):  # the next mover is still at its start in this frame
            nxt = u.movers[i + 1]
            start = (float(nxt.xy()[0]), float(nxt.xy()[1]), nxt.yaw())
            assert _mask_in_footprint(u, asset, nxt, start, z=shapes.THICKNESS) > 0.9
    assert all(s in VF.STACK_SHAPES for s in [b.attrs["shape"]] + [m.attrs["shape"] for m in u.movers])


# ---------------------------------------------------------------------------------- oracle
@pytest.mark.parametrize("task,seed", [("RearrangeObjtoGoal", 5), ("RearrangeObjtoGoalthenRestore", 8),
                                       ("FollowMotionObj", 3), ("StackObjFollow", 5)])
def test_oracle_solves(envs, task, seed):
    info, steps = run_oracle(envs[task], seed)
    u = envs[task].unwrapped
    assert info["success"] and not info["fail"], (task, info.get("failure"))
    assert len(steps) <= u.step_limit
    assert all(s.subinstruction.startswith("put the ") for s in steps)


@pytest.mark.slow
def test_tall_stacks_eight_movers_and_late_movers_start_clear_of_the_stack(envs):
    env = envs["StackObjFollow"]
    u = env.unwrapped
    for seed in range(6):
        env.reset(seed=seed)
        b = Point(*(float(v) for v in u.bottom.xy()))
        for i, m in enumerate(u.movers, start=1):
            if i >= VF.TALL_FROM:
                assert u.footprint(m).distance(b) >= VF.TALL_CLEARANCE - 1e-9, (seed, i)
    info, steps = run_oracle(env, 16)  # 8 movers: a 9-slab (27 cm) stack
    assert len(u.movers) == 8 and info["success"] and not info["fail"] and len(steps) == 8
    assert u.movers[-1].z() == pytest.approx(8 * shapes.THICKNESS, abs=VF.STACK_Z_TOL)


# ---------------------------------------------------------------------------------- predicates
def test_rearrange_predicates(envs):
    env = envs["RearrangeObjtoGoal"]
    env.reset(seed=5)  # 2 targets
    u = env.unwrapped
    ts = u.target_objects()
    assert not u._check_success()[0]
    # every target on the other's goal: wrong goals
    goals = [u.goals[o.id] for o in ts]
    for o, g in zip(ts, goals[1:] + goals[:1]):
        u.set_pose_now(o, g[0], g[1], g[2])
    for d in u.distractor_objects():  # off every goal (goal centres lie >= 3.5 cm inside the edge)
        u.set_pose_now(d, *_off_table_edge(u.objects.index(d)))
    assert not u._check_success()[0]
    for o in ts:  # right goals (within POS_EPS, yaw free)
        g = u.goals[o.id]
        u.set_pose_now(o, g[0] + 0.03, g[1], g[2] + 1.0)
    ok, progress = u._check_success()
    assert ok and progress == 1.0
    d = u.distractor_objects()[0]
    g = goals[0]
    u.set_pose_now(d, g[0], g[1] + 0.02, 0.0)  # a distractor on a goal
    assert not u._check_success()[0]


def test_restore_needs_the_goal_first_then_the_start(envs):
    env = envs["RearrangeObjtoGoalthenRestore"]
    env.reset(seed=2)
    u = env.unwrapped
    starts = dict(u.starts)
    _next_step(u)  # objects still at their starts: restored, but the goal was never reached
    assert u._check_success() == (False, pytest.approx(0.5 * u.goal_setup_reached()[1]))
    far = {o.id: _off_table_edge(i) for i, o in enumerate(u.objects)}
    for o in u.target_objects():
        u.set_pose_now(o, *u.goals[o.id])
    for d in u.distractor_objects():
        u.set_pose_now(d, *far[d.id])
    _next_step(u)
    ok, progress = u._check_success()
    assert not ok and u.goal_reached and progress >= 0.5  # goal reached, restore not done
    for o in u.objects:
        u.set_pose_now(o, *starts[o.id])
    _next_step(u)
    assert u._check_success() == (True, 1.0)


def test_follow_motion_wrong_order_fails(envs):
    env = envs["FollowMotionObj"]
    env.reset(seed=0)
    u = env.unwrapped
    frames = u.frames
    later = next(i for i, f in enumerate(frames) if math.dist(f[:2], frames[0][:2]) > 2 * VR.POS_EPS)
    u.set_pose_now(u.target, *frames[later])
    _next_step(u)
    ok, _ = u._check_success()
    assert not ok and u.failed and "instead of frame 1" in u.failure_reason
    assert u.plan_next() is None
    assert bool(u.evaluate()["fail"][0])


def test_follow_motion_step_matching_no_frame_fails(envs):
    env = envs["FollowMotionObj"]
    env.reset(seed=0)
    u = env.unwrapped
    obj = u.target
    step = u.plan_next()
    # the oracle's grasp, but put down in a corner that no frame shows
    corner = (workspace.X_MIN + 0.045, workspace.Y_MIN + 0.045)
    assert all(math.dist(corner, f[:2]) > VR.POS_EPS for f in u.frames)
    a = np.array(step.action, dtype=np.float64)
    a[3:5] = corner
    _, _, terminated, truncated, info = env.step(a)
    assert math.dist(obj.xy(), u.frames[0][:2]) > VR.POS_EPS
    assert terminated and not truncated and info["fail"] and not info["success"]
    assert info["failure"] and info["failure_reason"] == "the step matched no frame"


def test_stack_order_predicates(envs):
    env = envs["StackObjFollow"]
    env.reset(seed=5)
    u = env.unwrapped

    def stack(objs):
        bx, by = (float(v) for v in u.bottom.xy())
        for i, o in enumerate(objs):
            u.set_pose_now(o, bx + 0.005, by, o.yaw(), z=(i + 1) * shapes.THICKNESS)

    assert len(u.movers) >= 2
    stack(u.movers[:1])
    _next_step(u)
    assert u._check_success() == (False, pytest.approx(1 / len(u.movers))) and not u.failed
    stack(u.movers)  # everything at once in the right order: the frames in between were skipped
    _next_step(u)
    assert not u._check_success()[0] and u.failed
    env.reset(seed=5)  # (a reset rebuilds the actors)
    stack([u.movers[1]])  # the second mover first: wrong order
    _next_step(u)
    assert not u._check_success()[0] and u.failed
    env.reset(seed=5)
    for k in range(1, len(u.movers) + 1):
        stack(u.movers[:k])
        _next_step(u)
        u._check_success()
        assert not u.failed
    assert u._check_success() == (True, 1.0)
