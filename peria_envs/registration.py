"""Registration of PERIA envs with Gymnasium and ManiSkill, without importing the simulator.

``import peria_envs`` registers every id of :data:`CATALOG` with Gymnasium, each with the entry
point ``partial(make, env_id=...)``, and imports no task module: SAPIEN, ManiSkill and torch load
only when an env is built.  :func:`make` (what ``gym.make("PERIA/<Task>-v0")`` calls) imports the
id's task module first; its ``@peria_env("Name")`` class decorator then registers the class in
ManiSkill's registry (so ManiSkill tools see it) and in :data:`TASKS`.  ``TASKS[env_id]`` imports
the class's module the same way; :func:`env_ids` and :func:`select` read the catalog only.

The task modules are one per family, in one package per domain (``peria_envs/tasks/<domain>/
<family>.py``, the family's base beside them).  A new task is a ``@peria_env`` class in its family's
module plus its row in :data:`CATALOG` (``tests/test_registration.py`` checks that the two agree).
A domain package exposes its task classes and ``ALL_TASKS`` through :func:`package_getattr`,
which imports only the family module asked for.
"""

from __future__ import annotations

import fnmatch
import importlib
from collections.abc import Callable, Iterator, Mapping
from functools import partial
from typing import Any, NamedTuple

import gymnasium as gym

NAMESPACE = "PERIA"


class TaskEntry(NamedTuple):
    """One row of the catalog: a task's name, the module that defines it, its domain, and its family
    (the paper's Table 1 column; the class's ``FAMILY``, tested to agree)."""

    name: str
    module: str
    domain: str
    family: str = ""

    @property
    def env_id(self) -> str:
        return f"{NAMESPACE}/{self.name}-v0"


_TABLE: tuple[tuple[str, str, str, tuple[str, ...]], ...] = (
    ("blocks_bowls.move", "blocks_bowls", "move", (
        "MoveBlocktoArea", "MoveColorBlocktoArea", "MoveBlockinAreatoArea", "MoveSizeBlocktoCorner",
    )),
    ("blocks_bowls.stack", "blocks_bowls", "stack", (
        "StackAllBlocks", "StackBlocksOfSameSize", "StackBlocksOfSameColor", "StackBlocksInAlternateColors",
        "StackColorBlockstoArea",
    )),
    ("blocks_bowls.matching", "blocks_bowls", "matching", (
        "PutBlockInMatchingBowl", "PutBlockInMismatchingBowl", "PutBlockinZonewithMatchingColor",
    )),
    ("letters.shape", "letters", "shape", (
        "SortVerticalSymmBlockstoArea", "SortHorizontalSymmBlockstoArea", "SortCentralSymmBlockstoArea",
    )),
    ("letters.orders", "letters", "orders", (
        "PutLettersAlphabeticalOrder", "PutLettersRevAlphabeticalOrder", "SortConsLettersOrder",
    )),
    ("letters.spell", "letters", "spell", ("SpellLongWords", "SpellCSConfName", "SpellTransName")),
    # VIMA-BENCH: the paper's three categories (App. A): Rearrange, Follow, Constraints (the sweeps and
    # the two same-texture / same-shape tasks)
    ("vima.rearrange", "vima", "rearrange", ("RearrangeObjtoGoal", "RearrangeObjtoGoalthenRestore")),
    ("vima.follow", "vima", "follow", ("FollowMotionObj", "StackObjFollow")),
    ("vima.same", "vima", "constraint", ("PutSameTextfromGoal", "PutSameShapefromGoal")),
    ("vima.sweep", "vima", "constraint", ("SweepNoExceedCons", "SweepNoTouchCons")),
)
#: Every PERIA task, in registration order (the order ``TASKS`` and ``env_ids()`` list them).
CATALOG: tuple[TaskEntry, ...] = tuple(
    TaskEntry(name, f"peria_envs.tasks.{module}", domain, family) for module, domain, family, names in _TABLE for name in names
)


_FAMILIES = {e.env_id: e.family for e in CATALOG}


def family_of(env_id: str) -> str | None:
    """The catalog family of a PERIA env id (no task module is imported), ``None`` for other ids."""
    return _FAMILIES.get(env_id)


