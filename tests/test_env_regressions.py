"""The episodes behind the envs' rules.

The library comments state a rule (a bowl's piles hold two objects, picks keep the fingers off a
base's walls ...); the episode (level, reset seed) where breaking it showed up is kept here: each
test rebuilds that episode and checks the behaviour the rule describes, and where the oracle runs
it, that it solves the episode.  Envs run with ``obs_mode="none"`` (nothing is rendered), so an
oracle run takes a few seconds.
"""

from __future__ import annotations

import collections
import math

import gymnasium as gym
import numpy as np
import pytest
from conftest import run_oracle
from shapely.geometry import Point
from shapely.ops import unary_union

from peria_envs import workspace
from peria_envs.letters import grasping
from peria_envs.oracles import packing, vima_goals
from peria_envs.oracles.geometry import PLACE_GAP, ZONE_MARGIN
from peria_envs.tasks.vima import base as vima_base
from peria_envs.tasks.vima import follow as vima_follow
from peria_envs.vima import shapes

TEXT = "PERIA/PutSameTextfromGoal-v0"
STACK = "PERIA/StackObjFollow-v0"
TOUCH = "PERIA/SweepNoTouchCons-v0"


def _env(envs, env_id: str, level: str):
    return envs.get(env_id, level=level, obs_mode="none")


def _solved(env, seed: int) -> None:
    info, steps = run_oracle(env, seed)
    u = env.unwrapped
    assert info["success"], (seed, info.get("failure_reason"), [s.subinstruction for s in steps])
    assert len(steps) == u.horizon


# ------------------------------------------------------------------------------ layouts
def test_a_sweep_layout_may_need_more_than_fifty_attempts(monkeypatch):
    """``VimaEnv.LAYOUT_ATTEMPTS``: the SweepNoTouchCons train layout of seed 338047 is the
    57th attempt (the sweeps reject every layout whose simulated plan has a blocked push)."""
    env = gym.make(TOUCH, level="train", obs_mode="none")
    try:
        monkeypatch.setattr(vima_base.VimaEnv, "LAYOUT_ATTEMPTS", 50)
        with pytest.raises(RuntimeError, match="no layout in 50 attempts"):
            env.reset(seed=338047)
        monkeypatch.undo()
        _solved(env, 338047)
    finally:
        env.close()


# ------------------------------------------------------------------------------ PutSameTextfromGoal
@pytest.mark.parametrize("seed", [8, 17])
def test_bowl_piles_hold_two_objects(envs, seed):
    """``packing.MAX_LAYERS_BOWL``: L1 seeds 8 and 17 put 3 and 4 objects into a bowl; with
    piles of three the third object tilted on its pile (8) or took the spot another one needed
    (17).  The dry-run plan and the episode the oracle plays keep every pile at two."""
    env = _env(envs, TEXT, "L1")
    env.reset(seed=seed)
    u = env.unwrapped
    assert u.target_base().attrs["shape"] == "bowl" and u.horizon >= 3
    plan = u.oracle.packing()
    assert all(sp is not None for sp in plan)  # the sampler's promise: every matching object has a spot
    piles = collections.Counter(sp.support for sp in plan if sp.support is not None)
    assert max(piles.values(), default=0) + 1 <= 2
    # offered twice as many of these shapes, the bowl still piles two at most (a container three)
    twice = [o.attrs["shape"] for o in u.matching()] * 2
    for base_shape, most in (("bowl", 2), ("container", 3)):
        plan = packing.pack(base_shape, twice)
        piles = collections.Counter(sp.support for sp in plan if sp is not None and sp.support is not None)
        assert max(piles.values(), default=0) + 1 <= most
    _solved(env, seed)
    base = u.target_base()
    assert max(u.layer(o, base) for o in u.matching()) <= 2


