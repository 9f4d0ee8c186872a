"""Compare the episodes of two runs step for step: ``python scripts/compare_episodes.py RUN_A RUN_B``.

RUN_A and RUN_B are run folders (holding ``episodes.jsonl``) or the files themselves. Episodes are
matched on (env id, run seed, index); for every episode present in both, the outcome fields
(success, steps, horizon, progress, sub-instructions, error) must be equal. Prints one line per
differing episode and a summary; exits 1 when any episode differs, 2 when none are shared. Used to
show that a refactor leaves committed results unchanged (the same command on the old and the new
code, or a committed run against a replay).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

FIELDS = ("success", "steps", "horizon", "progress", "subinstructions", "error")


def load(path: str) -> dict[tuple[str, int, int], dict]:
    p = Path(path)
    if p.is_dir():
        p = p / "episodes.jsonl"
    out = {}
    for line in p.read_text().splitlines():
        try:
            r = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by a kill
        out[(r["env_id"], int(r.get("run_seed", 0)), int(r["index"]))] = r
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--fields", default=",".join(FIELDS), help="comma-separated episode fields to compare")
    args = ap.parse_args(argv)
    a, b = load(args.a), load(args.b)
    fields = [f for f in args.fields.split(",") if f]
    shared = sorted(set(a) & set(b))
    if not shared:
        print(f"no episode is in both ({len(a)} and {len(b)} episodes)")
        return 2
    differ = 0
    for key in shared:
        diffs = [f for f in fields if a[key].get(f) != b[key].get(f)]
        if diffs:
            differ += 1
            print(f"{key[0]} seed {key[1]} #{key[2]}: " + "; ".join(f"{f} {a[key].get(f)!r} vs {b[key].get(f)!r}" for f in diffs))
    print(f"{len(shared) - differ}/{len(shared)} shared episodes identical in {', '.join(fields)} "
          f"({len(a) - len(shared)} only in A, {len(b) - len(shared)} only in B)")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
