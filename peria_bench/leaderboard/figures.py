"""The paper's Fig. 5 as PNG files, drawn from the same results as the tables (issue 21 item 2).

* ``fig5a_consistency.png``: language-image consistency of every run whose plans hold both a
  sub-instruction and a subgoal image (paired-retrieval agreement, and the image-text cosine of the
  domain's frozen encoder where recorded); PERIA's [IMG]-token and consistency-loss ablations are
  separate runs, so they appear as separate bars;
* ``fig5b_horizon.png``: success against horizon length, one panel per domain;
* ``fig5c_levels.png``: success at L1 / L2 / L3 per agent and domain.

Written by ``peria-bench leaderboard`` next to the markdown files (``write``); the PNGs carry no
timestamp, so the same results and matplotlib version give the same bytes.
"""

from __future__ import annotations

import re
from pathlib import Path

from peria_bench.leaderboard.common import DOMAIN_NAMES, Board, ablation, agent_name
from peria_bench.leaderboard.plans import plan_groups

FILES = ("fig5a_consistency.png", "fig5b_horizon.png", "fig5c_levels.png")
LEVELS = ("L1", "L2", "L3")
META = {"Software": None}  # no matplotlib version / date in the file


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata=META)
    _plt().close(fig)
    return path


def consistency(b: Board, path: Path) -> Path:
    plt = _plt()
    groups = [(name, plans) for name, plans, _ in plan_groups(b) if any("consistency" in p for p in plans)]
    fig, ax = plt.subplots(figsize=(max(4.0, 1.2 * len(groups) + 2), 3.2))
    if not groups:
        ax.text(0.5, 0.5, "no run with both language and image plans", ha="center", va="center")
        ax.axis("off")
        return _save(fig, path)
    xs = range(len(groups))
    agree = [sum(p.get("consistency", 0) for p in pl) / max(1, sum("consistency" in p for p in pl)) for _, pl in groups]
    cos = [sum(p.get("image_text_cosine", 0) for p in pl) / max(1, sum("image_text_cosine" in p for p in pl)) for _, pl in groups]
    ax.bar([x - 0.2 for x in xs], agree, 0.4, label="retrieval agreement")
    ax.bar([x + 0.2 for x in xs], cos, 0.4, label="image-text cosine (encoder)")
    ax.set_xticks(list(xs), [n for n, _ in groups], rotation=20, ha="right", fontsize=7)
    ax.set_ylabel("consistency")
    ax.set_title("Fig. 5a: language-image consistency of the plans")
    ax.legend(fontsize=7)
    return _save(fig, path)


def horizon_runs(b: Board) -> list[int]:
    """The runs Fig. 5b draws: as the paper's, PERIA's own plans (L1, no ablation) through each actor it
    was run with (language / goal / both: the three planning paradigms); on a board without such a run,
    every L1 run that did not see ground truth."""
    def l1(i: int) -> bool:
        return (b.results[i].get("config") or {}).get("level") == "L1" and not b.apart(i)

    peria = [i for i in range(len(b.results)) if l1(i) and agent_name(b.results[i]) == "peria" and not ablation(b.results[i])]
    return peria or [i for i in range(len(b.results)) if l1(i)]


def horizon(b: Board, path: Path) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(1, len(b.domains), figsize=(4.2 * len(b.domains), 3.4), squeeze=False)
    runs = horizon_runs(b)
    for ax, d in zip(axes[0], b.domains):
        for i in runs:
            pts: dict[int, list[int]] = {}
            for e in b.tasks_of(d):
                for h, v in (b.results[i].get(e) or {}).get("by_horizon", {}).items():
                    n_k = pts.setdefault(int(h), [0, 0])
                    n_k[0] += v["episodes"]
                    n_k[1] += v["successes"]
            if pts:
                hs = sorted(pts)
                ax.plot(hs, [100 * pts[h][1] / pts[h][0] for h in hs], marker="o", label=b.labels[i])
        ax.set_title(DOMAIN_NAMES.get(d, d))
        ax.set_xlabel("horizon (sub-tasks)")
        ax.set_ylabel("success (%)")
        ax.set_ylim(-3, 103)
        if ax.lines:
            ax.legend(fontsize=5 if len(ax.lines) > 6 else 6, loc="upper right")
    what = "PERIA's plans through each actor" if runs and agent_name(b.results[runs[0]]) == "peria" else "the L1 runs"
    fig.suptitle(f"Fig. 5b: success against horizon length ({what})", fontsize=9)
    return _save(fig, path)