def test_a_pile_keeps_clear_of_the_objects_beside_it():
    """``packing.stacked_spot(neighbours=...)``: a piled object keeps ``PLACE_GAP`` and its open
    fingers ``ZONE_MARGIN`` from the objects beside its pile (in L1 episode 37 of the harness, a
    letter M put, turned, on one pile in a bowl knocked the letter T off the pile beside it)."""

    def clear(spot, shape, beside) -> bool:
        fp = shapes.footprint(shape, spot.x, spot.y, spot.yaw)
        zones = grasping.world_zones(spot.grasp, spot.x, spot.y, spot.yaw, ZONE_MARGIN)
        return fp.distance(beside) >= PLACE_GAP and not any(z.intersects(beside) for z in zones)

    # a container: ignoring the letter T beside the pile, the first yaw would touch it; another fits
    beside = shapes.footprint("letter_T", 0.0, 0.065, 0.0)
    loose = packing.stacked_spot("letter_M", "container", (0.0, 0.0, 0.0), (0.0, 0.0), 0.0)
    assert loose is not None and not clear(loose, "letter_M", beside)
    spot = packing.stacked_spot("letter_M", "container", (0.0, 0.0, 0.0), (0.0, 0.0), 0.0, neighbours=[beside])
    assert spot is not None and clear(spot, "letter_M", beside)
    # the bowl's dry-run plan for T, T: the second lies beside the first, so nothing is piled there
    first, second, _ = packing.pack("bowl", ["letter_T", "letter_T", "letter_M"])
    beside = shapes.footprint("letter_T", second.x, second.y, second.yaw)
    loose = packing.stacked_spot("letter_M", "bowl", (0.0, 0.0, 0.0), (first.x, first.y), first.yaw)
    assert loose is not None and not clear(loose, "letter_M", beside)
    assert packing.stacked_spot("letter_M", "bowl", (0.0, 0.0, 0.0), (first.x, first.y), first.yaw,
                                  neighbours=[beside]) is None


def test_picks_and_free_spots_keep_the_fingers_off_a_base_wall(envs):
    """``PutSameOracle._pick_ok`` / ``grasp_for`` (recovery benchmark, L1 episode 20, reset seed
    71097): a letter V put 5 cm beside the container's wall, its three grasps closing towards the
    wall, missed all three and then had none left.  No grasp fits such a spot, so no free spot
    (``step_away``, the perturbations) is one; where only some grasps hit the wall the oracle
    picks with another, and solves the episode from there."""
    env = _env(envs, TEXT, "L1")
    env.reset(seed=71097)
    u = env.unwrapped
    base = u.target_base()
    v = next(o for o in u.matching() if o.attrs["shape"] == "letter_V")
    assert base.attrs["shape"] == "container" and base.yaw() == 0.0
    x, y = float(base.xy()[0]), float(base.xy()[1]) + shapes.BASE_SIZE / 2 + 0.05
    walls = u.oracle.walls_at(x, y)

    def hits(g, yaw) -> bool:
        return any(z.intersects(walls) for z in grasping.world_zones(g, x, y, yaw, ZONE_MARGIN))

    grasps = shapes.grasps("letter_V")
    assert all(hits(g, 0.0) for g in grasps) and u.oracle.grasp_for(v, x, y, 0.0) is None
    yaw = math.pi / 4
    assert 0 < sum(hits(g, yaw) for g in grasps) < len(grasps)
    u.set_pose_now(v, x, y, yaw)
    allowed = u.oracle._pick_ok(v)
    assert [g for g in grasps if allowed(g)] == [g for g in grasps if not hits(g, yaw)]
    steps = []
    while (step := u.plan_next()) is not None and len(steps) < u.step_limit:
        steps.append(step)
        *_, info = env.step(step.action)
    assert info["success"], [s.subinstruction for s in steps]


def test_the_oracle_solves_the_l_shape_episode(envs):
    """``PutSameOracle.spot_in`` prefers grasps closing along a long carry (train seed 694784: an
    L-shape carried across its grip into a bowl pivoted between the pads onto the wall)."""
    _solved(_env(envs, TEXT, "train"), 694784)


# ------------------------------------------------------------------------------ StackObjFollow
def test_grasps_close_along_long_carries(envs):
    """``VimaOracle.closes_across_carry``: for a carry over ``CARRY_ALIGN_MIN`` the oracle takes a
    grasp closing within 45 degrees of the carry where one is clear (train seed 951093: a block
    carried 26 cm across its closing axis landed tilted beside the pentagon it was meant for)."""
    env = _env(envs, STACK, "train")
    env.reset(seed=951093)
    u = env.unwrapped
    bx, by = (float(v) for v in u.bottom.xy())
    checked = 0
    for m in u.movers:
        across = u.oracle.closes_across_carry(m, bx, by)
        if across is None:
            continue
        grasps = u.oracle.grasps_of(m)
        clear = [g for g in grasps if u.oracle.hand_clear(g, m, bx, by, m.yaw(), (u.bottom,))] or grasps[:1]
        if any(not across(g) for g in clear):
            assert not across(u.oracle.prefer_hand_clear(grasps, m, bx, by, m.yaw(), (u.bottom,)))
            checked += 1
    assert checked
    _solved(env, 951093)


