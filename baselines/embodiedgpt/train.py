"""Train EmbodiedGPT: ``python -m baselines.embodiedgpt.train --data DIR --out CKPT`` (``peria-bench train --agent embodiedgpt``).

Every (episode, t) of the training split is one example: keyframe t, the instruction and the steps
before t -> the remaining plan ``s_t .. s_T <done>`` (t = T: just ``<done>``).  The embodied-former
and the projection are trained from scratch, the shared LM (``--lm``, default the committed
``components/blocks_bowls/lm``) is fully fine-tuned, the vision encoder (``--vision``) is frozen.
The default budget is the one every LM planner here shares: 600 steps x batch 16, AdamW 3e-4,
seed 0.  The loop is the shared components' (``train_loop``): deterministic, resumable,
``train_log.jsonl`` + ``loss_curves.png``, the budget in ``config.json``; bad input is refused in
one line before anything is written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from baselines.embodiedgpt.model import EmbodiedGPT, load_lm
from peria_agents.components import corpora, defaults, prompt_images
from peria_agents.components import train_loop as loop
from peria_agents.training import Trainer

COMMON = ("data", "seed", "batch_size", "lr", "warmup", "weight_decay", "limit_episodes", "steps", "lm", "vision",
          "queries", "former_layers")


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    loop.add_loop_arguments(p, steps=600, batch=16, lr=3e-4)
    p.set_defaults(val_every=300, save_every=100)
    p.add_argument("--lm", default=None, help="the shared language model to start from (default: the committed one of --data's domain)")
    p.add_argument("--vision", default=None, help="the frozen vision encoder (default: the committed one of --data's domain)")
    p.add_argument("--queries", type=int, default=16, help="learned query tokens of the embodied-former")
    p.add_argument("--former-layers", type=int, default=2, help="layers of the embodied-former")
    p.add_argument("--val-limit", type=int, default=32, help="test-split next-step cases scored when validating")
    return p


def _settings(args: argparse.Namespace) -> dict:
    s = {k: getattr(args, k, None) for k in COMMON}
    s["data"] = ",".join(str(Path(d).resolve()) for d in args.data.split(",") if d)
    return s


def examples(kf: corpora.Keyframes) -> tuple[list[int], list[tuple[str, list[str], list[str]]], list[torch.Tensor]]:
    """(keyframe index, (instruction, steps before t, steps from t), the prompt's pictures) for every
    t = 0 .. T of every episode.  A multimodal (VIMA) episode's instruction is its prompt's template
    and its pictures (uint8 ``[n, 3, h, w]`` at the keyframes' size, one tensor shared by the
    episode's examples) fill the placeholders; a text prompt has none."""
    size = (kf.images.shape[-1], kf.images.shape[-2])
    idx, out, pics = [], [], []
    for ep in kf.eps:
        s, steps = kf.start[(ep.env_id, ep.episode_id)], list(ep.subinstructions)
        prompt = prompt_images.episode_prompt(ep)
        p = prompt_images.images(prompt, size)
        words = prompt_images.template(prompt if len(p) else None, ep.instruction)
        for t in range(len(steps) + 1):
            idx.append(s + t)
            out.append((words, steps[:t], steps[t:]))
            pics.append(p)
    return idx, out, pics


def patches_of(model: EmbodiedGPT, images: torch.Tensor, idx: list[int]) -> torch.Tensor:
    return torch.cat([model.patch_tokens(images[idx[s:s + 256]]).cpu() for s in range(0, len(idx), 256)])


def picture_patches(model: EmbodiedGPT, pics: list[torch.Tensor]) -> list[torch.Tensor]:
    """The frozen patch tokens of each example's prompt pictures, encoded once per episode."""
    done: dict[int, torch.Tensor] = {}
    for p in pics:
        if id(p) not in done:
            done[id(p)] = model.patch_tokens(p).cpu() if len(p) else torch.zeros(0)
    return [done[id(p)] for p in pics]


def _task(args: argparse.Namespace, resume: Path | None, device: str) -> loop.Task:
    if resume is not None:
        model = EmbodiedGPT.load(resume, device)
    else:
        lm = load_lm(args.lm, device)
        if args.tokenizer is not None:
            from peria_agents.components.trainers import tokenizer_for

            if tokenizer_for(args, 256).fingerprint() != lm.tokenizer.fingerprint():
                raise ValueError(f"--tokenizer {args.tokenizer} is not the tokenizer of --lm {args.lm}")
        if args.queries < 1 or args.former_layers < 1:
            raise ValueError("--queries and --former-layers must be >= 1")
        torch.manual_seed(args.seed)
        model = EmbodiedGPT.from_pretrained(lm, args.vision, queries=args.queries, layers=args.former_layers)
    size = model.vision.cfg.image_size
    kf = corpora.keyframes(args.data, "train", size, limit_episodes=args.limit_episodes)
    idx, ex, pics = examples(kf)
    patches, pics = patches_of(model, kf.images, idx), picture_patches(model, pics)
    try:
        tk = corpora.keyframes(args.data, "test", size)
        v_idx, v_ex, v_pics = (x[:64] for x in examples(tk))
        v_patches, v_pics = patches_of(model, tk.images, v_idx), picture_patches(model, v_pics)
    except ValueError:
        v_ex = []
    cases = [i for i, e in enumerate(v_ex) if e[2]][: args.val_limit]

    def losses(step: int, rank: int = 0, world: int = 1) -> dict[str, torch.Tensor]:
        b = loop.batch_indices(step, args.batch_size, len(ex), args.seed)[rank::world]
        return model.loss(patches[b], [ex[i] for i in b], [pics[i] for i in b])

    def validate() -> dict[str, float]:
        with torch.no_grad():
            out = model.loss(v_patches, v_ex, v_pics)
        hits = 0
        for i in cases:
            got = model.plan_patches(v_patches[i:i + 1], v_ex[i][0], v_ex[i][1], 1, v_pics[i] if len(v_pics[i]) else None)
            hits += bool(got) and got[0] == v_ex[i][2][0]
        return {"loss": float(out["loss"]), "token_accuracy": float(out["token_accuracy"]),
                "next_step_exact_match": hits / max(1, len(cases))}

    n_train = sum(p.numel() for p in model.parameters() if p.requires_grad)
    n_former = sum(p.numel() for p in model.former.parameters())
    return loop.Task(model, losses, validate if v_ex else None,
                     f"EmbodiedGPT on {device}: {n_train / 1e6:.2f}M trained parameters (embodied-former {n_former / 1e6:.2f}M, "
                     f"vision encoder frozen), {len(ex)} train examples", curve_keys=("loss", "token_accuracy"))


def train(args: argparse.Namespace) -> Path:
    defaults.fill(args, lm="lm", vision="vision")
    return loop.run(args, _settings(args), lambda r, d: _task(args, r, d), f"embodiedgpt · seed {args.seed} · plan-chain CE")


TRAINER = Trainer("embodiedgpt", "EmbodiedGPT: frozen ViT -> embodied-former -> prefix into the shared LM, trained on plan chains",
                  add_arguments, train)


def main(argv: list[str] | None = None) -> int:
    return TRAINER.main(argv, prog="python -m baselines.embodiedgpt.train", description=__doc__.split("\n")[0])


if __name__ == "__main__":
    raise SystemExit(main())
