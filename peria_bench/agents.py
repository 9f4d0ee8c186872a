"""Agent registry: every agent, built-in or third-party, is an entry point in ``peria_bench.agents``.

Built-ins are declared in the project's own ``setup.cfg`` exactly as a plugin declares its agents
(see ``docs/plugins.md``); any importable class can also be named directly as
``package.module:Class``.  Listing names reads entry points only; :func:`describe` imports each
agent's module (agent modules import torch and checkpoints lazily, in ``__init__``) to read the
class attributes ``plans_in``, ``spec.privileged`` and ``default_checkpoint``.
"""

from __future__ import annotations

import hashlib
import importlib
import os
from dataclasses import dataclass, field
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path
from typing import Any

from peria_agents.base import Agent

ENTRY_POINT_GROUP = "peria_bench.agents"
PROJECT = "peria-bench"


def _entry_points(group: str) -> dict[str, EntryPoint]:
    return {ep.name: ep for ep in sorted(entry_points(group=group), key=lambda e: e.name)}


def available() -> dict[str, str]:
    """name -> "module:Class" of every registered agent (nothing is imported)."""
    return {name: ep.value for name, ep in _entry_points(ENTRY_POINT_GROUP).items()}


def source(name: str) -> str:
    """``built-in`` for the project's own agents, else ``plugin (<distribution>)``."""
    ep = _entry_points(ENTRY_POINT_GROUP).get(name)
    dist = getattr(getattr(ep, "dist", None), "name", None)
    if dist is None:
        return "unknown"
    return "built-in" if dist.replace("_", "-").lower() == PROJECT else f"plugin ({dist})"


@dataclass(frozen=True)
class AgentInfo:
    """What ``peria-bench list agents`` prints for one agent."""

    name: str
    target: str
    source: str
    plans_in: str | None = None
    privileged: bool | None = None
    default_checkpoint: str | None = None
    error: str | None = None


def describe(name: str) -> AgentInfo:
    """The registry's view of one agent (its class is imported; a broken plugin gives ``error``)."""
    target = resolve(name)
    try:
        cls = load_class(name)
    except ValueError as exc:
        return AgentInfo(name, target, source(name), error=str(exc))
    spec = getattr(cls, "spec", None)
    return AgentInfo(name, target, source(name), plans_in=getattr(cls, "plans_in", None),
                     privileged=bool(getattr(spec, "privileged", False)),
                     default_checkpoint=getattr(cls, "default_checkpoint", None))


def resolve(name: str) -> str:
    """The ``module:Class`` target of a registered name or of a target string itself."""
    target = available().get(name, name)
    if ":" not in target:
        raise ValueError(f"unknown agent {name!r}; available: {', '.join(available())} (or give package.module:Class)")
    return target


def import_target(target: str, what: str, name: str) -> Any:
    """The object behind an entry-point style ``package.module:attr`` string; ``ValueError`` when it
    cannot be imported (``what`` and ``name`` say which agent or trainer, for the message)."""
    module, _, attr = target.partition(":")
    try:
        obj = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"cannot load {what} {name!r} from {target!r}: {exc}") from exc
    return obj


def load_class(name: str) -> Any:
    """Import the class (or factory) behind an agent name; this is where model code gets imported."""
    return import_target(resolve(name), "agent", name)


def load(name: str, checkpoint: str | None = None, **kwargs: Any) -> Agent:
    """An agent by registered name or by ``package.module:Class``; ``checkpoint`` is passed as a kwarg."""
    factory = load_class(name)
    if checkpoint is not None:
        kwargs["checkpoint"] = checkpoint
    try:
        agent = factory(**kwargs)
    except TypeError as exc:
        raise ValueError(f"cannot build agent {name!r} with arguments {sorted(kwargs)}: {exc}") from exc
    if not isinstance(agent, Agent):
        raise TypeError(f"{resolve(name)} is not a peria_agents.Agent")
    return agent


@dataclass(frozen=True)
class AgentRef:
    """A picklable recipe for an agent, so every worker process builds its own copy."""

    name: str
    checkpoint: str | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def target(self) -> str:
        return resolve(self.name)

    def build(self) -> Agent:
        return load(self.name, self.checkpoint, **self.kwargs)


def checkpoint_hash(path: str | os.PathLike | None) -> str | None:
    """sha256 of a checkpoint file, or of every file under a checkpoint directory (sorted paths)."""
    if path is None:
        return None
    p = Path(path)
    if not p.exists():
        return None
    h = hashlib.sha256()
    files = [p] if p.is_file() else sorted(f for f in p.rglob("*") if f.is_file())
    for f in files:
        if p.is_dir():
            h.update(str(f.relative_to(p)).encode() + b"\0")
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()
