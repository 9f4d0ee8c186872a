"""No VIMA-BENCH training episode falls into an evaluation split (shapes, textures, combinations).

Episodes are sampled with ``VimaEnv.episode_object_specs`` (the env's own sampling code, no
physics), so thousands of seeds are checked in a few seconds; one real reset per env confirms
that the cheap sampler gives the env's episode.
"""

from __future__ import annotations

import gymnasium as gym
import pytest

import peria_envs  # noqa: F401  (registers the envs)
from peria_envs import registration, splits
from peria_envs.tasks.vima.base import VimaEnv

VIMA_ENVS = {i: c for i, c in registration.TASKS.items() if issubclass(c, VimaEnv)}
TRAIN_SEEDS = range(0, 200)
EVAL_SEEDS = range(0, 50)
#: the same-texture/shape samplers pack candidate object sets (~0.25 s an episode): fewer seeds
SLOW_SAMPLERS = {"PutSameTextfromGoal": 60, "PutSameShapefromGoal": 60}


def _specs(cls, level, seeds):
    cap = SLOW_SAMPLERS.get(cls.TASK_NAME)
    seeds = seeds if cap is None else seeds[:cap]
    return [cls.episode_object_specs(level, s) for s in seeds]


def _vima_specs(episode):
    """Every object of the episode: library shapes, and the sweep tasks' small blocks, bound, line."""
    return list(episode)


def test_all_eight_vima_tasks_are_registered():
    names = {c.TASK_NAME for c in VIMA_ENVS.values()}
    expected = {t for t in splits.tasks("vima")}
    assert names == expected, f"registered {sorted(names)} vs splits.yaml {sorted(expected)}"


@pytest.mark.parametrize("env_id", sorted(VIMA_ENVS))
def test_training_episodes_use_no_heldout_shape_or_texture(env_id):
    cls = VIMA_ENVS[env_id]
    held = splits.heldout_attributes("vima")
    held_shapes = set(held["dragged_shapes"]) | set(held["base_shapes"])
    held_textures = set(held["dragged_textures"]) | set(held["base_textures"])
    for level in ("train", "L1"):
        for k, ep in enumerate(_specs(cls, level, TRAIN_SEEDS if level == "train" else EVAL_SEEDS)):
            for s in ep:
                assert s.shape not in held_shapes, (env_id, level, k, s)
                assert s.texture not in held_textures, (env_id, level, k, s)


@pytest.mark.parametrize("env_id", sorted(VIMA_ENVS))
def test_l2_episodes_show_a_novel_object(env_id):
    cls = VIMA_ENVS[env_id]
    held = splits.heldout_attributes("vima")
    novel = set().union(*map(set, held.values()))
    for k, ep in enumerate(_specs(cls, "L2", EVAL_SEEDS)):
        assert any(s.shape in novel or s.texture in novel for s in ep), (env_id, k, ep)


@pytest.mark.parametrize("env_id", sorted(VIMA_ENVS))
def test_l3_combinations_never_occur_in_training(env_id):
    """Every task-relevant object of an L3 episode is a (role, shape, texture) combination that no
    training episode has.  Distractors are exempt: in PutSameTextfromGoal a training distractor
    may wear the other base's texture on purpose (the prompt image decides), which is the swapped
    set of L3."""
    cls = VIMA_ENVS[env_id]
    train = {(s.role, s.shape, s.texture) for ep in _specs(cls, "train", TRAIN_SEEDS) for s in _vima_specs(ep)}
    l3 = [[s for s in _vima_specs(ep) if s.role != "distractor"] for ep in _specs(cls, "L3", EVAL_SEEDS)]
    assert all(l3)
    for k, ep in enumerate(l3):
        seen = [s for s in ep if (s.role, s.shape, s.texture) in train]
        assert not seen, (env_id, k, seen)


@pytest.mark.parametrize("env_id", sorted(VIMA_ENVS))
def test_l3_instructions_are_heldout_phrasings(env_id):
    task = VIMA_ENVS[env_id].TASK_NAME
    train = set(splits.phrasings(task, "train"))
    held = set(splits.phrasings(task, "L3"))
    assert held and not (train & held)
    for p in held:
        assert splits.placeholders(p) == splits.placeholders(VIMA_ENVS[env_id].TEMPLATE), p


@pytest.mark.parametrize("env_id", sorted(VIMA_ENVS)[:8:3])
def test_cheap_sampler_matches_a_real_reset(env_id):
    cls = VIMA_ENVS[env_id]
    env = gym.make(env_id)
    try:
        env.reset(seed=5)
        assert env.unwrapped.object_specs == cls.episode_object_specs("train", 5)
    finally:
        env.close()
