"""What a full ``peria-bench reproduce`` costs, summed from committed provenance, stage by stage.

``python -m peria_bench.reproduce.cost [--domains blocks_bowls,letters,vima]`` prints the table
quoted in ``docs/reproduce.md``.  The sources, per kind of stage:

* training: the budget each committed checkpoint records (``config.json``: ``extras.training``,
  ``extras.perceive``, ``extras.alignment_training``; measured process CPU seconds), scaled to the
  pipeline's steps where the committed run stopped early (PAR's planner, EmbodiedGPT, CoTDiffusion,
  PERIA); the CLIPort actors trained before budgets were recorded: the figures of docs/cliport.md;
* evaluation: the wall seconds of every invocation in the committed ``results.json`` (scaled to
  the pipeline's episodes where they differ); no CPU time is recorded, so CPU is bounded above by
  wall x workers (the machine was shared, so the walls are inflated);
* data: the documented wall time of the committed collection, bounded the same way.

Wall time on an idle 2-core machine is estimated as each stage's CPU over the cores it can use
(its ``--threads`` or ``--workers``, at most 2).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from peria_bench.reproduce.pipeline import DOMAINS, Options, build
from peria_bench.reproduce.stages import RunCheck, Stage, TrainCheck

REPO = Path(__file__).resolve().parents[2]
ROOT = Path("runs/reproduce")
_CLIPORT_DOC = "docs/cliport.md (training table; the checkpoint predates recorded budgets)"
_VIMA_DOC = "docs/cliport.md, VIMA-BENCH: 500-562 CPU-s per variant, 1200 steps (upper figure used)"
#: stages whose committed outputs record no budget: (CPU s or None, wall s, cores it ran on, source)
DOCUMENTED: dict[str, tuple[float | None, float | None, int, str]] = {
    "blocks_bowls/data": (None, 2494.0, 2, "docs/components.md: 2494 s with 2 workers"),
    "letters/data": (None, 534.5, 2, "docs/components.md: 534.5 s with 2 workers"),
    "vima/data": (None, 441.3, 2, "docs/components.md: 441.3 s with 2 workers"),
    "blocks_bowls/cliport-e2e": (632.0, 40.5 * 60, 1, _CLIPORT_DOC),
    "blocks_bowls/cliport-language": (632.0, 40.2 * 60, 1, _CLIPORT_DOC),
    "blocks_bowls/cliport-goal": (664.0, 41.0 * 60, 1, _CLIPORT_DOC),
    "blocks_bowls/cliport-both": (699.0, 41.8 * 60, 1, _CLIPORT_DOC),
    **{f"vima/cliport-{v}": (562.0, None, 1, _VIMA_DOC) for v in ("e2e",)},  # the others record their budget
}
#: training stages whose recipe's committed checkpoint sits elsewhere than the stage's own name
COMMITTED_CHECKPOINTS = {
    "blocks_bowls/editor": "checkpoints/components/blocks_bowls/editor_cw",  # the default editor's recipe
}
#: the committed results.json each evaluation stage reproduces
COMMITTED_RUNS = {
    "blocks_bowls/eval-cliport-e2e": "leaderboards/cliport/runs/e2e",
    "blocks_bowls/eval-cliport-language": "leaderboards/cliport/runs/language",
    "blocks_bowls/eval-cliport-goal": "leaderboards/cliport/runs/goal",
    "blocks_bowls/eval-cliport-both": "leaderboards/cliport/runs/both",
    "blocks_bowls/eval-cliport-language_shared": "leaderboards/cliport/runs/language_shared",
    "blocks_bowls/eval-lisa-L1": "leaderboards/lisa/runs/bb_L1_s5e2",
    "blocks_bowls/eval-lisa-L2": "leaderboards/lisa/runs/bb_L2_s5e1",
    "blocks_bowls/eval-lisa-L3": "leaderboards/lisa/runs/bb_L3_s5e1",
    "blocks_bowls/eval-cliport-language_roles": "leaderboards/cliport/runs/language_roles",
    "blocks_bowls/eval-cliport-language_objects": "leaderboards/cliport/runs/language_objects",
    "blocks_bowls/eval-par": "leaderboards/par/runs/bb_L1_objects",
    "blocks_bowls/eval-embodiedgpt": "leaderboards/embodiedgpt/runs/bb_L1_objects",
    "blocks_bowls/eval-susie": "leaderboards/susie/runs/bb_L1_cw",
    "blocks_bowls/eval-cotdiffusion": "leaderboards/cotdiffusion/runs/bb_L1_cw",
    "blocks_bowls/eval-peria": "leaderboards/peria/runs/bb_L1_cw",
    **{f"blocks_bowls/eval-{m}-{lv}": f"leaderboards/{m}/runs/bb_{lv}_{variant}" for m, variant in
       (("par", "objects"), ("embodiedgpt", "objects"), ("susie", "cw"), ("cotdiffusion", "cw"), ("peria", "cw"))
       for lv in ("L2", "L3")},
    "blocks_bowls/eval-oracle": "results/leaderboard/oracle_blocks_bowls_L1",
    "blocks_bowls/eval-random": "results/leaderboard/random_blocks_bowls_L1",
    "blocks_bowls/eval-goal-diff": "results/leaderboard/goal-diff_oracle-image_blocks_bowls_L1",
    **{f"{d}/eval-cliport-{v}": f"leaderboards/cliport/{d}/runs/{v}" for d in ("letters", "vima")
       for v in ("e2e", "language", "goal", "both")},
    "letters/eval-random": "leaderboards/cliport/letters/runs/random",
    **{f"letters/eval-{m}": f"leaderboards/{m}/runs/letters_L1" for m in ("embodiedgpt", "susie", "cotdiffusion", "peria")},
    **{f"letters/eval-{m}-{lv}": f"leaderboards/{m}/runs/letters_{lv}" for m in ("embodiedgpt", "susie", "cotdiffusion", "peria")
       for lv in ("L2", "L3")},
    **{f"letters/eval-lisa-{lv}": f"leaderboards/lisa/runs/letters_{lv}" for lv in ("L2", "L3")},  # its L1 ran 1 episode, the stage 2
    "vima/eval-random": "leaderboards/cliport/vima/runs/random",
    **{f"vima/eval-{m}": f"leaderboards/{m}/runs/vima_L1" for m in ("par", "embodiedgpt", "susie", "cotdiffusion", "peria")},
    **{f"vima/eval-{m}-{lv}": f"leaderboards/{m}/runs/vima_{lv}" for m in ("par", "embodiedgpt", "susie", "cotdiffusion", "peria")
       for lv in ("L2", "L3")},
    **{f"vima/eval-lisa-{lv}": f"leaderboards/lisa/runs/vima_{lv}" for lv in ("L1", "L2", "L3")},
    "letters/eval-oracle": "results/oracle_letters_L2",
    "vima/eval-oracle-L1": "results/oracle_vima_L1",
    "vima/eval-oracle-L2": "results/oracle_vima_L2",
    "vima/eval-oracle-L3": "results/oracle_vima_L3",
}


@dataclass(frozen=True)
class Row:
    stage: str
    cpu: float | None  # CPU seconds (measured, scaled, or an upper bound)
    bound: bool  # True: cpu is wall x cores, an upper bound
    wall: float | None  # recorded wall seconds (shared machine)
    cores: int
    source: str


def _read(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def _get(obj: Any, dotted: str) -> Any:
    for key in dotted.split("."):
        obj = obj.get(key) if isinstance(obj, dict) else None
    return obj


def _cores(stage: Stage) -> int:
    for opt in ("--threads", "--workers"):
        if opt in stage.argv:
            return min(2, int(stage.argv[stage.argv.index(opt) + 1]))
    return 1


def training_row(stage: Stage, repo: Path) -> Row | None:
    """The committed checkpoint's recorded budget, scaled to the pipeline's steps."""
    assert isinstance(stage.check, TrainCheck)
    folder = repo / COMMITTED_CHECKPOINTS.get(stage.name, Path("checkpoints") / stage.out.relative_to(ROOT / "checkpoints"))
    cfg = _read(folder / stage.check.config)
    keys = stage.check.steps_keys or ("extras.training.steps",)
    cpu = wall = 0.0
    notes = []
    for key in keys:
        block = _get(cfg, key.rsplit(".", 1)[0])
        if not isinstance(block, dict) or "cpu_seconds" not in block:
            return None
        want = stage.check.expect.get(key, block["steps"])
        scale = want / block["steps"]
        cpu += block["cpu_seconds"] * scale
        wall += block["wall_seconds"] * scale
        if scale != 1:
            notes.append(f"{key.rsplit('.', 2)[-2]} {block['steps']} -> {want} steps")
    source = f"{folder.relative_to(repo) / stage.check.config}" + (f" (scaled: {'; '.join(notes)})" if notes else "")
    return Row(stage.name, cpu, False, wall, _cores(stage), source)


def evaluation_row(stage: Stage, repo: Path) -> Row | None:
    """The committed run's wall seconds (every invocation); CPU bounded by wall x workers."""
    assert isinstance(stage.check, RunCheck)
    folder = COMMITTED_RUNS.get(stage.name)
    res = _read(repo / folder / "results.json") if folder else None
    if res is None:
        return None
    cfg, prov = res["config"], res.get("provenance") or {}
    walls = [i.get("wall_seconds") or 0.0 for i in prov.get("invocations") or []]
    wall = sum(walls) if walls else (res.get("timing") or {}).get("wall_seconds_total", 0.0)
    want = stage.check.expect
    scale = (len(want["env_ids"]) * want["episodes"] * len(want["seeds"])) / (
        len(cfg["env_ids"]) * cfg["episodes"] * len(cfg["seeds"]))
    workers = max(1, int(cfg.get("workers") or 1))
    note = f" (scaled x{scale:.2f} to the pipeline's episodes)" if scale != 1 else ""
    return Row(stage.name, wall * scale * workers, True, wall * scale, min(2, workers),
               f"{folder}/results.json: wall x {workers} worker(s){note}")


