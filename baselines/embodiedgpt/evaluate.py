"""Held-out figures of an EmbodiedGPT checkpoint: ``python -m baselines.embodiedgpt.evaluate CKPT --data DIR``.

On the test split (layouts never trained on): next sub-instruction exact match over the first
``--limit`` (t < T) cases in episode order (the cases the shared LM's 0.005 was measured on), with
seconds per plan step; the exact match of the whole remaining chain over the first
``--chain-limit`` cases; teacher-forced token accuracy of the chains.  Writes ``eval.json`` into
the checkpoint (or ``--out``) and prints it.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from baselines.embodiedgpt.model import EmbodiedGPT
from baselines.embodiedgpt.train import examples, patches_of, picture_patches
from peria_agents import checkpoints
from peria_agents.components import corpora


def _norm(s: str) -> str:
    return " ".join(s.split())


@torch.no_grad()
def evaluate(folder: Path, roots: str, limit: int, chain_limit: int) -> dict:
    model = EmbodiedGPT.load(folder).eval()
    kf = corpora.keyframes(roots, "test", model.vision.cfg.image_size)
    idx, ex, pics = examples(kf)
    keep = [k for k, e in enumerate(ex) if e[2]]  # t < T: a next step exists
    idx, ex, pics = [idx[k] for k in keep], [ex[k] for k in keep], [pics[k] for k in keep]
    n = min(limit, len(ex))
    patches = patches_of(model, kf.images, idx[:max(n, chain_limit)])
    pics = picture_patches(model, pics[:max(n, chain_limit)])
    own = lambda k: pics[k] if len(pics[k]) else None  # noqa: E731
    hits, times, shown = 0, [], []
    for k in range(n):
        t0 = time.perf_counter()
        got = model.plan_patches(patches[k:k + 1], ex[k][0], ex[k][1], 1, own(k))
        times.append(time.perf_counter() - t0)
        step = got[0] if got else ""
        hits += _norm(step) == _norm(ex[k][2][0])
        if len(shown) < 6:
            shown.append({"instruction": ex[k][0], "previous": ex[k][1], "planned": step, "ground_truth": ex[k][2][0]})
    m = min(chain_limit, len(ex))
    chain_hits = 0
    for k in range(m):
        chain = model.plan_patches(patches[k:k + 1], ex[k][0], ex[k][1], 12, own(k))
        chain_hits += [_norm(s) for s in chain] == [_norm(s) for s in ex[k][2]]
        if k < len(shown):
            shown[k]["planned_chain"], shown[k]["ground_truth_chain"] = chain, ex[k][2]
    acc, cnt = 0.0, 0
    for s in range(0, n, 32):
        out = model.loss(patches[s:min(n, s + 32)], ex[s:min(n, s + 32)], pics[s:min(n, s + 32)])
        acc += float(out["token_accuracy"]) * len(ex[s:min(n, s + 32)])
        cnt += len(ex[s:min(n, s + 32)])
    return {"checkpoint": folder.as_posix(), "data": roots, "split": "test",
            "next_step_exact_match": round(hits / max(1, n), 4), "cases": n,
            "seconds_per_plan_step": round(sum(times) / max(1, len(times)), 3),
            "chain_exact_match": round(chain_hits / max(1, m), 4), "chain_cases": m,
            "chain_token_accuracy": round(acc / max(1, cnt), 4), "examples": shown}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.embodiedgpt.evaluate", description=__doc__.split("\n")[0])
    ap.add_argument("checkpoint", help="an EmbodiedGPT checkpoint folder or name (e.g. embodiedgpt/blocks_bowls)")
    ap.add_argument("--data", required=True)
    ap.add_argument("--limit", type=int, default=200)
    ap.add_argument("--chain-limit", type=int, default=50)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None, help="JSON file (default CKPT/eval.json)")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    try:
        folder = checkpoints.resolve(a.checkpoint, prefix="embodiedgpt")
        res = evaluate(folder, a.data, a.limit, a.chain_limit)
    except (ValueError, checkpoints.CheckpointNotFound) as exc:
        raise SystemExit(f"error: {exc}") from None
    out = Path(a.out) if a.out else folder / "eval.json"
    out.write_text(json.dumps(res, indent=1))
    print(json.dumps({k: v for k, v in res.items() if k != "examples"}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
