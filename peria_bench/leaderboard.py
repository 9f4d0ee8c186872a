"""``peria-bench leaderboard``: markdown tables in the shape of the paper's Tables 1-3 and Fig. 5.

Input: ``results.json`` files written by ``peria-bench run``.  Output: one markdown file per
table, byte-identical when regenerated from the same files (no timestamps, fixed orders, fixed
number formats), each stating the command that made it.  Nothing here imports the envs: domain,
family and task order come from the results themselves.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

from peria_bench import metrics

DOMAIN_NAMES = {"blocks_bowls": "Blocks&Bowls", "letters": "Letters", "vima": "VIMA-BENCH"}
FILES = ("README.md", "table1_success.md", "tasks.md", "horizon.md", "table2_language.md", "table3_vision.md")


def _load(path: str | Path) -> tuple[str, dict[str, Any]]:
    p = Path(path)
    if p.is_dir():
        p = p / "results.json"
    return p.as_posix(), json.loads(p.read_text())


def _tasks(res: dict[str, Any]) -> list[str]:
    """Env ids of a results file, in the run's task order."""
    ids = [k for k in res if "/" in k]
    order = (res.get("config") or {}).get("env_ids") or []
    return [e for e in order if e in ids] + sorted(e for e in ids if e not in order)


def _label(res: dict[str, Any]) -> str:
    cfg = res.get("config") or {}
    prov = res.get("provenance") or {}
    label = str(cfg.get("agent") or prov.get("agent") or "agent")
    if cfg.get("planner"):
        label += f" + {cfg['planner']}"
    sha = prov.get("checkpoint_sha256")
    if sha:
        label += f" @{sha[:8]}"
    return label


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def _pm(m: float, s: float) -> str:
    return f"{100 * m:.1f} ± {100 * s:.1f}"


def _table(header: list[str], rows: list[list[str]], align: list[str] | None = None) -> str:
    align = align or ["l"] + ["r"] * (len(header) - 1)
    sep = ["---:" if a == "r" else "---" for a in align]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(sep) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


class Board:
    """The loaded results and the domain/family/task structure they share."""

    def __init__(self, paths: list[str | Path]):
        self.paths, self.results = [], []
        for p in paths:
            name, res = _load(p)
            self.paths.append(name)
            self.results.append(res)
        if not self.results:
            raise ValueError("no results given")
        self.labels = [_label(r) for r in self.results]
        for i, lab in enumerate(list(self.labels)):  # the same agent twice (e.g. two levels): tell them apart
            if [_label(r) for r in self.results].count(lab) > 1:
                lvl = (self.results[i].get("config") or {}).get("level", "train")
                self.labels[i] = f"{lab} ({lvl})"
        dup = [self.labels.count(lab) > 1 for lab in self.labels]
        self.labels = [f"{lab} [{i + 1}]" if d else lab for i, (lab, d) in enumerate(zip(self.labels, dup))]
        self.order: list[str] = []
        self.meta: dict[str, tuple[str, str]] = {}
        for res in self.results:
            for e in _tasks(res):
                if e not in self.meta:
                    self.order.append(e)
                    self.meta[e] = (res[e].get("domain") or "other", res[e].get("family") or "other")
        self.domains: list[str] = []
        self.families: dict[str, list[str]] = defaultdict(list)
        for e in self.order:
            d, f = self.meta[e]
            if d not in self.domains:
                self.domains.append(d)
            if f not in self.families[d]:
                self.families[d].append(f)

    def tasks_of(self, domain: str, family: str | None = None) -> list[str]:
        return [e for e in self.order if self.meta[e][0] == domain and (family is None or self.meta[e][1] == family)]

    @staticmethod
    def group_success(res: dict[str, Any], tasks: list[str]) -> tuple[float, float] | None:
        """Mean ± std over seeds of the group's success (tasks averaged within each seed)."""
        present = [res[t] for t in tasks if t in res]
        if not present:
            return None
        seeds = sorted({s for t in present for s in t["seeds"]}, key=int)
        per_seed = []
        for s in seeds:
            rates = [t["seeds"][s]["success_rate"] for t in present if s in t["seeds"]]
            per_seed.append(sum(rates) / len(rates))
        return metrics.mean_std(per_seed)


