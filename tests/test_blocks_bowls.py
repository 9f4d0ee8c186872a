"""Blocks&Bowls envs: API compliance, seeding, oracle, success predicates, annotations."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
import sapien
from conftest import BLOCKS_BOWLS_IDS, run_oracle

from peria_envs import relations, workspace
from peria_envs.palette import BLOCK_SIZES, HELDOUT_COLORS, TRAIN_COLORS


def test_all_twelve_registered():
    assert len(BLOCKS_BOWLS_IDS) == 12
    for env_id in BLOCKS_BOWLS_IDS:
        assert env_id in gym.registry
    assert "PERIA/StackBlocksOfSameColor-v0" in BLOCKS_BOWLS_IDS


@pytest.mark.slow
@pytest.mark.parametrize("env_id", BLOCKS_BOWLS_IDS)
def test_env_checkers(envs, env_id):
    """Gymnasium's and SB3's env checkers accept every env (they reset and step it for real)."""
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = envs.get(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gym_check(env, skip_render_check=True)
        sb3_check(env, warn=False)


def _layout(env):
    return [(o.id, o.color, o.size, tuple(np.round(o.pose().p, 4))) for o in env.unwrapped.objects]


@pytest.mark.parametrize("env_id", BLOCKS_BOWLS_IDS)
def test_same_seed_same_episode(envs, env_id):
    env = envs.get(env_id)
    obs_a, info_a = env.reset(seed=7)
    layout_a, text_a = _layout(env), env.unwrapped.instruction
    env.reset(seed=8)
    layout_b = _layout(env)
    obs_c, _ = env.reset(seed=7)
    assert _layout(env) == layout_a
    assert env.unwrapped.instruction == text_a == info_a["instruction"]
    assert np.array_equal(obs_a["top_rgb"], obs_c["top_rgb"])
    assert layout_b != layout_a


@pytest.mark.parametrize("env_id", BLOCKS_BOWLS_IDS)
def test_oracle_solves(envs, env_id):
    env = envs.get(env_id)
    for seed in (3, 11):
        info, steps = run_oracle(env, seed)
        assert info["success"], f"{env_id} seed {seed}: progress {info['progress']}"
        assert info["progress"] == pytest.approx(1.0)
        u = env.unwrapped
        assert u.HORIZON[0] <= u.horizon <= u.HORIZON[1]
        assert len(steps) <= u.step_limit
        assert all(s.subinstruction.startswith("pick up the ") for s in steps)


def test_horizon_and_truncation(envs):
    """An agent that never changes anything is truncated at horizon + 2 steps."""
    env = envs.get("PERIA/MoveBlocktoArea-v0")
    env.reset(seed=5)
    u = env.unwrapped
    empty = np.array([workspace.X_MIN + 0.01, workspace.Y_MIN + 0.01, 0.0] * 2, dtype=np.float32)
    for k in range(u.step_limit):
        _, _, terminated, truncated, info = env.step(empty)
        assert not terminated
        assert truncated == (k == u.step_limit - 1)
    assert info["success"] is False or info["success"] == 0


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "action, match",
    [
        (np.array([np.nan, 0, 0, 0, 0, 0]), "non-finite"),
        (np.array([0, 0, 0, 0, np.inf, 0]), "non-finite"),
        (np.array([1.5, 0, 0, 0, 0, 0]), "outside the reachable"),
        (np.array([0, 0, 0, -0.1, -0.9, 0]), "outside the reachable"),
        (np.array([0, 0, 7.0, 0, 0, 0]), "yaw"),
        (np.zeros(5), "shape"),
    ],
)
def test_bad_actions_raise(envs, action, match):
    env = envs.get("PERIA/StackAllBlocks-v0")
    env.reset(seed=1)
    before = _layout(env)
    with pytest.raises(ValueError, match=match):
        env.step(action)
    assert _layout(env) == before  # the simulation was not touched
    info, _ = run_oracle(env, 1)
    assert info["success"]


def test_bad_env_arguments():
    with pytest.raises(ValueError, match="level"):
        gym.make("PERIA/StackAllBlocks-v0", level="L9")
    with pytest.raises(ValueError, match="views"):
        gym.make("PERIA/StackAllBlocks-v0", views=("side",))


def test_missed_grasp_is_a_real_outcome(envs):
    """Picking empty table closes the fingers on nothing: nothing moves, no teleport."""
    env = envs.get("PERIA/StackAllBlocks-v0")
    env.reset(seed=2)
    u = env.unwrapped
    spot = None
    for x in np.linspace(workspace.X_MIN + 0.03, workspace.X_MAX - 0.03, 9):
        for y in np.linspace(workspace.Y_MIN + 0.03, workspace.Y_MAX - 0.03, 9):
            if all(np.linalg.norm(o.xy() - [x, y]) > 0.12 for o in u.objects):
                spot = (x, y)
                break
        if spot:
            break
    before = _layout(env)
    target = u.blocks()[0]
    env.step(np.array([spot[0], spot[1], 0.0, *target.xy(), 0.0], dtype=np.float32))
    assert u.last_primitive.grasped is False
    assert np.allclose([p for *_, p in _layout(env)], [p for *_, p in before], atol=0.003)


# ---------------------------------------------------------------------- success predicates
def _pose(obj, x, y, z=None, yaw=0.0):
    z = obj.edge / 2 if z is None else z
    obj.actor.set_pose(sapien.Pose(p=[x, y, z], q=[math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]))


def _stack(objs, x, y):
    z = 0.0
    for o in objs:
        _pose(o, x, y, z + o.edge / 2)
        z += o.edge


def _spread(u, objs, region=workspace.WORKSPACE):
    """Lay objects out on a grid in a region (no physics needed for the predicates)."""
    xs = np.linspace(region.x_min + 0.04, region.x_max - 0.04, 4)
    ys = np.linspace(region.y_min + 0.04, region.y_max - 0.04, 5)
    cells = [(x, y) for x in xs for y in ys]
    for o, (x, y) in zip(objs, cells):
        _pose(o, x, y)


def test_stack_all_predicate(envs):
    env = envs.get("PERIA/StackAllBlocks-v0")
    env.reset(seed=4)
    u = env.unwrapped
    blocks = sorted(u.blocks(), key=lambda b: -b.edge)
    _stack(blocks, -0.1, 0.0)
    assert u._check_success() == (True, 1.0)
    _stack(blocks[:-1], -0.1, 0.0)
    _pose(blocks[-1], 0.05, 0.2)
    ok, progress = u._check_success()
    assert not ok and 0 < progress < 1
    # a fallen tower (all blocks displaced sideways) is not a stack
    for i, b in enumerate(blocks):
        _pose(b, -0.1 + 0.07 * i, -0.2)
    assert u._check_success()[0] is False


def test_stack_same_color_accepts_any_order_rejects_mixed(envs):
    env = envs.get("PERIA/StackBlocksOfSameColor-v0")
    env.reset(seed=6)
    u = env.unwrapped
    colors = sorted({b.color for b in u.blocks()})
    spots = [(-0.2, -0.15), (-0.2, 0.15), (0.0, 0.0)]
    for color, (x, y) in zip(colors, spots):
        group = [b for b in u.blocks() if b.color == color]
        group.sort(key=lambda b: (-b.edge, b.id))
        _stack(group[:1] + group[1:][::-1], x, y)  # any order of same-size blocks
    assert u._check_success()[0]
    # swap the top blocks of two towers: two mixed towers
    g0 = [b for b in u.blocks() if b.color == colors[0]]
    g1 = [b for b in u.blocks() if b.color == colors[1]]
    _stack([*sorted(g0, key=lambda b: -b.edge)[:-1], sorted(g1, key=lambda b: -b.edge)[-1]], *spots[0])
    _stack([*sorted(g1, key=lambda b: -b.edge)[:-1], sorted(g0, key=lambda b: -b.edge)[-1]], *spots[1])
    assert u._check_success()[0] is False


def test_alternate_colors_predicate(envs):
    env = envs.get("PERIA/StackBlocksInAlternateColors-v0")
    env.reset(seed=9)
    u = env.unwrapped
    first, second = u.colors
    a = [b for b in u.blocks() if b.color == first]
    b = [b for b in u.blocks() if b.color == second]
    order = [x for pair in zip(a, b + [None]) for x in pair if x is not None]
    _stack(order, -0.1, 0.0)
    assert u._check_success()[0]
    if len(a) == len(b):  # starting with the other color is wrong
        _stack([x for pair in zip(b, a) for x in pair], -0.1, 0.0)
        assert u._check_success()[0] is False
    _stack(a + b, -0.1, 0.0)  # same colors adjacent
    assert u._check_success()[0] is False


def test_move_to_area_predicate(envs):
    env = envs.get("PERIA/MoveColorBlocktoArea-v0")
    env.reset(seed=10)
    u = env.unwrapped
    region = u.region
    targets = u.targets()
    _spread(u, targets, region)
    assert u._check_success()[0]
    # moving a distractor out of place breaks the "others not moved" rule
    other = next(b for b in u.blocks() if b not in targets)
    x, y = u.start_xy[other.id]
    _pose(other, x + 0.06, y)
    assert u._check_success()[0] is False
    _pose(other, x, y)
    assert u._check_success()[0]
    # one target outside
    cx, cy = workspace.AREAS[[q for q in workspace.QUADRANTS if q != u.slots["area"]][0]].center
    _pose(targets[0], cx, cy)
    assert u._check_success()[0] is False


def test_bowl_predicates(envs):
    for env_id, good in (("PERIA/PutBlockInMatchingBowl-v0", True), ("PERIA/PutBlockInMismatchingBowl-v0", False)):
        env = envs.get(env_id)
        env.reset(seed=12)
        u = env.unwrapped
        bowls = {w.color: w for w in u.bowls()}
        blocks = u.blocks()
        colors = [b.color for b in blocks]
        if good:
            assign = {b.id: bowls[b.color] for b in blocks}
        else:
            # a cyclic shift is a derangement
            assign = {b.id: bowls[colors[(i + 1) % len(colors)]] for i, b in enumerate(blocks)}
        for b in blocks:
            w = assign[b.id]
            _pose(b, *w.xy(), 0.006 + b.edge / 2)
        assert u._check_success()[0], env_id
        # a block beside (not in) its bowl
        w = assign[blocks[0].id]
        _pose(blocks[0], w.xy()[0] + 0.09, w.xy()[1])
        assert u._check_success()[0] is False
        # matching task: a block in a wrong-colored bowl fails; mismatching: in its own color fails
        wrong = bowls[colors[1]] if good else bowls[colors[0]]
        _pose(blocks[0], *wrong.xy(), 0.006 + blocks[0].edge / 2)
        assert u._check_success()[0] is False


def test_zone_predicate(envs):
    env = envs.get("PERIA/PutBlockinZonewithMatchingColor-v0")
    env.reset(seed=13)
    u = env.unwrapped
    for b in u.targets():
        z = u.zone_of_color(b.color)
        _pose(b, *(z.xy() + np.array([0.0, 0.02 * (int(b.id[-1]) % 2)])))
    ok, progress = u._check_success()
    assert ok and progress == 1.0
    b = u.targets()[0]
    z = u.zone_of_color(b.color)
    _pose(b, z.xy()[0] + z.extent[0] / 2 + 0.02, z.xy()[1])
    assert u._check_success()[0] is False


def test_stack_color_to_area_predicate(envs):
    env = envs.get("PERIA/StackColorBlockstoArea-v0")
    env.reset(seed=14)
    u = env.unwrapped
    (group,) = u.groups()
    cx, cy = u.region.center
    _stack(sorted(group, key=lambda b: -b.edge), cx, cy)
    assert u._check_success()[0]
    # the right stack outside the side
    outside = next(q for q in workspace.QUADRANTS if not u.region.contains(*workspace.AREAS[q].center))
    _stack(sorted(group, key=lambda b: -b.edge), *workspace.AREAS[outside].center)
    assert u._check_success()[0] is False
    # a distractor on top of the stack
    distractor = next(b for b in u.blocks() if b not in group)
    _stack([*sorted(group, key=lambda b: -b.edge), distractor], cx, cy)
    assert u._check_success()[0] is False


# ---------------------------------------------------------------------- annotations and camera
def test_annotations_agree_with_scene(envs):
    env = envs.get("PERIA/StackBlocksOfSameColor-v0", obs_mode="rgb+segmentation")
    obs, info = env.reset(seed=21)
    u = env.unwrapped
    ann = info["annotations"]
    recs = {r["id"]: r for r in ann["objects"]}
    assert set(recs) == {o.id for o in u.objects}
    seg = obs["top_segmentation"][..., 0]
    for o in u.objects:
        r = recs[o.id]
        assert np.allclose(r["position"], o.pose().p, atol=1e-4)
        u0, v0, u1, v1 = r["pixel_box"]
        seg_id = o.actor.per_scene_id[0].item()
        mask = seg == seg_id
        assert mask.any(), o.id
        vs, us = np.nonzero(mask)
        # the segmentation mask of the object lies inside its annotated pixel box
        assert us.min() >= u0 - 1 and us.max() <= u1 + 1 and vs.min() >= v0 - 1 and vs.max() <= v1 + 1
    # the object the sub-instruction names is the one the oracle picks
    step = u.plan_next()
    assert ann["next_subinstruction"] == step.subinstruction
    picked = recs[step.pick_id]
    assert f"{picked['color']}" in step.subinstruction.split(" and place")[0]
    assert np.allclose(picked["position"][:2], step.action[:2], atol=1e-4)
    # after the step, the relation the sub-instruction announced holds
    obs, _, _, _, info = env.step(step.action)
    rels = {tuple(r) for r in info["annotations"]["relations"]}
    assert ("on", step.pick_id, step.target) in rels
    assert len(info["keyframes"]) == 2


def test_relations_of_stacked_blocks(envs):
    env = envs.get("PERIA/StackAllBlocks-v0")
    env.reset(seed=22)
    u = env.unwrapped
    b = sorted(u.blocks(), key=lambda o: -o.edge)
    _stack(b[:3], -0.1, 0.1)
    assert relations.is_on(b[1], b[0]) and relations.is_on(b[2], b[1])
    assert not relations.is_on(b[0], b[1]) and not relations.is_on(b[2], b[0])
    assert [len(t) for t in relations.stacks(b[:3])] == [3]


def test_pixel_table_round_trip(envs):
    env = envs.get("PERIA/StackAllBlocks-v0")
    env.reset(seed=0)
    u = env.unwrapped
    for x, y in [(workspace.X_MIN, workspace.Y_MAX), (0.0, 0.0), (workspace.X_MAX, workspace.Y_MIN)]:
        px, py = u.table_to_pixel(x, y)
        assert u.pixel_to_table(px, py) == pytest.approx((x, y), abs=1e-9)
    # image orientation: far edge at the top, robot's left on the left
    u_far, v_far = u.table_to_pixel(workspace.X_MAX, 0.0)
    u_near, v_near = u.table_to_pixel(workspace.X_MIN, 0.0)
    assert v_far < v_near
    u_left, _ = u.table_to_pixel(-0.1, workspace.Y_MAX)
    u_right, _ = u.table_to_pixel(-0.1, workspace.Y_MIN)
    assert u_left < u_right
    assert 0 <= u_left and u_right <= u.image_width


def test_heldout_colors_at_L2():
    env = gym.make("PERIA/StackBlocksOfSameColor-v0", level="L2")
    try:
        seen = set()
        for seed in range(4):
            env.reset(seed=seed)
            seen |= {o.color for o in env.unwrapped.objects}
        assert seen & set(HELDOUT_COLORS)
        env.reset(seed=0)
        train = gym.make("PERIA/StackBlocksOfSameColor-v0")
        train.reset(seed=0)
        assert {o.color for o in train.unwrapped.objects} <= set(TRAIN_COLORS)
        assert _layout(train) != _layout(env)  # disjoint seed streams
        train.close()
    finally:
        env.close()


def test_block_sizes_match_catalog(envs):
    env = envs.get("PERIA/StackBlocksOfSameSize-v0")
    env.reset(seed=3)
    sizes = {b.size: b.edge for b in env.unwrapped.blocks()}
    assert sizes == {"small": BLOCK_SIZES["small"], "big": BLOCK_SIZES["big"]}


def test_rollouts_replay_bitwise(envs):
    """(seed, actions) -> trajectory is bitwise reproducible, whatever ran before in the process."""
    env = envs.get("PERIA/PutBlockInMismatchingBowl-v0")

    def rollout(seed):
        env.reset(seed=seed)
        u = env.unwrapped
        poses = []
        for _ in range(2):
            step = u.plan_next()
            if step is None:
                break
            env.step(step.action)
            poses.append(np.concatenate([o.pose().p for o in u.objects]))
        return poses

    first = rollout(30)
    rollout(31)
    env.reset(seed=32)
    env.step(env.action_space.sample())
    again = rollout(30)
    assert len(first) == len(again) > 0
    assert all(np.array_equal(a, b) for a, b in zip(first, again))


def test_low_level_control_mode_keeps_maniskill_api():
    """RL users can still drive the Panda with ManiSkill's own controllers (batched torch API)."""
    import torch

    env = gym.make("PERIA/StackAllBlocks-v0", control_mode="pd_ee_delta_pose", obs_mode="state")
    try:
        obs, info = env.reset(seed=0)
        assert isinstance(obs, torch.Tensor) and obs.shape[0] == 1
        assert env.unwrapped.primitive_mode is False
        tcp0 = env.unwrapped.agent.tcp.pose.p.clone()
        action = torch.zeros((1, 7))
        action[0, 2] = 1.0  # move the end effector up (normalized delta)
        for _ in range(5):
            obs, reward, terminated, truncated, info = env.step(action)
        assert env.unwrapped.agent.tcp.pose.p[0, 2] > tcp0[0, 2] + 0.01
        assert "success" in info and "progress" in info
    finally:
        env.close()


@pytest.mark.parametrize("obs_mode", ["rgbd", "rgb+depth+segmentation"])
def test_depth_observations(obs_mode):
    env = gym.make("PERIA/StackAllBlocks-v0", obs_mode=obs_mode)
    try:
        obs, _ = env.reset(seed=0)
        depth = obs["top_depth"][..., 0]
        assert depth.shape == obs["top_rgb"].shape[:2]
        u = env.unwrapped
        b = u.blocks()[0]
        col, row = (int(round(v)) for v in u.table_to_pixel(*b.xy(), b.z() + b.edge / 2))
        # the camera is 2 m above the table: depth at a block's top is 2 m minus its height
        assert depth[row, col] == pytest.approx(2.0 - (b.z() + b.edge / 2), abs=0.004)
        assert ("top_segmentation" in obs) == ("segmentation" in obs_mode)
    finally:
        env.close()
