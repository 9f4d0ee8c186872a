"""The one interface every agent implements; the harness is the only caller.

An agent is reset with the episode's prompt and first observation, then asked for one env action
per step.  Planners may also expose their plan (sub-instruction and/or subgoal image) through
``plan``.  ``spec`` declares what the agent needs; an agent sees privileged annotations only if
it declares ``privileged=True`` (the oracle), and the harness enforces this.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class AgentSpec:
    views: tuple[str, ...] = ("top",)
    image_size: tuple[int, int] = (128, 96)
    depth: bool = False
    privileged: bool = False


@dataclass
class Plan:
    subinstruction: str | None = None
    subgoal_image: np.ndarray | None = None
    extras: dict[str, Any] = field(default_factory=dict)


class Agent(ABC):
    name: str = "agent"
    spec: AgentSpec = AgentSpec()

    def reset(self, instruction: str, obs: dict[str, np.ndarray], info: dict[str, Any]) -> None:  # noqa: B027
        """Start an episode with its prompt and first observation."""

    def plan(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> Plan | None:
        """Optional: the agent's current plan, for metrics and videos."""
        return None

    @abstractmethod
    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        """The next env action (a ``Box(6)`` pick-place primitive)."""
