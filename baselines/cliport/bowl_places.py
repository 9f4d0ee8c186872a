"""Where an actor's places land on the steps whose place is a bowl: on the named bowl, on another
bowl (and whether it is the bowl of the *picked* block's colour, the sign of a place head reading
the pick phrase), on a block, or on the table.  Offline, on a dataset split, from the stored
privileged annotations (``region_scores.annotations``); docs/cliport.md, "phrase roles".

    python -m baselines.cliport.bowl_places cliport/language_xattn --data runs/data/blocks_bowls
"""

from __future__ import annotations

import argparse
import collections
import json

import torch

from baselines.cliport.data import CLIPortSteps
from baselines.cliport.offline_eval import predictions
from baselines.cliport.region_scores import annotations, nearest, on_footprint
from baselines.cliport.word_analysis import phrases
from peria_agents.components.actor.model import CLIPort
from peria_envs.camera import TopCamera

KINDS = ("named bowl", "other bowl, the picked block's colour", "other bowl", "a block", "table")


def landing(ann: dict, action, place_xy: tuple[float, float]) -> str:
    """One of :data:`KINDS` for a predicted place (table frame) on a step whose target is a bowl."""
    objects = ann["objects"]
    picked = nearest(objects, float(action[0]), float(action[1]))
    target = nearest(objects, float(action[3]), float(action[4]), exclude=picked["id"])
    hit = [o for o in objects if o["id"] != picked["id"] and on_footprint(o, *place_xy)]
    if any(o["id"] == target["id"] for o in hit):
        return KINDS[0]
    bowls = [o for o in hit if o["kind"] == "bowl"]
    if bowls:
        return KINDS[1] if bowls[0]["color"] == picked["color"] else KINDS[2]
    return KINDS[3] if hit else KINDS[4]


def count(model: CLIPort, ds: CLIPortSteps) -> dict[str, int]:
    """Landing counts over the split's steps whose place phrase names a bowl."""
    steps = [i for i, s in enumerate(ds.subinstructions) if "bowl" in phrases(s.strip().rstrip("."))[1]]
    anns, actions = annotations(ds)
    _, pt = predictions(model, ds)
    cam = TopCamera(*ds.cfg.image_size)
    out = collections.Counter({k: 0 for k in KINDS})
    for i in steps:
        height = ds.height[i, 0].numpy() if ds.cfg.depth else None
        out[landing(anns[i], actions[i], cam.table_of(int(pt[i, 0]), int(pt[i, 1]), height))] += 1
    return dict(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.cliport.bowl_places", description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoint", help="a CLIPort checkpoint (name or folder) with a text condition")
    p.add_argument("--data", required=True, help="dataset folder(s), comma-separated")
    p.add_argument("--split", default="test")
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    from peria_agents import checkpoints

    model = CLIPort.load(checkpoints.resolve(a.checkpoint))
    ds = CLIPortSteps([d for d in a.data.split(",") if d], model.cfg, split=a.split)
    print(json.dumps({"checkpoint": a.checkpoint, "split": a.split, "landings": count(model, ds)}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
