"""EmbodiedGPT at CPU scale: frozen vision encoder -> embodied-former -> prefix into the shared LM.

* The shared vision encoder, frozen and referenced by name (its weights are not copied into this
  checkpoint), gives the keyframe's 48 patch tokens (128-d).
* The **embodied-former** (a small Q-Former): ``queries`` learned query tokens and the
  instruction's tokens (their own embedding table) share each layer's self-attention, as in
  EmbodiedGPT / InstructBLIP, so the instruction conditions what the queries extract; then the
  queries cross-attend the patch tokens, and a feed-forward block follows.  ``layers`` such
  layers, width ``dim``; a linear projection to the LM's width.
* The projected queries overwrite the ``<img>`` span of
  ``<bos> <img>xQ instruction <sep> s_1 <sep> ... s_t <sep>`` (EmbodiedGPT's placeholder span) and
  the shared LM, fully fine-tuned (the protocol every LM planner here shares), is trained to write
  the **whole remaining plan** as a chain, ``s_t+1 <sep> s_t+2 <sep> ... <done> <eos>`` (only the
  answer is scored).  Re-planned after every primitive; the first step of the chain is acted on.
* A multimodal (VIMA) prompt's pictures go through the same embodied-former, each read by the
  first ``picture_queries`` (4) queries, and their outputs fill ``<img>`` slots where the
  template's ``{placeholders}`` stand (:mod:`peria_agents.components.prompt_images`).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from peria_agents import checkpoints
from peria_agents.components import component_io as io
from peria_agents.components import defaults, prompt_images
from peria_agents.components.language_model import LanguageModel, LMConfig
from peria_agents.components.pinned import checkpoint_ref, load_frozen_vision, load_lm, weights_sha  # noqa: F401

COMPONENT = "embodiedgpt"
STEP_ROOM = 32  # pieces one generated step may take


@dataclass
class EmbodiedGPTConfig:
    component: str = COMPONENT
    lm: dict = None  # the LMConfig fields of the language model
    vision: str = defaults.VISION
    vision_sha: str = ""
    queries: int = 16
    dim: int = 128
    layers: int = 2
    heads: int = 4
    max_text: int = 48  # instruction pieces the former reads
    picture_queries: int = 4  # queries (the first ones) that read each prompt picture
    extras: dict = None

    def __post_init__(self):
        self.lm = dict(self.lm or {})
        self.extras = dict(self.extras or {})


class FormerLayer(nn.Module):
    """Self-attention over [queries; instruction], queries cross-attend the patches, then a feed-forward."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.n1, self.n2, self.n3, self.nkv = (nn.LayerNorm(dim) for _ in range(4))
        self.self_attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.cross_attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.ff = nn.Sequential(nn.Linear(dim, 4 * dim), nn.GELU(), nn.Linear(4 * dim, dim))

    def forward(self, q: torch.Tensor, text: torch.Tensor, text_pad: torch.Tensor, patches: torch.Tensor):
        nq = q.shape[1]
        x = torch.cat([q, text], 1)
        pad = torch.cat([torch.zeros(q.shape[0], nq, dtype=torch.bool, device=q.device), text_pad], 1)
        h = self.n1(x)
        x = x + self.self_attn(h, h, h, key_padding_mask=pad, need_weights=False)[0]
        q, text = x[:, :nq], x[:, nq:]
        kv = self.nkv(patches)
        q = q + self.cross_attn(self.n2(q), kv, kv, need_weights=False)[0]
        x = torch.cat([q, text], 1)
        x = x + self.ff(self.n3(x))
        return x[:, :nq], x[:, nq:]


class EmbodiedFormer(nn.Module):
    """Learned queries conditioned on the instruction, reading the patch tokens -> ``[B, Q, out_dim]``."""

    def __init__(self, cfg: EmbodiedGPTConfig, vision_dim: int, vocab: int, out_dim: int):
        super().__init__()
        self.query = nn.Parameter(torch.randn(1, cfg.queries, cfg.dim) * 0.02)
        self.text = nn.Embedding(vocab, cfg.dim, padding_idx=0)
        self.text_pos = nn.Parameter(torch.randn(1, cfg.max_text, cfg.dim) * 0.02)
        self.patch_in = nn.Linear(vision_dim, cfg.dim)
        self.layers = nn.ModuleList(FormerLayer(cfg.dim, cfg.heads) for _ in range(cfg.layers))
        self.norm = nn.LayerNorm(cfg.dim)
        self.proj = nn.Linear(cfg.dim, out_dim)

    def forward(self, patches: torch.Tensor, text_ids: torch.Tensor, queries: int | None = None) -> torch.Tensor:
        """``[B, queries, out_dim]`` (``queries``: the first that many learned queries; all by default)."""
        kv = self.patch_in(patches)
        text = self.text(text_ids) + self.text_pos[:, : text_ids.shape[1]]
        q = self.query[:, :queries].expand(patches.shape[0], -1, -1)
        for layer in self.layers:
            q, text = layer(q, text, text_ids == 0, kv)
        return self.proj(self.norm(q))


