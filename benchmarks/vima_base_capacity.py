"""How many copies of each VIMA dragged shape the PutSame oracle packs into each base.

    .venv/bin/python benchmarks/vima_base_capacity.py [--copies 9]

The dry-run packing (``vima_same.capacity``) is what the episode sampler uses to lower an
episode's matching count to what its base holds, so this table bounds the horizons of
PutSameTextfromGoal / PutSameShapefromGoal per base and shape.  Prints a markdown table; pure
geometry, no simulation (about 3 minutes on 2 CPU cores).
"""

from __future__ import annotations

import argparse

from peria_envs.tasks.vima import same as vima_same
from peria_envs.vima import shapes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=9, help="copies of the shape offered to the base")
    args = ap.parse_args()
    if args.copies < 1:
        ap.error("--copies must be at least 1")
    names = sorted(shapes.DRAGGED_SHAPES)
    bases = list(shapes.BASE_SHAPES)
    print(f"| shape ({args.copies} copies) | " + " | ".join(bases) + " |")
    print("|---|" + "---:|" * len(bases))
    for name in names:
        row = [str(vima_same.capacity(b, [name] * args.copies)) for b in bases]
        print(f"| {name} | " + " | ".join(row) + " |", flush=True)


if __name__ == "__main__":
    main()
