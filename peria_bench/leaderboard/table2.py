"""Table 2: accuracy of language planning (token accuracy, semantic similarity of sub-instructions)."""

from __future__ import annotations

from peria_bench.leaderboard.common import Board, header, table
from peria_bench.leaderboard.plans import avg, idf_versions, plan_groups

FILE = "table2_language.md"


def rows(b: Board) -> list[list[str]]:
    out = []
    for name, plans in plan_groups(b):
        if any("token_accuracy" in p for p in plans):
            tok = [p["token_accuracy"] for p in plans if "token_accuracy" in p]
            out.append([name, f"{100 * sum(tok) / len(tok):.1f}", avg(plans, "semantic_similarity"),
                        str(sum(p["steps"] for p in plans))])
    return out


def render(b: Board, cmd: str) -> str:
    t2 = rows(b)
    return (
        header(cmd, "Table 2: accuracy of language planning",
               "For agents that expose plans (`Agent.plan`), each step's sub-instruction against the ground-truth "
               "next sub-instruction computed from the agent's own state.  **Token** (%): 1 - token-level "
               "Levenshtein distance / the longer length.  **Semantic**: TF-IDF cosine of word 1-3-grams "
               "(IDF fitted on oracle sub-instructions), an offline *substitute* for the paper's CLIP text "
               f"similarity (IDF table: {idf_versions(b)}).  Averages over the domain's tasks.")
        + (table(["agent · domain", "Token ↑", "Semantic ↑", "steps"], t2) + b.legend() if t2
           else "No results with language plans.\n")
    )
