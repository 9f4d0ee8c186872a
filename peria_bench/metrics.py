"""Metrics of the PERIA paper, computed offline (no network, no pretrained weights).

- success rate and progress per task, mean ± std across seeds (Table 1), Wilson 95% intervals;
- success against horizon length (Fig. 5b);
- language planning (Table 2): **token accuracy** = 1 - token-level Levenshtein distance / the
  longer length (the matching rate of the paper), and **semantic similarity** = TF-IDF cosine of
  word 1-3-grams, a documented *substitute* for the paper's CLIP text-embedding similarity
  (the IDF table ships in ``peria_bench/data/subinstruction_idf.json``, fitted on oracle
  sub-instructions; see ``build_idf``);
- vision planning (Table 3): **SSIM** and **PSNR** of each subgoal image against the ground-truth
  keyframe, substitutes for the paper's FID (Inception weights are not available offline);
- language-image consistency (Fig. 5a): **paired-retrieval agreement**, a substitute for CLIP
  image-text similarity: for each step, the ground-truth step its sub-instruction is most similar
  to (TF-IDF) and the ground-truth step its subgoal image is most similar to (SSIM) must be the
  same; the score is the fraction of steps where they agree.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections import Counter
from collections.abc import Iterable, Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np

IDF_PATH = Path(__file__).parent / "data" / "subinstruction_idf.json"
Z95 = 1.959963984540054


# ----------------------------------------------------------------------------- success statistics
def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (sane at 0% and 100%, unlike the normal one)."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof=1; 0 for a single value), as across seeds in Table 1."""
    xs = np.asarray(list(values), dtype=np.float64)
    if xs.size == 0:
        return (float("nan"), float("nan"))
    return (float(xs.mean()), float(xs.std(ddof=1)) if xs.size > 1 else 0.0)


# ----------------------------------------------------------------------------- language planning
def tokens(text: str | None) -> list[str]:
    return re.findall(r"[a-z0-9]+", (text or "").lower())


def _levenshtein(a: Sequence[str], b: Sequence[str]) -> int:
    prev = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        cur = [i]
        for j, y in enumerate(b, 1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (x != y)))
        prev = cur
    return prev[-1]


def token_accuracy(pred: str | None, gt: str | None) -> float:
    """1 - token edit distance / max(len): 1.0 for identical sub-instructions, 0.0 for disjoint ones."""
    p, g = tokens(pred), tokens(gt)
    if not p and not g:
        return 1.0
    return 1.0 - _levenshtein(p, g) / max(len(p), len(g))


def _ngrams(text: str | None) -> Counter:
    """Word 1-, 2- and 3-grams: trigrams tell "red on blue" from "blue on red"."""
    t = tokens(text)
    return Counter(t + [f"{a} {b}" for a, b in zip(t, t[1:])] + [f"{a} {b} {c}" for a, b, c in zip(t, t[1:], t[2:])])


@lru_cache(maxsize=1)
def _idf_table() -> tuple[int, dict[str, int], str]:
    if not IDF_PATH.exists():
        return 0, {}, "uniform"
    raw = IDF_PATH.read_bytes()
    data = json.loads(raw)
    return int(data["documents"]), dict(data["df"]), "tfidf-" + hashlib.sha256(raw).hexdigest()[:12]


def semantic_version() -> str:
    """Which IDF table the semantic similarity used (recorded in results)."""
    return _idf_table()[2]


def _tfidf(text: str | None) -> dict[str, float]:
    n, df, _ = _idf_table()
    return {g: c * (math.log((1 + n) / (1 + df.get(g, 0))) + 1.0) for g, c in _ngrams(text).items()}


def semantic_similarity(pred: str | None, gt: str | None) -> float:
    """TF-IDF cosine of word 1-3-grams (substitute for CLIP text similarity), in [0, 1]."""
    a, b = _tfidf(pred), _tfidf(gt)
    if not a or not b:
        return float(not a and not b)
    dot = sum(v * b.get(k, 0.0) for k, v in a.items())
    na = math.sqrt(sum(v * v for v in a.values()))
    nb = math.sqrt(sum(v * v for v in b.values()))
    return float(min(1.0, dot / (na * nb)))


def build_idf(subinstructions: Iterable[str], source: str) -> dict:
    """Document frequencies of word 1-3-grams over ground-truth sub-instructions (one document each)."""
    docs = sorted(set(s for s in subinstructions if s))
    df: Counter = Counter()
    for d in docs:
        df.update(set(_ngrams(d)))
    return {"version": 1, "source": source, "documents": len(docs), "df": dict(sorted(df.items()))}


@lru_cache(maxsize=1)
def _slot_pattern() -> re.Pattern:
    """The words that decide an action, longest first: colours and textures, sizes, positions,
    letters ("letter e" and "letter E" differ), VIMA shapes; from the levels' attribute lists."""
    from peria_envs import splits, workspace
    from peria_envs.captions import shape_display

    words: set[str] = {"small", "big", *workspace.AREAS}
    for domain in splits.DOMAINS:
        for level in ("train", "L1", "L2", "L3"):
            for key, vals in splits.attributes(domain, level).items():
                if key == "colors" or key.endswith("textures"):
                    words.update(vals)
                elif key == "letters":
                    words.update(f"letter {v}" for v in vals)
                elif key.endswith("shapes"):
                    words.update(shape_display(v) for v in vals)
    alternatives = sorted((re.escape(w) for w in words if w), key=len, reverse=True)
    return re.compile(r"(?<![A-Za-z])(" + "|".join(alternatives) + r")(?![A-Za-z])")


