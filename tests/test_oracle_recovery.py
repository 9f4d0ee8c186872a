"""The oracles finish episodes from off-plan states (benchmarks/oracle_recovery.py).

The cases are the ones that exposed oracle bugs: a grasp that closes on nothing at the back
of the workspace was retried until the step limit (PutSameTextfromGoal), a distractor moved
out of a pending object's finger zones was moved again by 1 cm for ever (Restore), a sweep went
ahead with a distractor in its corridor and shoved it into the bound (SweepNoExceedCons 8: the
oracle now pushes the blocker aside first), and a block beside the bound was swept diagonally
with the blade over the bound's corner, which flung it over the line (SweepNoExceedCons 10: the
blade's path is now kept off the walls), and two blocks pushed into contact (SweepNoExceedCons 47,
SweepNoTouchCons 25: a clearing push with the blade shifted along its length moves one of them;
SweepNoExceedCons 35, SweepNoTouchCons 2: faces in contact, where the mover slides away along
the shared face, a direction the 30 degree grid missed, and the touching neighbour was counted as
in the mover's path), and a letter V put beside a 21 cm container's wall, where every grasp's
finger came down on the wall (PutSameTextfromGoal 20: free spots and picks now keep the fingers
off the base walls), and a Blocks&Bowls distractor moved off its start, which the MoveColor oracle
could never put back (MoveColorBlocktoArea 0: its "home" region was narrower than the block, so
no free spot fitted; 1 of 10 recovered before, 10 of 10 after).
"""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from shapely.geometry import Point

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import oracle_recovery  # noqa: E402


@pytest.mark.parametrize("env_id, index", [("PERIA/PutSameTextfromGoal-v0", 5),
                                           ("PERIA/PutSameTextfromGoal-v0", 20),
                                           ("PERIA/RearrangeObjtoGoalthenRestore-v0", 12),
                                           ("PERIA/SweepNoExceedCons-v0", 8),
                                           ("PERIA/SweepNoExceedCons-v0", 10),
                                           ("PERIA/SweepNoExceedCons-v0", 35),
                                           ("PERIA/SweepNoExceedCons-v0", 47),
                                           ("PERIA/SweepNoTouchCons-v0", 2),
                                           ("PERIA/SweepNoTouchCons-v0", 25),
                                           ("PERIA/MoveColorBlocktoArea-v0", 0)])
def test_oracle_finishes_after_off_plan_moves(env_id, index):
    r = oracle_recovery.run_task(env_id, episodes=index + 1, perturb=2, seed=1, level="L1", only=index)
    assert r["oracle_attempts"] == 1 and r["oracle_success"] == 1, r["failures"]


@pytest.mark.parametrize("env_id", ["PERIA/StackAllBlocks-v0", "PERIA/PutLettersAlphabeticalOrder-v0"])
def test_blocks_and_letters_are_perturbed_with_their_oracles_own_moves(env_id):
    env = gym.make(env_id, obs_mode="none", level="L1")
    try:
        env.reset(seed=3)
        u = env.unwrapped
        action, what = oracle_recovery.perturbation(env, np.random.default_rng(0))
        moved = what.split()[1]
        names = [o.id for o in (u.blocks() if hasattr(u, "blocks") else u.letters())]
        assert moved in names and action.shape == (6,)
        before = next(o for o in u.objects if o.id == moved).xy().copy()
        env.step(action)
        assert np.linalg.norm(next(o for o in u.objects if o.id == moved).xy() - before) > 0.02  # it was moved
    finally:
        env.close()
    r = oracle_recovery.run_task(env_id, episodes=1, perturb=2, seed=1, level="L1")
    assert r["oracle_attempts"] == 1 and r["oracle_success"] == 1, r["failures"]


def test_perturbations_are_seeded_and_stay_on_the_table():
    from peria_envs import workspace

    env = gym.make("PERIA/SweepNoTouchCons-v0", obs_mode="none", level="L1")
    try:
        env.reset(seed=5)
        a = oracle_recovery.perturbation(env, np.random.default_rng(0))
        b = oracle_recovery.perturbation(env, np.random.default_rng(0))
        assert np.array_equal(a[0], b[0]) and a[1] == b[1]
        assert workspace.WORKSPACE.contains(float(a[0][3]), float(a[0][4]))
    finally:
        env.close()