def rows(domains: tuple[str, ...], repo: Path = REPO) -> list[Row]:
    """One row per stage of the full pipeline for ``domains``."""
    out = []
    for stage in build(Options(root=ROOT, domains=domains)):
        row = None
        if stage.name in DOCUMENTED:
            cpu, wall, cores, source = DOCUMENTED[stage.name]
            row = Row(stage.name, cpu if cpu is not None else (wall or 0) * cores, cpu is None, wall, cores, source)
        elif isinstance(stage.check, TrainCheck):
            row = training_row(stage, repo)
        elif isinstance(stage.check, RunCheck):
            row = evaluation_row(stage, repo)
        out.append(row or Row(stage.name, None, False, None, _cores(stage), "not recorded"))
    return out


def summary(table: list[Row]) -> dict[str, float]:
    """CPU-hours measured, bounded and in all, and the estimated wall hours on an idle 2-core machine."""
    known = [r for r in table if r.cpu is not None]
    return {"measured_cpu_h": sum(r.cpu for r in known if not r.bound) / 3600,
            "bounded_cpu_h": sum(r.cpu for r in known if r.bound) / 3600,
            "cpu_h": sum(r.cpu for r in known) / 3600,
            "idle_wall_h": sum(r.cpu / r.cores for r in known) / 3600,
            "recorded_wall_h": sum(r.wall or 0.0 for r in known) / 3600,
            "not_recorded": float(len(table) - len(known))}


