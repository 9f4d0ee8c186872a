"""CLIPort's networks (Shridhar et al. 2021), sized by :class:`CLIPortConfig`.

* **Spatial stream** ("where"): a ResNet encoder-decoder over RGB-D (RGB + height) that also
  returns its decoder maps (``plain_resnet_lat``).
* **Semantic stream** ("what"): an image encoder (tiny ResNet, or frozen CLIP RN50) and a
  LingUNet decoder with skip connections; the condition is multiplied into the first three
  decoder stages (``lang_fusion_type: mult``) and the spatial stream's maps are joined at every
  stage of the same size (``FusionConvLat``).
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
from dataclasses import dataclass, replace

import torch
from torch import nn
from torch.nn import functional as F

from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.encoders import ImageEncoder, ResBlock, TextEncoder, TextEncoderConfig, norm

HEIGHT_SCALE = 10.0  # height channel in decimetres: ~[0, 3] like normalised RGB
RGB_MEAN = 0.5
RGB_STD = 0.25


@dataclass
class Cond:
    """A condition for the semantic decoders: a vector, and/or maps for the first 3 stages (deep first)."""

    vec: torch.Tensor | None = None
    maps: list[torch.Tensor] | None = None
    tokens: torch.Tensor | None = None  # word token states [B, L, D] (``xattn`` text fusion)
    pad: torch.Tensor | None = None  # [B, L], True at padding
    #: ``role_split``: [B, L] masks (True = not attended) of the pick and the place phrase's words
    pick_pad: torch.Tensor | None = None
    place_pad: torch.Tensor | None = None

    def role(self, name: str) -> Cond:
        """This condition as one head sees it: its words only (``"pick"`` or ``"place"``)."""
        pad = self.pick_pad if name == "pick" else self.place_pad
        return self if pad is None else replace(self, pad=pad)


def role_pads(ids: torch.Tensor, pad: torch.Tensor, boundaries: list[list[int]]) -> tuple[torch.Tensor, torch.Tensor]:
    """(pick, place) key-padding masks of token ids [B, L]: where the first of ``boundaries`` (id
    sequences) occurs at position j, the pick phrase is the words before j and the place phrase the
    words from j on; a row with no boundary keeps ``pad`` for both.  Position 0 (``<bos>``) stays
    visible to both, so that no row is wholly masked."""
    b, n = ids.shape
    cut = torch.full((b,), -1, dtype=torch.long)
    for row in range(b):
        seq = ids[row].tolist()
        hits = [j for bnd in boundaries for j in range(1, n - len(bnd) + 1) if seq[j:j + len(bnd)] == bnd]
        if hits:
            cut[row] = min(hits)
    pos = torch.arange(n)[None, :]
    has = (cut >= 0)[:, None]
    pick = pad | (has & (pos >= cut[:, None]))
    place = pad | (has & (pos < cut[:, None]) & (pos > 0))
    return pick, place


def _resize(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    return x if tuple(x.shape[-2:]) == tuple(size) else F.interpolate(x, size=size, mode="bilinear", align_corners=False)


class SpatialStream(nn.Module):
    """ResNet encoder-decoder (strides 1, 2, 4, 8) returning ``(out, laterals)``, laterals deep first."""

    def __init__(self, cin: int, channels: tuple[int, ...], out_dim: int):
        super().__init__()
        c = channels
        self.stem = nn.Sequential(nn.Conv2d(cin, c[0], 3, 1, 1, bias=False), norm(c[0]), nn.ReLU(), ResBlock(c[0], c[0]))
        self.down = nn.ModuleList([ResBlock(c[i - 1], c[i], 2) for i in range(1, len(c))])
        self.up = nn.ModuleList([ResBlock(c[i] + c[i - 1], c[i - 1]) for i in range(len(c) - 1, 0, -1)])
        self.head = nn.Conv2d(c[0], out_dim, 1)
        self.lat_channels = tuple(reversed(c))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        skips = [self.stem(x)]
        for d in self.down:
            skips.append(d(skips[-1]))
        y = skips.pop()
        lats = [y]
        for u in self.up:
            s = skips.pop()
            y = u(torch.cat([_resize(y, s.shape[-2:]), s], 1))
            lats.append(y)
        return self.head(y), lats


def position_features(h: int, w: int, device: torch.device, freqs: int = 3) -> torch.Tensor:
    """``[h * w, 4 * freqs]`` Fourier features of each pixel's normalised (u, v) position in [-1, 1],
    row-major.  The lowest frequency's period is 4 (``sin(pi u / 2)`` is one-to-one on [-1, 1]), so
    no two pixels share features (at period 2, opposite corners would)."""
    v, u = torch.meshgrid(torch.linspace(-1, 1, h, device=device), torch.linspace(-1, 1, w, device=device), indexing="ij")
    uv = torch.stack([u.flatten(), v.flatten()], 1)  # [h*w, 2]
    scaled = uv[:, :, None] * (math.pi / 2 * 2.0 ** torch.arange(freqs, device=device))  # [h*w, 2, freqs]
    return torch.cat([scaled.sin(), scaled.cos()], 1).flatten(1)


class PixelTextAttention(nn.Module):
    """Every pixel of a decoder map attends to the word tokens: ``x + W_o attn(q, words)`` with the
    query made from the pixel's normalised features and its position (Fourier features), so a word
    can select pixels by what they show and by where they are.  ``W_o`` starts at zero: at
    initialisation the decoder is CLIPort's."""

    FREQS = 3

    def __init__(self, channels: int, text_width: int, dim: int, heads: int):
        super().__init__()
        self.norm = nn.GroupNorm(1, channels)
        self.q = nn.Linear(channels + 4 * self.FREQS, dim)
        self.kv = nn.Linear(text_width, dim)
        self.attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.out = nn.Linear(dim, channels)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor, tokens: torch.Tensor, pad: torch.Tensor | None) -> torch.Tensor:
        b, c, h, w = x.shape
        pos = position_features(h, w, x.device, self.FREQS).expand(b, -1, -1)
        q = self.q(torch.cat([self.norm(x).flatten(2).transpose(1, 2), pos], -1))
        kv = self.kv(tokens)
        y, _ = self.attn(q, kv, kv, key_padding_mask=pad, need_weights=False)
        return x + self.out(y).transpose(1, 2).reshape(b, c, h, w)


