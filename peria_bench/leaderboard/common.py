"""What every table shares: loading results, labels, number formats, markdown tables, the header."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

from peria_bench import metrics
from peria_bench.results_schema import RESULTS_SCHEMA, problem
from peria_envs import registration

DOMAIN_NAMES = {"blocks_bowls": "Blocks&Bowls", "letters": "Letters", "vima": "VIMA-BENCH"}
DIRTY_MARK = " †dirty"
PRIVILEGED_MARK = " ‡privileged"
SEGMENTATION_MARK = " ‡segmentation"
APART_ROW = "*ranked apart: saw ground truth (‡)*"
#: what each ground-truth mark means, as the legends say it
GROUND_TRUTH_LEGEND = {
    PRIVILEGED_MARK: ("the agent declared `AgentSpec(privileged=True)` and read the env's full `info`, including the "
                      "privileged `annotations` (object poses, relations, the oracle's next step) and `success` / "
                      "`progress`: a reference, not a competitor"),
    SEGMENTATION_MARK: ("the agent's observations included the simulator's ground-truth segmentation masks "
                        "(`AgentSpec(segmentation=True)`)"),
}


class ResultsFileError(ValueError):
    """A results file that cannot be read or is not a ``peria-bench-results/1`` file (one line)."""


def load(path: str | Path) -> tuple[str, dict[str, Any]]:
    """A results file, validated against the schema; :class:`ResultsFileError` names the file and the problem."""
    p = Path(path)
    if p.is_dir():
        p = p / "results.json"
    try:
        res = json.loads(p.read_text())
    except OSError as exc:
        raise ResultsFileError(f"{p.as_posix()}: cannot read it ({exc.strerror or exc})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ResultsFileError(f"{p.as_posix()}: not JSON ({str(exc).splitlines()[0]})") from None
    wrong = problem(res)
    if wrong:
        raise ResultsFileError(f"{p.as_posix()}: not a {RESULTS_SCHEMA} results file: {wrong}")
    return p.as_posix(), res


def tasks(res: dict[str, Any]) -> list[str]:
    """Env ids of a results file, in the run's task order."""
    ids = [k for k in res if "/" in k]
    order = (res.get("config") or {}).get("env_ids") or []
    return [e for e in order if e in ids] + sorted(e for e in ids if e not in order)


def agent_name(res: dict[str, Any]) -> str:
    """The run's agent as users type it: a ``package.module:Class`` that is a registered agent's
    entry point reads as that agent's name (runs made before the agent was registered)."""
    cfg = res.get("config") or {}
    name = str(cfg.get("agent") or (res.get("provenance") or {}).get("agent") or "agent")
    if ":" in name:
        from peria_bench import agents

        for registered, target in agents.available().items():
            if target == name:
                return registered
    return name


#: the ablations a checkpoint's folder name declares (``peria/blocks_bowls_no_vision``): key, what it removes
ABLATIONS = (("no_perception", "w/o perceive pretrain"), ("no_vision", "w/o vision planning"),
             ("no_consistency", "w/o alignment"), ("_k1", "K = 1 [IMG]"), ("_k2", "K = 2 [IMG]"),
             ("_k8", "K = 8 [IMG]"))


def ablation(res: dict[str, Any]) -> str | None:
    """What the run's checkpoint leaves out (``"w/o vision planning"``), from its folder's name; ``None``
    for a full method."""
    name = Path(str((res.get("config") or {}).get("checkpoint") or "")).name.replace("-", "_")
    return next((what for key, what in ABLATIONS if key in name), None)


def label(res: dict[str, Any]) -> str:
    """Agent name, the ablation its checkpoint declares, planner, extra agent arguments
    (``--agent-arg``), checkpoint hash prefix and the level its episodes ran at."""
    cfg = res.get("config") or {}
    prov = res.get("provenance") or {}
    label = agent_name(res)
    if what := ablation(res):
        label += f" {what}"
    if cfg.get("planner"):
        label += f" + {cfg['planner']}"
    kwargs = cfg.get("agent_kwargs") or {}
    if kwargs:
        label += " [" + ", ".join(f"{k}={v}" for k, v in sorted(kwargs.items())) + "]"
    sha = prov.get("checkpoint_sha256")
    if sha:
        label += f" @{sha[:8]}"
    return label + f" ({cfg.get('level', 'train')})"


def ground_truth_marks(res: dict[str, Any]) -> list[str]:
    """The marks of a run whose agent saw ground truth: its spec (as the run recorded it) declared
    ``privileged`` (the full ``info`` with the annotations) and/or ``segmentation`` (simulator masks)."""
    spec = (res.get("provenance") or {}).get("agent_spec") or {}
    return [m for m, key in ((PRIVILEGED_MARK, "privileged"), (SEGMENTATION_MARK, "segmentation")) if spec.get(key)]


def pct(x: float) -> str:
    return f"{100 * x:.1f}"


def pm(m: float, s: float) -> str:
    return f"{100 * m:.1f} ± {100 * s:.1f}"


