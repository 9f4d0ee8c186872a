"""The two streams of CLIPort's nets and how a condition enters them (Shridhar et al. 2021).

* :class:`Cond`: the condition of one forward pass (sentence vector and tokens, goal maps), and
  :func:`role_pads`, which cuts a sub-instruction into the pick and the place phrase
  (``CLIPortConfig.role_split``);
* :class:`SpatialStream` ("where"): a ResNet encoder-decoder over RGB-D that also returns its
  decoder maps (``plain_resnet_lat``);
* :class:`SemanticDecoder` ("what"): a LingUNet decoder with skip connections; the condition is
  multiplied into the first decoder stages (``lang_fusion_type: mult``), or read per pixel by
  :class:`PixelTextAttention`, and the spatial stream's maps are joined at every stage of the
  same size (``FusionConvLat``);
* :class:`TwoStream` (both streams added) and :class:`CrossAttentionFusion` (goal maps attending
  the sentence's tokens, Appendix E).

``nets.py`` assembles them into the attention and transport nets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import torch
from torch import nn
from torch.nn import functional as F

from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.encoders import ResBlock, norm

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
    #: ``object_prior``: [B, 1, H, W] maps of the object the pick / the place phrase names (grounding.py)
    pick_prior: torch.Tensor | None = None
    place_prior: torch.Tensor | None = None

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
