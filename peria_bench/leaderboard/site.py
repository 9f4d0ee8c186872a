"""The leaderboard as one static web page (issue 21 item 8): ``DIR/site/index.html``.

Written by ``peria-bench leaderboard ... --out DIR`` beside the markdown files.  The page holds
every markdown table of the board (converted from the very text the table modules render, so it
cannot disagree with them), the Fig. 5 PNGs, the legend lines and the stating command, and, per
run, a few of its episodes from the ``episodes.jsonl`` beside its ``results.json``: the
instruction, and a strip of its steps with the run's own plan (sub-instruction; SSIM/PSNR of its
subgoal image, whose pixels are not recorded) beside the ground-truth sub-instruction.  Images that
are committed elsewhere in the repository are shown for what they are: the oracle's gallery picture
of the episode's task (``docs/images/gallery``, ``docs/images/letters``: another layout, not the
episode) and a method's own offline plan figure (``PLAN_FIGURES``).

Self-contained: no script, no font and no link leaves ``site/``; every image is a file that the same
command copies under ``site/``.  Byte-identical for the same inputs (no timestamps, fixed orders).
"""

from __future__ import annotations

import html
import json
import re
import shutil
from pathlib import Path
from typing import Any

from peria_bench.leaderboard import figures, index
from peria_bench.leaderboard.common import DOMAIN_NAMES, Board, agent_name

