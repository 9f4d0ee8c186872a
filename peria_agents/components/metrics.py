"""Image and text metrics, the learned ones in the frozen vision encoder's feature space.

Named for what they are: :func:`encoder_frechet_distance` is the Fréchet distance between
Gaussians fitted to the *project's own* encoder's pooled features, not FID (which needs Inception
weights this project does not have), so its values compare only with each other under one encoder
checkpoint.  :func:`image_text_consistency` is the mean cosine of matched image and text
embeddings (Fig. 5a's consistency), :func:`text_similarity` the cosine of two texts' text-tower
embeddings (Table 2's semantic similarity).  :func:`ssim` and :func:`psnr` are the pixel metrics
they are printed beside.  Images are ``[B, 3, H, W]``, uint8 or float in [0, 1].
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch.nn import functional as F


def _unit(images: torch.Tensor) -> torch.Tensor:
    return images.float() / 255.0 if images.dtype == torch.uint8 else images.float()


def psnr(a: torch.Tensor, b: torch.Tensor, eps: float = 1e-10) -> torch.Tensor:
    """Per-image PSNR in dB (peak 1)."""
    mse = ((_unit(a) - _unit(b)) ** 2).flatten(1).mean(1)
    return 10 * torch.log10(1.0 / (mse + eps))


def ssim(a: torch.Tensor, b: torch.Tensor, window: int = 7, sigma: float = 1.5) -> torch.Tensor:
    """Per-image SSIM (Gaussian window, channels averaged, C1/C2 of Wang et al. 2004 for range 1)."""
    x, y = _unit(a), _unit(b)
    if x.shape != y.shape:
        raise ValueError(f"ssim: shapes differ {tuple(x.shape)} vs {tuple(y.shape)}")
    k = min(window, x.shape[-1], x.shape[-2])
    k -= 1 - k % 2
    r = torch.arange(k, dtype=torch.float32) - (k - 1) / 2
    g = torch.exp(-(r ** 2) / (2 * sigma ** 2))
    g = (g / g.sum())
    w = (g[:, None] * g[None, :]).expand(x.shape[1], 1, k, k).contiguous()
    conv = lambda t: F.conv2d(t, w, groups=x.shape[1])  # noqa: E731
    mx, my = conv(x), conv(y)
    sxx, syy, sxy = conv(x * x) - mx ** 2, conv(y * y) - my ** 2, conv(x * y) - mx * my
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    m = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx ** 2 + my ** 2 + c1) * (sxx + syy + c2))
    return m.flatten(1).mean(1)


def frechet_distance(fa: torch.Tensor, fb: torch.Tensor) -> float:
    """``|mu_a - mu_b|^2 + tr(S_a + S_b - 2 (S_a S_b)^(1/2))`` of two feature sets ``[N, D]`` (float64)."""
    a, b = fa.double(), fb.double()
    if a.shape[0] < 2 or b.shape[0] < 2:
        raise ValueError("the Fréchet distance needs at least two samples per set")
    mu_a, mu_b = a.mean(0), b.mean(0)
    sa, sb = torch.cov(a.T).reshape(a.shape[1], -1), torch.cov(b.T).reshape(b.shape[1], -1)
    ev, evec = torch.linalg.eigh(sa)
    root_a = evec @ torch.diag(ev.clamp(min=0).sqrt()) @ evec.T
    cross = torch.linalg.eigvalsh(root_a @ sb @ root_a).clamp(min=0).sqrt().sum()
    d = (mu_a - mu_b).pow(2).sum() + torch.trace(sa) + torch.trace(sb) - 2 * cross
    return max(0.0, float(d))


def _fit(encoder: Any, images: torch.Tensor) -> torch.Tensor:
    """Images at the encoder's size: pooled down from a multiple, or bilinearly resized otherwise."""
    w, h = encoder.cfg.image_size
    x = _unit(images)
    H, W = x.shape[-2:]
    if (W % w or H % h or W // w != H // h) and (W, H) != (w, h):
        x = F.interpolate(x, size=(h, w), mode="bilinear", align_corners=False)
    return x


@torch.no_grad()
def image_features(encoder: Any, images: torch.Tensor, batch: int = 64) -> torch.Tensor:
    """The encoder's pooled image features ``[N, dim]`` (before the contrastive projection)."""
    return torch.cat([encoder.encode_image(_fit(encoder, images[s:s + batch]))[1].cpu()
                      for s in range(0, images.shape[0], batch)])


def encoder_frechet_distance(encoder: Any, images_a: torch.Tensor, images_b: torch.Tensor) -> float:
    """Fréchet distance between two image sets in ``encoder``'s pooled feature space (not FID)."""
    return frechet_distance(image_features(encoder, images_a), image_features(encoder, images_b))


def cosine_consistency(image_emb: torch.Tensor, text_emb: torch.Tensor) -> torch.Tensor:
    """Per-pair cosine of row i of each (any scale)."""
    return F.cosine_similarity(image_emb.float(), text_emb.float(), dim=-1)


@torch.no_grad()
def image_text_consistency(encoder: Any, images: torch.Tensor, texts: Sequence[str]) -> float:
    """Mean cosine of each image's embedding with its own text's (the contrastive space)."""
    if images.shape[0] != len(texts):
        raise ValueError(f"{images.shape[0]} images but {len(texts)} texts")
    img = encoder.image_embedding(_fit(encoder, images))
    return float(cosine_consistency(img, encoder.text_embedding(list(texts))).mean())


@torch.no_grad()
def text_similarity(encoder: Any, texts_a: Sequence[str], texts_b: Sequence[str]) -> torch.Tensor:
    """Per-pair cosine of the text tower's embeddings of ``texts_a[i]`` and ``texts_b[i]``."""
    if len(texts_a) != len(texts_b):
        raise ValueError(f"{len(texts_a)} texts vs {len(texts_b)}")
    return cosine_consistency(encoder.text_embedding(list(texts_a)), encoder.text_embedding(list(texts_b))).cpu()
