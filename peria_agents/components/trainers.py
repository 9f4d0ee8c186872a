"""``peria-bench train --agent tokenizer | vision-encoder | language-model | image-editor``.

Each reads PERIA dataset folders (``--data``, comma-separated: one domain or all three) and writes a
checkpoint loadable by name through the resolver.  The tokenizer comes first (the other three take
it with ``--tokenizer``, or train the same one on ``--data`` themselves and store it).  The loop,
resume and reports are ``components/train_loop.py``'s; what each trains on is
``components/corpora.py``'s.  See ``docs/components.md`` for the commands and budgets.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from peria_agents.components import corpora
from peria_agents.components import train_loop as loop
from peria_agents.components.text_tokenizer import TextTokenizer
from peria_agents.training import Trainer, add_common_arguments, budget, check_args, check_out_folder

COMMON = ("data", "seed", "batch_size", "lr", "warmup", "weight_decay", "size", "tokenizer", "limit_episodes", "steps")


def _settings(args: argparse.Namespace, extra: tuple[str, ...] = ()) -> dict:
    s = {k: getattr(args, k, None) for k in COMMON + extra}
    s["data"] = ",".join(str(Path(d).resolve()) for d in args.data.split(",") if d)
    return s


# ---------------------------------------------------------------------- tokenizer
def add_tokenizer_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    add_common_arguments(p, steps=1, batch=1)
    p.add_argument("--vocab-size", type=int, default=1000, help="BPE vocabulary size (specials included)")
    p.add_argument("--img-tokens", type=int, default=4, help="K generation tokens [IMG0]..[IMG{K-1}]")
    p.add_argument("--max-len", type=int, default=128)
    return p


def train_tokenizer(args: argparse.Namespace) -> Path:
    """Byte-level BPE on every training-split text of ``--data`` (``--steps``/``--batch`` are unused)."""
    check_args(args)
    out = Path(args.out)
    check_out_folder(out, out / "config.json")
    if (out / "config.json").is_file() and json.loads((out / "config.json").read_text()).get("component") != "tokenizer":
        raise ValueError(f"{out} holds another component's checkpoint; use another --out")
    t0, c0 = time.perf_counter(), time.process_time()
    texts = corpora.all_text(args.data, "train")
    if not texts:
        raise ValueError(f"--data {args.data}: no training-split text")
    tok = TextTokenizer.train(texts, vocab_size=args.vocab_size, n_img=args.img_tokens, max_len=args.max_len)
    tok.save(out)
    args.batch_size = len(texts)
    cfg = {"component": "tokenizer", "type": "byte-level-bpe", "vocab_size": len(tok), "img_tokens": args.img_tokens,
           "max_len": args.max_len, "fingerprint": tok.fingerprint(), "texts": len(texts),
           "extras": {"training": budget(args, 1, time.perf_counter() - t0, time.process_time() - c0, "cpu")}}
    (out / "config.json").write_text(json.dumps(cfg, indent=1))
    print(f"tokenizer: {len(tok)} ids from {len(texts)} texts -> {out}")
    return out


def tokenizer_for(args: argparse.Namespace, max_len: int) -> TextTokenizer:
    """``--tokenizer`` (a tokenizer checkpoint by folder or name) or one trained on ``--data``'s training text."""
    if args.tokenizer is None:
        return TextTokenizer.train(corpora.all_text(args.data, "train"), max_len=max_len)
    from peria_agents.checkpoints import CheckpointNotFound, resolve
    from peria_agents.components.component_io import read_config

    try:
        folder = resolve(args.tokenizer, prefix="components")
    except CheckpointNotFound as exc:
        raise ValueError(f"--tokenizer: {exc}") from None
    read_config(folder, "tokenizer")
    return TextTokenizer.load(folder, max_len=max_len)


# ---------------------------------------------------------------------- vision encoder
def add_vision_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    loop.add_loop_arguments(p, steps=2000, batch=64, lr=3e-4)
    p.add_argument("--val-limit", type=int, default=512, help="test-split pairs used for validation")
    p.add_argument("--dense-weight", type=float, default=0.0,
                   help="> 0: add a linear head on the patch tokens trained to name the object covering each patch "
                        "(privileged annotations of the training split), at this weight beside InfoNCE")
    p.add_argument("--dense-fields", default=",".join(corpora.LABEL_FIELDS),
                   help="the object fields a patch's class is made of (e.g. 'letter': the glyph alone)")
    return p


