"""Small text and image encoders that the baselines train on the project's own data.

They stand in for CLIP's text and image towers on CPU (see docs/cliport.md): a 2-layer
transformer over word ids, and a 3-stage ResNet that returns its multi-scale feature maps (the
skip connections a LingUNet decoder needs) as CLIP's ``prepool_im`` does.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as F


def norm(channels: int) -> nn.GroupNorm:
    """GroupNorm: batch-size independent (CLIPort avoids BatchNorm because it trains with batch 1)."""
    return nn.GroupNorm(min(8, channels), channels)


class ResBlock(nn.Module):
    """Pre-activation-free basic residual block; ``stride=2`` halves the resolution."""

    def __init__(self, cin: int, cout: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.n1 = norm(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.n2 = norm(cout)
        self.skip = None if (cin == cout and stride == 1) else nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), norm(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.n1(self.conv1(x)))
        y = self.n2(self.conv2(y))
        return F.relu(y + (x if self.skip is None else self.skip(x)))


class ImageEncoder(nn.Module):
    """ResNet over an image: feature maps at strides 2, 4, 8 (``channels``) and a pooled vector.

    ``forward`` returns ``(maps, pooled)`` with ``maps[i]`` of shape ``[B, channels[i], H/2^(i+1),
    W/2^(i+1)]`` and ``pooled`` ``[B, channels[-1]]``; H and W must be multiples of 8.
    """

    def __init__(self, in_channels: int = 3, channels: tuple[int, ...] = (32, 64, 128)):
        super().__init__()
        self.channels = tuple(channels)
        self.stem = nn.Sequential(nn.Conv2d(in_channels, channels[0] // 2, 3, 1, 1, bias=False), norm(channels[0] // 2), nn.ReLU())
        stages, cin = [], channels[0] // 2
        for c in channels:
            stages.append(nn.Sequential(ResBlock(cin, c, 2), ResBlock(c, c)))
            cin = c
        self.stages = nn.ModuleList(stages)

    def forward(self, x: torch.Tensor) -> tuple[list[torch.Tensor], torch.Tensor]:
        x = self.stem(x)
        maps = []
        for s in self.stages:
            x = s(x)
            maps.append(x)
        return maps, x.mean(dim=(2, 3))


@dataclass
class TextEncoderConfig:
    vocab_size: int
    dim: int = 128
    layers: int = 2
    heads: int = 4
    max_len: int = 32
    dropout: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


class TextEncoder(nn.Module):
    """Transformer encoder over word ids (pad id 0).

    ``forward(ids)`` returns ``(sentence [B, dim], tokens [B, L, dim], pad_mask [B, L])``; the
    sentence vector is the masked mean of the tokens (CLIPort multiplies a sentence vector into its
    decoder; the tokens feed cross-attention fusion).
    """

    def __init__(self, cfg: TextEncoderConfig):
        super().__init__()
        self.cfg = cfg
        self.embed = nn.Embedding(cfg.vocab_size, cfg.dim, padding_idx=0)
        self.pos = nn.Parameter(torch.zeros(1, cfg.max_len, cfg.dim))
        nn.init.normal_(self.pos, std=0.02)
        layer = nn.TransformerEncoderLayer(cfg.dim, cfg.heads, 4 * cfg.dim, cfg.dropout, batch_first=True, norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, cfg.layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(cfg.dim)

    @property
    def dim(self) -> int:
        return self.cfg.dim

    def forward(self, ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        pad = ids == 0
        x = self.embed(ids) * math.sqrt(self.cfg.dim) + self.pos[:, : ids.shape[1]]
        x = self.norm(self.encoder(x, src_key_padding_mask=pad))
        keep = (~pad).unsqueeze(-1).float()
        sentence = (x * keep).sum(1) / keep.sum(1).clamp(min=1.0)
        return sentence, x, pad
