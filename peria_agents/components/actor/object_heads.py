"""Auxiliary object heads: the actor's trainable image encoder learns to name the objects it sees.

The language actor must find "the cyan letter e" among several cyan letters. Imitation gives it
one pick pixel per step, and that did not teach it 43 glyphs (docs/cliport.md, "Letters: object
heads"). During training only, a head reads the trainable image encoder's stride-2 map at a 3x3
grid of points around each object's centre (RoIAlign's bilinear sampling, He et al. 2017) and names
each of the object's fields: its colour and letter (Letters), or its colour and size
(Blocks&Bowls). There is one linear classifier per field, so a rare colour x glyph pair still
teaches both. The objects and their centres come from the dataset's privileged pixel boxes
(``annotations[t]["objects"][i]["pixel_box"]``), which every collected step stores. The heads are
not used to act, unless ``CLIPortConfig.object_prior`` applies them at every pixel to mark the
object each phrase names (``grounding.py``); the features they shape are, through the decoders and
the word attention.

A per-pixel head on every cell of an object's box was tried first and did not learn glyphs (the
cells at a box's corners show table, and a cell can name its object from the layout around it
rather than its shape); sampling around the centre does (see the docs).

Targets per step: an instance map, int16 [1, H, W], with object ``k``'s box painted ``k + 1``
(zones, then bowls, then blocks and letters on top), and a table, int16 [MAX_OBJECTS, F], row
``k`` holding object ``k``'s class + 1 per field (0 = it lacks the field). The instance map rides
the shift and rotation augmentations (``transforms.shift_batch`` / ``rotate_batch``, ``maps=``;
zero fill = no object), and each object's centre is the centroid of its pixels after them.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import torch
from torch import nn
from torch.nn import functional as F

#: paint order of the boxes: zones, then bowls, then blocks and letters on top (what the camera sees)
_PAINT_ORDER = {"zone": 0, "bowl": 1, "block": 2, "letter": 2}
#: the most objects a step may hold (the instance map's ids)
MAX_OBJECTS = 32


def object_classes(annotations: Iterable[dict], fields: Sequence[str]) -> dict[str, list[str]]:
    """For each field, the sorted values the training annotations' objects take (e.g. colours)."""
    found: dict[str, set[str]] = {f: set() for f in fields}
    for ann in annotations:
        for o in ann["objects"]:
            for f in fields:
                if o.get(f) not in (None, ""):
                    found[f].add(str(o[f]))
    return {f: sorted(v) for f, v in found.items()}


