"""Shared fixtures: envs are expensive to build (~3 s), so each test module reuses them."""

from __future__ import annotations

import gymnasium as gym
import pytest

import peria_envs  # noqa: F401  (registers the envs, configures Vulkan)
from peria_envs import registration

BLOCKS_BOWLS_IDS = registration.select("blocks_bowls")


class EnvCache:
    def __init__(self):
        self.envs: dict[tuple, gym.Env] = {}

    def get(self, env_id: str, **kwargs) -> gym.Env:
        key = (env_id, tuple(sorted(kwargs.items())))
        if key not in self.envs:
            self.envs[key] = gym.make(env_id, **kwargs)
        return self.envs[key]

    def close(self):
        for env in self.envs.values():
            env.close()


@pytest.fixture(scope="session")
def envs():
    cache = EnvCache()
    yield cache
    cache.close()


@pytest.fixture()
def tiny_vision_encoder(tmp_path):
    """``make(texts) -> folder``: a tiny random shared vision encoder whose tokenizer is trained on
    ``texts``, saved under ``tmp_path / "vision"`` (the actor tests' stand-in for a committed one)."""
    def make(texts: list[str]):
        import torch

        from peria_agents.components.text_tokenizer import TextTokenizer
        from peria_agents.components.vision import VisionConfig, VisionEncoder

        tok = TextTokenizer.train(texts * 4, vocab_size=300, n_img=4, max_len=48)
        torch.manual_seed(0)
        VisionEncoder(VisionConfig.tiny(len(tok)), tok).save(tmp_path / "vision")
        return tmp_path / "vision"

    return make


def run_oracle(env, seed: int, max_steps: int = 40):
    """Roll the oracle out; returns (final info, list of oracle steps)."""
    obs, info = env.reset(seed=seed)
    steps = []
    for _ in range(max_steps):
        step = env.unwrapped.plan_next()
        if step is None:
            break
        steps.append(step)
        obs, _, terminated, truncated, info = env.step(step.action)
        if terminated or truncated:
            break
    return info, steps


#: Single cases of parametrized tests (and tests of files without a pytest import) that belong to
#: the slow tier; whole tests are marked with ``@pytest.mark.slow`` where they are defined.
#: See docs/testing.md for what each tier holds and why.
SLOW_CASES = {
    # many-seed sweeps: PutSameTextfromGoal's sampler is the slowest by far (~100 s of the three);
    # the other VIMA tasks keep these checks in the default tier
    "tests/test_vima_splits.py::test_training_episodes_use_no_heldout_shape_or_texture[PERIA/PutSameTextfromGoal-v0]",
    "tests/test_vima_splits.py::test_l3_combinations_never_occur_in_training[PERIA/PutSameTextfromGoal-v0]",
    "tests/test_vima_splits.py::test_l2_episodes_show_a_novel_object[PERIA/PutSameTextfromGoal-v0]",
    # long rollouts that replay once-failing episodes: one per family stays (StackObjFollow L3,
    # SweepNoExceedCons L1)
    "tests/test_vima_grasps.py::test_oracle_solves_the_episodes_that_failed[PERIA/StackObjFollow-v0-train-951093]",
    "tests/test_vima_grasps.py::test_oracle_solves_the_episodes_that_failed[PERIA/PutSameTextfromGoal-v0-train-682922]",
    "tests/test_vima_grasps.py::test_oracle_solves_the_episodes_that_failed[PERIA/PutSameTextfromGoal-v0-L3-653813]",
    "tests/test_vima_grasps.py::test_oracle_solves_the_episodes_that_failed[PERIA/SweepNoExceedCons-v0-L3-62116]",
    # recovery from off-plan states: one episode per task stays
    "tests/test_oracle_recovery.py::test_oracle_finishes_after_off_plan_moves[PERIA/PutSameTextfromGoal-v0-20]",
    "tests/test_oracle_recovery.py::test_oracle_finishes_after_off_plan_moves[PERIA/SweepNoExceedCons-v0-8]",
    "tests/test_oracle_recovery.py::test_oracle_finishes_after_off_plan_moves[PERIA/SweepNoExceedCons-v0-35]",
    "tests/test_oracle_recovery.py::test_oracle_finishes_after_off_plan_moves[PERIA/SweepNoExceedCons-v0-47]",
    "tests/test_oracle_recovery.py::test_oracle_finishes_after_off_plan_moves[PERIA/SweepNoTouchCons-v0-25]",
    # a CLI run of the random agent to its step limit (the CLI run itself stays: test_run_oracle_writes_results)
    "tests/test_setup.py::test_random_agent_fails_honestly",
}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.nodeid in SLOW_CASES:
            item.add_marker(pytest.mark.slow)
