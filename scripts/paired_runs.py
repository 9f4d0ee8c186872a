"""Two runs compared over the episodes both played (same seeds, tasks, indices and level):
successes of each, episodes won and lost, the paired difference with its 95 % bootstrap interval
and McNemar's exact p (``peria_bench.leaderboard.paired``, the statistics of the boards' paired.md).

    python scripts/paired_runs.py leaderboards/susie/runs/bb_L1_cw/results.json \\
        leaderboards/susie/runs/bb_L1_editor_cw/results.json
"""

from __future__ import annotations

import argparse

from peria_bench.leaderboard.paired import pair


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python scripts/paired_runs.py", description=__doc__.split("\n\n")[0])
    p.add_argument("a", help="a results.json with episodes.jsonl beside it")
    p.add_argument("b", help="the run to compare it with")
    args = p.parse_args(argv)
    try:
        s = pair(args.a, args.b)
    except ValueError as exc:
        p.error(str(exc))
    print(f"{s['n']} paired episodes: {s['successes_a']} against {s['successes_b']} successes, "
          f"{s['wins']} won / {s['losses']} lost, diff {100 * s['diff']:+.1f} points "
          f"[{100 * s['lo']:+.1f}, {100 * s['hi']:+.1f}], McNemar p = {s['p']:.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