def pad_examples(seqs: Sequence[tuple[list[int], list[int]]]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    n = max(len(s) for s, _ in seqs)
    ids = torch.zeros(len(seqs), n, dtype=torch.long)
    mask = torch.zeros(len(seqs), n, dtype=torch.long)
    labels = torch.full((len(seqs), n), -100, dtype=torch.long)
    for i, (s, lab) in enumerate(seqs):
        ids[i, : len(s)] = torch.tensor(s)
        mask[i, : len(s)] = 1
        labels[i, : len(lab)] = torch.tensor(lab)
    return ids, mask, labels


class EmbodiedGPT(nn.Module):
    """(keyframe, instruction, previous steps) -> the remaining plan (see the module docstring)."""

    def __init__(self, cfg: EmbodiedGPTConfig, tokenizer: Any, lm: LanguageModel | None = None, device: str = "cpu"):
        super().__init__()
        self.cfg = cfg
        self.lm = lm if lm is not None else LanguageModel(LMConfig(**cfg.lm), tokenizer)
        vision = load_frozen_vision(cfg.vision, cfg.vision_sha or None, device)
        object.__setattr__(self, "vision", vision)  # not a submodule: frozen, referenced, never saved here
        self.former = EmbodiedFormer(cfg, vision.cfg.dim, len(self.lm.tokenizer), self.lm.cfg.n_embd)

    # ------------------------------------------------------------------ files
    @classmethod
    def from_pretrained(cls, lm: LanguageModel, vision_ref: str, **kw: Any) -> EmbodiedGPT:
        try:
            folder = checkpoints.resolve(vision_ref, prefix="components")
        except checkpoints.CheckpointNotFound as exc:
            raise ValueError(f"--vision: {exc}") from None
        cfg = EmbodiedGPTConfig(lm=dataclasses.asdict(lm.cfg) | {"extras": {}}, vision=checkpoint_ref(folder),
                                vision_sha=weights_sha(folder), **kw)
        return cls(cfg, lm.tokenizer, lm=lm, device=str(lm.device))

    def save(self, folder: str | os.PathLike, metadata: dict[str, str] | None = None) -> Path:
        return io.save_checkpoint(folder, self.cfg, self, self.tokenizer, metadata)

    @classmethod
    def load(cls, folder: str | os.PathLike, device: str = "cpu") -> EmbodiedGPT:
        d, fp = io.split_config(io.read_config(folder, COMPONENT))
        cfg = io.config_from_dict(EmbodiedGPTConfig, d)
        model = cls(cfg, io.load_tokenizer(folder, fp, cfg.lm["n_positions"]), device=device)
        return io.load_weights(model, folder, device).to(device)

    @property
    def tokenizer(self):
        return self.lm.tokenizer

    @property
    def device(self) -> torch.device:
        return self.lm.device

    # ------------------------------------------------------------------ sequences
    @torch.no_grad()
    def patch_tokens(self, images: torch.Tensor) -> torch.Tensor:
        """The frozen encoder's patch tokens ``[B, N, C]`` of uint8 keyframes ``[B, 3, H, W]``."""
        return self.vision.encode_image(images)[0]

    def text_ids(self, instructions: Sequence[str]) -> torch.Tensor:
        return self.tokenizer(list(instructions), max_len=self.cfg.max_text, pad_to_longest=True).to(self.device)

    def sequence(self, instruction: str, previous: Sequence[str], remaining: Sequence[str] | None) -> tuple[list[int], list[int]]:
        """(ids, labels) of the prompt then ``s_t+1 <sep> ... <done> <eos>`` (``None``: the prompt only)."""
        tok, n_pos = self.tokenizer, self.lm.cfg.n_positions
        head = [tok.bos_id] + [tok.img_id] * self.cfg.queries
        for piece in prompt_images.pieces(instruction):
            head += [tok.img_id] * self.cfg.picture_queries if piece is None else tok.encode(piece, bos=False, eos=False)
        head.append(tok.sep_id)
        steps = [tok.encode(s, bos=False, eos=False) + [tok.sep_id] for s in previous]
        while steps and len(head) + sum(map(len, steps)) > n_pos - STEP_ROOM:
            steps = steps[1:]  # only very long histories: the oldest steps go
        ids = head + [i for s in steps for i in s]
        labels = [-100] * len(ids)
        if remaining is not None:
            ans = [i for s in remaining for i in tok.encode(s, bos=False, eos=False)[: STEP_ROOM - 1] + [tok.sep_id]]
            ans = (ans + [tok.done_id, tok.eos_id])[: n_pos - len(ids)]
            ids, labels = ids + ans, labels + ans
        return ids, labels

    def embeds(self, patches: torch.Tensor, instructions: Sequence[str], ids: torch.Tensor,
               pictures: Sequence[torch.Tensor] | None = None) -> torch.Tensor:
        """The LM's input embeddings: the former's queries over each keyframe in the first ``<img>`` span;
        ``pictures`` (per row, the prompt pictures' patch tokens ``[n, N, C]``) fill the later slots."""
        prefix = self.former(patches.to(self.device), self.text_ids(instructions))
        emb = self.lm.embed(ids)
        q = self.cfg.queries
        if pictures is None or not any(len(p) for p in pictures):
            return torch.cat([emb[:, :1], prefix, emb[:, 1 + q:]], 1)
        rows = []
        for i, pics in enumerate(pictures):
            rows.append(prefix[i])
            if len(pics):
                text = self.text_ids([instructions[i]] * len(pics))
                rows.append(self.former(pics.to(self.device), text, self.cfg.picture_queries).reshape(-1, prefix.shape[-1]))
        slot = (ids == self.tokenizer.img_id).unsqueeze(-1)
        vis = torch.cat(rows)
        if vis.shape[0] != int(slot.sum()):
            raise ValueError(f"{int(slot.sum())} <img> slots but {vis.shape[0]} query outputs")
        return emb.masked_scatter(slot, vis.to(emb.dtype))

    def loss(self, patches: torch.Tensor, examples: Sequence[tuple[str, Sequence[str], Sequence[str]]],
             pictures: Sequence[torch.Tensor] | None = None) -> dict[str, torch.Tensor]:
        """Chain cross-entropy over (instruction, previous, remaining) examples with their keyframes' patch
        tokens (and, per example, its prompt pictures' patch tokens)."""
        ids, mask, labels = pad_examples([self.sequence(*e) for e in examples])
        ids, mask, labels = ids.to(self.device), mask.to(self.device), labels.to(self.device)
        emb = self.embeds(patches, [e[0] for e in examples], ids, pictures)
        out = self.lm.lm(inputs_embeds=emb, attention_mask=mask, labels=labels)
        pred, tgt = out.logits.detach()[:, :-1].argmax(-1), labels[:, 1:]
        m = tgt != -100
        return {"loss": out.loss, "token_accuracy": (pred[m] == tgt[m]).float().mean()}

    # ------------------------------------------------------------------ planning
    @torch.no_grad()
    def plan_patches(self, patches: torch.Tensor, instruction: str, previous: Sequence[str], max_steps: int = 1,
                     pictures: torch.Tensor | None = None) -> list[str]:
        """Up to ``max_steps`` next steps of the remaining plan, greedy (``[]``: the model says done);
        ``pictures``: the prompt pictures' patch tokens ``[n, N, C]``, one per ``{placeholder}``."""
        tok = self.tokenizer
        n = len(prompt_images.occurrences(instruction))
        if n != (0 if pictures is None else len(pictures)):
            raise ValueError(f"{n} picture placeholders in {instruction!r} but {0 if pictures is None else len(pictures)} pictures")
        ids, _ = self.sequence(instruction, previous, None)
        emb = self.embeds(patches[:1], [instruction], torch.tensor([ids], device=self.device),
                          None if pictures is None else [pictures])
        stop = [tok.done_id, tok.eos_id, tok.pad_id] + ([tok.sep_id] if max_steps == 1 else [])
        room = min(max_steps * STEP_ROOM, self.lm.cfg.n_positions - emb.shape[1])
        if room <= 0:
            return []
        gen = self.lm.lm.generate(inputs_embeds=emb, attention_mask=torch.ones(emb.shape[:2], dtype=torch.long, device=emb.device),
                                  max_new_tokens=room, do_sample=False, eos_token_id=stop, pad_token_id=tok.pad_id)
        steps, cur = [], []
        for i in gen[0].tolist():
            if i == tok.sep_id or i in stop:
                if cur:
                    steps.append(tok.decode(cur))
                cur = []
                if i != tok.sep_id or len(steps) >= max_steps:
                    break
            else:
                cur.append(i)
        else:
            if cur:
                steps.append(tok.decode(cur))
        return [s for s in steps if s][:max_steps]

    @torch.no_grad()
    def next_step(self, image: torch.Tensor, instruction: str, previous: Sequence[str],
                  pictures: torch.Tensor | None = None) -> str:
        """The next sub-instruction for one uint8 keyframe ``[3, H, W]``; ``""`` when done (``pictures``:
        the prompt's, uint8 ``[n, 3, H, W]``)."""
        x = image if image.ndim == 4 else image[None]
        pics = self.patch_tokens(pictures) if pictures is not None and len(pictures) else None
        steps = self.plan_patches(self.patch_tokens(x), instruction, previous, 1, pics)
        return steps[0] if steps else ""
