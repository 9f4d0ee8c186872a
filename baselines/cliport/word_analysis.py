"""Why a language-conditioned actor fails: per-step accuracy by word type, and whether words move it.

``python -m baselines.cliport.word_analysis CKPT --data DIR [--out JSON]``

For every test-split step of a dataset, the sub-instruction is split into its pick phrase (before
"and place", or "to the" on Letters) and its place phrase, and each phrase is typed by the words it holds: colour, size,
position (areas, sides, corners), letter, or none of these. Reported per type:

- **pick / place accuracy** (within 1 pixel at the network's resolution, as ``offline_eval``);
- **word sensitivity**: the share of steps whose predicted pick (or place) pixel moves by more than
  2 pixels when the phrase's colour (or position) word is swapped for another one of the same type.
  An actor that ignores the word scores 0; one that follows it moves its prediction almost always.

The same model's goal-image variant needs no words, so the analysis applies to ``e2e``,
``language`` and ``both`` checkpoints.
"""

from __future__ import annotations

import argparse
import json
import re
from collections import defaultdict

import torch

from baselines.cliport.data import CLIPortSteps
from peria_agents.components.actor.model import CLIPort
from peria_agents.components.actor.nets import unravel

COLOURS = ("blue", "red", "green", "yellow", "brown", "gray", "cyan", "orange", "purple", "pink", "white")
SIZES = ("small", "big")
POSITIONS = ("top left", "top right", "bottom left", "bottom right", "left side", "right side", "top side", "bottom side")


#: where a sub-instruction's pick phrase ends and its place phrase starts, per template: Blocks&Bowls
#: ("pick up the red block and place it in the blue bowl"), then Letters ("move the cyan letter e to
#: the bottom left area", "... to the right of the red letter b"); the first one found is the cut
PLACE_MARKERS = (" and place ", " to the ")


def phrases(text: str) -> tuple[str, str]:
    """(pick phrase, place phrase) of a sub-instruction, cut at the first of :data:`PLACE_MARKERS`
    it holds; ``(text, "")`` when it holds none (a general instruction, a VIMA step)."""
    for marker in PLACE_MARKERS:
        head, sep, tail = text.partition(marker)
        if sep:
            return head, tail
    return text, ""


def word_types(phrase: str) -> tuple[str, ...]:
    """The attribute types a phrase names, in a fixed order; ``("none",)`` when it names none."""
    words = set(re.findall(r"[a-z]+", phrase.lower()))
    types = []
    if words & set(COLOURS):
        types.append("colour")
    if words & set(SIZES):
        types.append("size")
    if any(p in phrase for p in POSITIONS):
        types.append("position")
    if re.search(r"\bletter\b|\b[A-Za-z]\b(?= block| letter)", phrase):
        types.append("letter")
    return tuple(types) or ("none",)


def swap_word(phrase: str, kind: str) -> str | None:
    """The phrase with its first colour (or position) word replaced by another of the same kind."""
    pool = COLOURS[:7] if kind == "colour" else POSITIONS[:4]
    for w in pool:
        pattern = rf"\b{w}\b"
        if re.search(pattern, phrase):
            other = pool[(pool.index(w) + 1) % len(pool)]
            return re.sub(pattern, other, phrase, count=1)
    return None


