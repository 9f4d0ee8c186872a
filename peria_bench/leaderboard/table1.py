"""Table 1: success rate per domain and family, mean ± std across seeds; and the runs behind it."""

from __future__ import annotations

from typing import Any

from peria_bench.leaderboard import paper
from peria_bench.leaderboard.common import DOMAIN_NAMES, Board, env_hashes, header, pm, ran_invocations, table, tasks

FILE = "table1_success.md"


def _success_rows(b: Board) -> tuple[list[str], list[list[str]]]:
    head = ["agent"]
    cols: list[tuple[str, str | None]] = []
    for d in b.domains:
        for f in b.families[d]:
            head.append(f"{DOMAIN_NAMES.get(d, d)} · {f.capitalize()}")
            cols.append((d, f))
        head.append(f"{DOMAIN_NAMES.get(d, d)} · all")
        cols.append((d, None))
    rows = []
    for lab, res in zip(b.labels, b.results):
        row = [lab]
        for d, f in cols:
            ms = b.group_success(res, b.tasks_of(d, f))
            row.append("-" if ms is None else pm(*ms))
        rows.append(row)
    return head, b.grouped(rows, [b.apart(i) for i in range(len(rows))])


def _run_row(lab: str, res: dict[str, Any], path: str) -> list[str]:
    cfg, prov = res.get("config") or {}, res.get("provenance") or {}
    ran = ran_invocations(res)
    revs = []
    for inv in ran:  # the code revisions that ran this run's episodes
        r = (inv.get("git_revision") or "?")[:10] + ("+dirty" if inv.get("git_dirty") else "")
        if r not in revs:
            revs.append(r)
    rev = ", ".join(f"`{r}`" for r in revs) or "?"
    seeds = cfg.get("seeds") or prov.get("seeds") or []
    return [lab, f"`{path}`", str(cfg.get("episodes", "?")), ",".join(map(str, seeds)), str(cfg.get("level", "?")),
            str(sum(res[e]["errors"] for e in tasks(res))), rev, env_hashes(ran, prov)]


def render(b: Board, cmd: str) -> str:
    head, rows = _success_rows(b)
    runs = b.grouped([_run_row(lab, res, path) for lab, res, path in zip(b.labels, b.results, b.paths)],
                     [b.apart(i) for i in range(len(b.results))])
    return (
        header(cmd, "Table 1: success rate (%)",
               "Mean ± standard deviation across seeds (sample std, ddof=1), as in Table 1 of the paper: for each "
               "seed, a family's success is the mean of its tasks' success rates; per-task numbers with Wilson 95% "
               "intervals are in [tasks.md](tasks.md).")
        + table(head, rows)
        + paper.table1_section(b)
        + "\n## Runs\n\n"
        + table(["agent", "results", "episodes/task/seed", "seeds", "level", "errors", "git revision", "env code"],
                runs, ["l"] * 8)
        + b.legend()
    )