def level_groups(b: Board) -> dict[str, dict[tuple[str, str], float]]:
    """Success (%) per bar group and (domain, level): one group per run identity (agent, planner,
    arguments, checkpoint), so a method's L1 and its L2 / L3 runs stand together even when the board
    tells their rows apart by commit.  Two runs of one identity at one level keep their own groups:
    the one with more episodes there (the first listed, on a tie) joins the identity's group, the
    other stands apart under its full label.  Groups are in the order of their first run."""
    cells = []  # (base, full, domain, level, episodes, index, success)
    for i, (lab, res) in enumerate(zip(b.labels, b.results)):
        level = str((res.get("config") or {}).get("level", ""))
        if level not in LEVELS:
            continue
        full = re.sub(r" \((L\d|train)\)", "", lab)
        base = re.sub(r" \[(git [0-9a-f]+|\d+)\]", "", full)
        for d in b.domains:
            ms = b.group_success(res, b.tasks_of(d))
            if ms is not None:
                n = sum(int((res.get(t) or {}).get("episodes", 0)) for t in b.tasks_of(d))
                cells.append((base, full, d, level, n, i, 100 * ms[0]))
    agents: dict[str, dict[tuple[str, str], float]] = {}
    first: dict[str, int] = {}
    for base, full, d, level, _, i, value in sorted(cells, key=lambda c: (-c[4], c[5])):
        key = base if (d, level) not in agents.get(base, {}) else full  # two runs of one identity: keep both
        agents.setdefault(key, {})[(d, level)] = value
        first[key] = min(first.get(key, i), i)
    return {k: agents[k] for k in sorted(agents, key=first.__getitem__)}


def held_out_groups(agents: dict[str, dict[tuple[str, str], float]], domain: str) -> list[str]:
    """The groups of :func:`level_groups` that ran in ``domain`` at L2 or L3 (an L1-only group says
    nothing about generalisation), in the board's order."""
    return [a for a, v in agents.items() if any(k[0] == domain and k[1] != "L1" for k in v)]


def levels(b: Board, path: Path) -> Path:
    """Fig. 5c: a bar per level in each group of :func:`held_out_groups`, a panel per domain."""
    plt = _plt()
    agents = level_groups(b)
    counts = [len(held_out_groups(agents, d)) for d in b.domains]
    widths = [max(4.2, 0.45 * n) for n in counts]
    fig, axes = plt.subplots(1, len(b.domains), figsize=(sum(widths), 3.6), squeeze=False,
                             gridspec_kw={"width_ratios": widths})
    for ax, d in zip(axes[0], b.domains):
        names = held_out_groups(agents, d)
        if not names:
            ax.text(0.5, 0.5, "no L2 / L3 run yet", ha="center", va="center", transform=ax.transAxes)
        for i, level in enumerate(LEVELS):
            ax.bar([x + (i - 1) * 0.27 for x in range(len(names))], [agents[a].get((d, level), 0) for a in names], 0.27, label=level)
        ax.set_xticks(range(len(names)), names, rotation=30, ha="right", fontsize=6)
        ax.set_title(DOMAIN_NAMES.get(d, d))
        ax.set_ylabel("success (%)")
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Fig. 5c: generalisation levels L1 / L2 / L3 of the runs evaluated at L2 or L3 (missing bars: not run)",
                 fontsize=9)
    return _save(fig, path)


def write(b: Board, out: Path) -> list[Path]:
    """Draw the three figures under ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    return [consistency(b, out / FILES[0]), horizon(b, out / FILES[1]), levels(b, out / FILES[2])]
