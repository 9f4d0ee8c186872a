"""VIMA sweep tasks: the push primitive, VIMA's rules (checked during motion), oracle, determinism."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import sapien
from conftest import run_oracle

from peria_envs.executors.push import validate_push
from peria_envs.vima.sweep_geometry import EDGE

EXCEED, TOUCH = "PERIA/SweepNoExceedCons-v0", "PERIA/SweepNoTouchCons-v0"
IDS = (EXCEED, TOUCH)


def _poses(env) -> list:
    b = env.unwrapped
    out = [tuple(np.round(o.pose().p, 7)) + tuple(np.round(o.pose().q, 7)) for o in b.objects]
    return out + [tuple(np.round(b.agent.robot._objs[0].get_qpos(), 7))]


def _place(obj, x: float, y: float, yaw: float = 0.0) -> None:
    obj.actor.set_pose(sapien.Pose(p=[x, y, EDGE / 2], q=[math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]))


def test_registered_with_push_default():
    import gymnasium as gym

    for env_id in IDS:
        assert env_id in gym.registry


@pytest.mark.parametrize("env_id", IDS)
def test_prompt_and_annotations(envs, env_id):
    env = envs.get(env_id)
    _, info = env.reset(seed=3)
    b = env.unwrapped
    verb = "exceeding" if env_id == EXCEED else "touching"
    q = b.episode_spec["quantity"]
    assert b.instruction == f"Sweep {q} {{object}} into {{bounds}} without {verb} {{constraint}}."
    assert b.prompt.template == f"Sweep {q} {{swept_obj}} into {{bounds}} without {verb} {{constraint}}."
    assert set(b.prompt.assets) == {"swept_obj", "bounds", "constraint"}
    kinds = {o["kind"] for o in info["annotations"]["objects"]}
    assert kinds == {"small_block", "bound", "line"}
    assert info["annotations"]["next_subinstruction"].startswith("push the ")
    assert b.primitive_name == "push"
    lo, hi = b.HORIZON
    assert lo <= b.horizon <= hi


@pytest.mark.parametrize("env_id", IDS)
def test_push_moves_block_along_line(envs, env_id):
    env = envs.get(env_id)
    env.reset(seed=5)
    b = env.unwrapped
    action, obj_id, target, free, _yaw, _ = b.oracle.plan_on(b.oracle.state())
    assert free
    block = next(o for o in b.objects if o.id == obj_id)
    start = block.xy().copy()
    env.step(action)
    end = block.xy()
    # the block travels to the commanded target (the blade's face stops at its face)
    assert np.linalg.norm(end - target) < 0.012, (end, target)
    d = (target - start) / np.linalg.norm(target - start)
    lateral = abs(float((end - start) @ np.array([-d[1], d[0]])))
    assert lateral < 0.01
    assert b.last_primitive.max_track_error < 0.003  # the spatula follows the hand within 3 mm
    assert not b.last_primitive.ik_failed


@pytest.mark.parametrize(
    "action, match",
    [
        (np.zeros(5), "shape"),
        (np.array([np.nan, 0, 0, -0.1, 0, 0]), "non-finite"),
        (np.array([0.5, 0.0, 0.0, -0.1, 0.0, 0.0]), "outside the reachable"),
        (np.array([-0.1, 0.0, 0.0, -0.1, 0.005, 0.0]), "push length"),
        (np.array([-0.1, 0.0, 4.0, -0.2, 0.0, 0.0]), "yaw"),
    ],
)
def test_bad_push_raises_and_leaves_sim(envs, action, match):
    env = envs.get(EXCEED)
    env.reset(seed=2)
    before = _poses(env)
    with pytest.raises(ValueError, match=match):
        env.step(action)
    assert _poses(env) == before
    with pytest.raises(ValueError, match=match):
        validate_push(action)


@pytest.mark.parametrize("env_id", IDS)
def test_oracle_solves(envs, env_id):
    env = envs.get(env_id)
    for seed in (21, 22):
        info, steps = run_oracle(env, seed)
        assert info["success"], (seed, info.get("failure_reason"))
        assert not info["failure"]
        assert len(steps) == env.unwrapped.horizon
        assert env.unwrapped.plan_next() is None


def _seed_with_spare(env, need: int = 2) -> None:
    for seed in range(100):
        env.reset(seed=seed)
        if env.unwrapped.episode_spec["n_swept"] >= need:
            return
    raise AssertionError("no layout with enough swept blocks")


@pytest.mark.parametrize("env_id", IDS)
def test_predicates(envs, env_id):
    env = envs.get(env_id)
    _seed_with_spare(env)
    b = env.unwrapped
    swept, distractors = b.swept(), b.distractors()
    slots = b.slots_xy
    spec = b.episode_spec
    spec["target_num"] = 1  # "one": exactly one block must end in the bound

    _place(swept[0], *slots[0])
    assert b._check_success()[0] and b.failure_reason() is None
    # one block too many is a failure (VIMA: over-achieving)
    _place(swept[1], *slots[1])
    assert not b._check_success()[0]
    assert "2 blocks in the bound" in b.failure_reason()
    _place(swept[1], 0.05, 0.0 if env_id == EXCEED else -0.2 * b.side)
    assert b._check_success()[0]
    # a distractor in the bound is a failure
    _place(distractors[0], *slots[1])
    assert "distractor" in b.failure_reason()
    _place(distractors[0], 0.05, -0.25 * b.side)
    assert b.failure_reason() is None
    # a block that is only partly inside does not count
    zone = b.zone()
    x0, y0, x1, y1 = zone.bounds
    if env_id == EXCEED:
        _place(swept[0], x1, slots[0][1])  # straddles the opening
    else:
        _place(swept[0], slots[0][0], y1 if b.side > 0 else y0)
    assert not b._check_success()[0]
    _place(swept[0], *slots[0])
    # the constraint: a block on/beyond the line (exceed) or touching it (touch) latches a failure
    lx, ly = b.line.xy()
    if env_id == EXCEED:
        _place(swept[1], lx - 0.03, 0.0)  # beyond the line, inside the bound
    else:
        _place(swept[1], lx + b.LINE.width / 2 + EDGE / 2 - 0.002, ly)  # 2 mm over the line's edge
    assert "the line" in b.failure_reason()
    _place(swept[1], 0.05, 0.0 if env_id == EXCEED else -0.2 * b.side)
    assert b.violated and "the line" in b.failure_reason()  # latched: touching once is enough
    assert not b._check_success()[0]
    info = b.evaluate()
    assert bool(info["fail"][0]) and not bool(info["success"][0])


def test_touching_close_but_clear_is_fine(envs):
    env = envs.get(TOUCH)
    env.reset(seed=4)
    b = env.unwrapped
    lx, ly = b.line.xy()
    _place(b.swept()[0], lx + b.LINE.width / 2 + EDGE / 2 + 0.002, ly)  # 2 mm clear
    assert b.failure_reason() is None


def test_violation_during_push_ends_episode(envs):
    """A push that drives a block across the line fails the episode, even if it ends elsewhere."""
    env = envs.get(EXCEED)
    env.reset(seed=6)
    b = env.unwrapped
    block = b.swept()[0]
    lane = b.slots_xy[0][1]
    _place(block, b.open_x + 0.04, lane)
    b._settle_objects(5)
    # push far past the line, deep into the bound's back
    a = np.array([b.open_x + 0.075, lane, 0.0, b.line_x - 0.02, lane, 0.0])
    _, _, terminated, _, info = env.step(a)
    assert info["failure"] and terminated and not info["success"]
    assert "exceeded" in info["failure_reason"]


@pytest.mark.slow
@pytest.mark.parametrize("env_id", IDS)
def test_env_checker(envs, env_id):
    from gymnasium.utils.env_checker import check_env

    env = envs.get(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    assert obs["top_rgb"].shape == (96, 128, 3)
    assert env.action_space.shape == (6,)
    obs, r, term, trunc, info = env.step(env.unwrapped.plan_next().action)
    assert obs["top_rgb"].shape == (96, 128, 3) and isinstance(r, float)
    assert isinstance(term, bool) and isinstance(trunc, bool)


def test_top_view_shows_blocks_bound_line(envs):
    env = envs.get(EXCEED)
    obs, _ = env.reset(seed=8)
    b = env.unwrapped
    img = obs["top_rgb"].astype(int)
    u0, v0 = b.table_to_pixel(-0.30, 0.25)  # an empty corner of the table
    table = img[int(v0), int(u0)]
    for obj in (b.bound, b.line, *b.swept()):
        u, v = b.table_to_pixel(*obj.xy())
        if obj.kind == "bound":  # the back wall
            u, v = b.table_to_pixel(obj.xy()[0] - b.BOUND.depth / 2 - 0.005, obj.xy()[1])
        px = img[int(v), int(u)]
        assert np.abs(px - table).sum() > 30, (obj.id, px)


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_actions_same_poses(envs, env_id):
    env = envs.get(env_id)
    env.reset(seed=9)
    actions = []
    for _ in range(2):
        step = env.unwrapped.plan_next()
        actions.append(step.action)
        env.step(step.action)
    first = _poses(env)
    env.reset(seed=10)
    env.reset(seed=9)
    for a in actions:
        env.step(a)
    assert _poses(env) == first
