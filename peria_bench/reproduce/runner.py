"""Run the selected stages in order: skip what is done, refuse what was made with other settings,
run the rest as subprocesses of the existing CLIs, and record wall and CPU seconds in a ledger.

The ledger (``ROOT/ledger.json``) keeps, per stage, the command that made its output and every
run's wall and CPU seconds (``resource.getrusage(RUSAGE_CHILDREN)`` deltas: the stage's processes
and every worker they waited for).  A stage whose output exists but whose recorded command differs
from the pipeline's (speed options aside: ``--threads --workers --device``) is refused, like an
output whose own settings file differs.
"""

from __future__ import annotations

import json
import os
import resource
import shlex
import shutil
import subprocess
import sys
import time
from fnmatch import fnmatch
from pathlib import Path
from typing import Any

from peria_agents.training import processor
from peria_bench.reproduce.pipeline import Options
from peria_bench.reproduce.stages import Stage, Status, settings_argv

LEDGER = "ledger.json"
SCHEMA = "peria-bench-reproduce/1"


class Refused(Exception):
    """A one-line reason to stop before (or instead of) running a stage."""


# ---------------------------------------------------------------------- selection
def _matches(stage: Stage, token: str) -> bool:
    return stage.group == token or fnmatch(stage.name, token) or fnmatch(stage.short, token)


def select(stages: list[Stage], only: str | None = None, start: str | None = None) -> list[Stage]:
    """``--only A,B`` (names, short names, globs or groups) or ``--from A`` (that stage and every later one)."""
    if only and start:
        raise Refused("--only and --from exclude each other")
    names = ", ".join(s.name for s in stages)
    if only:
        tokens = [t.strip() for t in only.split(",") if t.strip()]
        for t in tokens:
            if not any(_matches(s, t) for s in stages):
                raise Refused(f"--only: no stage matches {t!r}; stages: {names}")
        return [s for s in stages if any(_matches(s, t) for t in tokens)]
    if start:
        for i, s in enumerate(stages):
            if _matches(s, start):
                return stages[i:]
        raise Refused(f"--from: no stage matches {start!r}; stages: {names}")
    return list(stages)


# ---------------------------------------------------------------------- ledger
def load_ledger(root: Path, quick: bool) -> dict[str, Any]:
    path = root / LEDGER
    if not path.is_file():
        return {"schema": SCHEMA, "quick": quick, "stages": {}}
    try:
        ledger = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise Refused(f"{path} cannot be read ({type(exc).__name__}); restore it or use another --out") from None
    if ledger.get("quick") != quick:
        made = "--quick" if ledger.get("quick") else "full"
        raise Refused(f"{root} holds a {made} run; use another --out for a {'--quick' if quick else 'full'} one")
    return ledger


def save_ledger(root: Path, ledger: dict[str, Any]) -> None:
    root.mkdir(parents=True, exist_ok=True)
    tmp = root / (LEDGER + ".tmp")
    tmp.write_text(json.dumps(ledger, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, root / LEDGER)


def status_of(stage: Stage, ledger: dict[str, Any]) -> Status:
    """The output's own check, then the ledger's: a finished output made by another command is refused."""
    st = stage.status()
    rec = ledger["stages"].get(stage.name)
    if st.state != "todo" and rec and rec.get("done") and settings_argv(shlex.split(rec["command"])) != stage.settings_argv():
        return Status("mismatch", f"{stage.out} was made by `{rec.get('command')}`; this pipeline runs `{stage.command()}`")
    return st


# ---------------------------------------------------------------------- running
def _executable(argv: tuple[str, ...]) -> list[str]:
    """``peria-bench ...`` as the console script beside this interpreter (else ``python -m peria_bench.cli``)."""
    script = Path(sys.executable).parent / argv[0]
    if script.is_file():
        return [str(script), *argv[1:]]
    found = shutil.which(argv[0])
    return [found, *argv[1:]] if found else [sys.executable, "-m", "peria_bench.cli", *argv[1:]]


def environment(root: Path) -> dict[str, str]:
    """The stages' environment: the pipeline's checkpoints first in the resolver's search path."""
    env = dict(os.environ)
    env["PERIA_CHECKPOINTS"] = os.pathsep.join(p for p in (str(root / "checkpoints"), env.get("PERIA_CHECKPOINTS")) if p)
    return env


def run_one(stage: Stage, env: dict[str, str]) -> dict[str, Any]:
    """Run a stage's command; its return code, wall and CPU seconds (children's user + system)."""
    before, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    try:
        rc = subprocess.run(_executable(stage.argv), env=env).returncode
    except KeyboardInterrupt:
        rc = 130
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"started_utc": started, "returncode": rc, "wall_seconds": round(time.perf_counter() - t0, 1),
            "cpu_seconds": round(cpu, 1), "command": stage.command(), "cores": os.cpu_count(),
            "processor": processor()}


def _recorded_cpu(ledger: dict[str, Any], name: str) -> float:
    return sum(r.get("cpu_seconds", 0.0) for r in ledger["stages"].get(name, {}).get("runs", []))


