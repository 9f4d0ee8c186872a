"""VIMA grasps: the sim-trialled table, the hand-body and carry rules, and the oracle episodes that failed."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from peria_envs.letters import grasping
from peria_envs.vima import shapes

NON_LETTERS = [n for n in shapes.DRAGGED_SHAPES if not n.startswith("letter_")]


@pytest.mark.parametrize("name", NON_LETTERS)
def test_trial_table_names_exactly_the_current_candidates(name):
    """Changing the candidate generator without re-running benchmarks/vima_grasp_trials.py fails here."""
    keys = {grasping.grasp_key(g) for g in shapes.grasp_candidates(name)}
    assert set(shapes.GRASP_TRIALS[name]) == keys
    assert all(0 <= v <= shapes.GRASP_TRIAL_COUNT for v in shapes.GRASP_TRIALS[name].values())


def test_grasp_keys_do_not_hang_on_float_noise():
    """Trial tables are looked up by name on every machine: the name of a candidate must not
    change with noise in its last bits (whole-mm keys put offsets like 22.5 mm on a rounding
    boundary; an AMD EPYC and an Intel Xeon named one L-shape grasp differently)."""
    a = grasping.Grasp((0.0225 + 1e-13, -1e-15), math.radians(75), -0.01, 0.01, 0.0)
    b = grasping.Grasp((0.0225 - 1e-13, 1e-15), math.radians(75) + 1e-12, -0.01, 0.01, 0.0)
    assert grasping.grasp_key(a) == grasping.grasp_key(b) == "75:22.5:0.0"
    # and no candidate of any table lies near a boundary of the 0.1 mm rounding
    cands = [g for n in NON_LETTERS for g in shapes.grasp_candidates(n)]
    cands += [g for c in grasping.GRASP_TRIALS for g in grasping.grasp_candidates(c)]
    tenths = np.array([v * 1e4 for g in cands for v in g.offset])
    assert np.min(np.abs(tenths - np.floor(tenths) - 0.5)) > 1e-6


def test_bands_five_mm_apart_are_both_kept():
    """Band offsets come in 1 mm steps, so "at least 5 mm apart" must not be decided by float
    noise (grasping.BAND_SEPARATION): the L-shape's 75-degree family keeps its band 5 mm from the best."""
    keys = {grasping.grasp_key(g) for g in shapes.grasp_candidates("l_shape")}
    assert {"75:-21.0:17.6", "75:-20.3:22.6"} <= keys


@pytest.mark.parametrize("name", NON_LETTERS)
def test_grasps_are_trial_passing_candidates_best_score_first(name):
    trials = shapes.GRASP_TRIALS[name]
    gs = shapes.grasps(name)
    assert len(gs) >= 2
    assert all(trials[grasping.grasp_key(g)] >= shapes.GRASP_TRIAL_PASS for g in gs)
    assert [g.score for g in gs] == sorted((g.score for g in gs), reverse=True)
    # a candidate that failed most trials is never used (e.g. the block's corner pinches, 0/6)
    failed = {k for k, v in trials.items() if v < shapes.GRASP_TRIAL_PASS}
    assert not failed & {grasping.grasp_key(g) for g in gs}


def test_bases_and_letters_have_no_geometric_candidates():
    with pytest.raises(ValueError, match="not grasped"):
        shapes.grasp_candidates("bowl")
    with pytest.raises(ValueError, match="letters use grasping.grasps"):
        shapes.grasp_candidates("letter_A")
    assert shapes.grasps("bowl") == ()


def _run_oracle(env_id: str, level: str, seed: int) -> dict:
    """The episode as the harness's oracle agent plays it: the annotations' (rounded) next action."""
    env = gym.make(env_id, level=level, views=("top",), image_size=(128, 96), obs_mode="rgb")
    try:
        _, info = env.reset(seed=seed)
        for _ in range(env.unwrapped.step_limit):
            action = info["annotations"]["next_action"]
            if action is None:
                break
            _, _, term, trunc, info = env.step(np.asarray(action, dtype=np.float32))
            if term or trunc:
                break
        return info
    finally:
        env.close()


@pytest.mark.parametrize("env_id, level, seed", [
    ("PERIA/StackObjFollow-v0", "L3", 424631),  # the hand landed on a 3-high stack: grasp missed
    ("PERIA/StackObjFollow-v0", "train", 951093),  # a block carried across its grip landed tilted
    ("PERIA/PutSameTextfromGoal-v0", "train", 682922),  # an extra half wrist turn: L-shape on the rim
    ("PERIA/PutSameTextfromGoal-v0", "L3", 653813),  # the hand swept the top of a pile out of the base
    ("PERIA/SweepNoExceedCons-v0", "L1", 936759),  # lane pushes grazing a side wall were refused
    ("PERIA/SweepNoExceedCons-v0", "L3", 62116),  # a block moved itself out of the way in a loop
])
def test_oracle_solves_the_episodes_that_failed(env_id, level, seed):
    info = _run_oracle(env_id, level, seed)
    assert info["success"], info.get("failure_reason")


def test_hand_clear_sees_a_tall_stack_under_the_hand():
    """Along the closing axis the hand reaches 11 cm from the TCP; a 3-high stack there blocks it."""
    env = gym.make("PERIA/StackObjFollow-v0", obs_mode="none", level="L3")
    try:
        env.reset(seed=424631)
        u = env.unwrapped
        bottom, movers = u.bottom, u.movers
        bx, by = (float(v) for v in bottom.xy())
        for i, o in enumerate(movers[:2]):  # a stack of three
            u.set_pose_now(o, bx, by, o.yaw(), z=(i + 1) * shapes.THICKNESS + 0.0005)
        obj = movers[2]
        g = shapes.grasps(obj.attrs["shape"])[0]
        # put obj 11 cm from the stack along g's closing axis, then 11 cm across it
        ax = obj.yaw() + g.yaw
        along = np.array([-math.sin(ax), math.cos(ax)])
        across = np.array([math.cos(ax), math.sin(ax)])
        for direction, clear in ((along, False), (across, True)):
            x, y = np.array([bx, by]) + 0.11 * direction
            u.set_pose_now(obj, float(x), float(y), obj.yaw())
            assert u.oracle.hand_clear(g, obj, -0.25, 0.2, obj.yaw()) is clear
    finally:
        env.close()
