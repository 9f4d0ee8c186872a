"""Worker processes that hold envs: the one pool behind ``peria-bench run`` and ``peria-bench collect``.

A worker is a spawned process (never forked: a process may hold a renderer) that builds its state
once, ``state, info = init(*init_args)`` (an agent and its envs, or only an env cache), then runs
the items the parent sends it, ``work(state, item, report) -> result``; ``report(x)`` sends
progress to the parent while an item runs.  Items of one group (an env id) go preferably to the
worker that ran that group last, since creating an env is slow.  ``init`` and ``work`` must be
module-level functions (they are pickled into the worker).

What a dying worker costs is the caller's choice: with ``on_death`` the item it was running is
handed to ``on_death(item, reason)`` and a fresh worker takes over (the harness: one failed
episode, never a dead run); without it the pool raises :class:`WorkerDied` (collection: finished
shards are kept and rerunning the same command resumes).  An exception raised by ``work`` is
raised again in the parent; a worker whose ``init`` fails raises :class:`WorkerStartError`.
"""

from __future__ import annotations

import pickle
import time
import traceback
from collections import OrderedDict, deque
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from typing import Any


class WorkerDied(BrokenProcessPool):
    """A worker process died (killed, out of memory, ``os._exit``) while the pool had no ``on_death``."""


class WorkerStartError(RuntimeError):
    """A worker could not build its state; ``traceback`` is the worker's."""

    def __init__(self, tb: str):
        super().__init__(tb.strip().splitlines()[-1] if tb.strip() else "worker failed to start")
        self.traceback = tb


class RemoteTraceback(Exception):
    """The traceback of an exception raised in a worker (the ``__cause__`` of the one re-raised)."""

    def __str__(self) -> str:
        return "\n" + str(self.args[0])


class Scheduler:
    """Hands out pending items, keeping each worker on the group it already has (env creation is slow)."""

    def __init__(self, items: list, group: Callable[[Any], str] | None = None):
        self.group = group or (lambda item: item.env_id)
        self.queues: OrderedDict[str, deque] = OrderedDict()
        for it in items:
            self.queues.setdefault(self.group(it), deque()).append(it)

    def __len__(self) -> int:
        return sum(len(q) for q in self.queues.values())

    def next(self, prefer: str | None = None, busy: tuple[str, ...] = ()):
        if prefer is not None and self.queues.get(prefer):
            return self.queues[prefer].popleft()
        live = [(g, q) for g, q in self.queues.items() if q]
        if not live:
            return None
        _, q = max(live, key=lambda kv: (kv[0] not in busy, len(kv[1])))
        return q.popleft()


def run_inline(state: Any, work: Callable, items: list, on_result: Callable, *, group: Callable | None = None,
               on_start: Callable | None = None, report: Callable | None = None) -> None:
    """The same items in this process, in the order one worker would run them."""
    sched = Scheduler(items, group)
    last = None
    while (item := sched.next(last)) is not None:
        if on_start is not None:
            on_start(item)
        on_result(work(state, item, report or (lambda _x: None)))
        last = sched.group(item)


def _worker_main(conn, init: Callable, init_args: tuple, work: Callable) -> None:
    """Body of a worker process: build the state once, then run the items the parent sends."""
    try:
        try:
            import torch

            torch.set_num_threads(1)  # one core per worker: workers scale, threads would fight
        except ImportError:
            pass
        state, info = init(*init_args)
    except BaseException:
        conn.send(("fatal", traceback.format_exc()))
        return
    conn.send(("ready", info))
    try:
        while True:
            item = conn.recv()
            if item is None:
                break
            try:
                result = work(state, item, lambda x: conn.send(("progress", x)))
            except Exception as exc:
                tb = traceback.format_exc()
                try:
                    pickle.dumps(exc)
                except Exception:
                    exc = RuntimeError(f"{type(exc).__name__}: {exc}")
                conn.send(("error", exc, tb))
                continue
            conn.send(("result", result))
    except (EOFError, KeyboardInterrupt, BrokenPipeError):
        pass
    finally:
        close = getattr(state, "close", None)
        if callable(close):
            close()


class _Proc:
    def __init__(self, ctx, init: Callable, init_args: tuple, work: Callable, daemon: bool = True):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, init, init_args, work), daemon=daemon)
        self.proc.start()
        child.close()
        self.ready = False
        self.item: Any = None
        self.started = 0.0
        self.last_group: str | None = None


