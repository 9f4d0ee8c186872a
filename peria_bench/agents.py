"""Agent registry: built-in names, third-party entry points and ``package.module:Class`` strings.

Everything is resolved lazily: listing agents reads names and ``"module:Class"`` strings only, so
it never imports model code (torch, checkpoints).  Third-party packages register agents under the
entry-point group ``peria_bench.agents`` (see ``docs/plugins.md``); any importable class can also
be named directly as ``package.module:Class``.
"""

from __future__ import annotations

import hashlib
import importlib
import os
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from peria_agents.base import Agent

ENTRY_POINT_GROUP = "peria_bench.agents"
BUILTIN: dict[str, str] = {
    "oracle": "peria_agents.reference:OracleAgent",
    "random": "peria_agents.reference:RandomAgent",
    "goal-diff": "peria_agents.reference:GoalDiffAgent",
    "sb3": "peria_agents.sb3:SB3Agent",
}


def available() -> dict[str, str]:
    """name -> "module:Class", built-ins first, then installed plugins (nothing is imported)."""
    out = dict(BUILTIN)
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        out.setdefault(ep.name, ep.value)
    return out


def resolve(name: str) -> str:
    """The ``module:Class`` target of a registered name or of a target string itself."""
    target = available().get(name, name)
    if ":" not in target:
        raise ValueError(f"unknown agent {name!r}; available: {', '.join(available())} (or give package.module:Class)")
    return target


def load_class(name: str) -> Any:
    """Import the class (or factory) behind an agent name; this is where model code gets imported."""
    target = resolve(name)
    module, _, attr = target.partition(":")
    try:
        obj = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"cannot load agent {name!r} from {target!r}: {exc}") from exc
    return obj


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