def test_picks_beside_a_stack_keep_the_fingers_off_it(envs):
    """``StackFollowOracle.grasp_for``: at the pick the open fingers keep ``STACK_FINGER_GAP`` from
    the stack where a grasp allows it (L1 seed 717494: a finger came down on a 3-high stack 9 cm
    from the pick, knocked it askew and the grasp missed).  Checked for the third mover at poses
    7-10 cm from a 3-high stack of that episode; then the oracle solves the episode."""
    env = _env(envs, STACK, "L1")
    env.reset(seed=717494)
    u = env.unwrapped
    bx, by = (float(v) for v in u.bottom.xy())
    for i, o in enumerate(u.movers[:2]):
        u.set_pose_now(o, bx, by, o.yaw(), z=(i + 1) * shapes.THICKNESS + 0.0005)
    chain = (u.bottom, *u.movers[:2])
    mover = u.movers[2]
    stack = unary_union([u.footprint(o) for o in chain]).buffer(vima_goals.STACK_FINGER_GAP)
    checked = 0
    for d in (0.07, 0.08, 0.09, 0.10):
        for k in range(16):
            x, y = bx + d * math.cos(k * math.pi / 8), by + d * math.sin(k * math.pi / 8)
            for yaw in (0.0, math.pi / 4, math.pi / 2, 3 * math.pi / 4):
                u.set_pose_now(mover, x, y, yaw)
                if not workspace.WORKSPACE.contains(x, y) or any(
                        u.footprint(mover).intersects(u.footprint(o)) for o in u.objects if o is not mover):
                    continue

                def off_stack(g, x=x, y=y, yaw=yaw) -> bool:
                    return not any(z.intersects(stack) for z in grasping.world_zones(g, x, y, yaw, ZONE_MARGIN))

                if any(off_stack(g) and u.oracle._grasp_clears_others(g, mover, bx, by, yaw, chain) for g in u.oracle.grasps_of(mover)):
                    assert off_stack(u.oracle.grasp_for(mover, bx, by, yaw, chain)), (d, k, yaw)
                    checked += 1
    assert checked > 50
    _solved(env, 717494)


def test_late_movers_start_clear_of_a_tall_stack(envs):
    """``TALL_FROM`` / ``TALL_CLEARANCE``: movers picked once the stack is 4 slabs high start 20 cm
    from it (without, 8-mover L1 episodes lost the top of a 7-8 slab stack to the wrist;
    ``benchmarks/tall_stacks.py``).  L1 seed 11 is the first with 8 movers."""
    seed = next(s for s in range(60) if len(vima_follow.StackObjFollow.episode_object_specs("L1", s)) == 10)
    assert seed == 11
    env = _env(envs, STACK, "L1")
    env.reset(seed=seed)
    u = env.unwrapped
    bottom = Point(*(float(v) for v in u.bottom.xy()))
    assert len(u.movers) == 8
    for i, m in enumerate(u.movers, start=1):
        if i >= vima_follow.TALL_FROM:
            assert u.footprint(m).distance(bottom) >= vima_follow.TALL_CLEARANCE - 1e-9, i
    _solved(env, seed)


# ------------------------------------------------------------------------------ SweepNoTouchCons
def test_blocks_off_the_table_region_are_swept_last(envs):
    """``SweepOracle.plan_on``: a block beyond the task's table region (only an off-plan push puts
    one there) is pushed after the others, since its later pushes may start out of reach
    (recovery benchmark, SweepNoTouchCons L1 seed 108833: it was swept first, and the episode
    ended with no plan)."""
    env = _env(envs, TOUCH, "L1")
    env.reset(seed=108833)
    u = env.unwrapped
    state = u.oracle.state()
    first = u.oracle.plan_on(state, clear=True)[1]
    xy = state[first][0]
    state[first] = (np.array([workspace.X_MAX + 0.02, xy[1]]), state[first][1])
    assert workspace.REACH.contains(*state[first][0]) and not workspace.WORKSPACE.contains(*state[first][0])
    _action, pushed, *_ = u.oracle.plan_on(state, clear=True)
    assert pushed != first and workspace.WORKSPACE.contains(*state[pushed][0])
    _solved(env, 108833)
