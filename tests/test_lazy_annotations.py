"""``info["annotations"]`` asks the oracle only when its entries are read (no simulator here)."""

from __future__ import annotations

import copy
import gc
import json
import pickle
from types import SimpleNamespace

import numpy as np

from peria_envs import annotations
from peria_envs.annotations import PLAN_KEYS, SceneAnnotation


class FakeEnv:
    """Counts the oracle's calls; ``state`` stands for the scene the plan is made from."""

    def __init__(self) -> None:
        self.calls = 0
        self.state = 1

    def plan_next(self):
        self.calls += 1
        return SimpleNamespace(subinstruction=f"step at {self.state}", action=np.full(6, self.state / 3, np.float32))


FIELDS = {"task": "T", "instruction": "do it", "slots": {}, "horizon": 2, "objects": [], "relations": []}


def test_the_oracle_runs_once_and_only_when_its_entries_are_read():
    env = FakeEnv()
    ann = SceneAnnotation(env, dict(FIELDS))
    assert ann["task"] == "T" and ann.get("horizon") == 2 and "next_action" in ann
    assert env.calls == 0 and ann.pending
    assert ann["next_subinstruction"] == "step at 1" and ann.get("next_action") == [0.33333] * 6
    assert ann["next_action"] == [round(float(np.float32(1 / 3)), 5)] * 6
    assert env.calls == 1 and not ann.pending


def test_a_read_annotation_is_the_dict_it_was_before():
    env = FakeEnv()
    eager = {**FIELDS, "next_subinstruction": "step at 1", "next_action": [round(float(np.float32(1 / 3)), 5)] * 6}
    for use in (list, len, dict, repr, lambda a: json.dumps(a), lambda a: pickle.loads(pickle.dumps(a)),
                copy.deepcopy, lambda a: a.copy(), lambda a: {**a}, lambda a: list(a.items())):
        ann = SceneAnnotation(env, dict(FIELDS))
        out = use(ann)
        assert out == use(eager), use
        assert ann == eager and eager == ann and list(ann) == list(eager)  # same keys, same order
    assert type(pickle.loads(pickle.dumps(SceneAnnotation(env, dict(FIELDS))))) is dict


def test_the_env_settles_a_held_annotation_before_the_state_changes():
    env = FakeEnv()
    held = SceneAnnotation(env, dict(FIELDS))
    env._pending_annotation = __import__("weakref").ref(held)
    annotations.settle_pending(env)  # what step() and reset() call first
    env.state = 2
    assert held["next_subinstruction"] == "step at 1" and env.calls == 1
    dropped = SceneAnnotation(env, dict(FIELDS))
    env._pending_annotation = __import__("weakref").ref(dropped)
    del dropped
    gc.collect()
    annotations.settle_pending(env)  # nothing holds it: the oracle does not run
    assert env.calls == 1 and PLAN_KEYS == ("next_subinstruction", "next_action")
