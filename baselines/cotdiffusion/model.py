"""CoTDiffusion's model: semantic-alignment module S + the shared image editor E + a frozen vision encoder V.

* V: the image tower of the shared vision encoder (frozen): patch tokens of the first keyframe x0
  and of the current keyframe x_i-1, projected to the editor's condition width, with a learned
  type embedding each;
* S (:class:`AlignModule`): ``n_align`` learned queries; ``cross_layers`` decoder layers (self-
  attention among the queries, cross-attention to [instruction token states; x0 tokens; x_i-1
  tokens]), then a fusion of ``fusion_layers`` self-attention layers: the align tokens z_i.  Two
  heads on their mean: progress (which step, ``max_steps`` classes) and an embedding matched
  (InfoNCE) to V's pooled feature of the next keyframe;
* E: the editor's cross-attention condition is ``[instruction token states; z_i]``
  (``editor.edit(before, states=...)``), its instruction encoder is the editor's own text encoder;
* multimodal (VIMA) prompts (``prompt_pictures`` > 0, set from the training data): the words are the
  prompt's template and each picture occurrence adds V's patch tokens, pooled ``prompt_pool`` x
  ``prompt_pool`` (:mod:`peria_agents.components.prompt_images`), to S's memory with a picture type
  embedding and a per-occurrence slot embedding; empty slots are masked.  ``prompt_pictures`` 0 (text
  prompts) adds no parameter and computes exactly what it did before.

Everything lives in one checkpoint (``config.json`` with the editor's and V's configs nested,
``model.safetensors``, ``tokenizer.json``), loadable by name (``cotdiffusion/<domain>``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from peria_agents.components import component_io as io
from peria_agents.components import prompt_images
from peria_agents.components.image_editor import EditorConfig, ImageEditor
from peria_agents.components.vision import ImageTower, VisionConfig, prepare_images

COMPONENT = "cotdiffusion"


@dataclass
class CoTConfig:
    component: str = COMPONENT
    editor: dict = None  # EditorConfig fields
    vision: dict = None  # VisionConfig fields (only its image tower is kept)
    n_align: int = 8
    cross_layers: int = 2
    fusion_layers: int = 2
    heads: int = 4
    instr_len: int = 24  # instruction tokens (fixed length: the editor's cross-attention has no mask)
    max_steps: int = 16  # progress classes (step index 0..max_steps-1, clipped)
    tau: float = 0.1  # InfoNCE temperature
    text_scale: float = 5.0  # CFG on the condition (the shared editor's default)
    image_scale: float = 1.5
    sample_steps: int = 20
    prompt_pool: int = 2  # a prompt picture's patch tokens are average-pooled this many per side
    prompt_pictures: int = 0  # picture slots: the most picture occurrences of one prompt (0: text prompts only)
    extras: dict = None

    def __post_init__(self):
        if not self.editor or not self.vision:
            raise ValueError("CoTConfig needs the editor's and the vision encoder's configs")
        self.extras = dict(self.extras or {})
        d = self.editor_config().text_dim
        if d % self.heads:
            raise ValueError(f"heads {self.heads} must divide the editor's condition width {d}")
        if self.instr_len > self.editor_config().max_len:
            raise ValueError(f"instr_len {self.instr_len} exceeds the editor's text length {self.editor_config().max_len}")
        if self.prompt_pictures < 0 or self.prompt_pool < 1:
            raise ValueError(f"prompt_pictures {self.prompt_pictures} must be >= 0 and prompt_pool {self.prompt_pool} >= 1")

    def editor_config(self) -> EditorConfig:
        return io.config_from_dict(EditorConfig, self.editor)

    def vision_config(self) -> VisionConfig:
        return io.config_from_dict(VisionConfig, self.vision)


def picture_grid(cfg: CoTConfig) -> tuple[int, int]:
    """V's (w, h) patch grid."""
    v = cfg.vision_config()
    return v.image_size[0] // v.patch, v.image_size[1] // v.patch


def picture_token_count(cfg: CoTConfig) -> int:
    """Memory tokens of one prompt picture: V's patch grid pooled by ``prompt_pool`` (8 x 6 by 2: 12)."""
    pw, ph = prompt_images.pooled_grid(picture_grid(cfg), cfg.prompt_pool)
    return pw * ph


