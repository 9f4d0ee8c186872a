"""One stage of the pipeline: the command a user would type, where it writes, and how to tell that it
is already done, by reading the output's *own* settings file and comparing it with the stage's.

Every check answers with a :class:`Status`: ``todo`` (nothing there), ``partial`` (an interrupted
run of the same settings: rerunning the command resumes it), ``done`` (skip it) or ``mismatch``
(the output was made with other settings: refused, never overwritten or deleted).  The checks are
the same rules the commands themselves apply (``peria-bench collect`` refuses a folder of another
collection, a trainer refuses a run of other settings, ``peria-bench run`` refuses a log of another
run); checking first lets the pipeline refuse before it starts anything.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple, Protocol

State = Literal["todo", "partial", "done", "mismatch"]
#: the pipeline's order: data -> shared parts -> every method -> every evaluation -> boards
GROUPS = ("data", "shared", "train", "eval", "board")
#: options that change how fast a stage runs, never what it makes (left out when comparing commands)
RUNTIME_OPTIONS = ("--threads", "--workers", "--device")


class Status(NamedTuple):
    state: State
    why: str


class Check(Protocol):
    def status(self, out: Path) -> Status: ...


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None


def _get(obj: Any, dotted: str) -> Any:
    for key in dotted.split("."):
        if not isinstance(obj, dict) or key not in obj:
            return None
        obj = obj[key]
    return obj


def _nonempty(folder: Path) -> bool:
    return folder.is_dir() and any(folder.iterdir())


@dataclass(frozen=True)
class CollectCheck:
    """``peria-bench collect``: ``collection.json`` must equal this collection's settings, and every
    shard of every task must be committed (``peria_data.collect.unit_done``)."""

    env_ids: tuple[str, ...]
    episodes: int
    seed: int
    level: str
    obs_mode: str
    image_size: tuple[int, int] = (128, 96)

    def status(self, out: Path) -> Status:
        from peria_data import format as fmt
        from peria_data.collect import CollectConfig, plan_units, unit_done

        cfg = CollectConfig(out=str(out), env_ids=self.env_ids, episodes=self.episodes, seed=self.seed, level=self.level,
                            image_size=self.image_size, obs_mode=self.obs_mode)
        have = _read_json(out / fmt.CONFIG_FILE)
        if have is None:
            return Status("mismatch", f"{out} exists without a readable {fmt.CONFIG_FILE}") if _nonempty(out) \
                else Status("todo", "no collection yet")
        want = {"format": fmt.FORMAT, "format_version": fmt.FORMAT_VERSION, **cfg.content_config()}
        if have != want:
            diff = sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
            return Status("mismatch", f"{out}/{fmt.CONFIG_FILE} holds other settings ({', '.join(diff)} differ)")
        units = plan_units(cfg)
        left = sum(not unit_done(cfg, u) for u in units)
        if left:
            return Status("partial", f"{left} of {len(units)} shards to collect")
        return Status("done", f"{len(units)} shards of {len(self.env_ids)} tasks")


@dataclass(frozen=True)
class TrainCheck:
    """A trainer's checkpoint: ``config`` (relative to the output) must hold ``expect`` (dotted keys,
    e.g. ``extras.training.steps``), and the saved state (``state``) the same seed, batch and data.

    A config.json with fewer steps than expected is an interrupted run (the trainer resumes it)."""

    expect: dict[str, Any]
    steps_keys: tuple[str, ...] = ("extras.training.steps",)
    config: str = "config.json"
    state: str = "train_state/state.json"
    state_expect: dict[str, Any] = field(default_factory=dict)

    def status(self, out: Path) -> Status:
        state = _read_json(out / self.state)
        if state is not None:
            settings = state.get("settings") or {}
            clash = [k for k, v in self.state_expect.items() if k in settings and settings[k] != v]
            if clash:
                return Status("mismatch", f"{out / self.state} holds a run with other settings ({', '.join(clash)} differ)")
        cfg = _read_json(out / self.config)
        if cfg is None:
            if _nonempty((out / self.config).parent):
                return Status("partial", "interrupted before its first save: the trainer resumes or refuses it")
            return Status("todo", "no checkpoint yet")
        short = []
        for key, want in self.expect.items():
            have = _get(cfg, key)
            if have == want:
                continue
            if key in self.steps_keys and isinstance(have, int) and isinstance(want, int) and have < want:
                short.append(f"{key} {have} of {want}")
                continue
            return Status("mismatch", f"{out / self.config} has {key} = {have!r}, this pipeline wants {want!r}")
        if short:
            return Status("partial", "interrupted: " + ", ".join(short) + " (the trainer resumes)")
        steps = [f"{k.rsplit('.', 2)[-2]} {self.expect[k]} steps" for k in self.steps_keys]
        return Status("done", ", ".join(steps) or f"{self.config} as wanted")


@dataclass(frozen=True)
class RunCheck:
    """``peria-bench run``: ``results.json``'s ``config`` must hold ``expect`` (agent, checkpoint, tasks,
    episodes, seeds, level, planner); ``run.json`` of other settings, or of a checkpoint that has
    changed since its episodes ran, is refused (as ``peria-bench run`` itself refuses it)."""

    expect: dict[str, Any]
    #: the keys that make a different run (the others, episodes and seeds, may grow: the harness resumes)
    same_run: tuple[str, ...] = ("agent", "agent_kwargs", "checkpoint", "level", "planner")

    def status(self, out: Path) -> Status:
        logged = _read_json(out / "run.json")
        if logged is None:
            if (out / "episodes.jsonl").exists():
                return Status("mismatch", f"{out} holds episodes.jsonl without a readable run.json")
            return Status("todo", "no episodes yet")
        clash = [k for k in self.same_run if logged.get(k) != self.expect.get(k)]
        if clash:
            return Status("mismatch", f"{out}/run.json is another run ({', '.join(clash)} differ)")
        ckpt = self.expect.get("checkpoint")
        if ckpt and logged.get("checkpoint_sha256") and Path(ckpt).exists():
            from peria_bench.agents import checkpoint_hash

            if checkpoint_hash(ckpt) != logged["checkpoint_sha256"]:
                return Status("mismatch", f"{ckpt} changed since the episodes in {out} ran")
        config = (_read_json(out / "results.json") or {}).get("config") or {}
        short = [k for k, v in self.expect.items() if config.get(k) != v]
        if short:
            from peria_bench.provenance import env_code_hash

            if logged.get("env_code_sha256") and logged["env_code_sha256"] != env_code_hash():
                return Status("mismatch", f"the env code changed since the episodes in {out} ran (the harness "
                                          "would not mix them with new ones)")
            return Status("partial", f"{', '.join(short)} not yet as wanted (the harness resumes)")
        n = len(self.expect["env_ids"]) * self.expect["episodes"] * len(self.expect["seeds"])
        return Status("done", f"{n} episodes")


@dataclass(frozen=True)
class BoardCheck:
    """``peria-bench leaderboard``: ``README.md`` states the command that made it; done when it is
    this command and no input ``results.json`` is newer (boards are regenerated from kept inputs)."""

    command: str
    inputs: tuple[str, ...]

    def status(self, out: Path) -> Status:
        readme = out / "README.md"
        if not readme.is_file():
            return Status("todo", "no board yet")
        head = readme.read_text().split("\n\n", 2)[1:2]
        if head != [f"Generated by `{self.command}`; do not edit by hand."]:
            return Status("mismatch", f"{readme} was made by another command")
        made = readme.stat().st_mtime
        newer = [p for p in self.inputs if Path(p).exists() and Path(p).stat().st_mtime > made]
        if newer:
            return Status("partial", f"{len(newer)} input(s) newer than the board")
        return Status("done", f"{len(self.inputs)} runs")


@dataclass(frozen=True)
class Stage:
    """A step of the pipeline: ``argv`` is what a user would type; it writes ``out``; it needs the
    stages named in ``needs`` done first; ``check`` reads ``out``'s own settings file."""

    name: str
    group: str
    argv: tuple[str, ...]
    out: Path
    check: Check
    needs: tuple[str, ...] = ()

    @property
    def short(self) -> str:
        return self.name.split("/", 1)[-1]

    @property
    def domain(self) -> str:
        return self.name.split("/", 1)[0]

    def status(self) -> Status:
        return self.check.status(self.out)

    def done(self) -> bool:
        return self.status().state == "done"

    def command(self) -> str:
        import shlex

        return shlex.join(self.argv)

    def settings_argv(self) -> list[str]:
        return settings_argv(self.argv)


def settings_argv(argv: tuple[str, ...] | list[str]) -> list[str]:
    """A command without the options that change only the speed, its options sorted: two commands
    that make the same output compare equal."""
    head: list[str] = []
    groups: list[list[str]] = []
    for a in argv:
        if a.startswith("--"):
            groups.append([a])
        elif groups:
            groups[-1].append(a)
        else:
            head.append(a)
    return head + [a for g in sorted(groups) if g[0] not in RUNTIME_OPTIONS for a in g]
