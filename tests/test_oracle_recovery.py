"""The VIMA oracle finishes episodes from off-plan states (benchmarks/oracle_recovery.py).

The two cases are the ones that exposed oracle bugs: a grasp that closes on nothing at the back
of the workspace was retried until the step limit (PutSameTextfromGoal), and a distractor moved
out of a pending object's finger zones was moved again by 1 cm for ever (Restore).
"""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import oracle_recovery  # noqa: E402


@pytest.mark.parametrize("env_id, index", [("PERIA/PutSameTextfromGoal-v0", 5),
                                           ("PERIA/RearrangeObjtoGoalthenRestore-v0", 12)])
def test_oracle_finishes_after_off_plan_moves(env_id, index):
    r = oracle_recovery.run_task(env_id, episodes=index + 1, perturb=2, seed=1, level="L1", only=index)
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
