"""Imitation accuracy on a dataset's test split: ``python -m baselines.cliport.offline_eval CKPT --data DIR``.

For every held-out demonstration step: the pick (attention argmax) and the place (transport
argmax at the *predicted* pick, as when acting) against the oracle's, within 1 pixel (4.6 mm at
64x48) and within a rotation bin, per task.  This separates what the network learned from what
the simulated Panda then makes of it.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import torch

from baselines.cliport.data import CLIPortSteps
from peria_agents.components.actor.model import CLIPort
from peria_agents.components.actor.nets import unravel

KEYS = ("pick", "place", "pick_and_place", "pick_yaw", "place_rotation")


@torch.no_grad()
def predictions(model: CLIPort, ds: CLIPortSteps, bs: int = 16) -> tuple[torch.Tensor, torch.Tensor]:
    """The actor's decisions on every step of ``ds``: pick and place (u, v, bin) ``[N, 3]`` each, the
    place being the transport's argmax at the *predicted* pick, as when acting."""
    texts = ds.texts()
    picks, places = [], []
    for s in range(0, len(ds), bs):
        idx = list(range(s, min(len(ds), s + bs)))
        ids = model.tokenize([texts[i] for i in idx]) if model.cfg.uses_text else None
        height = ds.height[idx] if model.cfg.depth else None
        goal = ds.goal[idx] if model.cfg.uses_goal else None
        att, trans = model.net(ds.rgb[idx], height, ids, goal)
        picks.append(unravel(att))
        places.append(unravel(trans))
    return torch.cat(picks), torch.cat(places)


def step_scores(model: CLIPort, ds: CLIPortSteps, bs: int = 16,
                preds: tuple[torch.Tensor, torch.Tensor] | None = None) -> list[list[float]]:
    """For every step of ``ds``: 1.0 / 0.0 for each of :data:`KEYS` (pick and place within 1 px, both,
    pick yaw and place rotation within 1 bin); ``preds``: :func:`predictions`, if already made."""
    pa, pt = preds if preds is not None else predictions(model, ds, bs)
    np_, nq = model.cfg.pick_rotations, model.cfg.place_rotations
    lab = ds.labels[: len(pa)]
    pick = (pa[:, :2] - lab[:, :2]).abs().amax(1) <= 1
    place = (pt[:, :2] - lab[:, 3:5]).abs().amax(1) <= 1
    prot = torch.minimum((pa[:, 2] - lab[:, 2]) % np_, (lab[:, 2] - pa[:, 2]) % np_) <= 1
    qrot = torch.minimum((pt[:, 2] - lab[:, 5]) % nq, (lab[:, 5] - pt[:, 2]) % nq) <= 1
    return [[float(pick[j]), float(place[j]), float(pick[j] & place[j]), float(prot[j]), float(qrot[j])]
            for j in range(len(pa))]


def aggregate(scores: list[list[float]], groups: list[str], keys: tuple[str, ...] = KEYS) -> dict[str, dict[str, float]]:
    """Mean of each of ``keys`` (the columns of ``scores``) per group and over ``"all"``, with the step count."""
    rows: dict[str, list[list[float]]] = defaultdict(list)
    for r, g in zip(scores, groups):
        rows[g].append(r)
        rows["all"].append(r)
    return {t: {"steps": len(v), **{k: sum(r[n] for r in v) / len(v) for n, k in enumerate(keys)}} for t, v in sorted(rows.items())}


def evaluate(model: CLIPort, ds: CLIPortSteps, bs: int = 16) -> dict[str, dict[str, float]]:
    """:func:`step_scores` averaged per task and over all steps."""
    return aggregate(step_scores(model, ds, bs), ds.env_ids)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.cliport.offline_eval", description=__doc__.split("\n")[0])
    p.add_argument("checkpoint")
    p.add_argument("--data", required=True, help="dataset folder(s), comma-separated")
    p.add_argument("--split", default="test")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default=None, help="write the table as JSON here")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    model = CLIPort.load(a.checkpoint)
    ds = CLIPortSteps([d for d in a.data.split(",") if d], model.cfg, split=a.split)
    res = evaluate(model, ds)
    print(f"{'task':42s} steps  pick  place  both  pick-yaw  place-rot   (within 1 px / 1 bin)")
    for t, r in res.items():
        print(f"{t:42s} {r['steps']:5d} {r['pick']:5.2f} {r['place']:6.2f} {r['pick_and_place']:5.2f} {r['pick_yaw']:9.2f} {r['place_rotation']:10.2f}")
    if a.out:
        with open(a.out, "w") as f:
            json.dump({"checkpoint": a.checkpoint, "variant": model.cfg.variant, "split": a.split, "results": res}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
