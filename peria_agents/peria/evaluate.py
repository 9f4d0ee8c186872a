"""Held-out measures of the two stages (what the trainer validates and docs/peria.md reports).

* perceive (paper App. F.1): teacher-forced caption token accuracy per caption kind, and VQA
  accuracy (the greedy answer equals the reference, whitespace-normalised) per question type;
* plan: teacher-forced CE / token accuracy, next sub-instruction exact match (greedy), and the
  subgoal images' SSIM / PSNR against the ground-truth next keyframe, beside the "copy the
  current keyframe" baseline.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence

import torch

from peria_agents.peria.data import Example
from peria_agents.peria.model import PERIA


def norm(s: str) -> str:
    return " ".join(s.split()).strip().rstrip(".").lower()


def perceive_batch(model: PERIA, examples: Sequence[Example], visual: torch.Tensor, max_len: int = 160
                   ) -> dict[str, torch.Tensor]:
    """Token ids, labels and the visual tokens of stage-1 examples (``visual``: the keyframes' cache),
    cut to ``max_len`` tokens (long scene captions lose their tail)."""
    seqs = [model.perceive_ids(len(e.images), e.prompt, e.target) for e in examples]
    b = model.collate([(ids[:max(max_len, start + 1)], start) for ids, start in seqs])
    b["visual"] = visual[[i for e in examples for i in e.images]]
    return b


@torch.no_grad()
def perception(model: PERIA, examples: Sequence[Example], visual: torch.Tensor, limit: int = 64,
               vqa_limit: int = 64, batch: int = 16, max_len: int = 160) -> dict[str, float]:
    """Caption token accuracy per kind (``caption_acc/<kind>``), VQA accuracy per question type
    (``vqa_acc/<type>``) and overall; the first ``limit`` / ``vqa_limit`` examples of each."""
    out: dict[str, float] = {}
    by_kind: dict[str, list[Example]] = defaultdict(list)
    for e in examples:
        by_kind[e.kind].append(e)
    losses = []
    for kind, items in sorted(by_kind.items()):
        items = items[: (vqa_limit if kind == "vqa" else limit)]
        hits = total = 0
        for s in range(0, len(items), batch):
            b = perceive_batch(model, items[s:s + batch], visual, max_len)
            logits, _, _ = model.forward_tokens(b["ids"], b["mask"], b["visual"])
            ce, _ = model.text_loss(logits, b["labels"])
            losses.append(float(ce))
            tg = b["labels"][:, 1:]
            m = tg != -100
            hits += int((logits[:, :-1].argmax(-1)[m] == tg[m]).sum())
            total += int(m.sum())
        out[f"token_acc/{kind}"] = hits / max(1, total)
    out["loss"] = sum(losses) / max(1, len(losses))
    tok = model.tokenizer
    per_type: dict[str, list[int]] = defaultdict(list)
    for e in by_kind.get("vqa", [])[:vqa_limit]:
        ids, start = model.perceive_ids(1, e.prompt, "")
        ids = ids[:start]
        gen = model.generate(ids, visual[e.images], [tok.eos_id, tok.sep_id], 48)
        per_type[e.category].append(int(norm(tok.decode(gen)) == norm(e.target)))
    for cat, v in sorted(per_type.items()):
        out[f"vqa_acc/{cat}"] = sum(v) / len(v)
    if per_type:
        allv = [x for v in per_type.values() for x in v]
        out["vqa_acc"] = sum(allv) / len(allv)
    return out


def plan_batch(model: PERIA, examples: Sequence[Example], images: torch.Tensor, visual: torch.Tensor) -> dict:
    b = model.collate([model.plan_ids(e.prompt, e.previous, e.target) for e in examples])
    b["visual"] = torch.cat([model.plan_visual(visual[e.images[0]], visual[e.images[1:]]) for e in examples])[None]
    b["before"] = images[[e.images[0] for e in examples]]
    b["after"] = images[[e.after for e in examples]]
    b["subs"] = [e.target for e in examples]
    return b


@torch.no_grad()
def planning(model: PERIA, examples: Sequence[Example], images: torch.Tensor, visual: torch.Tensor, limit: int = 32,
             image_limit: int = 8, seed: int = 0, batch: int = 16) -> dict[str, float]:
    """Teacher-forced losses on ``limit`` examples; greedy exact match on them; subgoal image SSIM/PSNR
    (and the copy baseline's) on the first ``image_limit``."""
    from peria_agents.components import metrics

    items = list(examples[:limit])
    sums: dict[str, float] = defaultdict(float)
    n = 0
    for s in range(0, len(items), batch):
        b = plan_batch(model, items[s:s + batch], images, visual)
        draws = model.editor.draws(len(b["subs"]), torch.Generator().manual_seed(seed + s)) if model.cfg.img_tokens else None
        res = model.plan_loss(b, b["visual"], b["before"], b["after"], b["subs"], draws)
        for k, v in res.items():
            sums[k] += float(v) * len(b["subs"])
        n += len(b["subs"])
    out = {k: v / max(1, n) for k, v in sums.items()}
    hits, ssim, psnr, c_ssim, c_psnr, m = 0, 0.0, 0.0, 0.0, 0.0, 0
    for i, e in enumerate(items):
        text, img = model.plan(images[e.images[0]], e.prompt, e.previous, seed=seed + i, assets=images[e.images[1:]])
        hits += int(norm(text) == norm(e.target))
        if img is not None and i < image_limit:
            size = (img.shape[0], img.shape[1])
            gt = torch.nn.functional.adaptive_avg_pool2d(images[e.after][None].float() / 255, size)
            cur = torch.nn.functional.adaptive_avg_pool2d(images[e.images[0]][None].float() / 255, size)
            pred = torch.from_numpy(img).permute(2, 0, 1)[None].float() / 255
            ssim += float(metrics.ssim(pred, gt)[0])
            psnr += float(metrics.psnr(pred, gt)[0])
            c_ssim += float(metrics.ssim(cur, gt)[0])
            c_psnr += float(metrics.psnr(cur, gt)[0])
            m += 1
    out["next_step_exact_match"] = hits / max(1, len(items))
    if m:
        out.update({"subgoal_ssim": ssim / m, "subgoal_psnr": psnr / m, "copy_ssim": c_ssim / m, "copy_psnr": c_psnr / m})
    return out


def main(argv: list[str] | None = None) -> int:
    """``python -m peria_agents.peria.evaluate``: a checkpoint's held-out measures with its own test
    keyframes and with the keyframes shuffled across items (does the model read the image?)."""
    import argparse
    import json

    ap = argparse.ArgumentParser(prog="python -m peria_agents.peria.evaluate", description=main.__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True, help="a PERIA checkpoint (stage 1 or final)")
    ap.add_argument("--data", required=True)
    ap.add_argument("--stage", choices=("perceive", "plan"), default="plan")
    ap.add_argument("--limit", type=int, default=64, help="test items per measure")
    ap.add_argument("--vqa-limit", type=int, default=0, help="VQA questions answered greedily (perceive)")
    ap.add_argument("--editor", default=None, help="load with this editor (a stage-1 checkpoint trained before it)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    from peria_agents import checkpoints
    from peria_agents.peria import data as pdata

    torch.set_num_threads(1)
    model = PERIA.load(checkpoints.resolve(a.checkpoint), editor=a.editor).eval()
    te = pdata.load(a.data, "test")
    vis = torch.cat([model.visual(te.images[s:s + 256]) for s in range(0, len(te.images), 256)])
    perm = torch.randperm(len(vis), generator=torch.Generator().manual_seed(a.seed))
    for name, v, imgs in (("own keyframes", vis, te.images), ("shuffled keyframes", vis[perm], te.images[perm])):
        if a.stage == "perceive":
            r = perception(model, te.perceive, v, a.limit, a.vqa_limit)
        else:  # the shuffled run plans from another item's keyframe (text and subgoal both)
            r = planning(model, te.plan, imgs, v, a.limit, 0, a.seed)
        print(name, json.dumps({k: round(x, 4) for k, x in r.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