@torch.no_grad()
def _predict(model: CLIPort, ds: CLIPortSteps, idx: list[int], texts: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
    ids = model.tokenize(texts)
    height = ds.height[idx] if model.cfg.depth else None
    goal = ds.goal[idx] if model.cfg.uses_goal else None
    att, trans = model.net(ds.rgb[idx], height, ids, goal)
    return unravel(att), unravel(trans)


def analyse(model: CLIPort, ds: CLIPortSteps, bs: int = 16) -> dict[str, dict[str, dict[str, float]]]:
    """{"pick"|"place": {word type: {"steps", "accuracy", "colour_sensitivity", "position_sensitivity"}}}."""
    if not model.cfg.uses_text:
        raise ValueError(f"a {model.cfg.variant!r} actor reads no words: nothing to analyse")
    texts = ds.texts()
    acc: dict[str, dict[str, list[float]]] = {"pick": defaultdict(list), "place": defaultdict(list)}
    sens: dict[tuple[str, str, str], list[float]] = defaultdict(list)
    for s in range(0, len(ds), bs):
        idx = list(range(s, min(len(ds), s + bs)))
        batch = [texts[i] for i in idx]
        pa, pt = _predict(model, ds, idx, batch)
        lab = ds.labels[idx]
        ok = {"pick": (pa[:, :2] - lab[:, :2]).abs().amax(1) <= 1, "place": (pt[:, :2] - lab[:, 3:5]).abs().amax(1) <= 1}
        split = [phrases(t) for t in batch]
        for j, (pick_p, place_p) in enumerate(split):
            for stage, phrase in (("pick", pick_p), ("place", place_p)):
                for t in word_types(phrase):
                    acc[stage][t].append(float(ok[stage][j]))
        for kind in ("colour", "position"):
            for stage, part in (("pick", 0), ("place", 1)):
                swapped = []
                for pick_p, place_p in split:
                    ph = (pick_p, place_p)[part]
                    new = swap_word(ph, kind)
                    swapped.append(None if new is None else (f"{new} and place {place_p}" if part == 0 else f"{pick_p} and place {new}"))
                keep = [j for j, t in enumerate(swapped) if t is not None]
                if not keep:
                    continue
                qa, qt = _predict(model, ds, [idx[j] for j in keep], [swapped[j] for j in keep])
                before = (pa if stage == "pick" else pt)[keep, :2]
                after = qa[:, :2] if stage == "pick" else qt[:, :2]
                moved = ((after - before).abs().amax(1) > 2).float().tolist()
                for j, m in zip(keep, moved):
                    for t in word_types(split[j][part]):
                        sens[(stage, t, kind)].append(m)
    out: dict[str, dict[str, dict[str, float]]] = {}
    for stage, by_type in acc.items():
        out[stage] = {}
        for t, v in sorted(by_type.items()):
            row = {"steps": len(v), "accuracy": sum(v) / len(v)}
            for kind in ("colour", "position"):
                m = sens.get((stage, t, kind))
                if m:
                    row[f"{kind}_sensitivity"] = sum(m) / len(m)
            out[stage][t] = row
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.cliport.word_analysis", description=__doc__.split("\n")[0])
    p.add_argument("checkpoint", help="a checkpoint folder or name (peria-bench list checkpoints)")
    p.add_argument("--data", required=True, help="dataset folder(s), comma-separated")
    p.add_argument("--split", default="test")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default=None, help="write the table as JSON here")
    a = p.parse_args(argv)
    from peria_agents import checkpoints

    torch.set_num_threads(a.threads)
    path = checkpoints.resolve(a.checkpoint, prefix="cliport")
    model = CLIPort.load(path)
    ds = CLIPortSteps([d for d in a.data.split(",") if d], model.cfg, split=a.split)
    try:
        res = analyse(model, ds)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    print(f"{'stage':6s} {'word type':10s} {'steps':>6s} {'accuracy':>9s} {'colour-swap moves':>18s} {'position-swap moves':>20s}")
    for stage, rows in res.items():
        for t, r in rows.items():
            cs, ps = r.get("colour_sensitivity"), r.get("position_sensitivity")
            print(f"{stage:6s} {t:10s} {r['steps']:6d} {r['accuracy']:9.2f} {'-' if cs is None else f'{cs:.2f}':>18s} "
                  f"{'-' if ps is None else f'{ps:.2f}':>20s}")
    if a.out:
        with open(a.out, "w") as f:
            json.dump({"checkpoint": str(path), "variant": model.cfg.variant, "split": a.split, "results": res}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