def markdown(table: list[Row]) -> str:
    lines = ["| stage | CPU-h | recorded wall h | source |", "|---|---:|---:|---|"]
    for r in table:
        cpu = "not recorded" if r.cpu is None else f"{'<= ' if r.bound else ''}{r.cpu / 3600:.2f}"
        wall = "-" if r.wall is None else f"{r.wall / 3600:.2f}"
        lines.append(f"| {r.stage} | {cpu} | {wall} | {r.source} |")
    s = summary(table)
    lines.append(f"| **total** | **{s['cpu_h']:.1f}** ({s['measured_cpu_h']:.1f} measured + <= {s['bounded_cpu_h']:.1f} "
                 f"bounded) | {s['recorded_wall_h']:.1f} | idle 2-core wall, estimated: {s['idle_wall_h']:.1f} h |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m peria_bench.reproduce.cost", description=__doc__.split("\n")[0])
    p.add_argument("--domains", default="blocks_bowls", help=f"comma-separated, of {', '.join(DOMAINS)}")
    args = p.parse_args(argv)
    domains = tuple(d for d in args.domains.split(",") if d)
    if any(d not in DOMAINS for d in domains):
        raise SystemExit(f"error: --domains takes {', '.join(DOMAINS)}")
    print(markdown(rows(domains)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
