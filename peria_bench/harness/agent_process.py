"""Agents out of the env's process: the message protocol and its two ends.

A worker (``--workers K``, local processes or Ray actors) runs the env, the ground truth (shadow
env, oracle planners) and the scoring in its own process, and the agent in a child process of its
own, built there from the pickled agent (an ``AgentRef`` or an :class:`~peria_agents.Agent`).  The
agent's code never holds a handle on the simulator: what it gets is what the messages carry.

The protocol, over a ``multiprocessing`` Pipe (each message a pickled tuple; observations are
numpy arrays, plans :class:`~peria_agents.Plan` dataclasses):

=========================================  ==================================================
env process -> agent process               agent process -> env process
=========================================  ==================================================
(on start)                                 ``("ready", {"name", "spec", "exposes_plans"})``
                                           or ``("fatal", traceback)`` if the build failed
``("reset", instruction, obs, info)``      ``("ok", None)``
``("plan", obs, info)``                    ``("ok", Plan | None)``
``("act", obs, info)``                     ``("ok", action)`` (a ``Box(6)`` array)
``("close",)``                             ``("ok", None)``, then the process exits
(any request)                              ``("error", "Type: message", traceback)``: the agent raised
=========================================  ==================================================

``obs`` and ``info`` are already filtered by the env process (``visible_obs`` / ``visible_info``:
the declared keys and the allow-list; everything for ``privileged=True``).

Failures cost one episode, never the run: an exception in the agent is re-raised in the env
process as :class:`AgentError` (the agent process lives on); an agent process that dies
(segfault, ``os._exit``, killed for memory) or does not answer within ``timeout`` seconds (it is
killed) raises :class:`AgentFailure` with the reason, and the next episode starts a fresh agent
process.  ``memory_mb`` caps how far the agent process's address space may grow once the agent is
built (``RLIMIT_AS``, Linux), so that an agent that allocates past it fails with ``MemoryError``
instead of the machine swapping.
"""

from __future__ import annotations

import signal
import time
import traceback
from typing import Any

from peria_agents.base import Agent, AgentSpec, exposes_plans

#: seconds to wait for an agent process to build its agent (loading weights may be slow)
START_TIMEOUT = 600.0


class AgentError(RuntimeError):
    """The agent raised; the message is its exception (``Type: message``) and traceback."""


class AgentFailure(RuntimeError):
    """The agent process died or did not answer in time (it was killed)."""


class AgentStartError(RuntimeError):
    """The agent could not be built in its process; the message is the last line of its traceback."""

    def __init__(self, tb: str):
        import os

        lines = [line for line in tb.strip().splitlines() if line.strip()]
        if os.environ.get("PERIA_BENCH_DEBUG"):
            super().__init__("the agent process's traceback:\n" + tb.strip())
        else:
            super().__init__(lines[-1] if lines else "the agent process failed to start")
        self.traceback = tb


def _die_with_parent() -> None:
    """Linux: the kernel kills this process when the env process dies (e.g. killed for a timeout)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except Exception:
        pass


def _address_space() -> int:
    """This process's virtual memory size in bytes (Linux ``/proc/self/statm``)."""
    import os

    with open("/proc/self/statm") as f:
        return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")


def _limit_memory(memory_mb: float | None) -> None:
    """Let the address space grow by at most ``memory_mb`` MiB from now on (``RLIMIT_AS``)."""
    if memory_mb:
        import resource

        limit = _address_space() + int(memory_mb * 2**20)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def agent_main(conn, agent_blob: bytes, memory_mb: float | None = None) -> None:
    """Body of the agent process: build the agent, then answer requests until ``close`` or EOF."""
    _die_with_parent()
    try:
        try:
            import torch

            torch.set_num_threads(1)  # one core per worker, as the env process
        except ImportError:
            pass
        from peria_bench.harness.runner import build_agent

        agent = build_agent(agent_blob)
        _limit_memory(memory_mb)  # after the build: libraries reserve address space they never touch
        ready = {"name": agent.name, "spec": agent.spec, "exposes_plans": exposes_plans(agent)}
    except BaseException:
        conn.send(("fatal", traceback.format_exc()))
        return
    conn.send(("ready", ready))
    handlers = {"reset": agent.reset, "plan": agent.plan, "act": agent.act, "close": agent.close}
    try:
        while True:
            kind, *args = conn.recv()
            try:
                value = handlers[kind](*args)
            except Exception as exc:
                conn.send(("error", f"{type(exc).__name__}: {exc}", traceback.format_exc(limit=6)))
                continue
            conn.send(("ok", value))
            if kind == "close":
                break
    except (EOFError, KeyboardInterrupt, BrokenPipeError):
        pass


