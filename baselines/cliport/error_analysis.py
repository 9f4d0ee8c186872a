"""Where do CLIPort actors go wrong, side by side?  Offline pick / place accuracy on a dataset's test
split, grouped by what the step's sub-instruction asks: the word types that name the object to pick
(``word_analysis.word_types``: colour, size, position, letter), the kind of place it names (bowl,
area, corner, side, zone, on a block, beside a letter) and whether the picked object's colour alone
names it in the scene (from the stored annotation), for several actors on the same steps, goal-image
actors included (``word_analysis`` probes one text-reading actor's sensitivity to its words):

    python -m baselines.cliport.error_analysis cliport/language_shared cliport/goal --data runs/data/blocks_bowls

A language actor that is right when the object is named by colour alone but wrong once a size or an
area decides it has not grounded those words; a goal actor's row on the same steps says how hard
the steps are when the answer is shown instead of said.  Each actor is scored twice: within 1 pixel
of the oracle's pick and place, and by object and region (``region_scores``: on the right block, in
the named area or on the named bowl or block), which is what the closed-loop success check accepts.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np
import torch

from baselines.cliport.data import CLIPortSteps
from baselines.cliport.offline_eval import KEYS, aggregate, predictions, step_scores
from baselines.cliport.region_scores import REGION_KEYS, annotations, nearest, region_scores
from baselines.cliport.word_analysis import phrases, word_types
from peria_agents.components.actor.model import CLIPort

PLACES = (("bowl", "a bowl"), ("zone", "a zone"), ("right of", "beside a letter"), ("corner", "a corner"),
          ("area", "an area"), ("side", "a side"), ("block", "on a block"))


def pick_kind(subinstruction: str) -> str:
    """The word types naming the object to pick (``"colour + size + position"``, ``"colour + letter"``);
    ``"other wording"`` for a sentence with no place phrase (``word_analysis.phrases``)."""
    pick, place = phrases(subinstruction.strip().rstrip("."))
    return " + ".join(word_types(pick)) if place else "other wording"


def place_kind(subinstruction: str) -> str:
    """What the sub-instruction's place phrase names (bowl, zone, a spot beside a letter, corner, area,
    side, a block)."""
    _, place = phrases(subinstruction.strip().rstrip("."))
    if not place:
        return "other wording"
    return next((name for word, name in PLACES if re.search(rf"\b{word}\b", place)), "other place")


def pick_colour(ann: dict, action: np.ndarray) -> str:
    """Whether the picked object's colour alone names it in the scene: ``"colour names it"``, or
    ``"colour shared"`` when another object of its kind has that colour too (then the size, position
    or letter word must decide). The picked object is the one nearest the oracle's pick point."""
    objects = ann.get("objects", [])
    target = nearest(objects, float(action[0]), float(action[1]))
    if target is None:
        return "no objects"
    twins = [o for o in objects if o is not target and o.get("kind") == target.get("kind")
             and o.get("color") == target.get("color")]
    return "colour shared" if twins else "colour names it"


def analyse(models: dict[str, CLIPort], ds: CLIPortSteps) -> dict[str, dict[str, dict[str, dict[str, float]]]]:
    """``{actor: {"pick_kind" | "place_kind" | "pick_colour": {group: accuracy row}}}`` over the same
    steps."""
    subs = ds.subinstructions
    stored = annotations(ds)  # read once, for the grouping and every actor's region scores
    groups = {"pick_kind": [pick_kind(s) for s in subs], "place_kind": [place_kind(s) for s in subs],
              "pick_colour": [pick_colour(a, x) for a, x in zip(*stored)]}
    out, cfg = {}, ds.cfg
    try:
        for name, model in models.items():
            ds.cfg = model.cfg  # its text field (prompt, sub-instruction or none); same size and depth
            preds = predictions(model, ds)
            pixel = step_scores(model, ds, preds=preds)
            scores = [p + r for p, r in zip(pixel, region_scores(ds, preds, pixel, stored))]
            out[name] = {g: aggregate(scores, labels, KEYS + REGION_KEYS) for g, labels in groups.items()}
    finally:
        ds.cfg = cfg
    return out


def table(res: dict, field: str, region: bool = False) -> str:
    """Markdown: one row per group, one column per actor; ``region``: the object / region score
    (``region_scores``) instead of the 1-pixel one."""
    names = list(res)
    groups = sorted({g for r in res.values() for g in r[field]}, key=lambda g: (g == "all", g))
    key = ("pick_object" if region else "pick") if field.startswith("pick") else ("place_region" if region else "place")
    head = f"| {field.replace('_', ' ')} | steps | " + " | ".join(f"{n} {key}" for n in names) + " |"
    lines = [head, "|" + " --- |" * (2 + len(names))]
    for g in groups:
        first = res[names[0]][field][g]
        lines.append(f"| {g} | {first['steps']} | " + " | ".join(f"{res[n][field][g][key]:.2f}" for n in names) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.cliport.error_analysis", description=__doc__.split("\n")[0])
    p.add_argument("checkpoints", nargs="+", help="CLIPort checkpoints (names or folders), scored on the same steps")
    p.add_argument("--data", required=True, help="dataset folder(s), comma-separated")
    p.add_argument("--split", default="test")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default=None, help="write the tables as JSON here")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    from peria_agents import checkpoints

    models = {c: CLIPort.load(checkpoints.resolve(c)) for c in a.checkpoints}
    views = {(tuple(m.cfg.image_size), m.cfg.depth) for m in models.values()}
    if len(views) != 1:
        p.error(f"the actors see different inputs (size, depth) {sorted(views)}: compare actors of one kind")
    first = next(iter(models.values()))
    ds = CLIPortSteps([d for d in a.data.split(",") if d], first.cfg, split=a.split)
    res = analyse(models, ds)
    print(table(res, "pick_kind"), table(res, "place_kind"), table(res, "pick_colour"), table(res, "pick_kind", True),
          table(res, "place_kind", True), table(res, "pick_colour", True), sep="\n\n")
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps({"checkpoints": a.checkpoints, "split": a.split, "results": res}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
