"""The leaderboard's web page (issue 21 item 8): ``peria-bench leaderboard ... --out DIR`` writes
``DIR/site/index.html`` with every table, the figures and a few episodes per run, self-contained and
byte-identical when rebuilt; the slow tier opens the committed pages in headless Chromium."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

from peria_bench import leaderboard
from peria_bench.leaderboard import site

REPO = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"
#: a method with a plan figure and image plans, one without plans, and the privileged oracle
RUNS = ["leaderboards/peria/runs/bb_L1/results.json", "leaderboards/cliport/runs/e2e/results.json",
        "results/leaderboard/oracle_blocks_bowls_L1/results.json"]
VOID = {"meta", "img", "br", "hr", "link", "input", "source", "col", "wbr"}


class Page(HTMLParser):
    """Tags, image sources, link targets and ids of a page; fails on unbalanced tags."""

    def __init__(self, text: str):
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.count: dict[str, int] = {}
        self.srcs: list[str] = []
        self.hrefs: list[str] = []
        self.ids: set[str] = set()
        self.feed(text)
        self.close()
        assert not self.stack, f"unclosed tags: {self.stack}"

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.count[tag] = self.count.get(tag, 0) + 1
        for key, into in (("src", self.srcs), ("href", self.hrefs)):
            if a.get(key) is not None:
                into.append(a[key])
        if a.get("id"):
            self.ids.add(a["id"])
        if tag not in VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, f"</{tag}> closes {self.stack[-1:]}"
        self.stack.pop()


def _md_tables(folder: Path) -> int:
    """Pipe tables in the board's markdown files (one separator line each)."""
    return sum(len(re.findall(r"^\| (?:-+:?|---:)(?: \| (?:-+:?|---:))* \|$", (folder / f).read_text(), re.M))
               for f, _ in site.SECTIONS)


def _check_page(folder: Path) -> Page:
    """What any board's page must be: parsed, every table of the board, images that resolve under
    site/ (or PNG data URIs), in-page links that land, nothing from the network."""
    text = (folder / site.FILE).read_text()
    assert not re.search(r"https?://|//[a-z0-9.-]+\.[a-z]{2,}/", text, re.I), "a network reference"
    assert "<script" not in text and "<link" not in text and "@import" not in text and "url(" not in text
    page = Page(text)
    assert page.count.get("table", 0) == _md_tables(folder) > 0
    assert page.srcs and len(page.srcs) == page.count["img"]
    for src in page.srcs:
        if src.startswith("data:"):
            import base64

            assert src.startswith("data:image/png;base64,") and base64.b64decode(src.split(",", 1)[1])[:8] == PNG
            continue
        f = (folder / "site" / src).resolve()
        assert f.is_relative_to((folder / "site").resolve()) and f.is_file(), src
        assert f.read_bytes()[:8] == PNG, src
    for href in page.hrefs:
        assert href.startswith("#") and href[1:] in page.ids or (folder / "site" / href).is_file(), href
    return page


def _write(runs: list[str], where: Path) -> list[Path]:
    """``peria-bench leaderboard RUNS --out board/`` run in ``where`` (so two builds state one command)."""
    where.mkdir(parents=True, exist_ok=True)
    cwd = os.getcwd()
    os.chdir(where)
    try:
        return [where / p for p in leaderboard.write([str(REPO / r) for r in runs], Path("board"))]
    finally:
        os.chdir(cwd)


def test_site_holds_every_table_and_image_and_rebuilds_byte_identically(tmp_path):
    first = _write(RUNS, tmp_path / "a")
    _write(RUNS, tmp_path / "b")
    board_a, board_b = tmp_path / "a" / "board", tmp_path / "b" / "board"
    assert board_a / site.FILE in first
    page = _check_page(board_a)
    text = (board_a / site.FILE).read_text()
    a, b = sorted(board_a.rglob("*")), sorted(board_b.rglob("*"))
    assert [p.relative_to(board_a) for p in a] == [p.relative_to(board_b) for p in b]
    for p in a:
        if p.is_file():
            assert p.read_bytes() == (board_b / p.relative_to(board_a)).read_bytes(), p.name
    # the command, the legend, the figures, the plan figure and one heading and episodes per run
    assert "--out board/</code>" in text and "‡privileged: the agent declared" in text
    assert {f"figures/{f}" for f in leaderboard.figures.FILES} | {"plans/peria.png"} <= set(page.srcs)
    assert page.count["h3"] >= len(RUNS) and text.count('<div class="episode ') == 3 * len(RUNS)
    assert "(differs)" in text and "SSIM 0." in text  # PERIA's own plans beside the ground truth
    assert "no plan of its own recorded" in text  # CLIPort e2e exposes none
    assert "[site/index.html](site/index.html)" in (board_a / "README.md").read_text()