def _env_hashes(ran: list[dict[str, Any]], prov: dict[str, Any]) -> str:
    """sha256 prefixes of the env code that ran the episodes (else: when results.json was written)."""
    hashes = [i["env_code_sha256"][:12] for i in ran if i.get("env_code_sha256")]
    if not hashes:
        hashes = [(prov.get("envs") or {}).get("env_code_sha256", "?")[:12] + " (at summary)"]
    return ", ".join(f"`{h}`" for h in dict.fromkeys(hashes))


def _header(cmd: str, title: str, what: str) -> str:
    return f"# {title}\n\nGenerated by `{cmd}`; do not edit by hand.\n\n{what}\n\n"


def render(paths: list[str | Path], out_label: str = "leaderboards/") -> dict[str, str]:
    """File name -> markdown text; ``out_label`` is the ``--out`` shown in the stated command."""
    b = Board(paths)
    cmd = "peria-bench leaderboard " + " ".join(b.paths) + f" --out {out_label}"
    files: dict[str, str] = {}

    # ---------------------------------------------------------------- Table 1
    header = ["agent"]
    cols: list[tuple[str, str | None]] = []
    for d in b.domains:
        for f in b.families[d]:
            header.append(f"{DOMAIN_NAMES.get(d, d)} · {f.capitalize()}")
            cols.append((d, f))
        header.append(f"{DOMAIN_NAMES.get(d, d)} · all")
        cols.append((d, None))
    rows = []
    for lab, res in zip(b.labels, b.results):
        row = [lab]
        for d, f in cols:
            ms = b.group_success(res, b.tasks_of(d, f))
            row.append("-" if ms is None else _pm(*ms))
        rows.append(row)
    runs = []
    for lab, res, path in zip(b.labels, b.results, b.paths):
        cfg, prov = res.get("config") or {}, res.get("provenance") or {}
        ran = [i for i in prov.get("invocations") or [prov] if i.get("episodes_run", 1)]
        revs = []
        for inv in ran:  # the code revisions that ran this run's episodes
            r = (inv.get("git_revision") or "?")[:10] + ("+dirty" if inv.get("git_dirty") else "")
            if r not in revs:
                revs.append(r)
        rev = ", ".join(f"`{r}`" for r in revs) or "?"
        seeds = cfg.get("seeds") or prov.get("seeds") or []
        runs.append([lab, f"`{path}`", str(cfg.get("episodes", "?")), ",".join(map(str, seeds)), str(cfg.get("level", "?")),
                     str(sum(res[e]["errors"] for e in _tasks(res))), rev,
                     _env_hashes(ran, prov)])
    files["table1_success.md"] = (
        _header(cmd, "Table 1: success rate (%)",
                "Mean ± standard deviation across seeds (sample std, ddof=1), as in Table 1 of the paper: for each "
                "seed, a family's success is the mean of its tasks' success rates; per-task numbers with Wilson 95% "
                "intervals are in [tasks.md](tasks.md).")
        + _table(header, rows)
        + "\n## Runs\n\n"
        + _table(["agent", "results", "episodes/task/seed", "seeds", "level", "errors", "git revision", "env code"],
                 runs, ["l"] * 8)
    )

    # ---------------------------------------------------------------- per task
    header = ["task", "domain · family"] + b.labels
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
            row.append(f"{_pct(s['success_rate'])} [{_pct(lo)}, {_pct(hi)}] ({s['successes']}/{s['episodes']})")
        rows.append(row)
    prog = []
    for e in b.order:
        row = [e.split("/")[-1]]
        for res in b.results:
            row.append(_pm(res[e]["progress_mean_over_seeds"], res[e]["progress_std_over_seeds"]) if e in res else "-")
        prog.append(row)
    files["tasks.md"] = (
        _header(cmd, "Success per task",
                "Success rate (%) over all episodes of all seeds, [Wilson 95% interval], (successes/episodes).")
        + _table(header, rows, ["l", "l"] + ["r"] * len(b.labels))
        + "\n## Progress (partial credit, %), mean ± std across seeds\n\n"
        + _table(["task"] + b.labels, prog)
    )

    # ---------------------------------------------------------------- horizon (Fig. 5b)
    parts = []
    for d in b.domains:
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
                row.append(f"{_pct(k / n)} ({k}/{n})" if n else "-")
            rows.append(row)
        parts.append(f"## {DOMAIN_NAMES.get(d, d)}\n\n" + _table(["agent"] + [f"h={h}" for h in horizons], rows))
    files["horizon.md"] = (
        _header(cmd, "Success against horizon length (Fig. 5b)",
                "Success rate (%) of episodes grouped by their horizon (the number of oracle sub-tasks sampled "
                "for the episode), over all tasks of a domain and all seeds, (successes/episodes).")
        + "\n".join(parts)
    )

    # ---------------------------------------------------------------- Table 2 and Table 3
    t2, t3 = [], []
    for lab, res in zip(b.labels, b.results):
        for d in b.domains:
            plans = [res[e]["plans"] for e in b.tasks_of(d) if e in res and "plans" in res[e]]
            if not plans:
                continue
            name = f"{lab} · {DOMAIN_NAMES.get(d, d)}"

            def avg(key: str, plans=plans) -> str:
                vals = [p[key] for p in plans if key in p]
                return f"{sum(vals) / len(vals):.3f}" if vals else "-"

            steps = sum(p["steps"] for p in plans)
            if any("token_accuracy" in p for p in plans):
                tok = [p["token_accuracy"] for p in plans if "token_accuracy" in p]
                t2.append([name, f"{100 * sum(tok) / len(tok):.1f}", avg("semantic_similarity"), str(steps)])
            if any("subgoal_ssim" in p for p in plans):
                t3.append([name, avg("subgoal_ssim"), avg("subgoal_psnr").replace(".000", ".0"), avg("consistency"),
                           str(sum(p.get("image_steps", 0) for p in plans))])
    idf_versions = ", ".join(sorted({f"`{(r.get('provenance') or {}).get('semantic_similarity', '?')}`"
                                     for r in b.results if any("plans" in r[e] for e in _tasks(r))})) or "-"
    files["table2_language.md"] = (
        _header(cmd, "Table 2: accuracy of language planning",
                "For agents that expose plans (`Agent.plan`), each step's sub-instruction against the ground-truth "
                "next sub-instruction computed from the agent's own state.  **Token** (%): 1 - token-level "
                "Levenshtein distance / the longer length.  **Semantic**: TF-IDF cosine of word 1-3-grams "
                "(IDF fitted on oracle sub-instructions), an offline *substitute* for the paper's CLIP text "
                f"similarity (IDF table: {idf_versions}).  Averages over the domain's tasks.")
        + (_table(["agent · domain", "Token ↑", "Semantic ↑", "steps"], t2) if t2 else "No results with language plans.\n")
    )
    files["table3_vision.md"] = (
        _header(cmd, "Table 3: fidelity of vision planning, and language-image consistency (Fig. 5a)",
                "For agents whose plans include subgoal images: **SSIM** and **PSNR** (dB) of each subgoal image "
                "against the ground-truth keyframe (the oracle's next step executed from the agent's state in a "
                "replayed copy of the episode).  These are *substitutes* for the paper's FID, which needs Inception "
                "weights not available offline.  **Consistency**: paired-retrieval agreement, a substitute for "
                "CLIP image-text similarity: the fraction of steps whose sub-instruction and subgoal image pick the "
                "same ground-truth step of the episode (TF-IDF for text, SSIM for images).")
        + (_table(["agent · domain", "SSIM ↑", "PSNR ↑", "consistency ↑", "steps"], t3) if t3
           else "No results with subgoal images yet.\n")
    )

    # ---------------------------------------------------------------- index
    index = [
        ("table1_success.md", "Table 1: success rate per domain and family, mean ± std across seeds"),
        ("tasks.md", "success per task with Wilson 95% intervals; progress"),
        ("horizon.md", "Fig. 5b: success against horizon length"),
        ("table2_language.md", "Table 2: token accuracy and semantic similarity of sub-instructions"),
        ("table3_vision.md", "Table 3: subgoal image fidelity (SSIM/PSNR), Fig. 5a: language-image consistency"),
    ]
    files["README.md"] = (
        _header(cmd, "Leaderboards", "Regenerate with the command above; `tests/test_harness.py` fails if these "
                "files differ from what it produces.")
        + "\n".join(f"- [{f}]({f}): {t}" for f, t in index) + "\n"
    )
    return files


def write(paths: list[str], out: Path) -> list[Path]:
    """Render and write the leaderboard files under ``out``."""
    label = out.as_posix().rstrip("/") + "/"
    files = render(paths, label)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in files.items():
        (out / name).write_text(text)
        written.append(out / name)
    return written
