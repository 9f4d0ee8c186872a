"""Table 2: accuracy of language planning (token accuracy, semantic similarity of sub-instructions)."""

from __future__ import annotations

from peria_bench.leaderboard.common import PRIVILEGED_MARK, Board, header, table
from peria_bench.leaderboard.plans import SELF_SCORED, avg, encoder_versions, idf_versions, plan_groups, reference_note

FILE = "table2_language.md"
HEAD = ["agent · domain", "Token ↑", "Semantic ↑", "Text cosine ↑", "steps"]


def rows(b: Board) -> list[tuple[list[str], bool]]:
    """(row, whether the run saw ground truth) per agent and domain with language plans."""
    out = []
    for name, plans, apart in plan_groups(b):
        if any("token_accuracy" in p for p in plans):
            tok = [p["token_accuracy"] for p in plans if "token_accuracy" in p]
            out.append(([name, f"{100 * sum(tok) / len(tok):.1f}", avg(plans, "semantic_similarity"),
                         avg(plans, "text_cosine"), str(sum(p["steps"] for p in plans))], apart))
    return out


def body(b: Board, all_rows: list[tuple[list[str], bool]], head: list[str], kind: str, none: str) -> str:
    """The results table (segmentation runs grouped apart) and, below it, the privileged runs'
    self-scored rows, which are not results."""
    results = [(r, a) for r, a in all_rows if PRIVILEGED_MARK not in r[0]]
    refs = [[f"{r[0]} · {SELF_SCORED}"] + r[1:] for r, _ in all_rows if PRIVILEGED_MARK in r[0]]
    if not all_rows:
        return none
    text = table(head, b.grouped([r for r, _ in results], [a for _, a in results])) if results else none
    if refs:
        text += reference_note(kind) + table(head, refs)
    return text + b.legend()


def render(b: Board, cmd: str) -> str:
    return (
        header(cmd, "Table 2: accuracy of language planning",
               "For agents that expose plans (`Agent.plan`), each step's sub-instruction against the ground-truth "
               "next sub-instruction computed from the agent's own state.  **Token** (%): 1 - token-level "
               "Levenshtein distance / the longer length.  **Semantic**: TF-IDF cosine of word 1-3-grams "
               "(IDF fitted on oracle sub-instructions), an offline *substitute* for the paper's CLIP text "
               f"similarity (IDF table: {idf_versions(b)}).  **Text cosine**: cosine of the two sentences' embeddings "
               "by the text tower of the domain's frozen vision encoder (`components/<domain>/vision`, "
               f"docs/components.md; {encoder_versions(b)}), the learned counterpart; `-` where a domain has "
               "no committed encoder or a run predates it.  Averages over the domain's tasks.")
        + body(b, rows(b), HEAD, "sub-instructions", "No results with language plans.\n")
    )