def object_targets(ann: dict, classes: dict[str, list[str]], image_size: tuple[int, int],
                   frame_size: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """(instance map int16 [1, H, W] at the network's ``image_size`` (W, H), class table int16
    [MAX_OBJECTS, len(classes)]) of one step's annotation; boxes are stored at ``frame_size``.
    An object whose value of a field is not among ``classes`` has no label for that field."""
    w, h = image_size
    sx, sy = w / frame_size[0], h / frame_size[1]
    ids = {f: {c: k + 1 for k, c in enumerate(cs)} for f, cs in classes.items()}
    inst = torch.zeros(1, h, w, dtype=torch.int16)
    table = torch.zeros(MAX_OBJECTS, len(classes), dtype=torch.int16)
    objs = [o for o in ann["objects"] if "pixel_box" in o]
    if len(objs) > MAX_OBJECTS:
        raise ValueError(f"{len(objs)} objects in one step; the object heads take at most {MAX_OBJECTS}")
    order = sorted(range(len(objs)), key=lambda k: _PAINT_ORDER.get(objs[k].get("kind", ""), 2))
    for k in order:
        o = objs[k]
        u0, v0, u1, v1 = o["pixel_box"]
        c0, c1 = max(0, int(u0 * sx)), min(w, int(u1 * sx) + 1)
        r0, r1 = max(0, int(v0 * sy)), min(h, int(v1 * sy) + 1)
        if c1 <= c0 or r1 <= r0:
            continue
        inst[0, r0:r1, c0:c1] = k + 1
        for j, f in enumerate(classes):
            table[k, j] = ids[f].get(str(o.get(f)), 0)
    return inst, table


def centroids(instances: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Pixel centroids (u, v) [B, MAX_OBJECTS, 2] of each object's pixels in instance maps
    [B, 1, H, W], and which objects have any pixel [B, MAX_OBJECTS]."""
    b, _, h, w = instances.shape
    ids = instances.reshape(b, -1).long()
    onehot = F.one_hot(ids, MAX_OBJECTS + 1)[..., 1:].float()  # [B, HW, M]
    count = onehot.sum(1)  # [B, M]
    vs, us = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij")
    uv = torch.stack([us.reshape(-1), vs.reshape(-1)], -1)  # [HW, 2]
    centre = torch.einsum("bpm,pc->bmc", onehot, uv) / count.clamp(min=1)[..., None]
    return centre, count > 0


class ObjectHeads(nn.Module):
    """Per field, a linear classifier over a feature map sampled on a ``grid`` x ``grid`` lattice of
    points ``spacing`` network pixels apart, centred on each object."""

    def __init__(self, channels: int, classes: dict[str, list[str]], grid: int = 3, spacing: float = 3.0):
        super().__init__()
        self.fields = list(classes)
        self.grid, self.spacing = grid, spacing
        self.heads = nn.ModuleDict({f: nn.Linear(channels * grid * grid, len(classes[f])) for f in self.fields})

    def sample(self, fmap: torch.Tensor, centre: torch.Tensor, image_size: tuple[int, int]) -> torch.Tensor:
        """Features [B, M, C * grid^2] of ``fmap`` [B, C, h, w] around pixel centres [B, M, 2] given
        at ``image_size`` (W, H), bilinear, zeros outside."""
        b, m, _ = centre.shape
        w, h = image_size
        d = (torch.arange(self.grid, dtype=fmap.dtype, device=fmap.device) - (self.grid - 1) / 2) * self.spacing
        dv, du = torch.meshgrid(d, d, indexing="ij")
        pu = centre[..., 0, None] + 0.5 + du.reshape(1, 1, -1)  # [B, M, g^2]
        pv = centre[..., 1, None] + 0.5 + dv.reshape(1, 1, -1)
        grid = torch.stack([pu / w * 2 - 1, pv / h * 2 - 1], -1)  # [B, M, g^2, 2]
        out = F.grid_sample(fmap, grid, mode="bilinear", padding_mode="zeros", align_corners=False)  # [B, C, M, g^2]
        return out.permute(0, 2, 1, 3).reshape(b, m, -1)

    def losses(self, fmap: torch.Tensor, instances: torch.Tensor, table: torch.Tensor) -> dict[str, torch.Tensor]:
        """Cross-entropy of every field over the objects visible in ``instances`` [B, 1, H, W] that
        have that field (``obj_<field>``), and the accuracy there (``obj_<field>_acc``)."""
        centre, present = centroids(instances.cpu())
        centre, present = centre.to(fmap.device), present.to(fmap.device)
        h, w = instances.shape[-2:]
        feats = self.sample(fmap, centre, (w, h))  # [B, M, D]
        out: dict[str, torch.Tensor] = {}
        for j, f in enumerate(self.fields):
            target = table[:, :, j].long().to(fmap.device) - 1  # -1: no label
            keep = present & (target >= 0)
            if not bool(keep.any()):
                out[f"obj_{f}"] = fmap.sum() * 0.0
                out[f"obj_{f}_acc"] = torch.tensor(0.0)
                continue
            logits = self.heads[f](feats[keep])
            out[f"obj_{f}"] = F.cross_entropy(logits, target[keep])
            with torch.no_grad():
                out[f"obj_{f}_acc"] = (logits.argmax(-1) == target[keep]).float().mean().cpu()
        return out
