"""PAR's two learned parts: the reporter (a captioner) and the planner (the text-only language model).

* :class:`Reporter` (the paper's "off-the-shelf VLM", trained here): the shared vision encoder,
  frozen and referenced by name (its weights are not copied into this checkpoint), gives 48 patch
  tokens (an 8x6 grid of 128-d); every 2x2 block of neighbouring patches is concatenated (12 tokens
  of 512-d, lossless) and a two-layer MLP projects them to the LM's width (LLaVA-1.5's projector).
  They overwrite the ``<img>`` span of ``<bos> <img>x12 <sep> caption <eos>`` and the shared
  language model, fully fine-tuned, learns to write the keyframe's scene caption
  (``peria_data.derived.scene_captions``).  Only the caption tokens are scored.
* :class:`Planner`: the shared language model, text only, fully fine-tuned on
  ``<bos> instruction <sep> report: caption <sep> step_1 <sep> ... step_t <sep>`` -> ``step_t+1 <sep>``
  (or ``<done> <eos>``).  It has no image input at all: the caption is the only way the scene
  reaches it.  Its context is the LM's 256 positions; a caption that does not fit is cut at the
  end (:func:`planner_prompt`).  The planner reads at most ``max_report`` (96) caption pieces and
  the reporter writes that much: the caption's beginning, which holds the counts, colours and
  sizes of the blocks and bowls and the first objects' places (a median caption is 176 pieces;
  this CPU-time compromise is stated with its measurements in ``docs/par.md``).

Both save as the shared components do (``config.json`` tagged with the part, ``model.safetensors``,
``tokenizer.json``) and load back with :meth:`load`.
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
from peria_agents.components import defaults
from peria_agents.components.language_model import LanguageModel, LMConfig
from peria_agents.components.pinned import checkpoint_ref, load_frozen_vision, load_lm, weights_sha  # noqa: F401

REPORTER = "par-reporter"
PLANNER = "par-planner"
REPORT_PREFIX = "report:"
#: positions kept free after a planner prompt for the generated step (the longest is 26 pieces)
STEP_ROOM = 32
#: instruction pieces the planner reads at most (its beginning): a text prompt is far shorter, a
#: multimodal one with its pictures' captions in place may not be (StackObjFollow: 8 scenes)
INSTRUCTION_ROOM = 160


# ---------------------------------------------------------------------- shared sequence helpers
def pad_examples(seqs: Sequence[tuple[list[int], list[int]]]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(ids, attention mask, labels) right-padded from (ids, labels) pairs; labels -100 where unscored."""
    n = max(len(s) for s, _ in seqs)
    ids = torch.zeros(len(seqs), n, dtype=torch.long)
    mask = torch.zeros(len(seqs), n, dtype=torch.long)
    labels = torch.full((len(seqs), n), -100, dtype=torch.long)
    for i, (s, lab) in enumerate(seqs):
        ids[i, : len(s)] = torch.tensor(s)
        mask[i, : len(s)] = 1
        labels[i, : len(lab)] = torch.tensor(lab)
    return ids, mask, labels


def token_accuracy(logits: torch.Tensor, labels: torch.Tensor) -> tuple[int, int]:
    """(hits, count) of teacher-forced argmax over the scored (shifted) targets."""
    pred, tgt = logits[:, :-1].argmax(-1), labels[:, 1:]
    m = tgt != -100
    return int((pred[m] == tgt[m]).sum()), int(m.sum())


@torch.no_grad()
def greedy(lm: LanguageModel, embeds: torch.Tensor, max_new: int, stop: Sequence[int]) -> list[int]:
    """Greedy continuation of one sequence of input embeddings ``[1, L, D]`` until a ``stop`` id (not returned)."""
    tok = lm.tokenizer
    max_new = min(max_new, lm.cfg.n_positions - embeds.shape[1])
    if max_new <= 0:
        return []
    gen = lm.lm.generate(inputs_embeds=embeds, attention_mask=torch.ones(embeds.shape[:2], dtype=torch.long, device=embeds.device),
                         max_new_tokens=max_new, do_sample=False, eos_token_id=list(stop), pad_token_id=tok.pad_id)
    out = []
    for i in gen[0].tolist():
        if i in stop:
            break
        out.append(i)
    return out


class _Saved(nn.Module):
    """save / load of a part: its dataclass config, weights and the LM's tokenizer."""

    COMPONENT: str
    CONFIG: type

    def save(self, folder: str | os.PathLike, metadata: dict[str, str] | None = None) -> Path:
        return io.save_checkpoint(folder, self.cfg, self, self.tokenizer, metadata)

    @classmethod
    def load(cls, folder: str | os.PathLike, device: str = "cpu") -> Any:
        d, fp = io.split_config(io.read_config(folder, cls.COMPONENT))
        cfg = io.config_from_dict(cls.CONFIG, d)
        tok = io.load_tokenizer(folder, fp, cfg.lm["n_positions"])
        model = cls(cfg, tok, device=device)
        return io.load_weights(model, folder, device).to(device)

    @property
    def tokenizer(self):
        return self.lm.tokenizer

    @property
    def device(self) -> torch.device:
        return self.lm.device


