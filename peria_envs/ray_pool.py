"""The Ray twin of :mod:`peria_envs.workers`: the same ``init`` / ``work`` functions run by Ray actors.

Each actor is one process (``num_cpus=1``) that builds its state once and keeps its envs between
items, exactly like a local worker; items of one group go preferably to the actor that ran that
group last.  A dead actor (killed, out of memory) or an item past ``timeout`` is handed to
``on_death(item, reason)`` and a fresh actor takes over, or, without ``on_death``, stops the run;
an exception raised by ``work`` goes to ``on_error(item, exc)`` or, without it, is raised again.
Connecting to (or starting) a cluster is the caller's business (``ray.init``).  Ray is an optional
dependency (``pip install 'peria-bench[ray]'``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from peria_envs.workers import Scheduler, WorkerStartError


class RayWorker:
    """Actor body: the state ``init(*init_args)`` builds, and ``work`` run on it."""

    def __init__(self, init: Callable, init_args: tuple, work: Callable):
        try:
            import torch

            torch.set_num_threads(1)
        except ImportError:
            pass
        self.work = work
        self.state, self._info = init(*init_args)

    def info(self) -> Any:
        return self._info

    def run(self, item: Any) -> Any:
        return self.work(self.state, item, lambda _x: None)


class RayPool:
    """``workers`` Ray actors running ``work`` on items; see the module docstring."""

    def __init__(self, init: Callable, init_args: tuple, work: Callable, workers: int, *,
                 group: Callable | None = None, on_start: Callable | None = None,
                 on_death: Callable | None = None, on_error: Callable | None = None,
                 timeout: float | None = None, actor_options: dict[str, Any] | None = None,
                 max_deaths: int = 3):
        import ray

        opts = {"num_cpus": 1, "max_restarts": 0, **(actor_options or {})}
        self.actor_cls = ray.remote(**opts)(RayWorker)
        self.args = (init, init_args, work)
        self.workers, self.group, self.on_start = workers, group, on_start
        self.on_death, self.on_error, self.timeout, self.max_deaths = on_death, on_error, timeout, max_deaths
        self.deaths = 0

    def _actor(self):
        return self.actor_cls.remote(*self.args)

    def run(self, items: list, on_result: Callable) -> Any:
        """Run every item; ``on_result`` gets each result.  Returns the first actor's ``info``."""
        import ray
        from ray.exceptions import RayActorError

        self.sched, self.on_result = Scheduler(items, self.group), on_result
        self.actors = [self._actor() for _ in range(max(1, min(self.workers, len(items))))]
        self.last: dict[int, str] = {}
        self.inflight: dict[Any, tuple[int, Any, float]] = {}
        try:
            try:
                info = ray.get(self.actors[0].info.remote())
            except RayActorError as exc:
                raise WorkerStartError(str(exc)) from exc
            for i in range(len(self.actors)):
                self._dispatch(i)
            while self.inflight:
                done, _ = ray.wait(list(self.inflight), num_returns=1, timeout=1.0)
                if done:
                    self._collect(done[0])
                elif self.timeout:
                    self._kill_overdue()
        finally:
            for a in self.actors:
                ray.kill(a)
        return info

    def _dispatch(self, i: int) -> None:
        busy = tuple(self.sched.group(it) for _, it, _ in self.inflight.values())
        item = self.sched.next(self.last.get(i), busy)
        if item is None:
            return
        self.last[i] = self.sched.group(item)
        if self.on_start is not None:
            self.on_start(item)
        self.inflight[self.actors[i].run.remote(item)] = (i, item, time.monotonic())

    def _restart(self, i: int, item: Any, reason: str) -> None:
        import ray

        if self.on_death is None:
            raise RuntimeError(f"a Ray worker died: {reason}")
        ray.kill(self.actors[i])
        self.on_death(item, reason)
        self.actors[i] = self._actor()
        self.last.pop(i, None)

    def _kill_overdue(self) -> None:
        for ref, (i, item, t) in list(self.inflight.items()):
            if time.monotonic() - t > self.timeout:
                del self.inflight[ref]
                self._restart(i, item, f"episode timed out after {self.timeout:.0f} s (actor killed)")
                self._dispatch(i)

    def _collect(self, ref) -> None:
        import ray
        from ray.exceptions import GetTimeoutError, RayActorError, RayTaskError

        i, item, _ = self.inflight.pop(ref)
        try:
            result = ray.get(ref, timeout=60)
        except (RayActorError, GetTimeoutError) as exc:
            self.deaths += 1
            if self.deaths > self.max_deaths:
                raise RuntimeError(f"Ray workers keep dying: {exc}") from exc
            self._restart(i, item, f"worker process died ({type(exc).__name__})")
        except RayTaskError as exc:
            if self.on_error is None:
                raise
            self.on_error(item, exc)
        else:
            self.deaths = 0
            self.on_result(result)
        self._dispatch(i)


__all__ = ["RayPool", "RayWorker"]
