"""Held-out figures of a trained component: ``python -m peria_agents.components.evaluate KIND CKPT --data DIR``.

* ``vision-encoder``: keyframe -> its caption among 32 candidates (top-1; fewer when the test
  split has fewer distinct texts, ``*_candidates`` says how many), and the same for
  sub-instructions, on the test split (``--limit`` pairs of each kind); image-text consistency of matched vs shuffled pairs;
* ``language-model``: perplexity on the test split's plans and documents; exact match of the
  next sub-instruction given the instruction and the previous steps (text only);
* ``image-editor``: SSIM, PSNR (and, with ``--encoder``, the encoder Fréchet distance) of the
  edits and of "copy the input" against the ground-truth next keyframe; seconds per sample.

Prints one JSON object (and writes it to ``--out`` when given).  ``CKPT`` is a folder or a
checkpoint name (the resolver's).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import torch

from peria_agents.components import corpora, metrics


def _resolve(ref: str) -> Path:
    from peria_agents.checkpoints import CheckpointNotFound, resolve

    try:
        return resolve(ref, prefix="components")
    except CheckpointNotFound as exc:
        raise ValueError(str(exc)) from None


def vision(ck: Path, data: str, limit: int, device: str) -> dict[str, Any]:
    from peria_agents.components.vision import VisionEncoder, retrieval_top1

    model = VisionEncoder.load(ck, device).freeze()
    images, idx, texts, kinds = corpora.keyframe_pairs(data, "test", model.cfg.image_size)
    keep = [i for kind in ("caption", "subinstruction") for i in [j for j, k in enumerate(kinds) if k == kind][:limit]]
    idx, texts, kinds = [idx[i] for i in keep], [texts[i] for i in keep], [kinds[i] for i in keep]
    with torch.no_grad():
        img = torch.cat([model.image_embedding(images[idx[s:s + 64]]).cpu() for s in range(0, len(idx), 64)])
        txt = torch.cat([model.text_embedding(texts[s:s + 64]).cpu() for s in range(0, len(idx), 64)])
    out: dict[str, Any] = {"pairs": len(idx)}
    for kind in ("caption", "subinstruction"):
        sel = [i for i, k in enumerate(kinds) if k == kind]
        distinct = len({texts[i] for i in sel})
        out[f"{kind}_top1_of32"] = retrieval_top1(img[sel], txt[sel], [texts[i] for i in sel], 32) if distinct > 1 else None
        out[f"{kind}_pairs"], out[f"{kind}_candidates"] = len(sel), min(32, distinct)
    out["consistency_matched"] = float(metrics.cosine_consistency(img, txt).mean())
    out["consistency_shuffled"] = float(metrics.cosine_consistency(img, txt.roll(1, 0)).mean())
    return out


def language_model(ck: Path, data: str, limit: int, device: str) -> dict[str, Any]:
    from peria_agents.components.language_model import LanguageModel, next_step_exact_match, plan_ids

    model = LanguageModel.load(ck, device).eval()
    tok = model.tokenizer
    plans = corpora.plans(data, "test")
    docs = corpora.documents(data, "test")
    t0 = time.perf_counter()
    em = next_step_exact_match(model, plans, limit=limit)
    cases = min(limit, sum(len(s) for _, s in plans))
    return {"plans": len(plans), "documents": len(docs),
            "perplexity_plans": model.perplexity([plan_ids(tok, i, s) for i, s in plans]),
            "perplexity_documents": model.perplexity(docs[:limit]) if docs else None,
            "next_step_exact_match": em, "next_step_cases": cases,
            "seconds_per_next_step": (time.perf_counter() - t0) / max(1, cases)}


def image_editor(ck: Path, data: str, limit: int, device: str, encoder: str | None, steps: int) -> dict[str, Any]:
    from peria_agents.components.image_editor import ImageEditor, evaluate_edits

    model = ImageEditor.load(ck, device).eval()
    enc = None
    if encoder:
        from peria_agents.components.vision import VisionEncoder

        enc = VisionEncoder.load(_resolve(encoder), device).freeze()
    before, after, texts = corpora.edits(data, "test", model.cfg.image_size)
    n = min(limit, len(texts))
    return evaluate_edits(model, before[:n], texts[:n], after[:n], steps=steps, encoder=enc)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m peria_agents.components.evaluate", description=__doc__.split("\n")[0])
    ap.add_argument("kind", choices=("vision-encoder", "language-model", "image-editor"))
    ap.add_argument("checkpoint")
    ap.add_argument("--data", required=True, help="dataset folder(s); the test split is evaluated")
    ap.add_argument("--limit", type=int, default=1000, help="at most this many pairs / next-step cases / edits")
    ap.add_argument("--encoder", default=None, help="image-editor: a vision-encoder checkpoint for the Fréchet distance")
    ap.add_argument("--sample-steps", type=int, default=20, help="image-editor: DDIM steps")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None, help="also write the JSON here")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    try:
        from peria_agents.training import resolve_device

        dev, ck = resolve_device(a.device), _resolve(a.checkpoint)
        if a.kind == "vision-encoder":
            res = vision(ck, a.data, a.limit, dev)
        elif a.kind == "language-model":
            res = language_model(ck, a.data, a.limit, dev)
        else:
            res = image_editor(ck, a.data, a.limit, dev, a.encoder, a.sample_steps)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    res = {"component": a.kind, "checkpoint": str(ck), "data": a.data, "threads": a.threads, "device": dev, **res}
    text = json.dumps(res, indent=1)
    print(text)
    if a.out:
        Path(a.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