class WorkerPool:
    """``workers`` spawned processes running ``work`` on items; see the module docstring."""

    def __init__(self, init: Callable, init_args: tuple, work: Callable, workers: int, *,
                 group: Callable | None = None, on_start: Callable | None = None,
                 on_progress: Callable | None = None, on_death: Callable | None = None,
                 timeout: float | None = None, max_startup_failures: int = 3, daemon: bool = True):
        import multiprocessing as mp

        self.ctx = mp.get_context("spawn")  # never fork a process that may hold a renderer
        self.init, self.init_args, self.work, self.workers = init, init_args, work, workers
        self.group, self.on_start, self.on_progress, self.on_death = group, on_start, on_progress, on_death
        self.timeout, self.max_startup_failures = timeout, max_startup_failures
        self.daemon = daemon  # False lets a worker start processes of its own (the harness's agent process)
        self.info: Any = None
        self.startup_failures = 0
        self.procs: list[_Proc] = []

    def _spawn(self) -> _Proc:
        return _Proc(self.ctx, self.init, self.init_args, self.work, self.daemon)

    def run(self, items: list, on_result: Callable) -> Any:
        """Run every item; ``on_result`` gets each result in the parent.  Returns a worker's ``info``."""
        from multiprocessing.connection import wait

        self.sched, self.on_result = Scheduler(items, self.group), on_result
        self.procs = [self._spawn() for _ in range(max(1, min(self.workers, len(items))))]
        try:
            while len(self.sched) or any(p.item is not None for p in self.procs):
                self._dispatch()
                waiting = [p for p in self.procs if (p.item is not None or not p.ready)]
                if not waiting:
                    break
                ready = wait([p.conn for p in waiting] + [p.proc.sentinel for p in waiting], timeout=1.0)
                self.procs = [self._poll(p, ready) if p in waiting else p for p in self.procs]
                self.procs = [p for p in self.procs if p is not None]
                if not self.procs and len(self.sched):
                    self.procs = [self._spawn()]
        except BaseException:
            self._join(grace=0)  # a stopped run: its workers are not waited for
            raise
        self._stop()
        self._join()
        return self.info

    def _dispatch(self) -> None:
        for i, p in enumerate(self.procs):
            if not (p.ready and p.item is None):
                continue
            busy = tuple(self.sched.group(q.item) for q in self.procs if q.item is not None)
            item = self.sched.next(p.last_group, busy)
            if item is None:
                continue
            p.item, p.started, p.last_group = item, time.monotonic(), self.sched.group(item)
            if self.on_start is not None:
                self.on_start(item)
            try:
                p.conn.send(item)
            except OSError:  # it died while idle; the item counts as run by a dead worker
                p.proc.join(5)
                self.procs[i] = self._replace(p, f"worker process died (exit code {p.proc.exitcode})")
        self.procs = [p for p in self.procs if p is not None]

    def _poll(self, p: _Proc, ready: list) -> _Proc | None:
        """Read what worker ``p`` sent; the worker that replaces it (or None) if it died or timed out."""
        if p.conn in ready:
            try:
                kind, *payload = p.conn.recv()
            except (EOFError, OSError):
                p.proc.join(5)
                return self._replace(p, f"worker process died (exit code {p.proc.exitcode})")
            self._message(p, kind, payload)
            return p
        if p.proc.sentinel in ready:
            p.proc.join(5)
            return self._replace(p, f"worker process died (exit code {p.proc.exitcode})")
        if self.timeout and p.item is not None and time.monotonic() - p.started > self.timeout:
            return self._replace(p, f"episode timed out after {self.timeout:.0f} s (worker killed)")
        return p

    def _message(self, p: _Proc, kind: str, payload: list) -> None:
        if kind == "fatal":
            raise WorkerStartError(payload[0])
        if kind == "ready":
            p.ready, self.info = True, payload[0]
        elif kind == "progress":
            if self.on_progress is not None:
                self.on_progress(payload[0])
        elif kind == "error":
            exc, tb = payload
            raise exc from RemoteTraceback(tb)
        elif kind == "result":
            p.item = None
            self.startup_failures = 0
            self.on_result(payload[0])

    def _replace(self, p: _Proc, reason: str) -> _Proc | None:
        """Account for the item ``p`` was running and start a fresh worker if work is left."""
        if p.proc.is_alive():
            p.proc.kill()
        p.proc.join(5)
        p.conn.close()
        if self.on_death is None:
            raise WorkerDied(reason)
        if p.item is not None:
            self.on_death(p.item, reason)
        elif not p.ready:
            self.startup_failures += 1
            if self.startup_failures > self.max_startup_failures:
                raise RuntimeError(f"worker processes keep dying at startup ({reason})")
        return self._spawn() if len(self.sched) else None

    def _stop(self) -> None:
        for p in self.procs:
            if p.proc.is_alive():
                try:
                    p.conn.send(None)
                except OSError:
                    pass

    def _join(self, grace: float = 10) -> None:
        for p in self.procs:
            p.proc.join(grace)
            if p.proc.is_alive():
                p.proc.kill()
                p.proc.join(5)


__all__ = ["RemoteTraceback", "Scheduler", "WorkerDied", "WorkerPool", "WorkerStartError", "run_inline"]
