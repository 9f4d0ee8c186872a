"""Paired comparisons (issue 21 item 4): PERIA against each other run, over the same episodes.

Two runs of the benchmark with the same seeds play the same layouts (episode seeds depend only on
run seed, task and index), so their successes pair up episode by episode.  Per domain, over the
episodes both runs have: the difference in success rate, McNemar's exact test (two-sided binomial
test on the discordant pairs) and a 95% paired bootstrap interval of the difference (2000
resamples, fixed seed).  The sentence under the table is generated from these numbers.

Episodes come from the ``episodes.jsonl`` next to each ``results.json``; a run without one is left
out (said in the text).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from peria_bench.leaderboard.common import DOMAIN_NAMES, Board, ablation, agent_name, header, table

FILE = "paired.md"
BOOTSTRAP = 2000
ALPHA = 0.05


def episodes_of(path: str) -> dict[tuple[str, int, int, str], tuple[str, bool]] | None:
    """(env id, run seed, index, level) -> (domain, success) from the ``episodes.jsonl`` beside a
    results file; the level is part of the key because each level plays other layouts."""
    f = Path(path).parent / "episodes.jsonl"
    if not f.is_file():
        return None
    out = {}
    for line in f.read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            key = (r["env_id"], int(r.get("run_seed", 0)), int(r["index"]), str(r.get("level", "train")))
            out[key] = (r.get("domain") or "other", bool(r["success"]))
    return out


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value for ``b`` and ``c`` discordant pairs."""
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def compare(a: list[bool], b: list[bool], seed: int = 0) -> dict[str, Any]:
    """Paired statistics of success lists ``a`` (PERIA) and ``b`` (the other run), same order."""
    x, y = np.array(a, dtype=float), np.array(b, dtype=float)
    d = x - y
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(d), size=(BOOTSTRAP, len(d)))
    boots = d[idx].mean(1)
    lo, hi = np.quantile(boots, [0.025, 0.975])
    wins, losses = int(((x == 1) & (y == 0)).sum()), int(((x == 0) & (y == 1)).sum())
    return {"n": len(d), "diff": float(d.mean()), "lo": float(lo), "hi": float(hi), "wins": wins, "losses": losses,
            "p": mcnemar_exact(wins, losses)}


def _peria_runs(b: Board) -> dict[str, tuple[int, dict]]:
    """Per domain, the first full PERIA run (no ablation, no oracle planner, not ranked apart) with
    episodes there."""
    picks: dict[str, tuple[int, dict]] = {}
    for i, res in enumerate(b.results):
        cfg = res.get("config") or {}
        if agent_name(res) != "peria" or ablation(res) or cfg.get("planner") or b.apart(i):
            continue
        eps = episodes_of(b.paths[i])
        for d in sorted({v[0] for v in (eps or {}).values()}):
            picks.setdefault(d, (i, eps))
    return picks


def sentence(name: str, other: str, domain: str, s: dict[str, Any]) -> str:
    verdict = ("beats" if s["diff"] > 0 else "trails") if s["p"] < ALPHA else "is not distinguishable from"
    return (f"On {domain}, PERIA {verdict} {other} ({100 * s['diff']:+.1f} points over {s['n']} paired episodes, "
            f"McNemar p = {s['p']:.3g}).")


def render(b: Board, cmd: str) -> str:
    intro = ("PERIA (per domain, the first full PERIA run of the command, no ablation, with episodes there) against every other run, over "
             "the episodes both ran (same seeds, tasks and indices play the same layouts). **diff**: PERIA's success rate minus the other's, in points, with a 95% paired bootstrap "
             f"interval ({BOOTSTRAP} resamples); **wins / losses**: episodes only PERIA / only the other solved; "
             f"**p**: McNemar's exact test; a difference is called at p < {ALPHA}.")
    head = header(cmd, "Paired comparisons", intro)
    picks = _peria_runs(b)
    if not picks:
        return head + "No PERIA run (without an oracle planner) with episodes on this board.\n"
    rows, lines, missing = [], [], []  # runs at another level share no episode with PERIA's
    for d in [d for d in b.domains if d in picks]:
        pi, mine = picks[d]
        dn = DOMAIN_NAMES.get(d, d)
        for j, (lab, path) in enumerate(zip(b.labels, b.paths)):
            if j == pi:
                continue
            theirs = episodes_of(path)
            if theirs is None:
                if lab not in missing:
                    missing.append(lab)
                continue
            keys = sorted(k for k in mine if k in theirs and mine[k][0] == d)
            if not keys:
                continue
            s = compare([mine[k][1] for k in keys], [theirs[k][1] for k in keys])
            rows.append([lab, dn, str(s["n"]), f"{100 * s['diff']:+.1f} [{100 * s['lo']:+.1f}, {100 * s['hi']:+.1f}]",
                         f"{s['wins']} / {s['losses']}", f"{s['p']:.3g}"])
            lines.append(sentence(b.labels[pi], lab, dn, s))
    text = head + (table(["other run", "domain", "paired episodes", "diff", "wins / losses", "p"], rows) if rows
                   else "No episodes in common with PERIA's run.\n")
    if lines:
        text += "\n" + "\n".join(f"- {x}" for x in lines) + "\n"
    if missing:
        text += "\nLeft out (no episodes.jsonl beside the results): " + ", ".join(missing) + ".\n"
    return text + b.legend()


def pair(a_path: str, b_path: str) -> dict[str, Any]:
    """Two runs compared over the episodes both have: :func:`compare` plus each run's successes."""
    a, b = episodes_of(a_path), episodes_of(b_path)
    if a is None or b is None:
        raise ValueError(f"no episodes.jsonl beside {a_path if a is None else b_path}")
    keys = sorted(set(a) & set(b))
    if not keys:
        raise ValueError("the two runs share no episode (other seeds, tasks or level)")
    s = compare([a[k][1] for k in keys], [b[k][1] for k in keys])
    return {**s, "successes_a": sum(a[k][1] for k in keys), "successes_b": sum(b[k][1] for k in keys)}