FILE = index.SITE
SITE = "site"
REPO = Path(__file__).resolve().parents[2]
EPISODES_PER_RUN = 3
MAX_STEPS = 10  # steps shown per episode strip; the rest are counted
#: committed pictures of each domain's tasks (one oracle episode per task), by task name
GALLERIES = ("docs/images/gallery", "docs/images/letters")
#: committed offline figures of a method's plans beside the ground truth, by agent name
PLAN_FIGURES = {
    "peria": ("leaderboards/peria/examples.png",
              "PERIA's plans on two held-out test episodes (offline, every 97th test primitive): the current keyframe, "
              "PERIA's subgoal image with its generated sub-instruction against the gold one, and the ground-truth next "
              "keyframe. Made by <code>python -m peria_agents.peria.examples</code>; not the benchmark episodes below."),
    "susie": ("docs/images/susie/test_edits.png",
              "SuSIE's subgoal edits on test-split primitives (offline): keyframe t, the ground truth at t+1, and SuSIE's "
              "subgoal. Made by <code>python -m baselines.susie.evaluate --figure</code>; not the benchmark episodes below."),
    "cotdiffusion": ("docs/images/cotdiffusion/test_chain.png",
                     "CoTDiffusion on one test episode (offline): the ground truth, the subgoals planned from each true "
                     "keyframe (closed loop) and the chain generated from x0 alone (open loop). Made by "
                     "<code>python -m baselines.cotdiffusion.evaluate --figure</code>; not the benchmark episodes below."),
}
SECTIONS = [(f, t) for f, t in index.INDEX]  # (markdown file, what it holds), in the board's order
STYLE = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0 auto;max-width:1400px;padding:0 1.2em 3em;
color:#1b1b1b;line-height:1.45}
nav{position:sticky;top:0;background:#fff;border-bottom:1px solid #ddd;padding:.4em 0;font-size:.9em;z-index:1}
nav a{margin-right:1em}
h2{border-bottom:2px solid #333;padding-top:.6em}
code{background:#f3f3f3;padding:0 .2em;border-radius:3px;font-size:.9em;overflow-wrap:anywhere}
.scroll{overflow-x:auto}
table{border-collapse:collapse;margin:.6em 0;font-size:.85em}
th,td{border:1px solid #ccc;padding:.2em .5em;vertical-align:top}
th{background:#f0f0f0}
td.r,th.r{text-align:right;white-space:nowrap}
figure{margin:1em 0}
figure img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:.85em;color:#444}
.episode{border:1px solid #ccc;border-radius:6px;padding:.6em;margin:.8em 0}
.episode.ok{border-left:6px solid #2e7d32}
.episode.fail{border-left:6px solid #c62828}
figure.task img{max-height:220px}
.plans img{max-width:min(100%,760px)}
.strip{display:flex;gap:.4em;overflow-x:auto;padding:.3em 0}
.step{flex:0 0 15em;border:1px solid #bbb;border-radius:4px;padding:.3em;font-size:.8em;background:#fafafa}
.step.same{border-color:#2e7d32;background:#f1f8f1}
.step.differs{border-color:#c62828;background:#fdf3f3}
.step b{display:block}
.muted{color:#666;font-size:.85em}
"""


# ----------------------------------------------------------------------------- markdown -> HTML
def inline(text: str) -> str:
    """One line of the boards' markdown (``code``, **bold**, *italic*, [links](x)) as escaped HTML."""
    parts = re.split(r"`([^`]*)`", text)
    out = []
    for k, part in enumerate(parts):
        if k % 2:
            out.append(f"<code>{html.escape(part)}</code>")
            continue
        s = html.escape(part, quote=False)
        s = re.sub(r"\[([^\]]+)\]\(([^)\s]+)\)", lambda m: f'<a href="{_href(m.group(2))}">{m.group(1)}</a>', s)
        s = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", s)
        s = re.sub(r"\*([^*]+)\*", r"<em>\1</em>", s)
        out.append(s)
    return "".join(out)


def _href(target: str) -> str:
    """A board link, pointed inside the page: a markdown file is its section, a figure its copy."""
    if target.endswith(".md"):
        return "#" + _anchor(target)
    if target in figures.FILES:
        return "figures/" + target
    return target.replace('"', "&quot;")


def _anchor(md_file: str) -> str:
    return md_file.rsplit("/", 1)[-1].removesuffix(".md")


def _table(lines: list[str]) -> str:
    def cells(line: str) -> list[str]:
        return [c.strip() for c in line.strip().removeprefix("|").removesuffix("|").split("|")]

    head, seps, rows = cells(lines[0]), cells(lines[1]), [cells(x) for x in lines[2:]]
    cls = [' class="r"' if s.endswith(":") else "" for s in seps]
    out = ['<div class="scroll"><table>', "<thead><tr>" + "".join(f"<th{c}>{inline(h)}</th>" for h, c in zip(head, cls))
           + "</tr></thead>", "<tbody>"]
    out += ["<tr>" + "".join(f"<td{c}>{inline(v)}</td>" for v, c in zip(r, cls)) + "</tr>" for r in rows]
    return "\n".join(out + ["</tbody></table></div>"])


def markdown(text: str, level: int = 2) -> str:
    """The subset of markdown the table modules write (headings, paragraphs, pipe tables, bullet
    lists) as HTML; ``#`` becomes ``<h{level}>``.  The "Generated by" line is left out (the page
    states the command once)."""
    out: list[str] = []
    blocks = re.split(r"\n\s*\n", text.strip("\n"))
    for block in blocks:
        lines = block.splitlines()
        first = lines[0]
        if first.startswith("Generated by `"):
            continue
        if first.startswith("#"):
            hashes = len(first) - len(first.lstrip("#"))
            h = min(6, level + hashes - 1)
            out.append(f"<h{h}>{inline(first.lstrip('#').strip())}</h{h}>")
            lines = lines[1:]
            if not lines:
                continue
        if lines[0].startswith("|"):
            out.append(_table(lines))
        elif all(x.startswith("- ") for x in lines):
            out.append("<ul>\n" + "\n".join(f"<li>{inline(x[2:])}</li>" for x in lines) + "\n</ul>")
        else:
            out.append(f"<p>{inline(' '.join(lines))}</p>")
    return "\n".join(out)


# ----------------------------------------------------------------------------- assets
def task_name(env_id: str) -> str:
    """``PERIA/MoveBlocktoArea-v0`` -> ``MoveBlocktoArea``."""
    return re.sub(r"-v\d+$", "", env_id.split("/")[-1])


def _gallery(task: str) -> Path | None:
    for d in GALLERIES:
        p = REPO / d / f"{task}.png"
        if p.is_file():
            return p
    return None


def episodes(path: str) -> list[dict[str, Any]]:
    """The records of the ``episodes.jsonl`` beside a results file (none: empty)."""
    f = Path(path).parent / "episodes.jsonl"
    if not f.is_file():
        return []
    return [json.loads(line) for line in f.read_text().splitlines() if line.strip()]


def pick(b: Board, records: list[dict[str, Any]], n: int = EPISODES_PER_RUN) -> list[dict[str, Any]]:
    """A few episodes of a run, by a fixed rule: in board task order (then seed, index), the first
    success, the first failure, then the first episodes of tasks not shown yet."""
    order = {e: i for i, e in enumerate(b.order)}
    recs = sorted(records, key=lambda r: (order.get(r["env_id"], len(order)), r["env_id"], int(r.get("run_seed", 0)),
                                          int(r["index"]), str(r.get("level", ""))))
    chosen: list[dict[str, Any]] = []
    for want in (True, False):
        hit = next((r for r in recs if bool(r["success"]) is want), None)
        if hit is not None:
            chosen.append(hit)
    for r in recs:
        if len(chosen) >= n:
            break
        if r["env_id"] not in {c["env_id"] for c in chosen}:
            chosen.append(r)
    return sorted(chosen[:n], key=recs.index)


def assets(b: Board) -> dict[str, Path]:
    """Page-relative name -> committed source of every image the page shows besides the figures."""
    out: dict[str, Path] = {}
    seen: set[str] = set()
    for res, path in zip(b.results, b.paths):
        name = agent_name(res)
        if name in PLAN_FIGURES and name not in seen and (REPO / PLAN_FIGURES[name][0]).is_file():
            out[f"plans/{name}.png"] = REPO / PLAN_FIGURES[name][0]
        seen.add(name)
        for r in pick(b, episodes(path)):
            src = _gallery(task_name(r["env_id"]))
            if src is not None:
                out[f"tasks/{task_name(r['env_id'])}.png"] = src
    return dict(sorted(out.items()))


def write(b: Board, out: Path) -> list[Path]:
    """Copy the page's images under ``out/site/`` (the figures from ``out``, written first), and
    remove images of ours that the page no longer shows."""
    site = out / SITE
    wanted = {f"figures/{f}": out / f for f in figures.FILES} | assets(b)
    for sub in ("figures", "tasks", "plans"):
        for old in sorted((site / sub).glob("*.png")):
            if f"{sub}/{old.name}" not in wanted:
                old.unlink()
    written = []
    for name, src in wanted.items():
        dst = site / name
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dst)
        written.append(dst)
    return written


# ----------------------------------------------------------------------------- the page
def _figure(src: str, alt: str, caption: str, cls: str = "") -> str:
    cls = f' class="{cls}"' if cls else ""
    return (f'<figure{cls}><img src="{html.escape(src)}" alt="{html.escape(alt)}">'
            f"<figcaption>{caption}</figcaption></figure>")


def _step(k: int, s: dict[str, Any]) -> str:
    plan, gt = s.get("subinstruction"), s.get("gt_subinstruction")
    cls = "" if plan is None or gt is None else (" same" if plan == gt else " differs")
    mark = "" if not cls else (" (= ground truth)" if plan == gt else " (differs)")
    img = "".join(f" {key.upper()} {s[key]:.3f}" for key in ("ssim", "psnr") if key in s)
    img = f'<span class="muted">subgoal image vs ground-truth keyframe:{img}</span>' if img else ""
    return (f'<div class="step{cls}"><b>step {s.get("step", k + 1)}{mark}</b>'
            f"plan: {html.escape(plan) if plan else _no_text(s.get('extras') or {})}<br>"
            f"ground truth: {html.escape(gt) if gt else '<em>none (the task was done)</em>'}<br>{img}</div>")


def _no_text(extras: dict[str, Any]) -> str:
    """A plan without a sub-instruction: a skill planner's code (and the sub-task it sits nearest) when
    the run recorded it."""
    if "skill" not in extras:
        return "<em>no sub-instruction</em>"
    near = f" (nearest sub-task: {html.escape(str(extras['nearest']))})" if extras.get("nearest") else ""
    return f"<em>skill {html.escape(str(extras['skill']))}</em>{near}"


def _strip(r: dict[str, Any]) -> str:
    steps = r.get("plan_steps") or []
    if steps:
        what = "the run's own plan at each step beside the ground-truth next sub-instruction"
        cards = [_step(k, s) for k, s in enumerate(steps[:MAX_STEPS])]
        total = len(steps)
    else:
        fed = f" (the {r['planner']} planner fed it)" if r.get("planner") else ""
        what = f"no plan of its own recorded{fed}: the ground-truth sub-instruction at each step"
        gts = r.get("subinstructions") or []
        cards = [f'<div class="step"><b>step {k + 1}</b>{html.escape(t)}</div>' for k, t in enumerate(gts[:MAX_STEPS])]
        total = len(gts)
    more = f' <span class="muted">(first {MAX_STEPS} of {total} steps)</span>' if total > MAX_STEPS else ""
    if not cards:
        return '<p class="muted">No step recorded.</p>'
    return f'<p class="muted">Strip: {what}.{more}</p>\n<div class="strip">' + "".join(cards) + "</div>"


def _episode(r: dict[str, Any], shown: dict[str, Path]) -> str:
    task = task_name(r["env_id"])
    ok = bool(r["success"])
    facts = (f"{DOMAIN_NAMES.get(r.get('domain', ''), r.get('domain', '?'))} · level {r.get('level', '?')} · "
             f"run seed {r.get('run_seed', 0)} · episode {r['index']} (seed {r.get('seed', '?')}) · "
             f"{'success' if ok else 'failure'} · progress {100 * float(r.get('progress', 0)):.0f}% · "
             f"{r.get('steps', '?')} steps for a horizon of {r.get('horizon', '?')}")
    err = f'<p class="muted">error: {html.escape(str(r["error"]))}</p>' if r.get("error") else ""
    pic = ""
    if f"tasks/{task}.png" in shown:
        src = shown[f"tasks/{task}.png"].relative_to(REPO).as_posix()
        pic = (_figure(f"tasks/{task}.png", task, f"The task {html.escape(task)} as the oracle "
               f"plays another layout (seed 0), committed as <code>{html.escape(src)}</code>: not this episode.", "task"))
    return (f'<div class="episode {"ok" if ok else "fail"}"><h4>{html.escape(task)}: '
            f'{"✓" if ok else "✗"}</h4><p>{html.escape(facts)}</p>'
            f"<p>Instruction: <strong>{html.escape(r.get('instruction') or '')}</strong></p>{err}"
            f"{_strip(r)}\n{pic}</div>")


def _runs(b: Board) -> str:
    shown = assets(b)
    out = ['<h2 id="episodes">Episodes</h2>',
           f"<p>Per run, up to {EPISODES_PER_RUN} episodes from the <code>episodes.jsonl</code> beside its results "
           "(in task order: the first success, the first failure, then other tasks). No episode frame or subgoal "
           "image is recorded in these files, so each strip shows the recorded text: the run's plan beside the "
           "ground truth, and the SSIM / PSNR its subgoal image scored. Pictures are committed ones, said as such.</p>"]
    done: set[str] = set()
    for k, (lab, res, path) in enumerate(zip(b.labels, b.results, b.paths)):
        name = agent_name(res)
        out.append(f'<h3 id="run-{k + 1}">{html.escape(lab)}</h3><p class="muted">results: <code>{html.escape(path)}</code></p>')
        if f"plans/{name}.png" in shown and name not in done:
            out.append(_figure(f"plans/{name}.png", f"{name} plans", PLAN_FIGURES[name][1]
                               + f" Committed as <code>{PLAN_FIGURES[name][0]}</code>.", "plans"))
        done.add(name)
        recs = pick(b, episodes(path))
        out += [_episode(r, shown) for r in recs] or ['<p class="muted">No episodes.jsonl beside the results.</p>']
    return "\n".join(out)


def render(b: Board, cmd: str, boards: dict[str, str]) -> str:
    """The page, from the board and the markdown texts its table modules rendered (file -> text)."""
    nav = "".join(f'<a href="#{_anchor(f)}">{html.escape(f.removesuffix(".md"))}</a>' for f, _ in SECTIONS)
    nav += '<a href="#figures">figures</a><a href="#episodes">episodes</a>'
    body = [f'<nav>{nav}</nav>', "<h1>PERIA-Bench leaderboard</h1>",
            f"<p>Generated by <code>{html.escape(cmd)}</code>; do not edit by hand. The tables are those of the "
            "markdown files beside this folder; the page needs no network.</p>",
            "<ul>" + "".join(f'<li><a href="#{_anchor(f)}">{html.escape(f)}</a>: {inline(t)}</li>' for f, t in SECTIONS)
            + "</ul>"]
    for f, _ in SECTIONS:
        body.append(f'<section id="{_anchor(f)}">\n{markdown(boards[f])}\n</section>')
    body.append('<section id="figures"><h2>Figures</h2>'
                + "".join(_figure(f"figures/{f}", t, html.escape(t)) for f, t in index.FIGURES) + "</section>")
    body.append(f"<section>\n{_runs(b)}\n</section>")
    # line 3 states the command, as in the markdown files (escaped, so no "-->" can end the comment early)
    return (f"<!DOCTYPE html>\n<html lang=\"en\">\n<!-- Generated by `{html.escape(cmd)}`; do not edit by hand. -->\n"
            "<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>PERIA-Bench leaderboard</title>\n<style>{STYLE}</style>\n</head>\n<body>\n"
            + "\n".join(body) + "\n</body>\n</html>\n")