def print_table(rows: list[dict[str, Any]], ledger: dict[str, Any], title: str) -> None:
    """Per stage: what happened now, its wall and CPU seconds now, and the CPU-hours the ledger holds."""
    head = ("stage", "now", "wall s", "CPU s", "CPU-h", "CPU-h recorded")
    body = [(r["name"], r["action"], f"{r['wall']:.0f}" if r["wall"] else "-", f"{r['cpu']:.0f}" if r["cpu"] else "-",
             f"{r['cpu'] / 3600:.3f}" if r["cpu"] else "-", f"{_recorded_cpu(ledger, r['name']) / 3600:.3f}") for r in rows]
    wall, cpu = sum(r["wall"] for r in rows), sum(r["cpu"] for r in rows)
    rec = sum(_recorded_cpu(ledger, r["name"]) for r in rows)
    total = ("total", "", f"{wall:.0f}", f"{cpu:.0f}", f"{cpu / 3600:.3f}", f"{rec / 3600:.3f}")
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:
        widths = [max(len(str(x[i])) for x in (head, *body, total)) for i in range(len(head))]
        print(title)
        for line in (head, *body, total):
            print("  ".join(str(c).ljust(w) if i < 2 else str(c).rjust(w) for i, (c, w) in enumerate(zip(line, widths))))
        return
    table = Table(title=title)
    for i, col in enumerate(head):
        table.add_column(col, justify="left" if i < 2 else "right")
    for line in body:
        table.add_row(*line)
    table.add_row(*total, style="bold")
    Console(width=None if sys.stdout.isatty() else 140).print(table)


def dry_run(opt: Options, stages: list[Stage], ledger: dict[str, Any]) -> int:
    """Print every selected stage's command (and its status now); run nothing."""
    print(f"# every stage runs with PERIA_CHECKPOINTS={opt.root / 'checkpoints'}")
    for i, s in enumerate(stages, 1):
        st = status_of(s, ledger)
        print(f"# [{i}/{len(stages)}] {s.name} ({s.group}): {st.state}: {st.why}")
        print(s.command())
    return 0


def preflight(stages: list[Stage], everything: list[Stage], ledger: dict[str, Any]) -> dict[str, Status]:
    """Statuses of the selected stages; a refusal if any output is another run's, or if a stage needs
    an unselected stage that is not done."""
    statuses = {s.name: status_of(s, ledger) for s in stages}
    refused = [f"{n}: {st.why}" for n, st in statuses.items() if st.state == "mismatch"]
    if refused:
        raise Refused("refused (nothing was run, nothing deleted): " + "; ".join(refused) + "; use another --out")
    by_name, selected = {s.name: s for s in everything}, set(statuses)
    for s in stages:
        for need in s.needs:
            if need not in selected:
                st = status_of(by_name[need], ledger)
                if st.state != "done":
                    raise Refused(f"{s.name} needs {need}, which is not done ({st.state}: {st.why}); run it first")
    return statuses


def execute(opt: Options, stages: list[Stage], everything: list[Stage], ledger: dict[str, Any]) -> int:
    """Run what is not done, in order; stop at the first failure.  The table is printed in any case."""
    statuses = preflight(stages, everything, ledger)
    env, rows, code = environment(opt.root), [], 0
    for i, s in enumerate(stages, 1):
        st = status_of(s, ledger) if i > 1 else statuses[s.name]
        if st.state == "done":
            print(f"[{i}/{len(stages)}] {s.name}: done ({st.why}), skipped", flush=True)
            rows.append({"name": s.name, "action": "skipped (done)", "wall": 0.0, "cpu": 0.0})
            continue
        if st.state == "mismatch":
            print(f"error: {s.name}: {st.why}; use another --out", file=sys.stderr)
            rows.append({"name": s.name, "action": "refused", "wall": 0.0, "cpu": 0.0})
            code = 1
            break
        print(f"[{i}/{len(stages)}] {s.name}: {st.state} ({st.why})\n$ {s.command()}", flush=True)
        run = run_one(s, env)
        rec = ledger["stages"].setdefault(s.name, {"runs": []})
        rec["runs"].append(run)
        after = s.status() if run["returncode"] == 0 else Status("todo", "")
        rec.update(command=s.command(), done=after.state == "done")
        save_ledger(opt.root, ledger)
        action = "ran" if after.state == "done" else "failed"
        rows.append({"name": s.name, "action": action, "wall": run["wall_seconds"], "cpu": run["cpu_seconds"]})
        if run["returncode"]:
            print(f"error: {s.name} exited with status {run['returncode']}: `{s.command()}`", file=sys.stderr)
            code = run["returncode"]
            break
        if after.state != "done":
            print(f"error: {s.name} finished but its output does not check out ({after.state}: {after.why})", file=sys.stderr)
            code = 1
            break
    mode = "--quick" if opt.quick else "full"
    print_table(rows, ledger, f"peria-bench reproduce ({mode}) -> {opt.root}: CPU seconds of each stage's processes")
    print(f"ledger: {opt.root / LEDGER}")
    return code
