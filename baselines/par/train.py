"""Train PAR: ``python -m baselines.par.train --data DIR --out CKPT`` (``peria-bench train --agent par``).

Two parts, trained separately into ``CKPT/reporter`` and ``CKPT/planner`` (``--part`` trains one;
two processes may train the two parts at once), then ``CKPT/config.json`` names them:

* the **reporter** (``--reporter-steps``): keyframe -> scene caption, the frozen shared vision
  encoder + a projector + the shared LM, fully fine-tuned (``baselines.par.model.Reporter``);
* the **planner** (``--steps``, the planner budget shared with the other LM planners: 600 x 16,
  AdamW 3e-4): the shared LM, text only, fully fine-tuned on (instruction, ground-truth caption of
  the current keyframe, previous steps) -> next step.  At test time it reads the reporter's caption.

Both start from ``--lm`` (default the committed ``components/blocks_bowls/lm``, whose tokenizer is
``components/blocks_bowls/tokenizer``).  The loop is the shared components' (``train_loop``):
deterministic for ``--seed``, resumable, ``train_log.jsonl`` + ``loss_curves.png`` per part, the
budget in each part's ``config.json`` (``extras.training``); bad input is refused in one line
before anything is written.
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import torch

from baselines.par import data
from baselines.par.model import PLANNER, REPORTER, Planner, Reporter, load_lm
from peria_agents.components import defaults
from peria_agents.components import train_loop as loop
from peria_agents.training import Trainer, check_args, write_json

COMPONENT = "par"
PARTS = ("reporter", "planner")
OWN_FILES = {*PARTS, "config.json", "eval.json", "README.md"}
COMMON = ("data", "seed", "batch_size", "lr", "warmup", "weight_decay", "limit_episodes", "steps", "lm", "vision", "max_caption")


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    loop.add_loop_arguments(p, steps=600, batch=16, lr=3e-4)
    p.set_defaults(val_every=300, save_every=100)
    p.add_argument("--lm", default=None, help="the shared language model both parts start from (default: the committed one of --data's domain)")
    p.add_argument("--vision", default=None, help="the frozen vision encoder of the reporter (default: the committed one of --data's domain)")
    p.add_argument("--part", choices=("both", *PARTS), default="both", help="train one part only (the other may run in parallel)")
    p.add_argument("--reporter-steps", type=int, default=200, help="optimizer steps of the reporter (its own budget)")
    p.add_argument("--max-caption", type=int, default=96,
                   help="caption pieces the reporter learns / writes and the planner reads at most (the caption's beginning)")
    p.add_argument("--val-limit", type=int, default=32, help="test-split next-step cases scored when validating")
    p.add_argument("--caption-val", type=int, default=4, help="test-split captions generated when validating the reporter")
    return p


def _settings(args: argparse.Namespace) -> dict:
    s = {k: getattr(args, k, None) for k in COMMON}
    s["data"] = ",".join(str(Path(d).resolve()) for d in args.data.split(",") if d)
    return s


def _check_out(out: Path) -> None:
    if out.is_dir():
        extra = sorted(p.name for p in out.iterdir() if p.name not in OWN_FILES)
        if extra:
            raise ValueError(f"{out} exists and is not a PAR checkpoint ({', '.join(extra[:3])} ...); use another --out")
        cfg = out / "config.json"
        if cfg.is_file() and json.loads(cfg.read_text()).get("component") != COMPONENT:
            raise ValueError(f"{out} holds another model's checkpoint; use another --out")
    elif out.exists():
        raise ValueError(f"--out {out} is a file")


def _check_tokenizer(args: argparse.Namespace, lm) -> None:
    if args.tokenizer is None:
        return
    from peria_agents.components.trainers import tokenizer_for

    if tokenizer_for(args, 256).fingerprint() != lm.tokenizer.fingerprint():
        raise ValueError(f"--tokenizer {args.tokenizer} is not the tokenizer of --lm {args.lm}")


# ---------------------------------------------------------------------- the reporter
def _patches(model: Reporter, images: torch.Tensor, idx: list[int]) -> torch.Tensor:
    return torch.cat([model.patch_tokens(images[idx[s:s + 256]]).cpu() for s in range(0, len(idx), 256)])


def _reporter_task(args: argparse.Namespace, resume: Path | None, device: str) -> loop.Task:
    if resume is not None:
        model = Reporter.load(resume, device)
    else:
        lm = load_lm(args.lm, device)
        _check_tokenizer(args, lm)
        torch.manual_seed(args.seed)
        model = Reporter.from_pretrained(lm, args.vision, max_caption=args.max_caption)
    size = model.vision.cfg.image_size
    train = data.load(args.data, "train", size, args.limit_episodes)
    idx, texts = data.caption_items(train)
    patches = _patches(model, train.images, idx)
    try:
        test = data.load(args.data, "test", size)
        v_idx, v_texts = data.caption_items(test)
        v_idx, v_texts = v_idx[:64], v_texts[:64]
        v_patches = _patches(model, test.images, v_idx)
    except ValueError:
        v_texts = []

    def losses(step: int, rank: int = 0, world: int = 1) -> dict[str, torch.Tensor]:
        b = loop.batch_indices(step, args.batch_size, len(idx), args.seed)[rank::world]
        return model.loss(patches[b], [texts[i] for i in b])

    def validate() -> dict[str, float]:
        with torch.no_grad():
            out = model.loss(v_patches, v_texts)
        n = min(args.caption_val, len(v_texts))
        hits = sum(model.caption_patches(v_patches[i:i + 1]) == v_texts[i] for i in range(n))
        return {"loss": float(out["loss"]), "token_accuracy": float(out["token_accuracy"]), "caption_exact_match": hits / max(1, n)}

    n_train = sum(p.numel() for p in model.parameters() if p.requires_grad)
    return loop.Task(model, losses, validate if v_texts else None,
                     f"PAR reporter on {device}: {n_train / 1e6:.2f}M trained parameters (vision encoder frozen), "
                     f"{len(texts)} train captions", curve_keys=("loss", "token_accuracy"))


# ---------------------------------------------------------------------- the planner
def _planner_task(args: argparse.Namespace, resume: Path | None, device: str) -> loop.Task:
    if resume is not None:
        model = Planner.load(resume, device)
    else:
        lm = load_lm(args.lm, device)
        _check_tokenizer(args, lm)
        torch.manual_seed(args.seed)
        model = Planner.from_pretrained(lm, max_report=args.max_caption)
    cases = data.planner_cases(data.load(args.data, "train", None, args.limit_episodes))
    try:
        test = data.planner_cases(data.load(args.data, "test", None))
    except ValueError:
        test = []
    steps = [c for c in test if c[3] is not None][: args.val_limit]

    def losses(step: int, rank: int = 0, world: int = 1) -> dict[str, torch.Tensor]:
        b = loop.batch_indices(step, args.batch_size, len(cases), args.seed)[rank::world]
        return model.loss([cases[i] for i in b])

    def validate() -> dict[str, float]:
        with torch.no_grad():
            out = model.loss(test[:64])
        hits = sum(model.next_step(i, c, p) == g for i, c, p, g in steps)
        return {"loss": float(out["loss"]), "token_accuracy": float(out["token_accuracy"]),
                "next_step_exact_match": hits / max(1, len(steps))}

    n = sum(p.numel() for p in model.parameters())
    return loop.Task(model, losses, validate if test else None,
                     f"PAR planner on {device}: {n / 1e6:.2f}M parameters (text only), {len(cases)} train cases",
                     curve_keys=("loss", "token_accuracy"))


# ---------------------------------------------------------------------- both
def write_config(out: Path) -> Path | None:
    """``out/config.json`` naming the two parts, once both are trained."""
    parts = {p: json.loads((out / p / "config.json").read_text()) for p in PARTS if (out / p / "config.json").is_file()}
    if set(parts) != set(PARTS):
        return None
    if parts["reporter"]["component"] != REPORTER or parts["planner"]["component"] != PLANNER:
        raise ValueError(f"{out}: its parts are not a PAR reporter and planner")
    cfg = {"component": COMPONENT, "reporter": "reporter", "planner": "planner", "vision": parts["reporter"]["vision"],
           "training": {p: parts[p]["extras"].get("training") for p in PARTS}}
    write_json(out / "config.json", cfg)
    return out


def train(args: argparse.Namespace) -> Path:
    defaults.fill(args, lm="lm", vision="vision")
    check_args(args)
    if args.reporter_steps < 1:
        raise ValueError(f"--reporter-steps must be >= 1, got {args.reporter_steps}")
    out = Path(args.out)
    _check_out(out)
    parts = PARTS if args.part == "both" else (args.part,)
    for part in parts:
        a = copy.copy(args)
        a.out = str(out / part)
        if part == "reporter":
            a.steps = args.reporter_steps
            loop.run(a, _settings(a), lambda r, d, a=a: _reporter_task(a, r, d), f"par-reporter · seed {a.seed} · caption CE")
        else:
            loop.run(a, _settings(a), lambda r, d, a=a: _planner_task(a, r, d), f"par-planner · seed {a.seed} · next-step CE")
    write_config(out)
    return out


TRAINER = Trainer("par", "PAR: a captioner (reporter) and the text-only LM planner fed by its captions", add_arguments, train)


def main(argv: list[str] | None = None) -> int:
    return TRAINER.main(argv, prog="python -m baselines.par.train", description=__doc__.split("\n")[0])


if __name__ == "__main__":
    raise SystemExit(main())
