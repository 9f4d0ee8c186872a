"""The CLIP stand-in: a small ViT image tower and a transformer text tower trained contrastively.

* Image tower: patch embedding (``patch`` x ``patch`` pixels), a ``[CLS]`` token, learned position
  embeddings, ``depth`` pre-norm transformer layers.  ``encode_image`` returns the patch tokens
  ``[B, N, dim]`` (the MLLMs' visual tokens, the actor's semantic stream) and the pooled ``[CLS]``
  vector ``[B, dim]``.
* Text tower: :class:`~peria_agents.components.encoders.TextEncoder` over the shared BPE ids.
* Both are projected to ``embed_dim`` and L2-normalised; the loss is CLIP's symmetric InfoNCE with
  a learned temperature, with items of a batch that share a text as positives of each other (a
  soft target; templated sub-instructions repeat across episodes).  Equal texts have one
  embedding, so the loss value equals CLIP's one-hot loss; what changes is that the batch
  accuracy counts any of the equal texts as a hit.
* :meth:`VisionEncoder.freeze` turns gradients off for good (it is frozen once pretrained).

Images are ``uint8`` or float in [0, 1], ``[B, 3, H, W]``, at ``image_size`` (W, H) or an integer
multiple of it (average-pooled down, e.g. the 128x96 keyframes to 64x48); anything else is refused.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F

from peria_agents.components import component_io as io
from peria_agents.components.encoders import TextEncoder, TextEncoderConfig

COMPONENT = "vision-encoder"


@dataclass
class VisionConfig:
    component: str = COMPONENT
    image_size: tuple[int, int] = (64, 48)  # (W, H)
    patch: int = 8
    dim: int = 128
    depth: int = 4
    heads: int = 4
    text_dim: int = 128
    text_layers: int = 2
    text_heads: int = 4
    max_len: int = 192  # scene captions run to ~100-250 BPE pieces
    embed_dim: int = 128
    vocab_size: int = 0
    #: the privileged patch classes of the dense head (``corpora.patch_labels``; empty: no head, the
    #: CLIP-only encoders before 2026-12-21, eighth session)
    dense_classes: list = None
    dense_fields: list = None  # the object fields the classes are made of (corpora.LABEL_FIELDS when empty)
    extras: dict = None  # training budget etc.

    def __post_init__(self):
        self.image_size = tuple(self.image_size)
        self.dense_classes = list(self.dense_classes or [])
        self.dense_fields = list(self.dense_fields or [])
        self.extras = dict(self.extras or {})
        w, h = self.image_size
        if w % self.patch or h % self.patch:
            raise ValueError(f"image_size {self.image_size} is not a multiple of patch {self.patch}")

    @classmethod
    def tiny(cls, vocab_size: int) -> VisionConfig:
        return cls(image_size=(32, 24), patch=8, dim=32, depth=1, heads=2, text_dim=32, text_layers=1, text_heads=2,
                   max_len=48, embed_dim=32, vocab_size=vocab_size)


def prepare_images(images: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Float images in [-1, 1] at ``size`` (W, H); uint8 or [0, 1] floats at ``size`` or an integer multiple."""
    if images.ndim != 4 or images.shape[1] != 3:
        raise ValueError(f"images must be [B, 3, H, W], got {tuple(images.shape)}")
    x = images.float() / 255.0 if images.dtype == torch.uint8 else images.float()
    w, h = size
    H, W = x.shape[-2:]
    if (W, H) != (w, h):
        if W % w or H % h or W // w != H // h:
            raise ValueError(f"images are {W}x{H}; this model takes {w}x{h} or an integer multiple of it")
        x = F.avg_pool2d(x, W // w)
    return x * 2.0 - 1.0


class ImageTower(nn.Module):
    """ViT: ``forward(x)`` -> (patch tokens [B, N, dim], pooled [B, dim])."""

    def __init__(self, cfg: VisionConfig):
        super().__init__()
        w, h = cfg.image_size
        self.n_patches = (w // cfg.patch) * (h // cfg.patch)
        self.patch = nn.Conv2d(3, cfg.dim, cfg.patch, cfg.patch)
        self.cls = nn.Parameter(torch.zeros(1, 1, cfg.dim))
        self.pos = nn.Parameter(torch.randn(1, self.n_patches + 1, cfg.dim) * 0.02)
        layer = nn.TransformerEncoderLayer(cfg.dim, cfg.heads, 4 * cfg.dim, 0.0, batch_first=True, norm_first=True,
                                           activation="gelu")
        self.blocks = nn.TransformerEncoder(layer, cfg.depth, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(cfg.dim)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        t = self.patch(x).flatten(2).transpose(1, 2)
        t = torch.cat([self.cls.expand(t.shape[0], -1, -1), t], 1) + self.pos
        t = self.norm(self.blocks(t))
        return t[:, 1:], t[:, 0]


class VisionEncoder(io.Checkpointed, nn.Module):
    """Image and text towers with projections into one embedding space (see the module docstring)."""

    COMPONENT = COMPONENT
    CONFIG = VisionConfig

    def __init__(self, cfg: VisionConfig, tokenizer: Any):
        super().__init__()
        if cfg.vocab_size != len(tokenizer):
            raise ValueError(f"config vocab_size {cfg.vocab_size} != tokenizer size {len(tokenizer)}")
        self.cfg, self.tokenizer = cfg, tokenizer
        self.image_tower = ImageTower(cfg)
        self.text_tower = TextEncoder(TextEncoderConfig(cfg.vocab_size, cfg.text_dim, cfg.text_layers, cfg.text_heads,
                                                        cfg.max_len))
        self.image_proj = nn.Linear(cfg.dim, cfg.embed_dim, bias=False)
        self.text_proj = nn.Linear(cfg.text_dim, cfg.embed_dim, bias=False)
        self.logit_scale = nn.Parameter(torch.tensor(math.log(1 / 0.07)))
        if cfg.dense_classes:  # a linear read-out of every patch token: what object covers it
            self.dense_head = nn.Linear(cfg.dim, len(cfg.dense_classes))

    @property
    def device(self) -> torch.device:
        return self.logit_scale.device

    def encode_image(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(patch tokens [B, N, dim], pooled [B, dim]) of images (see :func:`prepare_images`)."""
        return self.image_tower(prepare_images(images, self.cfg.image_size).to(self.device))

    def tokenize(self, texts: Sequence[str]) -> torch.Tensor:
        return self.tokenizer(list(texts), max_len=self.cfg.max_len, pad_to_longest=True).to(self.device)

    def image_embedding(self, images: torch.Tensor, pooled: torch.Tensor | None = None) -> torch.Tensor:
        """Unit image embeddings; ``pooled``: :meth:`encode_image`'s pooled vector of ``images``, if at hand."""
        return F.normalize(self.image_proj(self.encode_image(images)[1] if pooled is None else pooled), dim=-1)

    def text_embedding(self, texts: Sequence[str] | torch.Tensor) -> torch.Tensor:
        ids = texts if torch.is_tensor(texts) else self.tokenize(texts)
        return F.normalize(self.text_proj(self.text_tower(ids.to(self.device))[0]), dim=-1)

    def contrastive_loss(self, images: torch.Tensor, texts: Sequence[str],
                         encoded: tuple[torch.Tensor, torch.Tensor] | None = None) -> dict[str, torch.Tensor]:
        """Symmetric InfoNCE; equal texts in the batch are positives of each other (see the module
        docstring).  ``encoded``: :meth:`encode_image` of ``images``, when the caller has it already."""
        img = self.image_embedding(images, None if encoded is None else encoded[1])
        txt = self.text_embedding(texts)
        logits = self.logit_scale.exp().clamp(max=100.0) * img @ txt.T
        keys = list(texts)
        same = torch.tensor([[a == b for b in keys] for a in keys], dtype=torch.float32, device=logits.device)
        target = same / same.sum(1, keepdim=True)
        loss = 0.5 * (torch.sum(-target * logits.log_softmax(1), 1).mean() + torch.sum(-target * logits.log_softmax(0).T, 1).mean())
        acc = (same[torch.arange(len(keys)), logits.argmax(1)] > 0).float().mean()
        return {"loss": loss, "batch_top1": acc}

    def dense_loss(self, images: torch.Tensor, labels: torch.Tensor,
                   encoded: tuple[torch.Tensor, torch.Tensor] | None = None) -> dict[str, torch.Tensor]:
        """Cross-entropy of the dense head over every patch (``labels`` [B, N], -100 ignored) and its
        accuracy on the patches an object covers (the table is most of the image).  ``encoded``: as
        :meth:`contrastive_loss`'s, so a step with both losses runs the image tower once."""
        if not self.cfg.dense_classes:
            raise ValueError("this vision encoder has no dense head (dense_classes is empty)")
        logits = self.dense_head((encoded if encoded is not None else self.encode_image(images))[0])
        labels = labels.to(logits.device)
        loss = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), labels.reshape(-1), ignore_index=-100)
        obj = labels > 0
        acc = (logits.argmax(-1)[obj] == labels[obj]).float().mean() if obj.any() else logits.new_zeros(())
        return {"dense": loss, "dense_object_acc": acc}

    def freeze(self) -> VisionEncoder:
        for p in self.parameters():
            p.requires_grad_(False)
        return self.eval()



@torch.no_grad()
def retrieval_top1(image_emb: torch.Tensor, text_emb: torch.Tensor, texts: Sequence[str], candidates: int = 32,
                   seed: int = 0) -> float:
    """Keyframe -> its caption among ``candidates`` (its own + ``candidates - 1`` items with other texts,
    drawn with ``seed``): the fraction whose own caption scores highest.  Ties count as misses."""
    n = len(texts)
    g = torch.Generator().manual_seed(seed)
    hits, total = 0, 0
    for i in range(n):
        others = [j for j in torch.randperm(n, generator=g).tolist() if texts[j] != texts[i]][: candidates - 1]
        if not others:
            continue
        cand = torch.tensor([i, *others])
        scores = image_emb[i] @ text_emb[cand].T
        hits += int(scores[0] > scores[1:].max())
        total += 1
    if total == 0:
        raise ValueError("retrieval needs at least two distinct texts")
    return hits / total
