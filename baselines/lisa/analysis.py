"""Frozen features of a step set, code assignment, and LISA's interpretability measurements.

``python -m baselines.lisa.analysis --checkpoint CK --data DIR [--out report.json]`` scores a
checkpoint on the test split: offline pick / place accuracy (within 1 pixel at the actor's
resolution, place at the predicted pick, as ``baselines/cliport/offline_eval``), codebook usage
(perplexity, codes used) and how the codes line up with the sub-task types of the steps they were
chosen on (normalised mutual information and purity per factor: the task, where the block goes,
the picked colour, the place target).  The sub-instructions are used here only, never in training.
"""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import torch

from baselines.lisa.data import LISASteps, subtask_factors
from baselines.lisa.model import LISA, code_stats
from peria_agents.components.actor.nets import unravel

FACTORS = ("task", "kind", "pick", "target")


class Features:
    """Frozen vision-encoder features of every step (patch tokens, pooled), of every distinct
    instruction (word tokens, padding) and of every episode's prompt pictures, computed once."""

    def __init__(self, model: LISA, ds: LISASteps, bs: int = 64):
        self.texts = sorted(set(ds.prompts))
        where = {t: i for i, t in enumerate(self.texts)}
        self.prompt_idx = torch.tensor([where[p] for p in ds.prompts], dtype=torch.long)
        tok, pad = [], []
        for s in range(0, len(self.texts), bs):
            t, p = model.text_features(self.texts[s:s + bs])
            tok.append(t)
            pad.append(p)
        n_len = max(t.shape[1] for t in tok) if tok else 1
        self.tokens = torch.cat([torch.nn.functional.pad(t, (0, 0, 0, n_len - t.shape[1])) for t in tok]) if tok else torch.zeros(0, 1, 1)
        self.pad = torch.cat([torch.nn.functional.pad(p, (0, n_len - p.shape[1]), value=True) for p in pad]) if pad else torch.zeros(0, 1, dtype=torch.bool)
        pats, pools = [], []
        for s in range(0, len(ds), bs):
            pa, po = model.image_features(ds.rgb[s:s + bs])
            pats.append(pa)
            pools.append(po)
        self.patches = torch.cat(pats) if pats else torch.zeros(0)
        self.pooled = torch.cat(pools) if pools else torch.zeros(0)
        self.with_pictures = model.cfg.prompt_pictures > 0
        if self.with_pictures:  # one row of picture tokens per episode, padded to the selector's slots
            keys = sorted(ds.pictures)
            row = {k: i + 1 for i, k in enumerate(keys)}  # row 0: no pictures
            slots = model.selector.picture_slots
            self.picture_tokens = torch.zeros(len(keys) + 1, slots, model.vision.cfg.dim)
            self.picture_pad = torch.ones(len(keys) + 1, slots, dtype=torch.bool)
            for k in keys:
                self.picture_tokens[row[k]], self.picture_pad[row[k]] = model.picture_slots(ds.pictures[k][1])
            self.picture_row = torch.tensor([row.get((e, ep), 0) for e, ep in zip(ds.env_ids, ds.episodes)], dtype=torch.long)

    def get(self, idx: list[int] | torch.Tensor) -> tuple[torch.Tensor, ...]:
        """The selector's inputs for steps ``idx``: (word tokens, padding, patches, pooled[, picture
        tokens, picture padding])."""
        pi = self.prompt_idx[idx]
        out = (self.tokens[pi], self.pad[pi], self.patches[idx], self.pooled[idx])
        if not self.with_pictures:
            return out
        r = self.picture_row[idx]
        return (*out, self.picture_tokens[r], self.picture_pad[r])


@torch.no_grad()
def assign_codes(model: LISA, feats: Features, bs: int = 256) -> np.ndarray:
    """The code the selector picks for every step (eval mode: no codebook update)."""
    was = model.training
    model.eval()
    out = []
    n = feats.patches.shape[0]
    for s in range(0, n, bs):
        out.append(model.skills(*feats.get(list(range(s, min(n, s + bs)))))[1])
    model.train(was)
    return torch.cat(out).numpy() if out else np.zeros(0, dtype=np.int64)


def factors_of(ds: LISASteps) -> dict[str, list[str]]:
    rows = [subtask_factors(s) for s in ds.subinstructions]
    out = {f: [r[f] for r in rows] for f in ("kind", "pick", "target")}
    out["task"] = [e.removeprefix("PERIA/").removesuffix("-v0") for e in ds.env_ids]
    return out


def _entropy(counts: Counter) -> float:
    n = sum(counts.values())
    return -sum(c / n * math.log(c / n) for c in counts.values() if c) if n else 0.0


def alignment(codes: np.ndarray, labels: list[str]) -> dict[str, float]:
    """How well codes predict a factor: ``nmi`` = I(code; factor) / H(factor), ``purity`` = share of
    steps whose factor is their code's most common one, ``chance_purity`` = the most common factor's share."""
    n = len(labels)
    if n == 0:
        return {"nmi": 0.0, "purity": 0.0, "chance_purity": 0.0}
    h_f = _entropy(Counter(labels))
    h_f_given_c, pure = 0.0, 0
    for c in set(codes.tolist()):
        sub = Counter(lab for lab, k in zip(labels, codes) if k == c)
        m = sum(sub.values())
        h_f_given_c += m / n * _entropy(sub)
        pure += max(sub.values())
    return {"nmi": (h_f - h_f_given_c) / h_f if h_f > 0 else 0.0, "purity": pure / n,
            "chance_purity": max(Counter(labels).values()) / n}