def table(header: list[str], rows: list[list[str]], align: list[str] | None = None) -> str:
    align = align or ["l"] + ["r"] * (len(header) - 1)
    sep = ["---:" if a == "r" else "---" for a in align]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(sep) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def disambiguate(labels: list[str], results: list[dict[str, Any]]) -> list[str]:
    """Labels that several runs share get the commit each run was made at (``[git 1a2b3c4]``) when
    that tells them apart (a default checkpoint that changed between commits), else their
    position (``[2]``)."""
    out = list(labels)
    for lab in set(labels):
        idx = [i for i, x in enumerate(labels) if x == lab]
        if len(idx) < 2:
            continue
        revs = [str((results[i].get("provenance") or {}).get("git_revision") or "")[:7] for i in idx]
        unique = all(revs) and len(set(revs)) == len(revs)
        for i, rev in zip(idx, revs):
            out[i] = f"{lab} [git {rev}]" if unique else f"{lab} [{i + 1}]"
    return out


class Board:
    """The loaded results and the domain/family/task structure they share."""

    def __init__(self, paths: list[str | Path]):
        loaded = [load(p) for p in paths]  # every file is checked before anything is rendered
        if not loaded:
            raise ValueError("no results given")
        #: the paths as given (the stated command); rows follow ``self.paths``
        self.given_paths = [name for name, _ in loaded]
        # runs whose agent saw ground truth are ranked apart: after the others, in the order given
        order = sorted(range(len(loaded)), key=lambda i: bool(ground_truth_marks(loaded[i][1])))
        self.paths = [loaded[i][0] for i in order]
        self.results = [loaded[i][1] for i in order]
        self.labels = [label(r) for r in self.results]
        self.labels = disambiguate(self.labels, self.results)
        self.diffs = [diff_hashes(r) for r in self.results]
        self.labels = [lab + DIRTY_MARK if d else lab for lab, d in zip(self.labels, self.diffs)]
        self.marks = [ground_truth_marks(r) for r in self.results]
        self.labels = [lab + "".join(m) for lab, m in zip(self.labels, self.marks)]
        self.order: list[str] = []
        self.meta: dict[str, tuple[str, str]] = {}
        for res in self.results:
            for e in tasks(res):
                if e not in self.meta:
                    self.order.append(e)
                    # the catalog's family (the paper's columns) over the one a results file recorded:
                    # committed runs regroup when a task's family is renamed, with no rerun
                    family = registration.family_of(e) or res[e].get("family") or "other"
                    self.meta[e] = (res[e].get("domain") or "other", family)
        self.domains: list[str] = []
        self.families: dict[str, list[str]] = defaultdict(list)
        for e in self.order:
            d, f = self.meta[e]
            if d not in self.domains:
                self.domains.append(d)
            if f not in self.families[d]:
                self.families[d].append(f)

    def legend(self) -> str:
        """The lines explaining the marks rows carry (dirty tree, ground truth seen), else nothing."""
        lines = []
        marked = [f"{lab.split(DIRTY_MARK)[0]}: " + ", ".join(f"`{h[:12]}`" for h in d)
                  for lab, d in zip(self.labels, self.diffs) if d]
        if marked:
            lines.append(DIRTY_MARK.strip() + ": a row whose episodes ran on a working tree with uncommitted changes "
                         "(its git revision alone does not reproduce them); sha256 of `git diff HEAD` per row: "
                         + "; ".join(marked) + ".")
        for mark, text in GROUND_TRUTH_LEGEND.items():
            if any(mark in m for m in self.marks):
                lines.append(f"{mark.strip()}: {text}; such rows are ranked apart, below the others.")
        return "".join("\n" + line + "\n" for line in lines)

    def apart(self, i: int) -> bool:
        """Whether run ``i`` saw ground truth (ranked apart)."""
        return bool(self.marks[i])

    def grouped(self, rows: list[list[str]], apart: list[bool]) -> list[list[str]]:
        """Table rows with a group line before the first row of the runs that saw ground truth."""
        out: list[list[str]] = []
        for k, (row, a) in enumerate(zip(rows, apart)):
            if a and k and not apart[k - 1]:
                out.append([APART_ROW] + [""] * (len(row) - 1))
            out.append(row)
        return out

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


def ran_invocations(res: dict[str, Any]) -> list[dict[str, Any]]:
    """The invocations that ran this run's episodes (older files: the provenance block itself)."""
    prov = res.get("provenance") or {}
    return [i for i in prov.get("invocations") or [prov] if i.get("episodes_run", 1)]


def diff_hashes(res: dict[str, Any]) -> list[str]:
    """sha256 of the uncommitted changes (``git diff HEAD``) of a dirty tree that ran episodes of
    this run, as recorded by ``peria-bench run``; empty for committed code (and for results written
    before the diff was recorded)."""
    prov = res.get("provenance") or {}
    found = [i.get("git_diff_sha256") for i in ran_invocations(res)] + [prov.get("git_diff_sha256")]
    return list(dict.fromkeys(h for h in found if h))


def env_hashes(ran: list[dict[str, Any]], prov: dict[str, Any]) -> str:
    """sha256 prefixes of the env code that ran the episodes (else: when results.json was written)."""
    hashes = [i["env_code_sha256"][:12] for i in ran if i.get("env_code_sha256")]
    if not hashes:
        hashes = [(prov.get("envs") or {}).get("env_code_sha256", "?")[:12] + " (at summary)"]
    return ", ".join(f"`{h}`" for h in dict.fromkeys(hashes))


def header(cmd: str, title: str, what: str) -> str:
    return f"# {title}\n\nGenerated by `{cmd}`; do not edit by hand.\n\n{what}\n\n"
