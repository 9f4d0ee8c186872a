"""Agents for tests/test_harness.py: they record what they see, crash, or kill their worker."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from peria_agents import Agent, AgentSpec
from peria_agents.reference import OracleAgent, RandomAgent


class RecordingAgent(RandomAgent):
    """Non-privileged; asks for two views, a small image and depth; records info keys and obs shapes."""

    name = "recording"
    spec = AgentSpec(views=("top", "front"), image_size=(64, 48), depth=True)

    def __init__(self, seed: int = 0):
        super().__init__(seed)
        self.seen: list[tuple[str, list[str], dict[str, tuple[int, ...]]]] = []

    def reset(self, instruction, obs, info):
        self.seen.append(("reset", sorted(info), {k: v.shape for k, v in obs.items()}))
        super().reset(instruction, obs, info)

    def act(self, obs, info):
        self.seen.append(("act", sorted(info), {k: v.shape for k, v in obs.items()}))
        return super().act(obs, info)


class RecordingOracle(OracleAgent):
    """The oracle, recording the plans the harness feeds it and the observations that follow."""

    name = "recording-oracle"

    def __init__(self):
        self.plans, self.obs, self.annotations = [], [], []

    def act(self, obs, info):
        self.plans.append(info.get("plan"))
        self.obs.append(obs["top_rgb"].copy())
        self.annotations.append(info.get("annotations"))
        return super().act(obs, info)


class CrashingAgent(RandomAgent):
    """Raises in ``act`` during its second episode."""

    name = "crashing"

    def __init__(self, seed: int = 0):
        super().__init__(seed)
        self.episodes = 0

    def reset(self, instruction, obs, info):
        self.episodes += 1
        super().reset(instruction, obs, info)

    def act(self, obs, info):
        if self.episodes == 2:
            raise RuntimeError("boom")
        return super().act(obs, info)


class DyingOnceOracle(OracleAgent):
    """The oracle, except that the first process to act after ``marker`` is created kills itself."""

    name = "dying-once-oracle"

    def __init__(self, marker: str):
        self.marker = Path(marker)

    def act(self, obs, info):
        try:
            fd = os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)  # exactly one process wins
        except FileExistsError:
            return super().act(obs, info)
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        os._exit(3)  # no exception, no cleanup: what a segfault in the simulator looks like


class NotAnAgent:
    pass


class ConstantAgent(Agent):
    name = "constant"

    def act(self, obs, info):
        return np.array([-0.1, 0.0, 0.0, -0.1, 0.1, 0.0], dtype=np.float32)
