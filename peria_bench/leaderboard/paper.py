"""The paper's numbers, quoted beside ours (issue 21 item 1): Tables 1-3 of Ni et al., NeurIPS 2024.

Quoted from ``peria-paper.txt`` (Table 1: success %, mean ± std over 5 seeds, three family columns
per domain; Table 2: token accuracy and CLIP-embedding semantic similarity; Table 3: FID).  A run
is matched to a paper row by its agent name (and, for SuSIE, the oracle sub-instructions the paper
grants it; for CLIPort, the end-to-end variant; for PERIA's ablations, the checkpoint's name).
Only success rates are the same metric on both sides, so only Table 1 gets a difference column.
"""

from __future__ import annotations

from typing import Any

from peria_bench.leaderboard.common import DOMAIN_NAMES, Board, ablation, agent_name, table

SOURCE = "quoted from the PERIA paper (Ni et al., NeurIPS 2024)"

#: Table 1 (success %, mean, std) per method and domain: the paper's three family columns
TABLE1_FAMILIES = {"blocks_bowls": ("Stacking", "Sort", "Matching"), "letters": ("Shape", "Orders", "Spell"),
                   "vima": ("Rearrange", "Follow", "Constraint")}
TABLE1: dict[str, dict[str, tuple[tuple[float, float], ...]]] = {
    "cliport": {"blocks_bowls": ((18.4, 3.2), (19.2, 4.6), (17.8, 2.9)), "letters": ((9.8, 1.4), (8.1, 2.7), (2.3, 0.8)),
                "vima": ((5.8, 1.9), (2.4, 0.6), (8.3, 2.1))},
    "lisa": {"blocks_bowls": ((26.6, 4.8), (22.1, 3.5), (31.1, 4.4)), "letters": ((18.4, 2.6), (16.1, 3.9), (10.2, 1.7)),
             "vima": ((8.9, 2.3), (6.3, 1.5), (11.9, 4.2))},
    "par": {"blocks_bowls": ((34.7, 5.5), (32.8, 6.3)), "letters": ((31.5, 5.8), (30.7, 4.9), (27.3, 7.2)),
            "vima": ((24.4, 6.1), (16.1, 3.7), (26.5, 4.6))},
    "embodiedgpt": {"blocks_bowls": ((48.6, 6.7), (49.1, 5.9)), "letters": ((40.9, 6.4), (48.2, 7.5), (52.7, 6.2)),
                    "vima": ((38.3, 5.3), (37.2, 4.7), (43.5, 6.9))},
    "susie": {"blocks_bowls": ((34.1, 3.8), (32.6, 4.1), (33.2, 5.7)), "letters": ((37.8, 6.6), (35.2, 4.3), (34.1, 7.4)),
              "vima": ((37.9, 6.8), (40.2, 5.4), (51.2, 7.1))},
    "cotdiffusion": {"blocks_bowls": ((47.9, 6.0), (44.3, 7.6), (56.6, 5.2)), "letters": ((46.1, 6.5), (53.9, 4.8), (44.8, 7.9)),
                     "vima": ((51.2, 6.3), (54.5, 7.3), (76.1, 5.6))},
    "peria": {"blocks_bowls": ((63.9, 5.8), (65.0, 6.4), (72.3, 7.1)), "letters": ((60.6, 5.2), (65.2, 6.7), (71.1, 7.5)),
              "vima": ((74.8, 6.0), (67.2, 7.8), (89.3, 4.9))},
}
#: the Matching column of PAR and EmbodiedGPT on Blocks&Bowls is lost in the paper's text (one value,
#: 31.1, is printed for the three language planners): their domain means use the two columns given
TABLE1_NOTE = ("The paper's text prints a single Blocks&Bowls · Matching value (31.1) for LISA, PAR and EmbodiedGPT; "
               "it is used for LISA, and the PAR and EmbodiedGPT Blocks&Bowls means are over the two other columns.")

