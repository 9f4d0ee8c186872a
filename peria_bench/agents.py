"""Agent registry: built-in names and third-party entry points, resolved lazily."""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points

from peria_agents.base import Agent

ENTRY_POINT_GROUP = "peria_bench.agents"
BUILTIN = {
    "oracle": "peria_agents.reference:OracleAgent",
    "random": "peria_agents.reference:RandomAgent",
}


def available() -> dict[str, str]:
    """name -> "module:Class", built-ins first, then installed plugins (nothing is imported)."""
    out = dict(BUILTIN)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        out.setdefault(ep.name, ep.value)
    return out


def load(name: str, **kwargs) -> Agent:
    """An agent by registered name or by ``package.module:Class``."""
    target = available().get(name, name)
    if ":" not in target:
        raise ValueError(f"unknown agent {name!r}; available: {', '.join(available())} (or give package.module:Class)")
    module, _, attr = target.partition(":")
    try:
        cls = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"cannot load agent {name!r} from {target!r}: {exc}") from exc
    agent = cls(**kwargs)
    if not isinstance(agent, Agent):
        raise TypeError(f"{target} is not a peria_agents.Agent")
    return agent