def test_a_blocked_sweep_is_preceded_by_a_clearing_push():
    """A distractor in the way of a swept block's push: the live oracle first pushes it aside."""
    env = gym.make("PERIA/SweepNoExceedCons-v0", obs_mode="none", level="L1")
    try:
        env.reset(seed=186919)  # an L1 episode whose first push is 22 cm long
        u = env.unwrapped
        state = u.oracle.state()
        blocked = u.oracle.plan_on(state)  # the layout-check planner: no clearing
        assert blocked is not None
        distractor = next(o for o in u.distractors())
        # put a distractor halfway along the first swept block's push
        xy = state[blocked[1]][0]
        state[distractor.id] = ((xy + np.asarray(blocked[2])) / 2, 0.0)
        assert not u.oracle.plan_on(state)[3]
        step = u.oracle.plan_on(state, clear=True)
        assert step[3] and step[1] == distractor.id and step[-1].startswith("out of the way")
        after = dict(state)
        after[step[1]] = (np.asarray(step[2]), 0.0)
        assert u.oracle.plan_on(after, walls=True)[3]  # the plan is free once the clearing push is done
        # the cleared block ends off the goal zone and the constraint
        dest = Point(float(step[2][0]), float(step[2][1])).buffer(0.02)
        assert not u.zone().intersects(dest) and not u.constraint_zone().intersects(dest)
    finally:
        env.close()


@pytest.mark.parametrize("side_deg", [0, 90, -90, 180, 45])
def test_a_block_touching_the_pushed_one_is_left_where_it_is(side_deg):
    """Two blocks in contact (behind the mover, where the blade comes down, beside it, ahead of
    it, or corner to corner): the live oracle first makes a clearing push whose blade and mover
    both miss the other block (SweepNoExceedCons 35; before, a touching neighbour always counted
    as in the mover's path, and no clearing push was ever found)."""
    from peria_envs.oracles.sweep import CLEARING_WORDS
    from peria_envs.vima.sweep_geometry import EDGE, block_footprint, mover_path
    from peria_envs.vima.sweep_geometry import blade_sweep as _blade_sweep

    env = gym.make("PERIA/SweepNoExceedCons-v0", obs_mode="none", level="L1")
    try:
        env.reset(seed=186919)
        u = env.unwrapped
        state = u.oracle.state()
        mover = u.oracle.plan_on(state)[1]
        xy = np.array([0.02, u.side * 0.12])  # mid-pile
        state[mover] = (xy, 0.0)
        target = np.asarray(u.oracle.plan_on(state)[2])
        d = (target - xy) / np.linalg.norm(target - xy)
        yaw = float(np.arctan2(d[1], d[0]))
        t = yaw + np.pi + np.radians(side_deg)  # 0: right behind the mover
        gap = EDGE * (1.0 if side_deg % 90 == 0 else np.sqrt(2))
        other = next(o for o in u.distractors()).id
        state[mover] = (xy, yaw)
        state[other] = (xy + gap * np.array([np.cos(t), np.sin(t)]), yaw)
        assert block_footprint(*state[mover]).distance(block_footprint(*state[other])) < 1e-9  # in contact
        assert not u.oracle.plan_on(state)[3]  # the plan push would take both
        action, moved, dest, free, *_, words = u.oracle.plan_on(state, clear=True)
        assert free and words.startswith(CLEARING_WORDS)
        still_fp = block_footprint(*state[other if moved == mover else mover])
        fp = block_footprint(*state[moved])
        path = mover_path(fp, np.asarray(dest) - np.asarray(state[moved][0]), u.oracle.CLEAR_MARGIN)
        assert not _blade_sweep(action[0:2], action[3:5]).intersects(still_fp)
        assert not path.intersects(still_fp)
        after = dict(state)
        after[moved] = (np.asarray(dest), state[moved][1])
        assert u.oracle.plan_on(after, clear=True, lookahead=False)[3]  # the plan is free afterwards
    finally:
        env.close()
