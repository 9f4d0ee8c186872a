"""Fig. 5b: success against horizon length, per domain."""

from __future__ import annotations

from peria_bench.leaderboard.common import DOMAIN_NAMES, Board, header, pct, table

FILE = "horizon.md"


def _domain(b: Board, d: str) -> str:
    horizons = sorted({int(h) for res in b.results for e in b.tasks_of(d) if e in res for h in res[e]["by_horizon"]})
    rows = []
    for lab, res in zip(b.labels, b.results):
        row = [lab]
        for h in horizons:
            n = k = 0
            for e in b.tasks_of(d):
                if e in res and str(h) in res[e]["by_horizon"]:
                    n += res[e]["by_horizon"][str(h)]["episodes"]
                    k += res[e]["by_horizon"][str(h)]["successes"]
            row.append(f"{pct(k / n)} ({k}/{n})" if n else "-")
        rows.append(row)
    rows = b.grouped(rows, [b.apart(i) for i in range(len(rows))])
    return f"## {DOMAIN_NAMES.get(d, d)}\n\n" + table(["agent"] + [f"h={h}" for h in horizons], rows)


def render(b: Board, cmd: str) -> str:
    return (
        header(cmd, "Success against horizon length (Fig. 5b)",
               "Success rate (%) of episodes grouped by their horizon (the number of oracle sub-tasks sampled "
               "for the episode), over all tasks of a domain and all seeds, (successes/episodes).")
        + "\n".join(_domain(b, d) for d in b.domains)
        + b.legend()
    )
