"""The plan metrics of a board, per (agent, domain): what Tables 2 and 3 are made of."""

from __future__ import annotations

from typing import Any

from peria_bench.leaderboard.common import DOMAIN_NAMES, Board, tasks

#: how a Table 2/3 row of an agent that saw ground truth is shown (not a result)
SELF_SCORED = "self-scored (reference)"


def plan_groups(b: Board) -> list[tuple[str, list[dict[str, Any]], bool]]:
    """(``agent (level) · domain``, the ``plans`` summaries of its tasks, whether the run saw ground
    truth) for every pair that has plans."""
    out = []
    for i, (lab, res) in enumerate(zip(b.labels, b.results)):
        for d in b.domains:
            plans = [res[e]["plans"] for e in b.tasks_of(d) if e in res and "plans" in res[e]]
            if plans:
                out.append((f"{lab} · {DOMAIN_NAMES.get(d, d)}", plans, b.apart(i)))
    return out


def reference_note(kind: str) -> str:
    """Why the rows below a Table 2/3 are not results."""
    return (f"\n## {SELF_SCORED[0].upper() + SELF_SCORED[1:]}: not results\n\nThese agents read the ground truth "
            f"their {kind} are scored against (a privileged agent's plan is the ground truth), so their rows only "
            "check the scoring.\n\n")


def avg(plans: list[dict[str, Any]], key: str) -> str:
    vals = [p[key] for p in plans if key in p]
    return f"{sum(vals) / len(vals):.3f}" if vals else "-"


def idf_versions(b: Board) -> str:
    """The IDF tables behind the semantic similarity of the results that have plans."""
    return ", ".join(sorted({f"`{(r.get('provenance') or {}).get('semantic_similarity', '?')}`"
                             for r in b.results if any("plans" in r[e] for e in tasks(r))})) or "-"


def encoder_versions(b: Board) -> str:
    """The frozen encoders behind the learned plan metrics of a board."""
    found = sorted({v for r in b.results for e in tasks(r) for v in str((r[e].get("plans") or {}).get("encoder", "")).split(", ") if v})
    return "encoders: " + (", ".join(f"`{v}`" for v in found) if found else "none in these runs")