# ---------------------------------------------------------------------- the reporter
@dataclass
class ReporterConfig:
    component: str = REPORTER
    lm: dict = None  # the LMConfig fields of the language model
    vision: str = defaults.VISION  # the frozen encoder, by name (or folder)
    vision_sha: str = ""
    merge: int = 2  # k x k neighbouring patches concatenated into one visual token
    max_caption: int = 96  # caption pieces scored / generated at most (its beginning: what the planner reads)
    extras: dict = None

    def __post_init__(self):
        self.lm = dict(self.lm or {})
        self.extras = dict(self.extras or {})


class Reporter(_Saved):
    """Keyframe -> scene caption (see the module docstring)."""

    COMPONENT = REPORTER
    CONFIG = ReporterConfig

    def __init__(self, cfg: ReporterConfig, tokenizer: Any, lm: LanguageModel | None = None, device: str = "cpu"):
        super().__init__()
        self.cfg = cfg
        self.lm = lm if lm is not None else LanguageModel(LMConfig(**cfg.lm), tokenizer)
        vision = load_frozen_vision(cfg.vision, cfg.vision_sha or None, device)
        object.__setattr__(self, "vision", vision)  # not a submodule: frozen, referenced, never saved here
        w, h = vision.cfg.image_size
        gw, gh = w // vision.cfg.patch, h // vision.cfg.patch
        k = cfg.merge
        if gw % k or gh % k:
            raise ValueError(f"a {gw}x{gh} patch grid cannot be merged in {k}x{k} blocks")
        self.grid = (gw, gh)
        self.n_visual = (gw // k) * (gh // k)
        width = self.lm.cfg.n_embd
        self.projector = nn.Sequential(nn.Linear(vision.cfg.dim * k * k, width), nn.GELU(), nn.Linear(width, width))

    @classmethod
    def from_pretrained(cls, lm: LanguageModel, vision_ref: str, **kw: Any) -> Reporter:
        try:
            folder = checkpoints.resolve(vision_ref, prefix="components")
        except checkpoints.CheckpointNotFound as exc:
            raise ValueError(f"--vision: {exc}") from None
        cfg = ReporterConfig(lm=dataclasses.asdict(lm.cfg) | {"extras": {}}, vision=checkpoint_ref(folder),
                             vision_sha=weights_sha(folder), **kw)
        return cls(cfg, lm.tokenizer, lm=lm, device=str(lm.device))

    @torch.no_grad()
    def patch_tokens(self, images: torch.Tensor) -> torch.Tensor:
        """The frozen encoder's patch tokens ``[B, 48, 128]`` of uint8 keyframes (precomputed for training)."""
        return self.vision.encode_image(images)[0]

    def visual_tokens(self, patches: torch.Tensor) -> torch.Tensor:
        """``[B, gw*gh, C]`` patch tokens -> ``[B, n_visual, width]`` prefix embeddings."""
        b, _, c = patches.shape
        gw, gh = self.grid
        k = self.cfg.merge
        x = patches.reshape(b, gh // k, k, gw // k, k, c).permute(0, 1, 3, 2, 4, 5).reshape(b, self.n_visual, k * k * c)
        return self.projector(x.to(self.device))

    def sequence(self, caption: str | None) -> tuple[list[int], list[int]]:
        """(ids, labels) of ``<bos> <img>xN <sep> caption <eos>`` (``None``: the prompt only)."""
        tok = self.tokenizer
        ids = [tok.bos_id] + [tok.img_id] * self.n_visual + [tok.sep_id]
        labels = [-100] * len(ids)
        if caption is not None:
            room = min(self.cfg.max_caption, self.lm.cfg.n_positions - len(ids) - 1)
            tgt = tok.encode(caption, bos=False, eos=False)[:room] + [tok.eos_id]
            ids, labels = ids + tgt, labels + tgt
        return ids, labels

    def embeds(self, patches: torch.Tensor, ids: torch.Tensor) -> torch.Tensor:
        emb = self.lm.embed(ids)
        return torch.cat([emb[:, :1], self.visual_tokens(patches), emb[:, 1 + self.n_visual:]], 1)

    def loss(self, patches: torch.Tensor, captions: Sequence[str]) -> dict[str, torch.Tensor]:
        """Caption cross-entropy (and teacher-forced token accuracy) given precomputed patch tokens."""
        ids, mask, labels = pad_examples([self.sequence(c) for c in captions])
        ids, mask, labels = ids.to(self.device), mask.to(self.device), labels.to(self.device)
        out = self.lm.lm(inputs_embeds=self.embeds(patches, ids), attention_mask=mask, labels=labels)
        hits, n = token_accuracy(out.logits.detach(), labels)
        return {"loss": out.loss, "token_accuracy": torch.tensor(hits / max(1, n))}

    @torch.no_grad()
    def caption_patches(self, patches: torch.Tensor) -> str:
        ids, _ = self.sequence(None)
        emb = self.embeds(patches[:1], torch.tensor([ids], device=self.device))
        tok = self.tokenizer
        return tok.decode(greedy(self.lm, emb, self.cfg.max_caption + 1, (tok.eos_id, tok.pad_id)))

    @torch.no_grad()
    def caption(self, image: torch.Tensor) -> str:
        """The caption of one uint8 keyframe ``[3, H, W]`` (or ``[1, 3, H, W]``), greedy."""
        x = image if image.ndim == 4 else image[None]
        return self.caption_patches(self.patch_tokens(x))


# ---------------------------------------------------------------------- the planner
@dataclass
class PlannerConfig:
    component: str = PLANNER
    lm: dict = None
    report_prefix: str = REPORT_PREFIX
    max_report: int = 96  # caption pieces the planner reads at most (the reporter writes as many)
    extras: dict = None

    def __post_init__(self):
        self.lm = dict(self.lm or {})
        self.extras = dict(self.extras or {})


def planner_prompt(tok: Any, n_positions: int, instruction: str, caption: str, previous: Sequence[str],
                   prefix: str = REPORT_PREFIX, max_report: int | None = None) -> tuple[list[int], int, int]:
    """(ids, caption pieces kept, caption pieces) of ``<bos> instruction <sep> report: caption <sep> s_1 <sep> ...``.

    The prompt leaves :data:`STEP_ROOM` positions for the answer: the instruction is cut to
    :data:`INSTRUCTION_ROOM` pieces, the caption's end is cut first, then (very long histories only)
    the oldest steps.  Text only: anything else is refused."""
    if not all(isinstance(x, str) for x in (instruction, caption, *previous)):
        raise TypeError("the PAR planner reads text only (instruction, caption, previous steps)")
    head = tok.encode(instruction, eos=False)[:INSTRUCTION_ROOM] + [tok.sep_id]
    steps = [tok.encode(s, bos=False, eos=False) + [tok.sep_id] for s in previous]
    cap = tok.encode(f"{prefix} {caption}".strip(), bos=False, eos=False)
    budget = n_positions - STEP_ROOM - len(head) - 1
    while steps and sum(map(len, steps)) > budget:
        steps = steps[1:]
    keep = max(0, min(len(cap), budget - sum(map(len, steps)), len(cap) if max_report is None else max_report))
    ids = head + cap[:keep] + [tok.sep_id] + [i for s in steps for i in s]
    return ids, keep, len(cap)


class Planner(_Saved):
    """(instruction, reporter caption, previous steps) -> next sub-instruction, text only."""

    COMPONENT = PLANNER
    CONFIG = PlannerConfig

    def __init__(self, cfg: PlannerConfig, tokenizer: Any, lm: LanguageModel | None = None, device: str = "cpu"):
        super().__init__()
        self.cfg = cfg
        self.lm = lm if lm is not None else LanguageModel(LMConfig(**cfg.lm), tokenizer)

    @classmethod
    def from_pretrained(cls, lm: LanguageModel, **kw: Any) -> Planner:
        return cls(PlannerConfig(lm=dataclasses.asdict(lm.cfg) | {"extras": {}}, **kw), lm.tokenizer, lm=lm)

    def prompt(self, instruction: str, caption: str, previous: Sequence[str]) -> list[int]:
        return planner_prompt(self.tokenizer, self.lm.cfg.n_positions, instruction, caption, previous, self.cfg.report_prefix,
                              self.cfg.max_report)[0]

    def sequence(self, instruction: str, caption: str, previous: Sequence[str], target: str | None) -> tuple[list[int], list[int]]:
        """(ids, labels): the prompt, then ``target <sep>`` (``None``: ``<done> <eos>``), only the answer scored."""
        tok = self.tokenizer
        ids = self.prompt(instruction, caption, previous)
        ans = [tok.done_id, tok.eos_id] if target is None else tok.encode(target, bos=False, eos=False)[: STEP_ROOM - 1] + [tok.sep_id]
        return ids + ans, [-100] * len(ids) + ans

    def loss(self, examples: Sequence[tuple[str, str, Sequence[str], str | None]]) -> dict[str, torch.Tensor]:
        ids, mask, labels = pad_examples([self.sequence(*e) for e in examples])
        ids, mask, labels = ids.to(self.device), mask.to(self.device), labels.to(self.device)
        out = self.lm.lm(input_ids=ids, attention_mask=mask, labels=labels)
        hits, n = token_accuracy(out.logits.detach(), labels)
        return {"loss": out.loss, "token_accuracy": torch.tensor(hits / max(1, n))}

    @torch.no_grad()
    def next_step(self, instruction: str, caption: str, previous: Sequence[str]) -> str:
        """The next sub-instruction, greedy; ``""`` when the planner says ``<done>``."""
        tok = self.tokenizer
        ids = torch.tensor([self.prompt(instruction, caption, previous)], device=self.device)
        out = greedy(self.lm, self.lm.embed(ids), STEP_ROOM, (tok.sep_id, tok.done_id, tok.eos_id, tok.pad_id))
        return tok.decode(out)