TABLE2 = {"par": (58.2, 0.63), "embodiedgpt": (65.9, 0.68), "peria": (97.6, 0.98),
          "peria w/o perceive pretrain": (80.2, 0.83), "peria w/o vision planning": (83.7, 0.79)}
TABLE3 = {"susie": (18.9, 18.1, 19.4), "cotdiffusion": (13.1, 15.8, 17.6), "peria": (10.2, 13.5, 11.4),
          "peria w/o alignment": (12.3, 14.2, 15.9)}


def paper_name(res: dict[str, Any]) -> str | None:
    """The paper row a run stands for, or ``None`` (oracle-planner rows, other agents, other levels)."""
    cfg = res.get("config") or {}
    agent, planner = agent_name(res), cfg.get("planner")
    if cfg.get("level") != "L1" or agent not in TABLE1:
        return None
    if (agent == "susie") != (planner == "oracle-language") or (planner and agent != "susie"):
        return None
    ck = str(cfg.get("checkpoint") or "").replace("-", "_")
    if agent == "cliport" and ck and "e2e" not in ck:
        return None
    what = ablation(res)
    return f"{agent} {what}" if what else agent


def _domain_mean(method: str, domain: str) -> tuple[float, float] | None:
    cols = TABLE1.get(method, {}).get(domain)
    if not cols:
        return None
    return sum(m for m, _ in cols) / len(cols), (sum(s * s for _, s in cols) / len(cols)) ** 0.5


def table1_section(b: Board) -> str:
    rows = []
    for lab, res in zip(b.labels, b.results):
        name = paper_name(res)
        if name is None or name not in TABLE1:
            continue
        for d in b.domains:
            ours = b.group_success(res, b.tasks_of(d))
            paper = _domain_mean(name, d)
            if ours is None or paper is None:
                continue
            quoted = " / ".join(f"{m:.1f}" for m, _ in TABLE1[name][d])
            rows.append([lab, DOMAIN_NAMES.get(d, d), quoted, f"{paper[0]:.1f}", f"{100 * ours[0]:.1f} ± {100 * ours[1]:.1f}",
                         f"{100 * ours[0] - paper[0]:+.1f}"])
    if not rows:
        return ""
    fams = "; ".join(f"{DOMAIN_NAMES[d]}: {', '.join(f)}" for d, f in TABLE1_FAMILIES.items())
    return (f"\n## Beside the paper\n\nThe paper's Table 1, {SOURCE}: its family columns ({fams}) and their mean, "
            "beside this run's success over the domain's tasks (its family split differs, see the table above). "
            f"{TABLE1_NOTE}\n\n"
            + table(["run", "domain", "paper: families", "paper: mean", "ours: all", "ours - paper"], rows))


def table2_section(b: Board) -> str:
    names = [n for n in (paper_name(r) for r in b.results) if n in TABLE2]
    rows = [[n, f"{TABLE2[n][0]:.1f}", f"{TABLE2[n][1]:.2f}"] for n in dict.fromkeys(names)]
    if not rows:
        return ""
    return (f"\n## Beside the paper\n\nThe paper's Table 2 ({SOURCE}; over all domains; semantic = CLIP text-embedding "
            "similarity, which this board replaces by TF-IDF and the text-tower cosine, so the columns are not the same "
            "metric) for the methods above:\n\n" + table(["method", "paper: Token", "paper: Semantic"], rows))


def table3_section(b: Board) -> str:
    names = [n for n in (paper_name(r) for r in b.results) if n in TABLE3]
    rows = [[n, *(f"{v:.1f}" for v in TABLE3[n])] for n in dict.fromkeys(names)]
    if not rows:
        return ""
    return (f"\n## Beside the paper\n\nThe paper's Table 3, FID ↓ ({SOURCE}; Inception features, not comparable in "
            "value with the encoder Fréchet distance above, only in ranking) for the methods above:\n\n"
            + table(["method", "paper: Blocks", "paper: Letters", "paper: VIMA"], rows))