def slots(text: str | None) -> list[str]:
    """The slot words of a sub-instruction in order (colour, size, position, letter, shape, texture)."""
    return _slot_pattern().findall(text or "")


def slot_accuracy(pred: str | None, gt: str | None) -> float | None:
    """The share of the ground truth's slot words that the plan has in the same place (the i-th slot
    of each; ``None`` when the ground truth has none).  Templated words score nothing here, so a
    constant plan is not rewarded for the template it shares with every step."""
    g = slots(gt)
    if not g:
        return None
    p = slots(pred)
    return sum(1 for i, w in enumerate(g) if i < len(p) and p[i] == w) / len(g)


def plan_floors(episodes: Sequence[tuple[str, Sequence[str]]]) -> dict[str, dict[str, float]]:
    """What two plans that never look at the scene score on these ground-truth steps: the best
    constant sub-instruction (the one ground-truth text that maximises the mean token accuracy over
    all steps) and echoing the previous step's ground truth (the instruction at the first step).
    ``episodes``: (instruction, ground-truth sub-instruction of each step) per episode."""
    gts = [g for _, steps in episodes for g in steps]
    if not gts:
        return {}
    uniq = sorted(set(gts))
    best = max(uniq, key=lambda c: (sum(token_accuracy(c, g) for g in gts), c))
    echo = [(prev, g) for instr, steps in episodes for prev, g in zip([instr, *steps[:-1]], steps)]

    def scores(pairs: list[tuple[str, str]]) -> dict[str, float]:
        slot = [x for x in (slot_accuracy(p, g) for p, g in pairs) if x is not None]
        return {"token_accuracy": float(np.mean([token_accuracy(p, g) for p, g in pairs])),
                "semantic_similarity": float(np.mean([semantic_similarity(p, g) for p, g in pairs])),
                **({"slot_accuracy": float(np.mean(slot))} if slot else {})}

    return {"constant": {**scores([(best, g) for g in gts]), "plan": best}, "echo": scores(echo)}


# ----------------------------------------------------------------------------- vision planning
def _as_pair(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    import cv2

    p = np.asarray(pred)
    g = np.asarray(gt)
    if p.ndim == 2:
        p = np.repeat(p[..., None], 3, axis=-1)
    p = p[..., :3]
    g = g[..., :3]
    if p.shape != g.shape:
        p = cv2.resize(np.ascontiguousarray(p), (g.shape[1], g.shape[0]), interpolation=cv2.INTER_AREA)
    if p.dtype != np.uint8:  # float images in [0, 1] or [0, 255]
        p = np.clip(p * (255.0 if p.max() <= 1.0 else 1.0), 0, 255)
    return p.astype(np.float64), g.astype(np.float64)


def ssim(pred: np.ndarray, gt: np.ndarray) -> float:
    """Structural similarity (Wang et al. 2004: 11x11 Gaussian window, sigma 1.5), mean over RGB."""
    import cv2

    x, y = _as_pair(pred, gt)
    c1, c2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2

    def blur(a):
        return cv2.GaussianBlur(a, (11, 11), 1.5, borderType=cv2.BORDER_REFLECT)

    mx, my = blur(x), blur(y)
    sxx = blur(x * x) - mx * mx
    syy = blur(y * y) - my * my
    sxy = blur(x * y) - mx * my
    m = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
    return float(m.mean())


def psnr(pred: np.ndarray, gt: np.ndarray) -> float:
    """Peak signal-to-noise ratio in dB (capped at 100 for identical images)."""
    x, y = _as_pair(pred, gt)
    mse = float(np.mean((x - y) ** 2))
    return 100.0 if mse == 0 else min(100.0, 10 * math.log10(255.0**2 / mse))


# ----------------------------------------------------------------------------- consistency
def _argmax_set(row: Sequence[float], tol: float = 1e-9) -> set[int]:
    best = max(row)
    return {i for i, v in enumerate(row) if v >= best - tol}


def retrieval_consistency(steps: Sequence[dict]) -> tuple[int, int]:
    """(agreeing steps, scored steps) of one episode's plan steps (see the module docstring).

    Each step needs ``subinstruction``, ``gt_subinstruction`` and ``image_ssim_row`` (SSIM of the
    step's subgoal image against every ground-truth keyframe of the episode, in step order).
    """
    gt_texts = [s.get("gt_subinstruction") for s in steps]
    agree = scored = 0
    for s in steps:
        row = s.get("image_ssim_row")
        if not s.get("subinstruction") or not row or len(row) != len(gt_texts):
            continue
        text_row = [semantic_similarity(s["subinstruction"], g) if g else -1.0 for g in gt_texts]
        img_row = [v if g else -1.0 for v, g in zip(row, gt_texts)]
        scored += 1
        agree += bool(_argmax_set(text_row) & _argmax_set(img_row))
    return agree, scored


def main(argv: list[str] | None = None) -> int:
    """``python -m peria_bench.metrics build-idf EPISODES.jsonl...``: refit the IDF table."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m peria_bench.metrics")
    sub = p.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build-idf", help="fit the IDF table on ground-truth sub-instructions of episode logs")
    b.add_argument("logs", nargs="+")
    b.add_argument("--out", default=str(IDF_PATH))
    args = p.parse_args(argv)
    texts: list[str] = []
    for log in args.logs:
        for line in Path(log).read_text().splitlines():
            try:
                texts.extend(json.loads(line).get("subinstructions") or [])
            except json.JSONDecodeError:
                continue
    data = build_idf(texts, source=" ".join(args.logs))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(f"{args.out}: {data['documents']} distinct sub-instructions, {len(data['df'])} terms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
