"""Every derived set (scene / action / demonstration captions, VQA) of some collections, as one JSON
file, to check that a refactor of ``peria_envs.captions`` or ``peria_envs.vqa`` changes no text.

    python scripts/derived_snapshot.py /tmp/before.json runs/data/letters:train,test runs/data/blocks_bowls:test
    # ... refactor ...
    python scripts/derived_snapshot.py /tmp/after.json runs/data/letters:train,test runs/data/blocks_bowls:test
    cmp /tmp/before.json /tmp/after.json
"""

from __future__ import annotations

import argparse
import json

from peria_data import derived


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("out", help="the JSON file to write")
    p.add_argument("collections", nargs="+", help="FOLDER:SPLIT[,SPLIT...] (a peria-bench collect folder)")
    args = p.parse_args(argv)
    out = {}
    for spec in args.collections:
        root, _, splits = spec.partition(":")
        for split in (splits or "train,test").split(","):
            for kind in ("scene", "action", "demonstration", "vqa"):
                out[f"{root}:{split}:{kind}"] = derived.build(kind, root, split)
    with open(args.out, "w") as f:
        json.dump(out, f, sort_keys=True, default=str)
    print({k: len(v) for k, v in out.items()})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