class TaskRegistry(Mapping[str, type]):
    """env id -> task class, in registration order; a class's module is imported on first access.

    Membership (``env_id in TASKS``), iteration and ``len`` read the catalog and import nothing;
    ``TASKS[env_id]``, ``.values()`` and ``.items()`` import the task modules they need.
    """

    def __init__(self, catalog: tuple[TaskEntry, ...]):
        self._entries = {e.env_id: e for e in catalog}
        self._classes: dict[str, type] = {}

    def __getitem__(self, env_id: str) -> type:
        cls = self._classes.get(env_id)
        if cls is not None:
            return cls
        entry = self._entries.get(env_id)
        if entry is None:
            raise KeyError(env_id)
        importlib.import_module(entry.module)
        if env_id not in self._classes:
            raise RuntimeError(f"{entry.module} defines no @peria_env({entry.name!r}) class (see CATALOG)")
        return self._classes[env_id]

    def __contains__(self, env_id: object) -> bool:
        return env_id in self._entries or env_id in self._classes

    def __iter__(self) -> Iterator[str]:
        extra = [i for i in self._classes if i not in self._entries]
        return iter([*self._entries, *extra])

    def __len__(self) -> int:
        return len(self._entries) + sum(i not in self._entries for i in self._classes)

    def entry(self, env_id: str) -> TaskEntry:
        """The catalog row of ``env_id`` (a class registered outside the catalog gets one from itself)."""
        if env_id in self._entries:
            return self._entries[env_id]
        cls = self._classes[env_id]
        return TaskEntry(cls.TASK_NAME, cls.__module__, cls.DOMAIN)

    def loaded(self) -> dict[str, type]:
        """The classes whose modules are already imported, without importing any other."""
        return {i: self._classes[i] for i in self if i in self._classes}

    def add(self, env_id: str, cls: type) -> None:
        self._classes[env_id] = cls


#: env id -> task class, in registration order (lazy: see :class:`TaskRegistry`).
TASKS = TaskRegistry(CATALOG)


def make(env_id: str, **kwargs: Any) -> gym.Env:
    """Build a PERIA env; the Gymnasium entry point of every ``PERIA/...`` id."""
    if env_id not in TASKS:
        raise gym.error.UnregisteredEnv(f"{env_id} is not a registered PERIA env")
    TASKS[env_id]  # imports the task module, which registers the class with ManiSkill
    from peria_envs.gym_wrapper import make_registered

    return make_registered(env_id, **kwargs)


def _register_gym(env_id: str) -> None:
    if env_id in gym.registry:
        del gym.registry[env_id]
    gym.register(env_id, entry_point=partial(make, env_id=env_id), disable_env_checker=True)


def peria_env(name: str, **defaults: Any) -> Callable[[type], type]:
    """Class decorator: register ``PERIA/<name>-v0`` with ManiSkill and Gymnasium (at import of the class)."""

    def wrap(cls: type) -> type:
        from mani_skill.utils.registration import REGISTERED_ENVS, register_env

        env_id = f"{NAMESPACE}/{name}-v0"
        if env_id in gym.registry and env_id not in REGISTERED_ENVS:
            del gym.registry[env_id]  # else ManiSkill re-registers it with a warning; ours comes back below
        register_env(env_id, max_episode_steps=None, override=True, **defaults)(cls)
        _register_gym(env_id)
        cls.ENV_ID = env_id
        cls.TASK_NAME = name
        TASKS.add(env_id, cls)
        return cls

    return wrap


def package_getattr(package: str) -> Callable[[str], Any]:
    """The module ``__getattr__`` (PEP 562) of the task package ``package``: its task classes by
    name and ``ALL_TASKS`` (all of them, in catalog order), each importing only the modules it needs."""
    entries = [e for e in CATALOG if e.module.startswith(package + ".")]

    def __getattr__(name: str) -> Any:
        if name == "ALL_TASKS":
            return [TASKS[e.env_id] for e in entries]
        for e in entries:
            if e.name == name:
                return TASKS[e.env_id]
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__


def load_all() -> dict[str, type]:
    """Import every task module (so ManiSkill's registry holds every PERIA id); the classes by id."""
    return dict(TASKS.items())


def env_ids(pattern: str = "*") -> list[str]:
    """Registered PERIA env ids matching a glob on the id or the bare task name."""
    return [i for i in TASKS if fnmatch.fnmatch(i, pattern) or fnmatch.fnmatch(TASKS.entry(i).name, pattern)]


def select(pattern: str) -> list[str]:
    """Env ids for a comma-separated list of task names, globs or suite (domain) names, in order.

    Raises ``ValueError`` naming the known tasks when a part matches nothing.
    """
    entries = [TASKS.entry(i) for i in TASKS]
    suites = {e.domain for e in entries}
    ids: list[str] = []
    for part in pattern.split(","):
        part = part.strip()
        if part in suites:
            matched = [e.env_id for e in entries if e.domain == part]
        else:
            matched = env_ids(part)
        if not matched:
            known = ", ".join(e.name for e in entries)
            raise ValueError(f"no task matches {part!r}; known tasks: {known}")
        ids.extend(m for m in matched if m not in ids)
    return ids


for _entry in CATALOG:
    _register_gym(_entry.env_id)

__all__ = ["CATALOG", "NAMESPACE", "TASKS", "TaskEntry", "TaskRegistry", "env_ids", "load_all", "make", "package_getattr", "peria_env", "select"]
