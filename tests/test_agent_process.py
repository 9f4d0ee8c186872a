"""Agents run out of the env's process (``peria_bench.harness.agent_process``): an agent that raises,
exits, segfaults, hangs or allocates past its cap fails only its episode, with the reason; an agent
has no handle on the simulator; results through the protocol equal those in-process."""

from __future__ import annotations

import json
import os
import pickle
import sys
from pathlib import Path

import numpy as np
import pytest

from peria_agents import AgentSpec
from peria_bench import agents, harness
from peria_bench.harness.agent_process import AgentError, AgentFailure, AgentProcess, AgentStartError

TESTS = Path(__file__).resolve().parent
BOWLS = "PERIA/PutBlockInMatchingBowl-v0"
COMPARED = ("seed", "success", "progress", "steps", "horizon", "instruction", "subinstructions", "error", "plan_steps")


@pytest.fixture(autouse=True)
def _tests_importable(monkeypatch):
    """Spawned worker and agent processes import the test agents through PYTHONPATH."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    if str(TESTS) not in sys.path:
        monkeypatch.syspath_prepend(str(TESTS))


def _obs():
    return {"top_rgb": np.zeros((96, 128, 3), np.uint8), "top_depth": np.zeros((96, 128, 1), np.float32)}


def test_the_protocol_without_an_env(tmp_path):
    """reset / plan / act / close as messages; the agent's own failures come back as exceptions."""
    ref = agents.AgentRef("isolation_agents:MisbehavingAgent",
                          kwargs={"counter": str(tmp_path / "n"), "modes": "ok,raise,exit,hang"})
    proxy = AgentProcess(pickle.dumps(ref), timeout=5)
    try:
        assert proxy.name == "misbehaving" and isinstance(proxy.spec, AgentSpec) and proxy.plans_exposed is False
        pid = proxy.pid
        proxy.reset("do it", _obs(), {"instruction": "do it"})
        assert proxy.plan(_obs(), {}) is None
        assert proxy.act(_obs(), {}).shape == (6,)
        proxy.reset("do it", _obs(), {})
        with pytest.raises(AgentError, match="RuntimeError: boom in act"):
            proxy.act(_obs(), {})
        assert proxy.pid == pid  # an exception does not cost the agent process
        proxy.reset("do it", _obs(), {})
        with pytest.raises(AgentFailure, match=r"agent process died during act \(exit code 3\)"):
            proxy.act(_obs(), {})
        proxy.reset("do it", _obs(), {})  # a fresh agent process
        assert proxy.pid != pid and proxy.restarts == 1
        with pytest.raises(AgentFailure, match="agent timed out: no answer to act within 5 s"):
            proxy.act(_obs(), {})
        assert not proxy.alive()
    finally:
        proxy.close()
    with pytest.raises(AgentStartError, match="ValueError: unknown agent"):
        AgentProcess(pickle.dumps(agents.AgentRef("nobody")))


def test_a_misbehaving_agent_fails_only_its_episode_and_the_run_goes_on(tmp_path):
    counter = tmp_path / "episodes"
    modes = ["ok", "raise", "exit", "segfault", "hang", "oom", "kill-env", "ok"]
    ref = agents.AgentRef("isolation_agents:MisbehavingAgent", kwargs={"counter": str(counter), "modes": ",".join(modes)})
    summary, results = harness.evaluate(ref, [BOWLS], len(modes), 0, tmp_path / "run", progress=False, workers=1,
                                        env_kwargs={"level": "L1"}, agent_timeout=5, agent_memory_mb=1024)
    errors = [r.error for r in results]
    assert errors[0] is None and errors[-1] is None and results[-1].steps > 0, errors
    assert "RuntimeError: boom in act" in errors[1] and "(in the agent process)" in errors[1]
    assert "agent process died during act (exit code 3)" in errors[2]
    assert "agent process died during act (killed by SIGSEGV)" in errors[3]
    assert "agent timed out: no answer to act within 5 s (agent process killed)" in errors[4]
    assert "MemoryError" in errors[5]
    assert len({r.worker for r in results[:6]}) == 1  # the env's process survived every one of them
    # an agent that kills the env's process (it is not a sandbox) costs its episode too; a fresh worker goes on
    assert "worker process died (exit code -9)" in errors[6] and results[7].worker not in (None, results[0].worker)
    assert summary[BOWLS]["errors"] == 6 and summary[BOWLS]["episodes"] == len(modes)
    assert len(counter.read_text()) == len(modes)


def test_an_agent_has_no_handle_on_the_simulator(tmp_path):
    """Through the protocol a probe that imports the harness and the env packages finds no env at all;
    in-process (``workers=0``, documented as no isolation) the same probe finds the episode's env."""
    isolated, inproc = tmp_path / "isolated.json", tmp_path / "inprocess.json"
    for report, workers in ((isolated, 1), (inproc, 0)):
        ref = agents.AgentRef("isolation_agents:SimulatorProbe", kwargs={"report": str(report)})
        agent = ref if workers else ref.build()
        _, results = harness.evaluate(agent, [BOWLS], 1, 0, progress=False, workers=workers, env_kwargs={"level": "L1"})
        assert results[0].error is None, results[0].error
    seen = json.loads(isolated.read_text())
    assert seen["envs"] == 0 and seen["caches_with_envs"] == 0 and seen["collect_envs"] == 0, seen
    assert seen["harness_env_names"] == []  # no module-level env handle in peria_bench.harness
    assert "annotations" not in seen["info_keys"] and "success" not in seen["info_keys"]
    assert json.loads(inproc.read_text())["envs"] >= 1  # the probe works: in-process the env is reachable


@pytest.mark.slow
@pytest.mark.parametrize("name", ["oracle", "random"])
def test_results_through_the_protocol_equal_those_in_process(name):
    ref = agents.AgentRef(name)
    _, isolated = harness.evaluate(ref, [BOWLS], 2, 0, progress=False, workers=1, env_kwargs={"level": "L1"})
    _, inproc = harness.evaluate(ref.build(), [BOWLS], 2, 0, progress=False, workers=0, env_kwargs={"level": "L1"})
    assert [{k: getattr(r, k) for k in COMPARED} for r in isolated] == [{k: getattr(r, k) for k in COMPARED} for r in inproc]
    assert all(r.error is None for r in isolated)
    assert all(r.success for r in isolated) if name == "oracle" else not any(r.success for r in isolated)


@pytest.mark.parametrize("option", ["--agent-timeout", "--agent-memory-mb"])
def test_agent_limits_are_checked_before_anything_runs(tmp_path, option):
    from peria_bench import cli

    with pytest.raises(SystemExit, match=f"error: {option} must be > 0, got 0.0"):
        cli.main(["run", "--agent", "random", option, "0", "--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()
