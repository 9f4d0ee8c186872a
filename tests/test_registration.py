"""Light registration (issue 22 item 5): ``import peria_envs`` and its pure helpers import neither
SAPIEN, ManiSkill nor a task module; ``gym.make`` imports the id's task module on demand, and the
29 ids, their Gymnasium specs and the ManiSkill registry are what eager registration gave.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from functools import partial
from pathlib import Path

import gymnasium as gym
import pytest

from peria_envs import registration

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("sapien", "mani_skill", "torch", "peria_envs.base_env", "peria_envs.scene_objects", "peria_envs.views",
         "peria_envs.tasks.common")
#: one id per domain (as tests/test_env_checker.py::ONE_PER_DOMAIN, which runs Gymnasium's checker on them)
ONE_PER_DOMAIN = ["PERIA/PutBlockInMatchingBowl-v0", "PERIA/SortVerticalSymmBlockstoArea-v0", "PERIA/SweepNoTouchCons-v0"]


def _python(code: str, *args: str, timeout: float = 300) -> str:
    """The last line a fresh interpreter prints running ``code`` (``args`` in ``sys.argv[1:]``)."""
    out = subprocess.run([sys.executable, "-c", code, *args], cwd=REPO, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout.strip().splitlines()[-1]


def test_import_peria_envs_is_light():
    assert _python("import peria_envs, sys; print('sapien' in sys.modules, 'mani_skill' in sys.modules)") == "False False"


@pytest.mark.parametrize("module", ["peria_envs", "peria_envs.captions", "peria_envs.splits", "peria_envs.camera"])
def test_pure_helpers_and_the_catalog_import_no_simulator(module):
    code = (f"import sys, json, {module}; from peria_envs import registration as r; import gymnasium as gym; "
            "ids = [i for i in gym.registry if i.startswith('PERIA/')]; "
            "sel = (r.select('vima'), r.env_ids('Stack*'), 'PERIA/StackAllBlocks-v0' in r.TASKS, len(r.TASKS)); "
            f"print(json.dumps([len(ids), [m for m in {list(HEAVY)!r} if m in sys.modules], sel]))")
    n_ids, heavy, (vima, stacks, member, n) = json.loads(_python(code))
    assert heavy == [] and n_ids == 29 and n == 29 and member
    assert len(vima) == 8 and "PERIA/StackAllBlocks-v0" in stacks


def test_gym_make_imports_only_the_task_module_it_needs():
    code = """
import json, sys
import gymnasium as gym
import peria_envs
def tasks(): return sorted(m[len('peria_envs.tasks.'):] for m in sys.modules if m.startswith('peria_envs.tasks.'))
out = []
for env_id in sys.argv[1:]:
    spec = gym.spec(env_id)
    before = (spec.entry_point.func.__qualname__, spec.entry_point.keywords, spec.kwargs)
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    after = gym.spec(env_id)
    same = before == (after.entry_point.func.__qualname__, after.entry_point.keywords, after.kwargs)
    out.append([tasks(), bool(info['instruction']), same, type(env.unwrapped).__name__])
    env.close()
print(json.dumps(out))
"""
    (bb, letters, vima) = json.loads(_python(code, *ONE_PER_DOMAIN, timeout=600))
    # only the family module of each id (and its domain's base), never a sibling family
    assert bb[0] == ["blocks_bowls", "blocks_bowls.base", "blocks_bowls.matching", "common"]
    assert {"letters", "letters.base", "letters.shape"} <= set(letters[0])
    assert {"vima", "vima.base", "vima.sweep", "vima.sweep_base"} <= set(vima[0])
    siblings = {"blocks_bowls.move", "blocks_bowls.stack", "letters.orders", "letters.spell", "vima.same",
                "vima.follow", "vima.rearrange"}
    assert not siblings & set(vima[0])
    assert all(r[1] and r[2] for r in (bb, letters, vima))
    assert [r[3] for r in (bb, letters, vima)] == [i.split("/")[1][:-3] for i in ONE_PER_DOMAIN]


def _decorated_names(module: str) -> list[str]:
    """The ``@peria_env("Name")`` names of a task module, read from its source."""
    tree = ast.parse((REPO / (module.replace(".", "/") + ".py")).read_text())
    names = []
    for node in tree.body:
        for dec in getattr(node, "decorator_list", []):
            if isinstance(dec, ast.Call) and getattr(dec.func, "id", None) == "peria_env":
                names.append(dec.args[0].value)
    return names


def test_the_catalog_is_what_the_task_modules_register():
    modules = list(dict.fromkeys(e.module for e in registration.CATALOG))
    assert [n for m in modules for n in _decorated_names(m)] == [e.name for e in registration.CATALOG]
    assert len(registration.CATALOG) == 29
    classes = registration.load_all()  # imports every task module
    assert list(classes) == list(registration.TASKS) == [e.env_id for e in registration.CATALOG]
    from mani_skill.utils.registration import REGISTERED_ENVS

    for e in registration.CATALOG:
        cls = classes[e.env_id]
        assert (cls.__module__, cls.DOMAIN, cls.TASK_NAME, cls.ENV_ID) == (e.module, e.domain, e.name, e.env_id)
        assert cls.FAMILY == e.family == registration.family_of(e.env_id) and e.family, e.env_id
        assert REGISTERED_ENVS[e.env_id].cls is cls
        spec = gym.spec(e.env_id)
        assert isinstance(spec.entry_point, partial) and spec.entry_point.func is registration.make
        assert spec.entry_point.keywords == {"env_id": e.env_id} and spec.kwargs == {}
        assert spec.disable_env_checker and spec.max_episode_steps is None and spec.vector_entry_point is None


def test_unknown_ids():
    assert "PERIA/Nope-v0" not in registration.TASKS and registration.family_of("PERIA/Nope-v0") is None
    with pytest.raises(KeyError):
        registration.TASKS["PERIA/Nope-v0"]
    with pytest.raises(gym.error.UnregisteredEnv):
        registration.make("PERIA/Nope-v0")
    with pytest.raises(ValueError, match="known tasks"):
        registration.select("Nope")
