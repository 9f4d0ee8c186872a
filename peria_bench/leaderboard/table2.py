"""Table 2: accuracy of language planning (token accuracy, semantic similarity of sub-instructions)."""

from __future__ import annotations

from peria_bench.leaderboard import paper
from peria_bench.leaderboard.common import PRIVILEGED_MARK, Board, header, table
from peria_bench.leaderboard.plans import SELF_SCORED, avg, encoder_versions, idf_versions, plan_groups, reference_note

FILE = "table2_language.md"
HEAD = ["agent · domain", "Token ↑", "Slot ↑", "Semantic ↑", "Text cosine ↑", "steps"]
FLOORS = (("constant", "floor: the best constant plan"), ("echo", "floor: echo the previous step"))


def rows(b: Board) -> list[tuple[list[str], bool]]:
    """(row, whether the run saw ground truth) per agent and domain with language plans."""
    out = []
    for name, plans, apart in plan_groups(b):
        if any("token_accuracy" in p for p in plans):
            tok = [p["token_accuracy"] for p in plans if "token_accuracy" in p]
            slot = [p["slot_accuracy"] for p in plans if "slot_accuracy" in p]
            out.append(([name, f"{100 * sum(tok) / len(tok):.1f}", f"{100 * sum(slot) / len(slot):.1f}" if slot else "-",
                         avg(plans, "semantic_similarity"), avg(plans, "text_cosine"), str(sum(p["steps"] for p in plans))], apart))
    return out


def floor_rows(b: Board) -> list[list[str]]:
    """Per domain, what plans that never look at the scene score on the first listed run's steps."""
    out, seen = [], set()
    for name, plans, _ in plan_groups(b):
        domain = name.rsplit(" · ", 1)[1]
        floors = [p["floors"] for p in plans if p.get("floors") and "token_accuracy" in p]
        if domain in seen or not floors:
            continue
        seen.add(domain)
        for key, what in FLOORS:
            fs = [f[key] for f in floors if key in f]
            tok = 100 * sum(f["token_accuracy"] for f in fs) / len(fs)
            slot = [f["slot_accuracy"] for f in fs if "slot_accuracy" in f]
            out.append([f"{what} · {domain} (on the steps of {name.rsplit(' · ', 1)[0]})", f"{tok:.1f}",
                        f"{100 * sum(slot) / len(slot):.1f}" if slot else "-", avg(fs, "semantic_similarity"), "-",
                        str(sum(p["steps"] for p in plans))])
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
               "Levenshtein distance / the longer length.  **Slot** (%): the share of the ground truth's "
               "action-deciding words (colour, texture, size, position, letter, shape) that the plan has in the "
               "same place.  **Semantic**: TF-IDF cosine of word 1-3-grams "
               "(IDF fitted on oracle sub-instructions), an offline *substitute* for the paper's CLIP text "
               f"similarity (IDF table: {idf_versions(b)}).  **Text cosine**: cosine of the two sentences' embeddings "
               "by the text tower of the domain's frozen vision encoder (`components/<domain>/vision`, "
               f"docs/components.md; {encoder_versions(b)}), the learned counterpart; `-` where a domain has "
               "no committed encoder or a run predates it.  Averages over the domain's tasks.")
        + body(b, rows(b), HEAD, "sub-instructions", "No results with language plans.\n")
        + floors_section(b)
        + paper.table2_section(b)
    )


def floors_section(b: Board) -> str:
    fl = floor_rows(b)
    if not fl:
        return ""
    return ("\n## Floors\n\nTemplated sub-instructions share most of their words, so token accuracy is high even for "
            "plans that ignore the scene.  Scored on the same ground-truth steps as the run named in each row: "
            "**the best constant plan** (the one ground-truth sub-instruction of the task that maximises the mean "
            "token accuracy, said at every step) and **echoing the previous step** (the previous ground-truth "
            "sub-instruction; the instruction at the first step).  A planner is only worth its margin over these.\n\n"
            + table(HEAD, fl))