class SemanticDecoder(nn.Module):
    """LingUNet-lat: from the deepest encoder map up to full resolution, with skips, condition
    fusion (multiplication) at the first three stages and lateral fusion with the spatial stream."""

    N_FUSE = 3

    def __init__(
        self,
        enc_channels: tuple[int, ...],
        dec_channels: tuple[int, ...],
        lat_channels: tuple[int, ...],
        out_dim: int,
        vec_dim: int | None,
        map_channels: tuple[int, ...] | None,
        text_attn: tuple[int, int, int, int] | None = None,
    ):
        """``text_attn``: (stages, token width, dim, heads) of :class:`PixelTextAttention` at the first
        ``stages`` decoder stages, or ``None`` (CLIPort's multiplication only)."""
        super().__init__()
        self.enc_channels, self.dec_channels = tuple(enc_channels), tuple(dec_channels)
        n_skip = len(enc_channels) - 1
        self.inp = nn.Sequential(nn.Conv2d(enc_channels[-1], dec_channels[0], 1), nn.ReLU())
        stages = []
        for i in range(1, len(dec_channels)):
            skip = enc_channels[-1 - i] if i <= n_skip else 0
            stages.append(ResBlock(dec_channels[i - 1] + skip, dec_channels[i]))
        self.stages = nn.ModuleList(stages)
        nf = min(self.N_FUSE, len(dec_channels))
        self.vec_proj = nn.ModuleList([nn.Linear(vec_dim, dec_channels[i]) for i in range(nf)]) if vec_dim else None
        self.map_proj = (
            nn.ModuleList([nn.Conv2d(map_channels[i], dec_channels[i], 1) for i in range(nf)]) if map_channels else None
        )
        # a lateral 1x1 conv for every lateral channel count that can meet a stage of the same size
        self.lat_fuse = nn.ModuleDict(
            {f"{i}_{c}": nn.Conv2d(dec_channels[i] + c, dec_channels[i], 1) for i in range(len(dec_channels)) for c in set(lat_channels)}
        )
        self.head = nn.Conv2d(dec_channels[-1], out_dim, 1)
        self.text_attn = None
        if text_attn is not None:
            stages, width, dim, heads = text_attn
            self.text_attn = nn.ModuleList([PixelTextAttention(dec_channels[i], width, dim, heads)
                                            for i in range(min(stages, len(dec_channels)))])

    def _fuse(self, i: int, x: torch.Tensor, cond: Cond, lats: list[torch.Tensor]) -> torch.Tensor:
        if self.text_attn is not None and i < len(self.text_attn):
            if cond.tokens is None:
                raise ValueError("this decoder attends to word tokens: the condition has none")
            x = self.text_attn[i](x, cond.tokens, cond.pad)
        if i < self.N_FUSE:
            if self.vec_proj is not None and cond.vec is not None:
                x = x * self.vec_proj[i](cond.vec)[:, :, None, None]
            if self.map_proj is not None and cond.maps is not None:
                x = x * self.map_proj[i](_resize(cond.maps[i], x.shape[-2:]))
        for lat in lats:
            if lat.shape[-2:] == x.shape[-2:]:
                x = self.lat_fuse[f"{i}_{lat.shape[1]}"](F.relu(torch.cat([x, lat], 1)))
                break
        return x

    def forward(self, enc: list[torch.Tensor], lats: list[torch.Tensor], cond: Cond, size: tuple[int, int]) -> torch.Tensor:
        x = self._fuse(0, self.inp(enc[-1]), cond, lats)
        n_skip = len(enc) - 1
        for i, stage in enumerate(self.stages, start=1):
            if i <= n_skip:
                s = enc[-1 - i]
                x = stage(torch.cat([_resize(x, s.shape[-2:]), s], 1))
            else:
                h, w = x.shape[-2:]
                x = stage(_resize(x, (min(2 * h, size[0]), min(2 * w, size[1]))))
            x = self._fuse(i, x, cond, lats)
        return self.head(_resize(x, size))


