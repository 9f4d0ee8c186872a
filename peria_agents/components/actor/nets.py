"""CLIPort's attention and transport nets (Shridhar et al. 2021), sized by :class:`CLIPortConfig`.

The streams they are built from, and the condition they read, are in ``streams.py``.

* **Conditions**: a sentence vector (language: e2e's general instruction or the step
  sub-instruction), goal-image feature maps (the subgoal keyframe through the same image encoder,
  with their difference to the observation's), or both, fused by cross-attention (Appendix E).
* **Attention** (pick): two-stream, streams added, ``pick_rotations`` output channels, softmax
  over pixels x yaw bins.  **Transport** (place): two-stream key and query nets (streams fused by
  a 1x1 conv); the query map is cropped around the pick pixel at ``place_rotations`` rotations and
  cross-correlated with the key map (``F.conv2d``), a softmax over rotations x pixels.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.actor.streams import (
    HEIGHT_SCALE,
    RGB_MEAN,
    RGB_STD,
    Cond,
    CrossAttentionFusion,
    SemanticDecoder,
    TwoStream,
    role_pads,
)
from peria_agents.components.encoders import ImageEncoder, TextEncoder, TextEncoderConfig


def rotated_crops(feat: torch.Tensor, pick_uv: torch.Tensor, crop: int, n_rot: int) -> torch.Tensor:
    """Crops of ``feat`` [B, C, H, W] around integer pixels ``pick_uv`` [B, 2] (u column, v row),
    rotated by ``r * pi / n_rot``: ``[B, n_rot, C, crop, crop]``.

    Crop pixel q (offset from the centre, index crop/2) of rotation theta shows the map at
    ``pick + R(-theta) q``, where ``R(theta) = [[cos, sin], [-sin, cos]]`` acts on (u, v): that is
    a table rotation by +theta (counter-clockwise seen from above) in the image's axes (u = -y,
    v = -x), so the crop looks like the picked object after a place with relative yaw theta.
    """
    b, c, h, w = feat.shape
    k = crop
    off = torch.arange(k, dtype=feat.dtype, device=feat.device) - k // 2
    dv, du = torch.meshgrid(off, off, indexing="ij")  # [k, k]
    th = torch.arange(n_rot, dtype=feat.dtype, device=feat.device) * (math.pi / n_rot)
    cos, sin = th.cos()[:, None, None], th.sin()[:, None, None]
    su = cos * du - sin * dv  # R(-theta) q
    sv = sin * du + cos * dv
    centre = pick_uv.to(feat.dtype) + 0.5  # pixel centres
    pu = centre[:, 0, None, None, None] + su[None]  # [B, R, k, k]
    pv = centre[:, 1, None, None, None] + sv[None]
    grid = torch.stack([pu / w * 2 - 1, pv / h * 2 - 1], dim=-1).reshape(b, n_rot * k, k, 2)
    out = F.grid_sample(feat, grid, mode="bilinear", padding_mode="zeros", align_corners=False)  # [B, C, R*k, k]
    return out.reshape(b, c, n_rot, k, k).permute(0, 2, 1, 3, 4)


def correlate(key: torch.Tensor, kernels: torch.Tensor) -> torch.Tensor:
    """Cross-correlation of key maps [B, C, H, W] with kernels [B, R, C, k, k]: [B, R, H, W], the
    logit at p being the match of the kernel centred on p."""
    b, c, h, w = key.shape
    _, r, _, k, _ = kernels.shape
    out = F.conv2d(key.reshape(1, b * c, h, w), kernels.reshape(b * r, c, k, k), padding=k // 2, groups=b)
    return out.reshape(b, r, out.shape[-2], out.shape[-1])[:, :, :h, :w]


class CLIPortNet(nn.Module):
    """Attention (pick) and transport (place) over one top-down RGB-D image and a condition."""

    def __init__(self, cfg: CLIPortConfig, clip_allow_random: bool = False):
        super().__init__()
        self.cfg = cfg
        cin = 4 if cfg.depth else 3
        self.shared = None
        if cfg.backbone == "clip_rn50":
            from peria_agents.components.actor.clip_backbone import ClipRN50

            self.clip = ClipRN50(cfg.clip_weights, allow_random=clip_allow_random)
            self.image_encoder = None
            enc_channels = ClipRN50.channels
            self.text_encoder = None
            text_dim, text_width = ClipRN50.text_dim, ClipRN50.text_dim
        elif cfg.backbone == "shared":
            self.clip = None
            self.shared = load_shared_encoder(cfg.encoder)
            self.image_encoder = ImageEncoder(3, cfg.semantic_channels)
            vc = self.shared.cfg
            if (vc.image_size[0] // vc.patch, vc.image_size[1] // vc.patch) != (cfg.image_size[0] // 8, cfg.image_size[1] // 8):
                raise ValueError(f"the shared encoder's patch grid ({vc.image_size}, patch {vc.patch}) does not match "
                                 f"the actor's stride-8 map at {cfg.image_size}")
            # the frozen patch tokens join the trainable encoder's deepest (stride 8) map
            enc_channels = (*cfg.semantic_channels[:-1], cfg.semantic_channels[-1] + vc.dim)
            self.text_encoder = None
            text_dim, text_width = vc.embed_dim, vc.text_dim
        else:
            self.clip = None
            self.image_encoder = ImageEncoder(3, cfg.semantic_channels)
            enc_channels = cfg.semantic_channels
            text_dim = text_width = cfg.text_dim
            if cfg.uses_text:
                if cfg.vocab_size <= 0:
                    raise ValueError("vocab_size must be set (from the tokenizer) for a text-conditioned variant")
                self.text_encoder = TextEncoder(TextEncoderConfig(cfg.vocab_size, cfg.text_dim, cfg.text_layers, cfg.text_heads, cfg.max_len))
            else:
                self.text_encoder = None
        self.enc_channels = tuple(enc_channels)
        vec_dim = text_dim if cfg.uses_text else None
        map_channels = None
        self.fusion = None
        if cfg.uses_goal:
            deep = [2 * c for c in reversed(enc_channels)][: SemanticDecoder.N_FUSE]  # goal and goal - obs
            if cfg.variant == "both":
                w, h = cfg.image_size
                stride = 32 if cfg.backbone == "clip_rn50" else 2 ** len(enc_channels)
                self.fusion = CrossAttentionFusion(deep[0], text_width, cfg.fusion_dim, cfg.fusion_layers, cfg.fusion_heads,
                                                   (math.ceil(h / stride), math.ceil(w / stride)))
                deep[0] = cfg.fusion_dim
            map_channels = tuple(deep)
        width = text_width if cfg.uses_text else None
        self.object_heads = None
        if cfg.object_fields and not cfg.object_classes:
            raise ValueError("object_fields needs object_classes (CLIPortSteps sets them from the training split)")
        if cfg.object_fields:
            from peria_agents.components.actor.object_heads import ObjectHeads

            self.object_heads = ObjectHeads(self.enc_channels[cfg.object_level], cfg.object_classes)
        extra = int(cfg.object_prior)  # the prior map joins the pick and place-key spatial inputs
        self.attention = TwoStream(cfg, cin + extra, self.enc_channels, cfg.pick_rotations, "add", vec_dim, map_channels, width)
        self.key = TwoStream(cfg, cin + extra, self.enc_channels, cfg.kernel_dim, "conv", vec_dim, map_channels, width)
        self.query = TwoStream(cfg, cin, self.enc_channels, cfg.kernel_dim, "conv", vec_dim, map_channels, width)

    def train(self, mode: bool = True) -> CLIPortNet:
        super().train(mode)
        if self.shared is not None:
            self.shared.eval()  # frozen: always in inference mode
        return self

    # ------------------------------------------------------------------ inputs
    def _image_maps(self, rgb01: torch.Tensor) -> list[torch.Tensor]:
        if self.clip is not None:
            with torch.no_grad():
                return self.clip.image_maps(rgb01)
        maps, _ = self.image_encoder((rgb01 - RGB_MEAN) / RGB_STD)
        if self.shared is not None:
            with torch.no_grad():
                tokens, _ = self.shared.encode_image(rgb01)
            b, _, h, w = maps[-1].shape
            maps[-1] = torch.cat([maps[-1], tokens.transpose(1, 2).reshape(b, -1, h, w)], 1)
        return maps

    def _text(self, ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        if self.clip is not None:
            with torch.no_grad():
                return self.clip.text(ids)
        if self.shared is not None:
            with torch.no_grad():
                sentence, tokens, pad = self.shared.text_tower(ids.to(self.shared.device))
                return self.shared.text_proj(sentence), tokens, pad  # the sentence in the image-aligned space
        return self.text_encoder(ids)

    def _role_boundaries(self) -> list[list[int]]:
        """``cfg.role_split`` as token id sequences of the text encoder's tokenizer (no specials)."""
        if getattr(self, "_boundaries", None) is None:
            self._boundaries = [self.shared.tokenizer.encode(p, bos=False, eos=False) for p in self.cfg.role_split]
        return self._boundaries

    def spatial_input(self, rgb: torch.Tensor, height: torch.Tensor | None) -> torch.Tensor:
        """uint8 RGB [B, 3, H, W] (+ height [B, 1, H, W] metres) -> the spatial stream's input."""
        x = (rgb.float() / 255.0 - RGB_MEAN) / RGB_STD
        if self.cfg.depth:
            if height is None:
                raise ValueError("this CLIPort was trained with depth: pass the height image (obs top_depth)")
            x = torch.cat([x, height.float() * HEIGHT_SCALE], 1)
        return x

    def encode(self, rgb: torch.Tensor, height: torch.Tensor | None, text_ids: torch.Tensor | None = None,
               goal_rgb: torch.Tensor | None = None) -> tuple[torch.Tensor, list[torch.Tensor], Cond]:
        """The inputs every head shares: spatial input, semantic encoder maps, the condition."""
        x = self.spatial_input(rgb, height)
        enc = self._image_maps(rgb.float() / 255.0)
        cond = Cond()
        tokens = pad = None
        if self.cfg.uses_text:
            if text_ids is None:
                raise ValueError(f"variant {self.cfg.variant!r} needs text")
            cond.vec, tokens, pad = self._text(text_ids)
            if self.cfg.text_fusion == "xattn":
                cond.tokens, cond.pad = tokens, pad
                if self.cfg.role_split:
                    pick, place = role_pads(text_ids.cpu(), pad.cpu(), self._role_boundaries())
                    cond.pick_pad, cond.place_pad = pick.to(pad.device), place.to(pad.device)
        if self.cfg.object_prior:
            self._priors(enc, text_ids, pad, cond, tuple(x.shape[-2:]))
        if self.cfg.uses_goal:
            if goal_rgb is None:
                raise ValueError(f"variant {self.cfg.variant!r} needs a subgoal image")
            genc = self._image_maps(goal_rgb.float() / 255.0)
            maps = [torch.cat([g, g - o], 1) for g, o in zip(reversed(genc), reversed(enc))][: SemanticDecoder.N_FUSE]
            if self.fusion is not None:
                maps[0] = self.fusion(maps[0], tokens, pad)
            cond.maps = maps
        return x, enc, cond

    def _priors(self, enc: list[torch.Tensor], text_ids: torch.Tensor, pad: torch.Tensor, cond: Cond, hw: tuple[int, int]) -> None:
        """``object_prior``: the maps of the object the pick and the place phrase name, into ``cond``."""
        from peria_agents.components.actor.grounding import class_token_ids, named_classes, prior_maps

        if getattr(self, "_class_tokens", None) is None:
            self._class_tokens = class_token_ids(self.shared.tokenizer, self.cfg.object_classes)
        ids = text_ids.cpu()
        named = [named_classes(ids, (pad if hidden is None else hidden).cpu(), self._class_tokens)
                 for hidden in (cond.pick_pad, cond.place_pad)]
        cond.pick_prior, cond.place_prior = prior_maps(self.object_heads, enc[self.cfg.object_level], named, (hw[1], hw[0]))

    # ------------------------------------------------------------------ heads
    def attention_logits(self, x: torch.Tensor, enc: list[torch.Tensor], cond: Cond) -> torch.Tensor:
        """[B, pick_rotations, H, W] pick logits."""
        if cond.pick_prior is not None:
            x = torch.cat([x, cond.pick_prior], 1)
        return self.attention(x, enc, cond.role("pick"))

    def transport_logits(self, x: torch.Tensor, enc: list[torch.Tensor], cond: Cond, pick_uv: torch.Tensor) -> torch.Tensor:
        """[B, place_rotations, H, W] place logits for picks at integer pixels ``pick_uv`` [B, 2]."""
        key = self.key(x if cond.place_prior is None else torch.cat([x, cond.place_prior], 1), enc, cond.role("place"))
        query = self.query(x, enc, cond.role("pick"))
        kernels = rotated_crops(query, pick_uv, self.cfg.crop, self.cfg.place_rotations)
        return correlate(key, kernels)

    def forward(self, rgb: torch.Tensor, height: torch.Tensor | None, text_ids: torch.Tensor | None = None,
                goal_rgb: torch.Tensor | None = None, pick_uv: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Pick logits, and place logits for ``pick_uv`` (default: the attention argmax)."""
        x, enc, cond = self.encode(rgb, height, text_ids, goal_rgb)
        att = self.attention_logits(x, enc, cond)
        if pick_uv is None:
            pick_uv = unravel(att)[:, :2]
        return att, self.transport_logits(x, enc, cond, pick_uv)


def load_shared_encoder(name: str | None):
    """The frozen shared vision encoder (a checkpoint name such as ``components/blocks_bowls/vision``, or a folder)."""
    from peria_agents import checkpoints
    from peria_agents.components.vision import VisionEncoder

    if not name:
        raise ValueError("the shared backbone needs a vision-encoder checkpoint (config encoder=)")
    return VisionEncoder.load(checkpoints.resolve(name)).freeze()


def unravel(logits: torch.Tensor) -> torch.Tensor:
    """Argmax of [B, R, H, W] logits as int64 [B, 3] = (u, v, rotation bin)."""
    b, r, h, w = logits.shape
    idx = logits.reshape(b, -1).argmax(1)
    rot, rest = idx // (h * w), idx % (h * w)
    return torch.stack([rest % w, rest // w, rot], 1)


def flat_index(u: torch.Tensor, v: torch.Tensor, rot: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """Index of (u, v, rotation) in logits flattened from [R, H, W] (the cross-entropy target)."""
    return rot * (h * w) + v * w + u