class AlignModule(nn.Module):
    """S: (instruction states, x0 tokens, current tokens[, prompt-picture tokens]) -> (align tokens,
    progress logits, embedding)."""

    def __init__(self, cfg: CoTConfig, vision_dim: int):
        super().__init__()
        d = cfg.editor_config().text_dim
        self.slots, self.picture_tokens = cfg.prompt_pictures, picture_token_count(cfg)
        self.vis_proj = nn.Linear(vision_dim, d)
        self.kind = nn.Parameter(torch.randn(3, d) * 0.02)  # instruction, first keyframe, current keyframe
        self.queries = nn.Parameter(torch.randn(cfg.n_align, d) * 0.02)
        dec = nn.TransformerDecoderLayer(d, cfg.heads, 4 * d, 0.0, batch_first=True, norm_first=True, activation="gelu")
        self.cross = nn.TransformerDecoder(dec, cfg.cross_layers)
        enc = nn.TransformerEncoderLayer(d, cfg.heads, 4 * d, 0.0, batch_first=True, norm_first=True, activation="gelu")
        self.fusion = nn.TransformerEncoder(enc, cfg.fusion_layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(d)
        self.progress = nn.Linear(d, cfg.max_steps)
        self.embed = nn.Linear(d, vision_dim)
        if self.slots:  # created last: a text-prompt model's parameters (and their initialisation) are unchanged
            self.picture_kind = nn.Parameter(torch.randn(d) * 0.02)
            self.picture_slot = nn.Parameter(torch.randn(self.slots, d) * 0.02)  # occurrence order

    def forward(self, instr: torch.Tensor, first: torch.Tensor, current: torch.Tensor,
                pictures: torch.Tensor | None = None, picture_pad: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``pictures`` [B, M, T, vision_dim] (M <= the slots, occurrence order), ``picture_pad`` [B, M]
        (True: an empty slot; ``None``: all M are pictures)."""
        memory = torch.cat([instr + self.kind[0], self.vis_proj(first) + self.kind[1], self.vis_proj(current) + self.kind[2]], 1)
        mask = None
        if self.slots:
            tok, pad = self.pad_pictures(pictures, picture_pad, memory)
            pic = self.vis_proj(tok) + self.picture_kind + self.picture_slot[:, None]
            keep = torch.zeros(memory.shape[:2], dtype=torch.bool, device=memory.device)  # never masked: no empty memory
            memory = torch.cat([memory, pic.flatten(1, 2)], 1)
            mask = torch.cat([keep, pad.repeat_interleave(self.picture_tokens, 1)], 1)
        elif pictures is not None and int(_real(pictures, picture_pad).sum()):
            raise ValueError(f"{int(_real(pictures, picture_pad).sum(1).max())} prompt pictures but this CoTDiffusion "
                             "reads text prompts only (prompt_pictures 0)")
        q = self.queries.expand(instr.shape[0], -1, -1)
        z = self.norm(self.fusion(self.cross(q, memory, memory_key_padding_mask=mask)))
        pooled = z.mean(1)
        return z, self.progress(pooled), self.embed(pooled)

    def pad_pictures(self, pictures: torch.Tensor | None, picture_pad: torch.Tensor | None,
                     like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The pictures padded to every slot ``[B, slots, T, dim]`` and the padding ``[B, slots]`` (True: empty)."""
        b, dim = like.shape[0], self.vis_proj.in_features
        tok = torch.zeros(b, self.slots, self.picture_tokens, dim, device=like.device)
        pad = torch.ones(b, self.slots, dtype=torch.bool, device=like.device)
        if pictures is None or not pictures.shape[1]:
            return tok, pad
        m = pictures.shape[1]
        if m > self.slots:
            raise ValueError(f"{m} prompt pictures > this CoTDiffusion's {self.slots} picture slots (prompt_pictures)")
        if pictures.shape[2] != self.picture_tokens:
            raise ValueError(f"{pictures.shape[2]} tokens per prompt picture, this model pools to {self.picture_tokens}")
        pad[:, :m] = ~_real(pictures, picture_pad).to(like.device)
        tok[:, :m] = pictures.to(like.device).masked_fill(pad[:, :m, None, None], 0.0)
        return tok, pad


def _real(pictures: torch.Tensor, picture_pad: torch.Tensor | None) -> torch.Tensor:
    """bool [B, M]: which of the M slots hold a picture."""
    if picture_pad is None:
        return torch.ones(pictures.shape[:2], dtype=torch.bool, device=pictures.device)
    return ~picture_pad.bool()


def picture_batch(tokens: torch.Tensor, start: torch.Tensor, count: torch.Tensor, slots: int
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """Per item, its prompt's pictures out of ``tokens`` [Q, T, dim] (item b: rows ``start[b]`` ..
    ``start[b] + count[b] - 1``, occurrence order) -> (``[B, slots, T, dim]``, padding ``[B, slots]``)."""
    if len(count) and int(count.max()) > slots:
        raise ValueError(f"a prompt with {int(count.max())} pictures > this CoTDiffusion's {slots} picture slots (prompt_pictures)")
    j = torch.arange(slots)
    pad = j[None] >= count.cpu().view(-1, 1)
    rows = (start.cpu().view(-1, 1) + j[None]).masked_fill(pad, 0)
    if not len(tokens):
        return torch.zeros(len(count), slots, *tokens.shape[1:], device=tokens.device), pad.to(tokens.device)
    pad = pad.to(tokens.device)
    return tokens[rows.to(tokens.device)].masked_fill(pad[..., None, None], 0.0), pad


class CoTDiffusion(io.Checkpointed, nn.Module):
    """See the module docstring.  ``condition`` is differentiable into S and the editor's text encoder."""

    COMPONENT = COMPONENT
    CONFIG = CoTConfig

    @staticmethod
    def tokenizer_max_len(cfg: CoTConfig) -> int:
        return cfg.editor_config().max_len

    def __init__(self, cfg: CoTConfig, tokenizer):
        super().__init__()
        self.cfg, self.tokenizer = cfg, tokenizer
        self.editor = ImageEditor(cfg.editor_config(), tokenizer)
        vcfg = cfg.vision_config()
        self.vision = ImageTower(vcfg)
        self.vision.requires_grad_(False)
        self.align = AlignModule(cfg, vcfg.dim)

    @classmethod
    def from_pretrained(cls, editor: ImageEditor, vision, **kw) -> CoTDiffusion:
        """A fresh S on the given (pretrained) editor and vision encoder (its image tower is copied)."""
        if vision.tokenizer.fingerprint() != editor.tokenizer.fingerprint():
            raise ValueError("the editor and the vision encoder were trained with different tokenizers")
        cfg = CoTConfig(editor=dataclasses.asdict(editor.cfg), vision=dataclasses.asdict(vision.cfg), **kw)
        model = cls(cfg, editor.tokenizer)
        model.editor.load_state_dict(editor.state_dict())
        model.vision.load_state_dict(vision.image_tower.state_dict())
        return model

    @property
    def device(self) -> torch.device:
        return self.editor.device

    def train(self, mode: bool = True) -> CoTDiffusion:
        super().train(mode)
        self.vision.eval()  # frozen
        return self

    # ------------------------------------------------------------------ pieces
    def instruction_ids(self, texts: list[str]) -> torch.Tensor:
        return self.tokenizer(list(texts), max_len=self.cfg.instr_len).to(self.device)

    def instruction_states(self, ids: torch.Tensor) -> torch.Tensor:
        return self.editor.token_states(ids)

    @torch.no_grad()
    def features(self, images: torch.Tensor, batch: int = 64) -> tuple[torch.Tensor, torch.Tensor]:
        """V's (patch tokens [B, N, dim], pooled [B, dim]) of uint8 / [0, 1] images (frozen, no gradient)."""
        size = self.cfg.vision_config().image_size
        toks, pooled = [], []
        for s in range(0, images.shape[0], batch):
            t, p = self.vision(prepare_images(images[s:s + batch], size).to(self.device))
            toks.append(t)
            pooled.append(p)
        return torch.cat(toks), torch.cat(pooled)

    @torch.no_grad()
    def picture_tokens(self, pictures: torch.Tensor) -> torch.Tensor:
        """A prompt's pictures, uint8 ``[n, 3, h, w]`` -> V's patch tokens pooled by ``prompt_pool``,
        ``[n, T, dim]`` (frozen)."""
        if not len(pictures):
            return torch.zeros(0, self.align.picture_tokens, self.cfg.vision_config().dim, device=self.device)
        return prompt_images.pool(self.features(pictures)[0], picture_grid(self.cfg), self.cfg.prompt_pool)

    def picture_slots(self, tokens: torch.Tensor, start: torch.Tensor, count: torch.Tensor
                      ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """:func:`picture_batch` into this model's slots; ``(None, None)`` for a text-prompt model on text
        prompts (a picture it cannot read: ``ValueError``)."""
        if not self.cfg.prompt_pictures:
            if len(count) and int(count.max()):
                raise ValueError(f"a prompt with {int(count.max())} pictures but this CoTDiffusion reads text "
                                 "prompts only (prompt_pictures 0)")
            return None, None
        return picture_batch(tokens, start, count, self.cfg.prompt_pictures)

    def prompt_pictures(self, pictures: Sequence[torch.Tensor] | None) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """One uint8 ``[n_b, 3, h, w]`` per item (its prompt's pictures; ``None``: none) -> ``condition``'s
        (pictures, picture_pad)."""
        if pictures is None or not any(len(p) for p in pictures):
            return None, None  # S masks every picture slot
        count = torch.tensor([len(p) for p in pictures], dtype=torch.long)
        start = torch.cumsum(count, 0) - count
        return self.picture_slots(self.picture_tokens(torch.cat(list(pictures))), start, count)

    def condition(self, ids: torch.Tensor, first: torch.Tensor, current: torch.Tensor, pictures: torch.Tensor | None = None,
                  picture_pad: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """The editor's condition ``[B, instr_len + n_align, text_dim]`` from instruction ids and V's patch
        tokens of x0 and x_i-1 (and of the prompt's pictures, ``[B, M, T, dim]`` with ``picture_pad``
        [B, M], True: empty, see :meth:`picture_slots`); also the align tokens, progress logits and the
        InfoNCE embedding."""
        instr = self.instruction_states(ids)
        if pictures is not None:
            pictures = pictures.to(self.device)
            picture_pad = None if picture_pad is None else picture_pad.to(self.device)
        z, progress, emb = self.align(instr, first.to(self.device), current.to(self.device), pictures, picture_pad)
        return {"states": torch.cat([instr, z], 1), "align": z, "progress": progress, "embedding": emb}

    def alignment_losses(self, out: dict[str, torch.Tensor], target_pooled: torch.Tensor, step: torch.Tensor,
                         target_ids: torch.Tensor) -> dict[str, torch.Tensor]:
        """Stage 1: InfoNCE of the align embedding to V's pooled feature of the true next keyframe (items
        with the same target keyframe are positives of each other) and the progress cross-entropy."""
        a = F.normalize(out["embedding"], dim=-1)
        b = F.normalize(target_pooled.to(self.device), dim=-1)
        logits = a @ b.T / self.cfg.tau
        same = (target_ids.view(-1, 1) == target_ids.view(1, -1)).float().to(self.device)
        nce = torch.sum(-(same / same.sum(1, keepdim=True)) * logits.log_softmax(1), 1).mean()
        prog = F.cross_entropy(out["progress"], step.clamp(max=self.cfg.max_steps - 1).to(self.device))
        acc = (out["progress"].argmax(1).cpu() == step.clamp(max=self.cfg.max_steps - 1)).float().mean()
        return {"nce": nce, "progress": prog, "progress_acc": acc}

    # ------------------------------------------------------------------ inference
    @torch.no_grad()
    def edit(self, current: torch.Tensor, first: torch.Tensor, instructions: list[str], seed: int = 0,
             pictures: Sequence[torch.Tensor] | None = None) -> torch.Tensor:
        """Next keyframes ``[B, 3, h, w]`` in [0, 1] at the editor's size from uint8 current / first keyframes
        (and per item its prompt's pictures, uint8 ``[n, 3, h, w]``, see :meth:`prompt_pictures`)."""
        c = self.condition(self.instruction_ids(instructions), self.features(first)[0], self.features(current)[0],
                           *self.prompt_pictures(pictures))
        return self.editor.edit(current, steps=self.cfg.sample_steps, text_scale=self.cfg.text_scale,
                                image_scale=self.cfg.image_scale, seed=seed, states=c["states"])

    def subgoal(self, first: np.ndarray, current: np.ndarray, instruction: str, seed: int = 0,
                pictures: torch.Tensor | None = None) -> np.ndarray:
        """One subgoal image (HxWx3 float in [0, 1]) from HxWx3 uint8 keyframes; ``pictures``: the prompt's
        pictures, uint8 ``[n, 3, h, w]`` in occurrence order (``prompt_images.images``; ``None``: text)."""
        if not instruction:
            raise ValueError("CoTDiffusion needs the episode's instruction")
        t = [torch.from_numpy(np.ascontiguousarray(x)).permute(2, 0, 1)[None] for x in (current, first)]
        with torch.inference_mode():
            out = self.edit(t[0], t[1], [instruction], seed, None if pictures is None else [pictures])
        return out[0].permute(1, 2, 0).numpy()
