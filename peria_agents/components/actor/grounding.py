"""The object prior: the object heads, applied at every pixel, mark the object the words name.

The object heads (``object_heads.py``) learn to name every object they see, from every object of
every training frame, while a pick label teaches one pixel per step. On Letters the heads name the
glyph of 0.80 of held-out letters, yet the language actor's pick lands on the named letter no more
often than without them (docs/cliport.md, "Letters: no rotation, and the object prior"): what the features know does
not reach the pick through the word attention. ``CLIPortConfig.object_prior`` joins the two by
name, the way open-vocabulary detectors score regions against class words:

* the heads' class names are token sequences of the shared tokenizer (``"cyan"``, ``"e"``);
* for the pick phrase and for the place phrase (``role_split``), each field's named class is the
  class whose tokens occur last in the phrase ("move the cyan letter e": colour cyan, letter e;
  "... to the right of the red letter b": colour red, letter b; "... to the bottom left area": none);
* the heads classify the features around every pixel (the same 3x3 sampling as at an object's
  centre), and the prior of a phrase is, per pixel, the sum over its named fields of the log
  probability of the named class: high where the named object is;
* the pick prior is a further input channel of the attention (pick) net's spatial stream, the place
  prior one of the transport key net's, so they learn where on that object to grasp and where beside
  it to place.

A phrase that names no class of a field (an area, a held-out colour or glyph at L2) adds nothing
for that field; one that names none gives a zero map.
"""

from __future__ import annotations

import torch
from torch.nn import functional as F

from peria_agents.components.actor.object_heads import ObjectHeads


def class_token_ids(tokenizer, classes: dict[str, list[str]]) -> dict[str, list[list[int]]]:
    """Per field, each class name as token ids (no specials) of ``tokenizer``."""
    return {f: [tokenizer.encode(c, bos=False, eos=False) for c in cs] for f, cs in classes.items()}


def named_classes(ids: torch.Tensor, hidden: torch.Tensor, tokens: dict[str, list[list[int]]]) -> torch.Tensor:
    """int64 [B, F]: per row of token ids [B, L] and field, the index of the class whose token
    sequence ends last among the positions not ``hidden`` [B, L] (True = outside the phrase), or -1."""
    b, n = ids.shape
    out = torch.full((b, len(tokens)), -1, dtype=torch.long)
    rows, keep = ids.tolist(), (~hidden).tolist()
    for r in range(b):
        seq = rows[r]
        for j, seqs in enumerate(tokens.values()):
            best = -1
            for c, t in enumerate(seqs):
                k = len(t)
                for end in range(n - k, -1, -1):
                    if seq[end:end + k] == t and all(keep[r][end:end + k]):
                        if end > best:
                            best, out[r, j] = end, c
                        break
    return out


def pixel_centres(b: int, size: tuple[int, int], device: torch.device) -> torch.Tensor:
    """[B, H * W, 2] (u, v) of every pixel of an image of ``size`` (W, H), row-major."""
    w, h = size
    v, u = torch.meshgrid(torch.arange(h, dtype=torch.float32, device=device),
                          torch.arange(w, dtype=torch.float32, device=device), indexing="ij")
    return torch.stack([u.reshape(-1), v.reshape(-1)], -1).expand(b, -1, -1)


def prior_maps(heads: ObjectHeads, fmap: torch.Tensor, named: list[torch.Tensor], size: tuple[int, int]) -> list[torch.Tensor]:
    """One [B, 1, H, W] map per phrase's ``named`` [B, F] (-1 = none): per pixel, the sum over the
    fields with a named class of the heads' log probability of that class, from ``fmap`` sampled
    around the pixel.  The features are sampled, and each field classified, once for all phrases."""
    b = fmap.shape[0]
    w, h = size
    feats = heads.sample(fmap, pixel_centres(b, size, fmap.device), size)  # [B, HW, D]
    totals = [fmap.new_zeros(b, h * w) for _ in named]
    for j, f in enumerate(heads.fields):
        which = [n[:, j].to(fmap.device) for n in named]
        if not any(bool((c >= 0).any()) for c in which):
            continue
        logp = F.log_softmax(heads.heads[f](feats), -1)  # [B, HW, C]
        for k, c in enumerate(which):
            picked = logp.gather(2, c.clamp(min=0)[:, None, None].expand(-1, h * w, 1))[..., 0]
            totals[k] = totals[k] + picked * (c >= 0)[:, None].to(fmap.dtype)
    return [t.reshape(b, 1, h, w) for t in totals]


def prior_map(heads: ObjectHeads, fmap: torch.Tensor, named: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """:func:`prior_maps` of one phrase."""
    return prior_maps(heads, fmap, [named], size)[0]
