"""Success per task with Wilson 95% intervals, and progress (partial credit) per task."""

from __future__ import annotations

from peria_bench.leaderboard.common import DOMAIN_NAMES, Board, header, pct, pm, table

FILE = "tasks.md"


def _success_rows(b: Board) -> list[list[str]]:
    rows = []
    for e in b.order:
        d, f = b.meta[e]
        row = [e.split("/")[-1], f"{DOMAIN_NAMES.get(d, d)} · {f}"]
        for res in b.results:
            if e not in res:
                row.append("-")
                continue
            s = res[e]
            lo, hi = s["success_ci95"]
            row.append(f"{pct(s['success_rate'])} [{pct(lo)}, {pct(hi)}] ({s['successes']}/{s['episodes']})")
        rows.append(row)
    return rows


def _progress_rows(b: Board) -> list[list[str]]:
    prog = []
    for e in b.order:
        row = [e.split("/")[-1]]
        for res in b.results:
            row.append(pm(res[e]["progress_mean_over_seeds"], res[e]["progress_std_over_seeds"]) if e in res else "-")
        prog.append(row)
    return prog


def render(b: Board, cmd: str) -> str:
    return (
        header(cmd, "Success per task",
               "Success rate (%) over all episodes of all seeds, [Wilson 95% interval], (successes/episodes).")
        + table(["task", "domain · family"] + b.labels, _success_rows(b), ["l", "l"] + ["r"] * len(b.labels))
        + "\n## Progress (partial credit, %), mean ± std across seeds\n\n"
        + table(["task"] + b.labels, _progress_rows(b))
        + b.legend()
    )
