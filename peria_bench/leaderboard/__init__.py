"""``peria-bench leaderboard``: markdown tables in the shape of the paper's Tables 1-3 and Fig. 5.

Input: ``results.json`` files written by ``peria-bench run``.  Output: one markdown file per
table, byte-identical when regenerated from the same files (no timestamps, fixed orders, fixed
number formats), each stating the command that made it.  Nothing here imports the envs: domain,
family and task order come from the results themselves.

One module per table (``table1``, ``tasks``, ``horizon``, ``table2``, ``table3``, ``paired``, ``index``),
each with ``render(board, command) -> str``; ``common`` loads the results into a :class:`Board`.
``figures`` draws Fig. 5 beside them and ``site`` makes ``site/index.html``, a static page of all of
it with a few episodes per run (its images are copied under ``site/`` by :func:`write`).
"""

from __future__ import annotations

from pathlib import Path

from peria_bench.leaderboard import figures, horizon, index, paired, site, table1, table2, table3, tasks
from peria_bench.leaderboard.common import DIRTY_MARK, DOMAIN_NAMES, Board

FILES = ("README.md", "table1_success.md", "tasks.md", "horizon.md", "table2_language.md", "table3_vision.md", "paired.md",
         site.FILE)
TABLES = (table1, tasks, horizon, table2, table3, paired, index)  # the order the files are written in


def _render(b: Board, out_label: str) -> dict[str, str]:
    cmd = "peria-bench leaderboard " + " ".join(b.given_paths) + f" --out {out_label}"
    files = {t.FILE: t.render(b, cmd) for t in TABLES}
    files[site.FILE] = site.render(b, cmd, files)
    return files


def render(paths: list[str | Path], out_label: str = "leaderboards/") -> dict[str, str]:
    """File name -> text (the markdown tables and ``site/index.html``); ``out_label`` is the
    ``--out`` shown in the stated command."""
    return _render(Board(paths), out_label)


def write(paths: list[str | Path], out: Path) -> list[Path]:
    """Render and write the leaderboard files under ``out``: the tables, the figures, and the page
    with the images it shows copied under ``out/site/``."""
    label = out.as_posix().rstrip("/") + "/"
    b = Board(paths)
    files = _render(b, label)
    written = []
    for name, text in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text(text)
        written.append(out / name)
    written += figures.write(b, out)
    return written + site.write(b, out)


__all__ = ["DIRTY_MARK", "DOMAIN_NAMES", "FILES", "Board", "render", "write"]
