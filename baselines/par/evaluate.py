"""Held-out figures of a PAR checkpoint: ``python -m baselines.par.evaluate CKPT --data DIR``.

On the test split (layouts never trained on):

* the reporter: teacher-forced caption token accuracy and loss over ``--caption-limit`` keyframes,
  and the exact match of ``--generate-limit`` generated captions against the caption's first
  ``max_caption`` pieces (what it is trained to write), with seconds per caption;
* the planner: next sub-instruction exact match over the first ``--limit`` (t < T) cases in episode
  order (the cases the shared LM's 0.005 was measured on), fed the ground-truth caption; and the
  whole PAR pipeline (the reporter's own caption of the keyframe) over the first
  ``--pipeline-limit`` cases, with seconds per plan step (caption + planner);
* with a multimodal (VIMA) prompt, the reporter's captions of the prompt pictures: exact match of
  the first ``--generate-limit`` test pictures' captions; the pipeline reads the instruction with
  the reporter's own picture captions in place (``PARParts.read_prompt``), as the agent does.

Writes ``eval.json`` into the checkpoint (or ``--out``) and prints it.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from baselines.par import data
from baselines.par.agent import PARParts
from peria_agents import checkpoints


def _norm(s: str) -> str:
    return " ".join(s.split())


@torch.no_grad()
def evaluate(folder: Path, roots: str, limit: int, pipeline_limit: int, caption_limit: int, generate_limit: int) -> dict:
    parts = PARParts(folder)
    rep, pl = parts.reporter, parts.planner
    tok = rep.tokenizer
    test = data.load(roots, "test", rep.vision.cfg.image_size)
    idx, texts = data.caption_items(test)
    idx, texts = idx[:caption_limit], texts[:caption_limit]
    hits = count = 0
    loss_sum = 0.0
    for s in range(0, len(idx), 32):
        patches = rep.patch_tokens(test.images[idx[s:s + 32]])
        out = rep.loss(patches, texts[s:s + 32])
        n = len(texts[s:s + 32])
        loss_sum += float(out["loss"]) * n
        hits += float(out["token_accuracy"]) * n
        count += n
    gen_hits, t_cap = 0, []
    for i in range(min(generate_limit, len(idx))):
        t0 = time.perf_counter()
        got = rep.caption(test.images[idx[i]])
        t_cap.append(time.perf_counter() - t0)
        want = tok.decode(tok.encode(texts[i], bos=False, eos=False)[: rep.cfg.max_caption])
        gen_hits += _norm(got) == _norm(want)
    cases = [c for c in data.planner_cases(test, done=False)]
    frames = [test.start[i] + t for i in range(len(test)) for t in range(len(test.steps[i]))]
    case_ep = [i for i in range(len(test)) for _ in range(len(test.steps[i]))]
    gt = sum(_norm(pl.next_step(i, c, p)) == _norm(g) for i, c, p, g in cases[:limit])
    pics = _pictures(parts, test, generate_limit)
    read: dict[int, str] = {}
    pipe, t_step, examples = 0, [], []
    for k, (ins, _, prev, gold) in enumerate(cases[:pipeline_limit]):
        t0 = time.perf_counter()
        e = case_ep[k]
        if test.pictures[e]:
            if e not in read:
                read[e] = parts.read_pictures(test.templates[e], test.images[test.pictures[e]])
            ins = read[e]
        caption = rep.caption(test.images[frames[k]])
        step = pl.next_step(ins, caption, prev)
        t_step.append(time.perf_counter() - t0)
        pipe += _norm(step) == _norm(gold)
        if len(examples) < 6:
            examples.append({"instruction": ins, "previous": prev, "report": caption, "planned": step, "ground_truth": gold})
    n_lim, n_pipe = min(limit, len(cases)), min(pipeline_limit, len(cases))
    return {
        "checkpoint": checkpoints.resolve(folder).as_posix(), "data": roots, "split": "test",
        "reporter": {"caption_token_accuracy": round(hits / max(1, count), 4), "caption_loss": round(loss_sum / max(1, count), 4),
                     "captions_scored": count, "caption_exact_match": round(gen_hits / max(1, min(generate_limit, len(idx))), 4),
                     "captions_generated": min(generate_limit, len(idx)),
                     "seconds_per_caption": round(sum(t_cap) / max(1, len(t_cap)), 3), "max_caption": rep.cfg.max_caption},
        **({"pictures": pics} if pics else {}),
        "planner": {"next_step_exact_match_gt_caption": round(gt / max(1, n_lim), 4), "cases": n_lim},
        "pipeline": {"next_step_exact_match": round(pipe / max(1, n_pipe), 4), "cases": n_pipe,
                     "seconds_per_plan_step": round(sum(t_step) / max(1, len(t_step)), 3), "examples": examples},
    }


def _pictures(parts: PARParts, test: data.Episodes, limit: int) -> dict:
    """Exact match of the reporter's captions of the first ``limit`` prompt pictures (``{}`` without any)."""
    rep, tok = parts.reporter, parts.reporter.tokenizer
    items = [(j, c) for js, cs in zip(test.pictures, test.picture_captions) for j, c in zip(js, cs)][:limit]
    if not items:
        return {}
    hits = sum(_norm(rep.caption(test.images[j])) == _norm(tok.decode(tok.encode(c, bos=False, eos=False)[: rep.cfg.max_caption]))
               for j, c in items)
    return {"caption_exact_match": round(hits / len(items), 4), "captions_generated": len(items)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.par.evaluate", description=__doc__.split("\n")[0])
    ap.add_argument("checkpoint", help="a PAR checkpoint folder or name (e.g. par/blocks_bowls)")
    ap.add_argument("--data", required=True)
    ap.add_argument("--limit", type=int, default=200)
    ap.add_argument("--pipeline-limit", type=int, default=60)
    ap.add_argument("--caption-limit", type=int, default=256)
    ap.add_argument("--generate-limit", type=int, default=16)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None, help="JSON file (default CKPT/eval.json)")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    try:
        folder = checkpoints.resolve(a.checkpoint, prefix="par")
        res = evaluate(folder, a.data, a.limit, a.pipeline_limit, a.caption_limit, a.generate_limit)
    except (ValueError, checkpoints.CheckpointNotFound) as exc:
        raise SystemExit(f"error: {exc}") from None
    out = Path(a.out) if a.out else folder / "eval.json"
    out.write_text(json.dumps(res, indent=1))
    print(json.dumps({k: v for k, v in res.items() if k != "pipeline"} | {"pipeline": {k: v for k, v in res["pipeline"].items()
                                                                                     if k != "examples"}}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
