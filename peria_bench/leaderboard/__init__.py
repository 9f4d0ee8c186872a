"""``peria-bench leaderboard``: markdown tables in the shape of the paper's Tables 1-3 and Fig. 5.

Input: ``results.json`` files written by ``peria-bench run``.  Output: one markdown file per
table, byte-identical when regenerated from the same files (no timestamps, fixed orders, fixed
number formats), each stating the command that made it.  Nothing here imports the envs: domain,
family and task order come from the results themselves.

One module per table (``table1``, ``tasks``, ``horizon``, ``table2``, ``table3``, ``paired``, ``index``),
each with ``render(board, command) -> str``; ``common`` loads the results into a :class:`Board`.
"""

from __future__ import annotations

from pathlib import Path

from peria_bench.leaderboard import figures, horizon, index, paired, table1, table2, table3, tasks
from peria_bench.leaderboard.common import DIRTY_MARK, DOMAIN_NAMES, Board

FILES = ("README.md", "table1_success.md", "tasks.md", "horizon.md", "table2_language.md", "table3_vision.md", "paired.md")
TABLES = (table1, tasks, horizon, table2, table3, paired, index)  # the order the files are written in


def render(paths: list[str | Path], out_label: str = "leaderboards/") -> dict[str, str]:
    """File name -> markdown text; ``out_label`` is the ``--out`` shown in the stated command."""
    b = Board(paths)
    cmd = "peria-bench leaderboard " + " ".join(b.given_paths) + f" --out {out_label}"
    return {t.FILE: t.render(b, cmd) for t in TABLES}


def write(paths: list[str], out: Path) -> list[Path]:
    """Render and write the leaderboard files under ``out``."""
    label = out.as_posix().rstrip("/") + "/"
    files = render(paths, label)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in files.items():
        (out / name).write_text(text)
        written.append(out / name)
    return written + figures.write(Board(paths), out)


__all__ = ["DIRTY_MARK", "DOMAIN_NAMES", "FILES", "Board", "render", "write"]