def nearest_subtask(entry: dict[str, Any], min_share: float = 0.5) -> str:
    """A code's sub-task in words: where the block goes (its most common kind), and the picked colour
    only when at least ``min_share`` of the code's steps pick that colour."""
    kind = entry["kind"]
    block = f"the {entry['pick']} block" if entry["pick_share"] >= min_share else "a block"
    where = {"block": "on a block", "other": "somewhere"}.get(kind, f"in {'an' if kind[0] in 'aeiou' else 'a'} {kind}")
    return f"pick up {block} and place it {where}"


def skill_table(codes: np.ndarray, ds: LISASteps, k: int) -> dict[str, Any]:
    """Per code: how often it was chosen and the sub-task it mostly stands for (its nearest sub-task)."""
    fac = factors_of(ds)
    table = {}
    for c in range(k):
        rows = [i for i, x in enumerate(codes.tolist()) if x == c]
        if not rows:
            table[str(c)] = {"count": 0}
            continue
        entry: dict[str, Any] = {"count": len(rows)}
        for f in FACTORS:
            top, m = Counter(fac[f][i] for i in rows).most_common(1)[0]
            entry[f] = top
            entry[f + "_share"] = round(m / len(rows), 3)
        entry["nearest"] = nearest_subtask(entry)
        entry["example"] = Counter(ds.subinstructions[i] for i in rows).most_common(1)[0][0]
        table[str(c)] = entry
    return table


def skills_file(codes: np.ndarray, ds: LISASteps, k: int) -> dict[str, Any]:
    """The ``skills.json`` of a checkpoint: the training split's code report (measured after training)."""
    return {"split": "train", "note": "measured after training from the sub-instructions; never a training signal",
            **report(codes, ds, k)}


def report(codes: np.ndarray, ds: LISASteps, k: int) -> dict[str, Any]:
    fac = factors_of(ds)
    return {"steps": len(ds), **code_stats(codes, k), "codebook_size": k,
            "alignment": {f: alignment(codes, fac[f]) for f in FACTORS}, "codes": skill_table(codes, ds, k)}


@torch.no_grad()
def offline_accuracy(model: LISA, ds: LISASteps, feats: Features, bs: int = 16) -> dict[str, Any]:
    """Pick / place within 1 pixel (place at the predicted pick) over every step, and per task."""
    model.eval()
    pick_ok, place_ok = [], []
    for s in range(0, len(ds), bs):
        idx = list(range(s, min(len(ds), s + bs)))
        skill, _, _ = model.skills(*feats.get(idx))
        height = ds.height[idx] if model.actor_cfg.depth else None
        x, enc, cond = model.net.encode(ds.rgb[idx], height, skill)
        pick = unravel(model.net.attention_logits(x, enc, cond))
        place = unravel(model.net.transport_logits(x, enc, cond, pick[:, :2]))
        lab = ds.labels[idx]
        pick_ok += ((pick[:, :2] - lab[:, :2]).abs().amax(1) <= 1).tolist()
        place_ok += ((place[:, :2] - lab[:, 3:5]).abs().amax(1) <= 1).tolist()
    both = [a and b for a, b in zip(pick_ok, place_ok)]
    per_task: dict[str, dict[str, float]] = {}
    for t in sorted(set(ds.env_ids)):
        rows = [i for i, e in enumerate(ds.env_ids) if e == t]
        per_task[t] = {"steps": len(rows), "pick": float(np.mean([pick_ok[i] for i in rows])),
                       "place": float(np.mean([place_ok[i] for i in rows])), "both": float(np.mean([both[i] for i in rows]))}
    return {"steps": len(ds), "pick": float(np.mean(pick_ok)) if pick_ok else 0.0,
            "place": float(np.mean(place_ok)) if place_ok else 0.0, "both": float(np.mean(both)) if both else 0.0,
            "per_task": per_task}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.lisa.analysis", description=__doc__.split("\n")[0])
    p.add_argument("--checkpoint", required=True, help="LISA checkpoint folder or name (lisa/blocks_bowls)")
    p.add_argument("--data", required=True, help="dataset folder")
    p.add_argument("--split", default="test")
    p.add_argument("--limit", type=int, default=None)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default=None, help="write the report as JSON here")
    p.add_argument("--rewrite-skills", action="store_true",
                   help="also recompute the checkpoint's skills.json on the train split (e.g. after a parser change)")
    args = p.parse_args(argv)
    from peria_agents import checkpoints

    torch.set_num_threads(max(1, args.threads))
    model = LISA.load(checkpoints.resolve(args.checkpoint))
    if args.rewrite_skills:
        folder = checkpoints.resolve(args.checkpoint)
        tr = LISASteps(args.data, model.actor_cfg, split="train", progress=True)
        skills = skills_file(assign_codes(model, Features(model, tr)), tr, model.cfg.codebook_size)
        (Path(folder) / "skills.json").write_text(json.dumps(skills, indent=1))
    ds = LISASteps(args.data, model.actor_cfg, split=args.split, limit=args.limit, progress=True)
    feats = Features(model, ds)
    codes = assign_codes(model, feats)
    out = {"checkpoint": str(args.checkpoint), "data": str(args.data), "split": args.split,
           "accuracy": offline_accuracy(model, ds, feats), "codes": report(codes, ds, model.cfg.codebook_size)}
    text = json.dumps(out, indent=1)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text + "\n")
    acc, cr = out["accuracy"], out["codes"]
    print(f"{args.split}: {acc['steps']} steps, pick {acc['pick']:.3f} place {acc['place']:.3f} both {acc['both']:.3f}; "
          f"codes used {cr['codes_used']}/{cr['codebook_size']}, perplexity {cr['perplexity']:.2f}; "
          + ", ".join(f"{f} nmi {a['nmi']:.2f} purity {a['purity']:.2f} (chance {a['chance_purity']:.2f})"
                      for f, a in cr["alignment"].items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
