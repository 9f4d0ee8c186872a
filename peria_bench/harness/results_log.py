"""The results folder of a run: ``run.json`` (the settings), the append-only ``episodes.jsonl``, and
the checks that let a rerun with the same ``--out`` resume (skip the episodes found there) without
ever mixing episodes of different settings or different env code under one results file."""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from peria_bench.harness.episode import EpisodeResult
from peria_bench.results_schema import RESULTS_SCHEMA


def read_log(path: Path) -> list[EpisodeResult]:
    """Episodes of an append-only log; a line cut short by a kill is skipped."""
    out = []
    if not path.exists():
        return out
    for line in path.read_text().splitlines():
        try:
            out.append(EpisodeResult.from_dict(json.loads(line)))
        except (json.JSONDecodeError, TypeError):
            continue
    return out


def previous_invocations(path: Path) -> list[dict[str, Any]]:
    """The invocations recorded in an earlier ``results.json`` of the folder (older files: one)."""
    try:
        old = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return []
    prov, timing = old.get("provenance") or {}, old.get("timing") or {}
    if "invocations" in prov:
        return list(prov["invocations"])
    return [{"git_revision": prov.get("git_revision"), "git_dirty": prov.get("git_dirty"), "command": prov.get("command"),
             "episodes_run": timing.get("episodes_this_invocation"), "wall_seconds": timing.get("wall_seconds_this_invocation", 0.0),
             "finished_utc": timing.get("finished_utc"), "workers": (old.get("config") or {}).get("workers"),
             "backend": (old.get("config") or {}).get("backend")}]


def compatible(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """The settings in which a logged run (``run.json``) differs from this one.

    The env code's hash counts too (where the log recorded it): episodes of changed envs must not
    be mixed with new ones under one results file.
    """
    keys = ("agent_target", "agent_kwargs", "checkpoint_sha256", "level", "planner", "env_kwargs")
    clash = [k for k in keys if old.get(k) != new.get(k)]
    if "env_code_sha256" in old and old["env_code_sha256"] != new.get("env_code_sha256"):
        clash.append("env_code_sha256 (the env code changed)")
    return clash


def _logged_episodes(log_path: Path) -> int:
    """How many non-empty lines the log holds (what a rerun could lose)."""
    try:
        return sum(1 for line in log_path.read_text().splitlines() if line.strip())
    except OSError:
        return 0


def move_aside(log_path: Path) -> Path:
    """Rename a log to ``episodes.jsonl.bak-<UTC time>`` (never deleted); the new path."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    dest = log_path.with_name(f"{log_path.name}.bak-{stamp}")
    n = 1
    while dest.exists():
        dest = log_path.with_name(f"{log_path.name}.bak-{stamp}-{n}")
        n += 1
    log_path.rename(dest)
    return dest


def open_folder(out: Path, logged: dict[str, Any], wanted: set, resume: bool,
                retry_errors: bool) -> dict[tuple[str, int, int], EpisodeResult]:
    """Prepare ``out`` for a run with settings ``logged``; the finished episodes to keep (by key).

    Logged episodes are never deleted.  Resuming, a log of other settings is refused, and so is a
    log whose settings cannot be established (``run.json`` missing or unreadable): ``ValueError``
    with how to resume or where to write instead.  With ``resume=False`` (``--fresh``) an existing
    log is moved aside to ``episodes.jsonl.bak-<time>``.
    """
    run_json, log_path = out / "run.json", out / "episodes.jsonl"
    done: dict[tuple[str, int, int], EpisodeResult] = {}
    n = _logged_episodes(log_path) if log_path.exists() else 0
    if resume and n:
        try:
            old = json.loads(run_json.read_text())
        except FileNotFoundError:
            raise ValueError(
                f"{out} holds {n} logged episode(s) in episodes.jsonl but no run.json, so their settings cannot be "
                "established; restore run.json to resume, or write elsewhere with another --out, or pass --fresh "
                "(the log is moved aside to episodes.jsonl.bak-<time>, not deleted)") from None
        except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(
                f"{out}/run.json cannot be read ({type(exc).__name__}), so the settings of the {n} logged episode(s) "
                "cannot be established; restore run.json to resume, or write elsewhere with another --out, or pass "
                "--fresh (the log is moved aside to episodes.jsonl.bak-<time>, not deleted)") from None
        clash = compatible(old if isinstance(old, dict) else {}, logged)
        if clash:
            raise ValueError(f"{out} holds episodes of a different run (differs in {', '.join(clash)}); "
                             "use another --out, or --fresh (the log is moved aside to episodes.jsonl.bak-<time>)")
        done = {r.key: r for r in read_log(log_path) if r.key in wanted and not (retry_errors and r.error)}
    elif n:
        move_aside(log_path)
    out.mkdir(parents=True, exist_ok=True)
    run_json.write_text(json.dumps(logged, indent=2, sort_keys=True, default=list) + "\n")
    return done


class EpisodeLog:
    """``episodes.jsonl`` opened for appending (or nothing, for a run without ``--out``)."""

    def __init__(self, path: Path | None):
        self.fh = None
        if path is not None:
            self.fh = open(path, "a")
            if self.fh.tell() and not path.read_bytes().endswith(b"\n"):
                self.fh.write("\n")  # a line cut short by a kill stays unparsable and is skipped

    def write(self, r: EpisodeResult) -> None:
        if self.fh is not None:
            self.fh.write(json.dumps(asdict(r)) + "\n")
            self.fh.flush()

    def close(self) -> None:
        if self.fh is not None:
            self.fh.close()


__all__ = ["RESULTS_SCHEMA", "EpisodeLog", "compatible", "move_aside", "open_folder", "previous_invocations", "read_log"]