def _exit_reason(exitcode: int | None) -> str:
    if exitcode is None:
        return "exit code unknown"
    if exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit code {exitcode}"


class AgentProcess(Agent):
    """The env process's end: an :class:`Agent` whose every call is a message to the agent process.

    ``name``, ``spec`` and whether the agent exposes plans are what the agent process reported
    once it had built the agent.  ``timeout``: seconds each call may take (``None``: no limit).
    """

    def __init__(self, agent_blob: bytes, timeout: float | None = 300.0, memory_mb: float | None = None):
        import multiprocessing as mp

        self._ctx = mp.get_context("spawn")
        self._blob, self.timeout, self.memory_mb = agent_blob, timeout, memory_mb
        self._proc = self._conn = None
        self.restarts = 0
        self._start()

    # -------------------------------------------------------------- process management
    def _start(self) -> None:
        self._conn, child = self._ctx.Pipe()
        self._proc = self._ctx.Process(target=agent_main, args=(child, self._blob, self.memory_mb), daemon=True,
                                       name="peria-agent")
        self._proc.start()
        child.close()
        if not self._conn.poll(START_TIMEOUT):
            self._kill()
            raise AgentStartError(f"the agent process did not report ready within {START_TIMEOUT:.0f} s")
        try:
            kind, payload = self._conn.recv()
        except (EOFError, OSError):
            self._proc.join(5)
            code = self._proc.exitcode
            self._kill()
            raise AgentStartError(f"the agent process died while building the agent ({_exit_reason(code)})") from None
        if kind == "fatal":
            self._kill()
            raise AgentStartError(payload)
        self.name, self.spec = str(payload["name"]), payload["spec"]
        if not isinstance(self.spec, AgentSpec):
            self._kill()
            raise AgentStartError(f"TypeError: the agent's spec is a {type(self.spec).__name__}, not an AgentSpec")
        self.plans_exposed = bool(payload["exposes_plans"])

    def _kill(self) -> None:
        if self._proc is not None:
            if self._proc.is_alive():
                self._proc.kill()
            self._proc.join(5)
        if self._conn is not None:
            self._conn.close()
        self._proc = self._conn = None

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    def alive(self) -> bool:
        return self._proc is not None and self._proc.is_alive()

    def _call(self, kind: str, *args: Any) -> Any:
        if not self.alive():
            raise AgentFailure(f"the agent process is not running (it failed earlier in this episode); {kind} not sent")
        t0 = time.monotonic()
        try:
            self._conn.send((kind, *args))
            if self.timeout is not None and not self._conn.poll(self.timeout):
                self._kill()
                raise AgentFailure(f"agent timed out: no answer to {kind} within {self.timeout:g} s "
                                   "(agent process killed)")
            reply = self._conn.recv()
        except (EOFError, OSError, BrokenPipeError):
            self._proc.join(5)
            code = self._proc.exitcode
            self._kill()
            raise AgentFailure(f"agent process died during {kind} ({_exit_reason(code)}) after "
                               f"{time.monotonic() - t0:.1f} s") from None
        if reply[0] == "error":
            raise AgentError(f"{reply[1]}\n(in the agent process)\n{reply[2]}")
        return reply[1]

    # -------------------------------------------------------------- the Agent interface
    def reset(self, instruction, obs, info) -> None:
        if not self.alive():  # the previous episode's agent died or hung: a fresh one for this episode
            self._kill()
            self.restarts += 1
            self._start()
        self._call("reset", instruction, obs, info)

    def plan(self, obs, info):
        return self._call("plan", obs, info)

    def act(self, obs, info):
        return self._call("act", obs, info)

    def close(self) -> None:
        if self.alive():
            try:
                self._conn.send(("close",))
                if self._conn.poll(10):
                    self._conn.recv()
            except (EOFError, OSError):
                pass
            self._proc.join(5)
        self._kill()


__all__ = ["START_TIMEOUT", "AgentError", "AgentFailure", "AgentProcess", "AgentStartError", "agent_main"]
