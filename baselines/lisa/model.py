"""LISA (Garg et al., NeurIPS 2022) at CPU scale: a skill selector with a VQ codebook and a
skill-conditioned CLIPort actor.

* **Skill selector** (LISA's ``OptionSelector``, ``method=traj_option``): the frozen shared vision
  encoder (``components/<domain>/vision``) gives the observation's 48 patch tokens + pooled vector
  and, through its text tower, the instruction's word tokens; a small trainable transformer
  (1 layer, d 128, 4 heads, ReLU, dropout 0.1, as LISA's) reads ``[instruction tokens ; patch
  tokens ; state token]`` and its state-token output is the option vector (``option_dim``).
* **Codebook**: ``vector_quantize_pytorch.VectorQuantize`` with LISA's settings (EMA codebook,
  decay 0.99, commitment 0.25, k-means init, codebook_dim 16, Euclidean), straight-through
  gradients, and dead-code replacement (``dead_code_threshold_ratio``) against collapse.
* **Low level**: the shared CLIPort network (two-stream attention + transport) whose sentence
  vector is replaced by the quantized skill vector (:class:`SkillActorNet`): it never sees the
  language, only the skill and the observation (LISA's low level sees only the option).
* One skill per primitive (H = K = 1, methods.md §2.4): a new code every env step.
* A multimodal (VIMA) prompt's pictures join the selector's input as the frozen encoder's patch
  tokens pooled 2 x 2 (12 per picture), with a picture-type embedding and a position per slot
  (``prompt_pictures`` slots, set from the training data; 0, text prompts only, adds nothing).

A checkpoint folder holds ``config.json`` (:class:`LISAConfig`, with the actor's CLIPortConfig),
``model.safetensors`` (selector, codebook buffers and actor; the frozen vision encoder is not
copied: it is loaded by name and its weights' hash is checked) and ``skills.json`` (what each code
was used for on the training split).  No pickle.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from peria_agents.components import component_io as io
from peria_agents.components import defaults, prompt_images
from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.actor.nets import CLIPortNet, flat_index, unravel
from peria_agents.components.actor.streams import Cond
from peria_agents.components.pinned import weights_sha

COMPONENT = "lisa"
MODEL_FILE, CONFIG_FILE, SKILLS_FILE = "model.safetensors", "config.json", "skills.json"


@dataclass
class LISAConfig:
    """The skill selector, the codebook and the actor; saved as ``config.json``."""

    component: str = COMPONENT
    vision: str = defaults.VISION  # frozen shared encoder: a checkpoint name or folder
    vision_sha256: str = ""  # of its model.safetensors, checked at load
    option_dim: int = 128
    layers: int = 1
    heads: int = 4
    dropout: float = 0.1
    codebook_size: int = 20
    codebook_dim: int = 16
    decay: float = 0.99
    commitment_weight: float = 0.25
    dead_code_threshold_ratio: float = 0.1
    prompt_pictures: int = 0  # most prompt pictures of one prompt the selector reads (0: text prompts only)
    actor: dict[str, Any] = field(default_factory=dict)  # CLIPortConfig.to_dict()
    extras: dict[str, Any] = field(default_factory=dict)

    def actor_config(self) -> CLIPortConfig:
        d = dict(self.actor)
        d.update(variant="language", text_dim=self.option_dim, vocab_size=1)
        return CLIPortConfig.from_dict(d)

    @classmethod
    def tiny(cls, vision: str, **kw: Any) -> LISAConfig:
        base = dict(vision=vision, option_dim=16, heads=2, codebook_size=4, codebook_dim=4,
                    actor=CLIPortConfig.tiny("language", depth=False).to_dict())
        base.update(kw)
        return cls(**base)


def load_vision(ref: str, expected_sha: str = ""):
    """The frozen shared vision encoder (name or folder); refused if its weights changed."""
    from peria_agents import checkpoints
    from peria_agents.components.vision import VisionEncoder

    folder = checkpoints.resolve(ref)
    sha = weights_sha(folder, length=64)
    if expected_sha and sha != expected_sha:
        raise ValueError(f"vision encoder {ref} ({folder}) is not the one this LISA was trained with "
                         f"(sha256 {sha[:12]} != {expected_sha[:12]})")
    return VisionEncoder.load(folder).freeze(), sha


class SkillActorNet(CLIPortNet):
    """The CLIPort network conditioned on a skill vector: ``Cond.vec`` is the quantized skill
    (multiplied into the semantic decoders like CLIPort's sentence vector); no text encoder."""

    def __init__(self, cfg: CLIPortConfig):
        super().__init__(cfg)
        self.text_encoder = None  # the skill replaces the sentence

    def encode(self, rgb: torch.Tensor, height: torch.Tensor | None, skill: torch.Tensor | None = None,
               goal_rgb: torch.Tensor | None = None) -> tuple[torch.Tensor, list[torch.Tensor], Cond]:
        if skill is None or skill.ndim != 2 or skill.shape[1] != self.cfg.text_dim:
            raise ValueError(f"the skill actor needs a skill vector [B, {self.cfg.text_dim}]")
        x = self.spatial_input(rgb, height)
        enc = self._image_maps(rgb.float() / 255.0)
        return x, enc, Cond(vec=skill)


class SkillSelector(nn.Module):
    """Frozen-encoder features of (instruction, observation) -> an option vector (before VQ)."""

    def __init__(self, cfg: LISAConfig, vis_dim: int, text_dim: int, n_patches: int, picture_tokens: int = 0):
        super().__init__()
        d = cfg.option_dim
        self.text_in = nn.Linear(text_dim, d)
        self.patch_in = nn.Linear(vis_dim, d)
        self.state_in = nn.Linear(vis_dim, d)
        self.type_emb = nn.Parameter(torch.zeros(3, d))  # text / patch / state token types
        self.patch_pos = nn.Parameter(torch.randn(1, n_patches, d) * 0.02)
        layer = nn.TransformerEncoderLayer(d, cfg.heads, 4 * d, cfg.dropout, activation="relu", batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, cfg.layers, enable_nested_tensor=False)
        self.out = nn.Linear(d, d)
        self.picture_slots = cfg.prompt_pictures * picture_tokens
        if self.picture_slots:  # created last: a text-only selector's initialisation is unchanged
            self.picture_in = nn.Linear(vis_dim, d)
            self.picture_pos = nn.Parameter(torch.randn(1, self.picture_slots, d) * 0.02)

    def forward(self, text_tokens: torch.Tensor, text_pad: torch.Tensor, patches: torch.Tensor,
                pooled: torch.Tensor, pictures: torch.Tensor | None = None,
                picture_pad: torch.Tensor | None = None) -> torch.Tensor:
        """``pictures`` [B, M, vis_dim] (M <= the picture slots) with ``picture_pad`` [B, M] (True: empty)."""
        b = patches.shape[0]
        t = self.text_in(text_tokens) + self.type_emb[0]
        p = self.patch_in(patches) + self.patch_pos + self.type_emb[1]
        s = self.state_in(pooled)[:, None] + self.type_emb[2]
        parts, pads = [t], [text_pad]
        if pictures is not None and pictures.shape[1]:
            if pictures.shape[1] > self.picture_slots:
                raise ValueError(f"{pictures.shape[1]} prompt-picture tokens > this selector's {self.picture_slots}")
            parts.append(self.picture_in(pictures) + self.picture_pos[:, : pictures.shape[1]])
            pads.append(picture_pad)
        pad = torch.cat([*pads, torch.zeros(b, p.shape[1] + 1, dtype=torch.bool, device=patches.device)], 1)
        h = self.encoder(torch.cat([*parts, p, s], 1), src_key_padding_mask=pad)
        return self.out(h[:, -1])


def code_stats(codes: torch.Tensor | np.ndarray, k: int) -> dict[str, float]:
    """Perplexity (exp of the usage entropy, nats) and the number of codes used."""
    c = np.bincount(np.asarray(codes, dtype=np.int64).ravel(), minlength=k).astype(np.float64)
    p = c / max(1.0, c.sum())
    nz = p[p > 0]
    return {"perplexity": float(np.exp(-(nz * np.log(nz)).sum())) if nz.size else 0.0, "codes_used": int((c > 0).sum())}


class LISA(nn.Module):
    """Selector + codebook + skill actor; ``vision`` is the frozen encoder (not part of the state)."""

    def __init__(self, cfg: LISAConfig, vision: Any):
        from vector_quantize_pytorch import VectorQuantize

        super().__init__()
        self.cfg = cfg
        self.actor_cfg = cfg.actor_config()
        object.__setattr__(self, "vision", vision)  # frozen, not a submodule: never saved or trained
        vc = vision.cfg
        self.grid = (vc.image_size[0] // vc.patch, vc.image_size[1] // vc.patch)
        pw, ph = prompt_images.pooled_grid(self.grid, 2)
        self.picture_tokens = pw * ph
        self.selector = SkillSelector(cfg, vc.dim, vc.text_dim, self.grid[0] * self.grid[1], self.picture_tokens)
        self.vq = VectorQuantize(dim=cfg.option_dim, codebook_size=cfg.codebook_size, codebook_dim=cfg.codebook_dim,
                                 decay=cfg.decay, commitment_weight=cfg.commitment_weight, kmeans_init=True,
                                 kmeans_iters=10, use_cosine_sim=False, rotation_trick=False,
                                 dead_code_threshold_ratio=cfg.dead_code_threshold_ratio)
        self.net = SkillActorNet(self.actor_cfg)

    # ------------------------------------------------------------------ frozen features
    @torch.no_grad()
    def image_features(self, rgb: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """uint8 [B, 3, H, W] (any multiple of the encoder's size) -> (patches [B, N, d], pooled [B, d])."""
        return self.vision.encode_image(rgb)

    @torch.no_grad()
    def picture_features(self, pictures: torch.Tensor) -> torch.Tensor:
        """A prompt's pictures, uint8 [n, 3, H, W] -> their tokens [n * 12, d] (patch tokens pooled 2 x 2)."""
        if not len(pictures):
            return torch.zeros(0, self.vision.cfg.dim)
        return prompt_images.pool(self.vision.encode_image(pictures)[0], self.grid, 2).reshape(-1, self.vision.cfg.dim)

    @torch.no_grad()
    def picture_slots(self, pictures: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """A prompt's pictures (uint8 [n, 3, H, W]) as the selector's picture input: tokens
        [slots, d] and padding [slots] (True: empty), cut to the selector's slots."""
        slots = self.selector.picture_slots
        f = self.picture_features(pictures)[:slots]
        tok = torch.zeros(slots, self.vision.cfg.dim)
        pad = torch.ones(slots, dtype=torch.bool)
        tok[: len(f)], pad[: len(f)] = f, False
        return tok, pad

    @torch.no_grad()
    def text_features(self, texts: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
        """Instruction word tokens [B, L, d] and padding mask [B, L] from the frozen text tower."""
        _, tokens, pad = self.vision.text_tower(self.vision.tokenize(texts))
        return tokens, pad

    # ------------------------------------------------------------------ skills
    def skills(self, text_tokens, text_pad, patches, pooled, pictures=None, picture_pad=None
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(quantized skill vectors [B, option_dim], code ids [B], commitment loss)."""
        z = self.selector(text_tokens, text_pad, patches, pooled, pictures, picture_pad)
        q, idx, commit = self.vq(z[:, None])
        return q[:, 0], idx[:, 0], commit.sum()

    @torch.no_grad()
    def init_codebook(self, text_tokens, text_pad, patches, pooled, pictures=None, picture_pad=None) -> None:
        """k-means initialisation of the codebook on a large batch (LISA's kmeans_init; methods.md
        §2.4: the first batch must be large and diverse)."""
        was = self.training
        self.train()
        self.vq(self.selector(text_tokens, text_pad, patches, pooled, pictures, picture_pad)[:, None])
        self.train(was)

    # ------------------------------------------------------------------ training
    def losses(self, rgb, height, feats: tuple[torch.Tensor, ...], labels: torch.Tensor) -> dict[str, torch.Tensor]:
        """Pick and place cross-entropies of the skill-conditioned actor + the commitment loss."""
        skill, idx, commit = self.skills(*feats)
        x, enc, cond = self.net.encode(rgb, height, skill)
        att = self.net.attention_logits(x, enc, cond)
        b, _, h, w = att.shape
        trans = self.net.transport_logits(x, enc, cond, labels[:, :2])
        la = F.cross_entropy(att.reshape(b, -1), flat_index(labels[:, 0], labels[:, 1], labels[:, 2], h, w))
        lt = F.cross_entropy(trans.reshape(b, -1), flat_index(labels[:, 3], labels[:, 4], labels[:, 5], h, w))
        with torch.no_grad():
            pa, pt = unravel(att), unravel(trans)
            pick_ok = ((pa[:, :2] - labels[:, :2]).abs().amax(1) <= 1).float().mean()
            place_ok = ((pt[:, :2] - labels[:, 3:5]).abs().amax(1) <= 1).float().mean()
        return {"loss": la + lt + commit, "attention": la, "transport": lt, "commitment": commit.detach(),
                "pick_acc": pick_ok, "place_acc": place_ok, "codes": idx.detach()}

    @torch.no_grad()
    def predict(self, rgb, height, feats) -> tuple[np.ndarray, np.ndarray, int]:
        """(pick u, v, bin), (place u, v, bin) and the code id for one observation."""
        skill, idx, _ = self.skills(*feats)
        x, enc, cond = self.net.encode(rgb, height, skill)
        att = self.net.attention_logits(x, enc, cond)
        pick = unravel(att)
        trans = self.net.transport_logits(x, enc, cond, pick[:, :2])
        return pick[0].numpy(), unravel(trans)[0].numpy(), int(idx[0])

    # ------------------------------------------------------------------ checkpoints
    def save(self, folder: str | os.PathLike, skills: dict[str, Any] | None = None, metadata: dict[str, str] | None = None) -> Path:
        from peria_agents.components.component_io import save_weights

        out = Path(folder)
        out.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().cpu().contiguous() for k, v in self.state_dict().items()}
        save_weights(out / MODEL_FILE, state, metadata={"format": "peria-lisa/1", **(metadata or {})})
        (out / CONFIG_FILE).write_text(json.dumps(dataclasses.asdict(self.cfg), indent=1, sort_keys=True))
        if skills is not None:
            (out / SKILLS_FILE).write_text(json.dumps(skills, indent=1))
        return out

    @classmethod
    def load(cls, folder: str | os.PathLike, vision: Any | None = None) -> LISA:
        from safetensors.torch import load_file

        p = Path(folder)
        if not (p / MODEL_FILE).is_file() or not (p / CONFIG_FILE).is_file():
            raise FileNotFoundError(f"{p}: not a LISA checkpoint (needs {MODEL_FILE} and {CONFIG_FILE})")
        d = json.loads((p / CONFIG_FILE).read_text())
        if d.get("component") != COMPONENT:
            raise ValueError(f"{p} is a checkpoint of {d.get('component') or 'another model'}, not of LISA")
        cfg = io.config_from_dict(LISAConfig, d)
        if vision is None:
            vision, _ = load_vision(cfg.vision, cfg.vision_sha256)
        model = cls(cfg, vision)
        model.load_state_dict(load_file(str(p / MODEL_FILE)), strict=True)
        return model.eval()


def load_skills(folder: str | os.PathLike) -> dict[str, Any]:
    """``skills.json`` of a checkpoint ({} when absent)."""
    p = Path(folder) / SKILLS_FILE
    return json.loads(p.read_text()) if p.is_file() else {}