def val_batch(n: int, size: int, seed: int) -> list[int]:
    """A fixed random sample of ``size`` of ``n`` validation items.  The first items in order come from
    one episode (near-identical keyframes, repeated texts), where InfoNCE stays at chance whatever the
    model: the vision encoder's validation loss read 4.15 (ln 64 = 4.16) that way, 2.27-2.37 on random
    batches of the same test split, against 1.57 on a training batch."""
    return torch.randperm(n, generator=torch.Generator().manual_seed(seed))[:size].tolist()


def _vision_task(args: argparse.Namespace, resume: Path | None, device: str) -> loop.Task:
    from peria_agents.components.vision import VisionConfig, VisionEncoder, retrieval_top1

    if resume is not None:
        model = VisionEncoder.load(resume, device)
    else:
        torch.manual_seed(args.seed)
        tok = tokenizer_for(args, 192)
        cfg = VisionConfig.tiny(len(tok)) if args.size == "tiny" else VisionConfig(vocab_size=len(tok))
        model = None
    size = model.cfg.image_size if model is not None else cfg.image_size
    kf = corpora.keyframes(args.data, "train", size, limit_episodes=args.limit_episodes)
    images, idx, texts, _ = corpora.keyframe_pairs(args.data, "train", size, kf=kf)
    try:
        v_kf = corpora.keyframes(args.data, "test", size)
        v_images, v_idx, v_texts, v_kinds = corpora.keyframe_pairs(args.data, "test", size, kf=v_kf)
    except ValueError:
        v_idx = []
    dense = args.dense_weight > 0
    if dense:
        c = model.cfg if model is not None else cfg
        grid = (c.image_size[0] // c.patch, c.image_size[1] // c.patch)
        fields = c.dense_fields or [f for f in args.dense_fields.split(",") if f]
        labels, classes = corpora.patch_labels(kf, grid, c.dense_classes or None, fields=fields)
        if model is None:
            cfg.dense_classes, cfg.dense_fields = classes, fields
        v_labels = corpora.patch_labels(v_kf, grid, classes, fields=fields)[0] if v_idx else None
    if model is None:
        torch.manual_seed(args.seed)
        model = VisionEncoder(cfg, tok).to(device)

    def losses(step: int, rank: int = 0, world: int = 1) -> dict[str, torch.Tensor]:
        if world > 1:
            raise ValueError("the vision encoder's InfoNCE needs negatives gathered from every rank (not implemented); "
                             "train it on one process")
        b = loop.batch_indices(step, args.batch_size, len(idx), args.seed)
        rows = [idx[i] for i in b]
        enc = model.encode_image(images[rows]) if dense else None  # one image-tower pass for both losses
        out = model.contrastive_loss(images[rows], [texts[i] for i in b], enc)
        if dense:
            d = model.dense_loss(images[rows], labels[rows], enc)
            out = {**out, **d, "infonce": out["loss"], "loss": out["loss"] + args.dense_weight * d["dense"]}
        return out

    def validate() -> dict[str, float]:
        n = min(len(v_idx), args.val_limit)
        with torch.no_grad():
            img = torch.cat([model.image_embedding(v_images[v_idx[s:min(n, s + 64)]]) for s in range(0, n, 64)])
            txt = torch.cat([model.text_embedding(v_texts[s:min(n, s + 64)]) for s in range(0, n, 64)])
            val = val_batch(len(v_idx), 64, args.seed)  # a random draw, as training batches are
            loss = float(model.contrastive_loss(v_images[[v_idx[i] for i in val]], [v_texts[i] for i in val])["loss"])
        out = {"loss": loss}
        if dense:
            rows = sorted(set(v_idx))[: args.val_limit]
            with torch.no_grad():
                out["dense_object_acc"] = float(model.dense_loss(v_images[rows], v_labels[rows])["dense_object_acc"])
        for kind in ("caption", "subinstruction"):
            sel = [i for i in range(n) if v_kinds[i] == kind]
            if len({v_texts[i] for i in sel}) > 1:
                out[f"{kind}_top1_of32"] = retrieval_top1(img[sel].cpu(), txt[sel].cpu(), [v_texts[i] for i in sel], 32, args.seed)
        return out

    n_params = sum(p.numel() for p in model.parameters())
    return loop.Task(model, losses, validate if v_idx else None,
                     f"vision encoder on {device}: {n_params / 1e6:.2f}M parameters, {len(idx)} train pairs, {len(v_idx)} val pairs")


def train_vision(args: argparse.Namespace) -> Path:
    return loop.run(args, _settings(args, ("dense_weight", "dense_fields")), lambda r, d: _vision_task(args, r, d),
                    f"vision-encoder · seed {args.seed} · InfoNCE" + (f" + dense x {args.dense_weight}" if args.dense_weight else ""))


# ---------------------------------------------------------------------- language model
def add_lm_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    loop.add_loop_arguments(p, steps=3000, batch=32, lr=1e-3)
    p.add_argument("--vqa-per-frame", type=int, default=2, help="VQA pairs per keyframe in the corpus")
    p.add_argument("--val-limit", type=int, default=64, help="test-split documents and next-step cases used for validation")
    return p


def _lm_task(args: argparse.Namespace, resume: Path | None, device: str) -> loop.Task:
    from peria_agents.components.language_model import LanguageModel, LMConfig, next_step_exact_match, plan_ids

    train_plans = corpora.plans(args.data, "train")[: args.limit_episodes]
    docs = corpora.documents(args.data, "train", args.vqa_per_frame, args.limit_episodes)
    test_plans = corpora.plans(args.data, "test")
    test_docs = corpora.documents(args.data, "test", args.vqa_per_frame) if test_plans else []
    if resume is not None:
        model = LanguageModel.load(resume, device)
    else:
        torch.manual_seed(args.seed)
        tok = tokenizer_for(args, 256)
        cfg = LMConfig.tiny(len(tok)) if args.size == "tiny" else LMConfig(vocab_size=len(tok))
        torch.manual_seed(args.seed)
        model = LanguageModel(cfg, tok).to(device)
    tok = model.tokenizer
    corpus = [plan_ids(tok, i, s) for i, s in train_plans] + [tok.encode(d) for d in docs]
    val_docs = ([plan_ids(tok, i, s) for i, s in test_plans] + [tok.encode(d) for d in test_docs])[: args.val_limit]

    def losses(step: int, rank: int = 0, world: int = 1) -> dict[str, torch.Tensor]:
        """The global batch's token-mean NLL, of which this rank holds rows rank::world (scaled so that
        the mean over ranks, and of their gradients, is the single-process value)."""
        b = loop.batch_indices(step, args.batch_size, len(corpus), args.seed)
        global_tokens = sum(min(len(corpus[i]), model.cfg.n_positions) - 1 for i in b)
        mine = b[rank::world]
        ids, mask = model.encode_docs([corpus[i] for i in mine])
        local_tokens = int(mask[:, 1:].sum())
        return {"loss": model.loss(ids, mask)["loss"] * local_tokens * world / global_tokens}

    def validate() -> dict[str, float]:
        ppl = model.perplexity(val_docs)
        return {"loss": float(torch.tensor(ppl).log()), "perplexity": ppl,
                "next_step_exact_match": next_step_exact_match(model, test_plans, limit=args.val_limit)}

    n_params = sum(p.numel() for p in model.parameters())
    return loop.Task(model, losses, validate if test_plans else None,
                     f"language model on {device}: {n_params / 1e6:.2f}M parameters, {len(corpus)} train documents "
                     f"({len(train_plans)} plans), {len(val_docs)} val documents")


def train_lm(args: argparse.Namespace) -> Path:
    return loop.run(args, _settings(args, ("vqa_per_frame",)), lambda r, d: _lm_task(args, r, d),
                    f"language-model · seed {args.seed} · causal LM")


# ---------------------------------------------------------------------- image editor
def add_editor_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    loop.add_loop_arguments(p, steps=2000, batch=16, lr=2e-4)
    p.add_argument("--image-size", default=None, help="W,H of the edited images (default 32,24; 64,48 is the actor's)")
    p.add_argument("--prediction-type", choices=("v_prediction", "epsilon", "sample"), default="v_prediction",
                   help="what the UNet predicts (epsilon: IP2P's; v_prediction: the default, see EditorConfig)")
    p.add_argument("--sample-steps", type=int, default=20, help="DDIM steps when validating")
    p.add_argument("--val-limit", type=int, default=16, help="test-split edits sampled when validating")
    p.add_argument("--encoder", default=None, help="a vision-encoder checkpoint: validation also reports its Fréchet distance")
    p.add_argument("--text-tower", default="", help="a vision-encoder checkpoint whose frozen text tower encodes the "
                   "sub-instructions (default: the editor's own text encoder, trained from scratch)")
    p.add_argument("--residual-scale", type=float, default=1.0,
                   help="multiply the diffused residual by this (its std is ~0.02; see EditorConfig.residual_scale)")
    p.add_argument("--change-weight", type=float, default=0.0,
                   help="weight the loss on the pixels that change by 1 + this (see EditorConfig.change_weight)")
    return p


def _editor_task(args: argparse.Namespace, resume: Path | None, device: str) -> loop.Task:
    from peria_agents.components.image_editor import EditorConfig, ImageEditor, evaluate_edits

    if resume is not None:
        model = ImageEditor.load(resume, device)
    else:
        torch.manual_seed(args.seed)
        tok = tokenizer_for(args, 48)
        cfg = EditorConfig.tiny(len(tok)) if args.size == "tiny" else EditorConfig(vocab_size=len(tok))
        if args.image_size:
            cfg.image_size = tuple(int(v) for v in args.image_size.split(","))
        cfg.prediction_type = args.prediction_type
        cfg.text_tower = args.text_tower
        cfg.residual_scale = args.residual_scale
        cfg.change_weight = args.change_weight
        cfg.__post_init__()
        torch.manual_seed(args.seed)
        model = ImageEditor(cfg, tok).to(device)
    size = model.cfg.image_size
    before, after, texts = corpora.edits(args.data, "train", size, args.limit_episodes)
    try:
        vb, va, vt = corpora.edits(args.data, "test", size)
    except ValueError:
        vt = []
    n_val = min(len(vt), args.val_limit)
    encoder = None
    if args.encoder:
        from peria_agents.components.evaluate import _resolve
        from peria_agents.components.vision import VisionEncoder

        encoder = VisionEncoder.load(_resolve(args.encoder), device).freeze()

    def losses(step: int, rank: int = 0, world: int = 1) -> dict[str, torch.Tensor]:
        b = loop.batch_indices(step, args.batch_size, len(texts), args.seed)
        draws = {k: v[rank::world] for k, v in model.draws(len(b), loop.step_generator(args.seed, step)).items()}
        b = b[rank::world]
        return {"loss": model.loss(before[b], [texts[i] for i in b], after[b], draws=draws)["loss"]}

    def validate() -> dict[str, float]:
        with torch.no_grad():
            loss = float(model.loss(vb[:64], vt[:64], va[:64], torch.Generator().manual_seed(args.seed))["loss"])
        ev = evaluate_edits(model, vb[:n_val], vt[:n_val], va[:n_val], steps=args.sample_steps, encoder=encoder)
        return {"loss": loss, **{k: v for k, v in ev.items() if k != "n"}}

    n_params = sum(p.numel() for p in model.parameters())
    return loop.Task(model, losses, validate if n_val else None,
                     f"image editor {size[0]}x{size[1]} on {device}: {n_params / 1e6:.2f}M parameters, {len(texts)} train edits, "
                     f"{len(vt)} val edits")


def train_editor(args: argparse.Namespace) -> Path:
    return loop.run(args, _settings(args, ("image_size", "prediction_type", "text_tower", "residual_scale",
                                                            "change_weight")), lambda r, d: _editor_task(args, r, d),
                    f"image-editor · seed {args.seed} · DDPM epsilon MSE")


TOKENIZER = Trainer("tokenizer", "the shared byte-level BPE tokenizer with <img> [IMGk] <sep> <done>, on training-split text",
                    add_tokenizer_arguments, train_tokenizer)
VISION_ENCODER = Trainer("vision-encoder", "the CLIP stand-in: ViT + text tower, InfoNCE on (keyframe, caption / sub-instruction)",
                         add_vision_arguments, train_vision)
LANGUAGE_MODEL = Trainer("language-model", "the LLM stand-in: GPT-2 from config, causal LM on plans, captions and VQA",
                         add_lm_arguments, train_lm)
IMAGE_EDITOR = Trainer("image-editor", "the InstructPix2Pix stand-in: pixel UNet, DDPM, DDIM + two-way CFG, on single-step edits",
                       add_editor_arguments, train_editor)