class TwoStream(nn.Module):
    """Spatial stream + semantic stream, fused by addition (attention) or a 1x1 conv (transport)."""

    def __init__(self, cfg: CLIPortConfig, cin: int, enc_channels: tuple[int, ...], out_dim: int, fusion: str,
                 vec_dim: int | None, map_channels: tuple[int, ...] | None, text_width: int | None = None):
        super().__init__()
        self.spatial = SpatialStream(cin, cfg.spatial_channels, out_dim)
        text_attn = None
        if text_width and cfg.text_fusion == "xattn":
            text_attn = (cfg.text_attn_stages, text_width, cfg.fusion_dim, cfg.fusion_heads)
        self.semantic = SemanticDecoder(enc_channels, cfg.decoder_channels, self.spatial.lat_channels, out_dim, vec_dim,
                                        map_channels, text_attn)
        self.fusion = fusion
        self.fuse = nn.Conv2d(2 * out_dim, out_dim, 1) if fusion == "conv" else None

    def forward(self, x: torch.Tensor, enc: list[torch.Tensor], cond: Cond) -> torch.Tensor:
        a, lats = self.spatial(x)
        b = self.semantic(enc, lats, cond, tuple(x.shape[-2:]))
        return a + b if self.fuse is None else self.fuse(F.relu(torch.cat([a, b], 1)))


class CrossAttentionFusion(nn.Module):
    """Appendix E's fusion of the sub-instruction and the subgoal image: goal-map tokens attend to
    the text tokens (``layers`` x [self-attention, cross-attention, MLP], ``heads`` heads)."""

    def __init__(self, map_channels: int, text_width: int, dim: int, layers: int, heads: int, grid: tuple[int, int]):
        super().__init__()
        self.inp = nn.Linear(map_channels, dim)
        self.txt = nn.Linear(text_width, dim)
        self.pos = nn.Parameter(torch.zeros(1, grid[0] * grid[1], dim))
        nn.init.normal_(self.pos, std=0.02)
        layer = nn.TransformerDecoderLayer(dim, heads, 4 * dim, 0.0, batch_first=True, norm_first=True)
        self.layers = nn.TransformerDecoder(layer, layers)
        self.out_dim = dim

    def forward(self, goal_map: torch.Tensor, tokens: torch.Tensor, pad: torch.Tensor) -> torch.Tensor:
        b, _, h, w = goal_map.shape
        q = self.inp(goal_map.flatten(2).transpose(1, 2)) + self.pos[:, : h * w]
        y = self.layers(q, self.txt(tokens), memory_key_padding_mask=pad)
        return y.transpose(1, 2).reshape(b, self.out_dim, h, w)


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
        self.attention = TwoStream(cfg, cin, self.enc_channels, cfg.pick_rotations, "add", vec_dim, map_channels, width)
        self.key = TwoStream(cfg, cin, self.enc_channels, cfg.kernel_dim, "conv", vec_dim, map_channels, width)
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
        if self.cfg.uses_goal:
            if goal_rgb is None:
                raise ValueError(f"variant {self.cfg.variant!r} needs a subgoal image")
            genc = self._image_maps(goal_rgb.float() / 255.0)
            maps = [torch.cat([g, g - o], 1) for g, o in zip(reversed(genc), reversed(enc))][: SemanticDecoder.N_FUSE]
            if self.fusion is not None:
                maps[0] = self.fusion(maps[0], tokens, pad)
            cond.maps = maps
        return x, enc, cond

    # ------------------------------------------------------------------ heads
    def attention_logits(self, x: torch.Tensor, enc: list[torch.Tensor], cond: Cond) -> torch.Tensor:
        """[B, pick_rotations, H, W] pick logits."""
        return self.attention(x, enc, cond.role("pick"))

    def transport_logits(self, x: torch.Tensor, enc: list[torch.Tensor], cond: Cond, pick_uv: torch.Tensor) -> torch.Tensor:
        """[B, place_rotations, H, W] place logits for picks at integer pixels ``pick_uv`` [B, 2]."""
        key = self.key(x, enc, cond.role("place"))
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