def test_a_rebuild_removes_the_images_the_page_no_longer_shows(tmp_path):
    _write(RUNS[:1], tmp_path)
    stale = tmp_path / "board" / "site" / "plans" / "old.png"
    stale.write_bytes(PNG)
    _write(RUNS[1:2], tmp_path)
    assert not stale.exists() and not (tmp_path / "board" / "site" / "plans" / "peria.png").exists()
    _check_page(tmp_path / "board")


def test_markdown_subset_converts_and_escapes():
    out = site.markdown("# T <x>\n\nGenerated by `cmd`; do not edit by hand.\n\nSee [tasks.md](tasks.md), **b** *i* "
                        "`a<b>` & [fig](fig5b_horizon.png).\n\n| a | n |\n| --- | ---: |\n| `x` | 1 |\n\n- one\n- two\n")
    assert out.startswith("<h2>T &lt;x&gt;</h2>") and "Generated by" not in out
    assert '<a href="#tasks">tasks.md</a>' in out and "<strong>b</strong> <em>i</em>" in out
    assert "<code>a&lt;b&gt;</code> &amp; " in out and '<a href="figures/fig5b_horizon.png">fig</a>' in out
    assert '<th class="r">n</th>' in out and "<li>two</li>" in out
    assert site.task_name("PERIA/MoveBlocktoArea-v0") == "MoveBlocktoArea"


def test_a_skill_plan_shows_its_code_and_nearest_sub_task():
    step = {"step": 2, "subinstruction": None, "gt_subinstruction": "put the <red> block in the bowl",
            "extras": {"skill": 7, "nearest": "pick up & place in a bowl"}}
    card = site._step(1, step)
    assert "<em>skill 7</em> (nearest sub-task: pick up &amp; place in a bowl)" in card
    assert "put the &lt;red&gt; block" in card and "no sub-instruction" not in card
    assert "<em>no sub-instruction</em>" in site._step(0, {"subinstruction": None, "gt_subinstruction": "x"})


def _committed_boards() -> list[Path]:
    return sorted(r.parent for r in (REPO / "leaderboards").rglob("README.md")
                  if "Generated by `peria-bench leaderboard" in r.read_text())


@pytest.mark.parametrize("folder", _committed_boards(), ids=lambda p: p.relative_to(REPO).as_posix())
def test_committed_sites_are_whole(folder):
    """Every committed board has its page, with its images committed beside it as the command
    copies them (the page's text itself is checked by tests/test_harness.py)."""
    page = _check_page(folder)
    for src in page.srcs:
        if src.startswith("figures/"):
            assert (folder / "site" / src).read_bytes() == (folder / src.split("/", 1)[1]).read_bytes(), src


# ----------------------------------------------------------------------------- slow: a real browser
CHECK = """<script>
window.addEventListener("load", () => {
  const imgs = [...document.images].map(i => [i.getAttribute("src"), i.complete && i.naturalWidth > 0]);
  const tables = [...document.querySelectorAll("table")].map(t => t.rows.length > 1 && t.offsetHeight > 0);
  const videos = [...document.querySelectorAll("video")].map(v => [v.currentSrc, v.readyState >= 1]);
  const pre = document.createElement("pre");
  pre.id = "peria-check";
  pre.textContent = JSON.stringify({imgs, tables, videos});
  document.body.appendChild(pre);
});
</script>
"""


def chromium() -> str | None:
    """A Chromium (or Chrome) binary: ``$PERIA_CHROMIUM``, else the first found on PATH."""
    names = [os.environ.get("PERIA_CHROMIUM", ""), "chromium", "chromium-browser", "google-chrome",
             "google-chrome-stable", "headless_shell"]
    return next((shutil.which(n) for n in names if n and shutil.which(n)), None)


@pytest.mark.slow
@pytest.mark.parametrize("folder", _committed_boards(), ids=lambda p: p.relative_to(REPO).as_posix())
def test_committed_site_loads_in_headless_chromium(folder, tmp_path):
    binary = chromium()
    if binary is None:
        pytest.skip("no chromium binary on PATH (apt-get install chromium, or set PERIA_CHROMIUM)")
    shutil.copytree(folder / "site", tmp_path / "site")
    page = tmp_path / "site" / "index.html"
    text = page.read_text()
    page.write_text(text.replace("</body>", CHECK + "</body>"))  # a copy: the committed page has no script
    cmd = [binary, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}",
           "--virtual-time-budget=20000", "--dump-dom", page.as_uri()]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=180).stdout
    m = re.search(r'<pre id="peria-check">(.*?)</pre>', dom, re.S)
    assert m, f"the page's load event never fired; chromium printed {dom[:300]!r}"
    got = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&").replace("&lt;", "<").replace("&gt;", ">"))
    want = Page(text)
    assert len(got["imgs"]) == want.count["img"] and [s for s, ok in got["imgs"] if not ok] == []
    assert len(got["tables"]) == want.count["table"] == _md_tables(folder) and all(got["tables"])
    assert [s for s, ok in got["videos"] if not ok] == []
