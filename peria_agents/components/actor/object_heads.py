"""Auxiliary object heads: the actor's trainable image encoder learns to name what is at each pixel.

The language actor must find "the cyan letter e" among several cyan letters. Imitation alone
gives it one pick pixel per step, too little to learn 43 glyphs from (docs/cliport.md, "Letters:
object heads"). Here, during training only, linear heads on the trainable image encoder's stride-4
and stride-8 maps predict, per cell, each named field of the object there: its colour and its
letter (Letters) or its colour and size (Blocks&Bowls). One head per field, so a rare
colour x glyph pair still teaches both. The labels are the dataset's privileged pixel boxes
(``annotations[t]["objects"][i]["pixel_box"]``), which every collected step stores. The heads
are not used to act; the features they shape are, through the decoders and the word attention.

Label maps are int16 with 0 = no object there (the table, or a field the object lacks), class
``c`` stored as ``c + 1``, so that the zero fill of the shift and rotation augmentations
(``transforms.shift_batch`` / ``rotate_batch``, ``maps=``) means "no label".
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import torch
from torch import nn
from torch.nn import functional as F

#: paint order of the boxes: zones, then bowls, then blocks and letters on top (what the camera sees)
_PAINT_ORDER = {"zone": 0, "bowl": 1, "block": 2, "letter": 2}
#: the strides of the image encoder maps the heads read (``ImageEncoder`` stages 2 and 3)
HEAD_STRIDES = (4, 8)


def object_classes(annotations: Iterable[dict], fields: Sequence[str]) -> dict[str, list[str]]:
    """For each field, the sorted values the training annotations' objects take (e.g. colours)."""
    found: dict[str, set[str]] = {f: set() for f in fields}
    for ann in annotations:
        for o in ann["objects"]:
            for f in fields:
                if o.get(f) not in (None, ""):
                    found[f].add(str(o[f]))
    return {f: sorted(v) for f, v in found.items()}


def object_label_map(ann: dict, classes: dict[str, list[str]], image_size: tuple[int, int],
                     frame_size: tuple[int, int]) -> torch.Tensor:
    """int16 [len(classes), H, W] at the network's ``image_size`` (W, H): each object's pixel box
    (stored at ``frame_size``) painted with its class + 1 per field, later kinds over earlier ones;
    0 where no object is, or the object lacks the field, or its value is not among ``classes``."""
    w, h = image_size
    sx, sy = w / frame_size[0], h / frame_size[1]
    ids = {f: {c: k + 1 for k, c in enumerate(cs)} for f, cs in classes.items()}
    out = torch.zeros(len(classes), h, w, dtype=torch.int16)
    for o in sorted(ann["objects"], key=lambda o: _PAINT_ORDER.get(o.get("kind", ""), 2)):
        if "pixel_box" not in o:
            continue
        u0, v0, u1, v1 = o["pixel_box"]
        c0, c1 = max(0, int(u0 * sx)), min(w, int(u1 * sx) + 1)
        r0, r1 = max(0, int(v0 * sy)), min(h, int(v1 * sy) + 1)
        if c1 <= c0 or r1 <= r0:
            continue
        for j, f in enumerate(classes):
            out[j, r0:r1, c0:c1] = ids[f].get(str(o.get(f)), 0)
    return out


class ObjectHeads(nn.Module):
    """One 1x1 conv per (field, encoder stage): logits over the field's classes at every cell."""

    def __init__(self, stage_channels: Sequence[int], classes: dict[str, list[str]]):
        super().__init__()
        self.fields = list(classes)
        self.heads = nn.ModuleDict({
            f: nn.ModuleList(nn.Conv2d(c, len(classes[f]), 1) for c in stage_channels) for f in self.fields
        })

    def losses(self, stage_maps: Sequence[torch.Tensor], label_maps: torch.Tensor) -> dict[str, torch.Tensor]:
        """Mean cross-entropy over the labelled cells of every stage, per field (``obj_<field>``), and
        the accuracy there (``obj_<field>_acc``). ``label_maps``: int [B, F, H, W] at full resolution;
        a stage of stride s reads the label at the centre of each s x s cell."""
        out: dict[str, torch.Tensor] = {}
        for j, f in enumerate(self.fields):
            ce, right, n = [], 0.0, 0
            for head, fmap in zip(self.heads[f], stage_maps):
                s = label_maps.shape[-1] // fmap.shape[-1]
                target = label_maps[:, j, s // 2::s, s // 2::s].long() - 1  # -1: no label
                logits = head(fmap)
                ce.append(F.cross_entropy(logits, target, ignore_index=-1))
                with torch.no_grad():
                    m = target >= 0
                    right += float((logits.argmax(1)[m] == target[m]).sum())
                    n += int(m.sum())
            loss = torch.stack(ce).nan_to_num(0.0).mean()  # a batch without any object of this field: 0
            out[f"obj_{f}"] = loss
            out[f"obj_{f}_acc"] = torch.tensor(right / max(1, n))
        return out
