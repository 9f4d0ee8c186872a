"""The board's README: the list of its tables."""

from __future__ import annotations

from peria_bench.leaderboard.common import Board, header

FILE = "README.md"
INDEX = [
    ("table1_success.md", "Table 1: success rate per domain and family, mean ± std across seeds"),
    ("tasks.md", "success per task with Wilson 95% intervals; progress"),
    ("horizon.md", "Fig. 5b: success against horizon length"),
    ("table2_language.md", "Table 2: token accuracy and semantic similarity of sub-instructions"),
    ("table3_vision.md", "Table 3: subgoal image fidelity (SSIM/PSNR), Fig. 5a: language-image consistency"),
    ("paired.md", "PERIA against each other run over the same episodes: paired differences and McNemar tests"),
]


SITE = "site/index.html"
FIGURES = [
    ("fig5a_consistency.png", "Fig. 5a: language-image consistency of the plans"),
    ("fig5b_horizon.png", "Fig. 5b: success against horizon length"),
    ("fig5c_levels.png", "Fig. 5c: success at L1 / L2 / L3"),
]


def render(b: Board, cmd: str) -> str:
    return (
        header(cmd, "Leaderboards", "Regenerate with the command above; `tests/test_harness.py` fails if these "
               "files differ from what it produces.")
        + "\n".join(f"- [{f}]({f}): {t}" for f, t in INDEX) + "\n"
        + "\nFigures (PNG, drawn from the same results by the same command):\n\n"
        + "\n".join(f"- [{f}]({f}): {t}" for f, t in FIGURES) + "\n"
        + f"\nWeb page: [{SITE}]({SITE}): all of the above and a few episodes per run (each run's plans beside the "
        "ground truth) in one static page that needs no network; open it in a browser.\n"
    )
