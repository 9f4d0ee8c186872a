"""Gymnasium's own env checker, called with its defaults on ``gym.make(id)`` (issue 15 item 8).

It resets and steps each env with seeds and random actions, and opens every render mode the
metadata declares; it must pass headless.  Two of its warnings are by design and allowed: the env
comes wrapped (``gym.make`` returns the numpy wrapper), and the action box is in table metres and
radians rather than [-1, 1].  Any other warning fails the test.

One env per domain runs by default (~15 s each), with Stable-Baselines3's checker as well; all 29
in the slow tier (and SB3's on every Blocks&Bowls env, ``test_blocks_bowls.py::test_env_checkers``).
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

from peria_envs.registration import TASKS

ALLOWED = ("is different from the unwrapped version", "we recommend using a symmetric and normalized space")
ONE_PER_DOMAIN = ["PERIA/PutBlockInMatchingBowl-v0", "PERIA/SortVerticalSymmBlockstoArea-v0", "PERIA/SweepNoTouchCons-v0"]


def _check(env_id: str, sb3: bool = False):
    env = gym.make(env_id)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env)
        unexpected = [str(w.message) for w in caught if not any(a in str(w.message) for a in ALLOWED)]
        assert not unexpected, unexpected
        if sb3:
            from stable_baselines3.common.env_checker import check_env as sb3_check

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sb3_check(env, warn=False)
    finally:
        env.close()


def test_metadata_is_headless():
    cls = TASKS[ONE_PER_DOMAIN[0]]
    assert "human" not in cls.metadata["render_modes"]
    assert cls.metadata["render_fps"] > 0


@pytest.mark.parametrize("env_id", ONE_PER_DOMAIN)
def test_check_env_one_per_domain(env_id):
    assert {TASKS[i].DOMAIN for i in ONE_PER_DOMAIN} == {c.DOMAIN for c in TASKS.values()}
    _check(env_id, sb3=True)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", [i for i in TASKS if i not in ONE_PER_DOMAIN])
def test_check_env_every_env(env_id):
    _check(env_id)
