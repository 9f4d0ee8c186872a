"""Agents for tests/test_agent_process.py: they misbehave in their own process, or look for the simulator."""

from __future__ import annotations

import gc
import json
import time
import warnings
from pathlib import Path

import numpy as np

from peria_agents import Agent

ACTION = np.array([-0.1, 0.0, 0.0, -0.1, 0.1, 0.0], dtype=np.float32)


class MisbehavingAgent(Agent):
    """Episode k (counted in ``counter``, a file, since a failed agent process is replaced) does
    ``modes[k]``: ``raise``, ``exit`` (``os._exit(3)``), ``segfault``, ``hang`` (sleeps forever),
    ``oom`` (allocates 4 GiB), ``kill-env`` (kills its parent, the env's process), anything else acts
    normally."""

    name = "misbehaving"

    def __init__(self, counter: str, modes: str):
        self.counter, self.modes = Path(counter), modes.split(",")
        self.mode = "ok"

    def reset(self, instruction, obs, info):
        with open(self.counter, "a") as f:
            f.write("x")
        k = len(self.counter.read_text()) - 1
        self.mode = self.modes[k] if k < len(self.modes) else "ok"

    def act(self, obs, info):
        if self.mode == "raise":
            raise RuntimeError("boom in act")
        if self.mode == "exit":
            import os

            os._exit(3)
        if self.mode == "segfault":
            import ctypes

            ctypes.string_at(0)
        if self.mode == "hang":
            while True:
                time.sleep(1)
        if self.mode == "kill-env":  # not a sandbox: an agent can still signal the env's process
            import os
            import signal

            os.kill(os.getppid(), signal.SIGKILL)
            time.sleep(60)
        if self.mode == "oom":
            self.hog = np.ones(2**32, dtype=np.uint8)
        return ACTION


class SimulatorProbe(Agent):
    """Non-privileged: imports the harness and the env packages and looks for any live env, writing
    what it found to ``report`` (a JSON file), then acts like a constant agent."""

    name = "simulator-probe"

    def __init__(self, report: str):
        self.report = Path(report)

    def act(self, obs, info):
        import gymnasium as gym

        import peria_bench.harness as harness
        from peria_data import collect
        from peria_envs.env_cache import EnvCache

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # isinstance on lazy torch attributes warns
            envs = [o for o in gc.get_objects() if isinstance(o, gym.Env)]
            caches = [o for o in gc.get_objects() if isinstance(o, EnvCache) and len(getattr(o, "envs", {}) or {})]
        handles = [n for n in dir(harness) if "ENV" in n.upper() and n not in ("EnvCache",)]
        found = {"envs": len(envs), "caches_with_envs": len(caches), "collect_envs": len(collect._PROCESS_ENVS.envs),
                 "harness_env_names": handles, "info_keys": sorted(info)}
        self.report.write_text(json.dumps(found))
        return ACTION
