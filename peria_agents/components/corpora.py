"""What the shared components train on, read from PERIA dataset folders (``peria-bench collect``).

* text (tokenizer, language model): instructions, plans (instruction -> sub-instructions), the
  derived scene / action / demonstration captions and VQA pairs (``peria_data.derived``);
* keyframe pairs (vision encoder): (keyframe, its scene caption) and (keyframe_t, sub-instruction_t);
* edits (image editor): (keyframe_t, sub-instruction_t) -> keyframe_t+1.

Keyframes are average-pooled from the stored resolution to the model's (an integer factor).  A
folder without the fields a component needs (no ``top_rgb`` frames, no annotations to caption,
not a dataset at all) raises a one-line ``ValueError`` before anything is written.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from peria_data import derived
from peria_data import format as fmt

Roots = str | os.PathLike | Sequence[str | os.PathLike]


def _roots(roots: Roots) -> list[str]:
    if isinstance(roots, (str, os.PathLike)):
        return [d for d in str(roots).split(",") if d]
    return [str(r) for r in roots]


def _read(root: str, split: str | None, view: str | None) -> list[fmt.EpisodeData]:
    """Episodes of one folder; with ``view``, only that observation key is read (the others stay on disk)."""
    out = []
    for shard in fmt.list_shards(root):
        with fmt.open_shard(shard.h5, shard.meta) as f:
            for e in shard.episodes:
                if split is not None and e["split"] != split:
                    continue
                ep = fmt.read_episode(f, e["episode_id"], frames=False)
                if view is not None:
                    obs = f[f"traj_{e['episode_id']}"]["obs"]
                    if view not in obs:
                        raise ValueError(f"--data {root}: no {view!r} frames stored (have {', '.join(obs) or 'none'}); "
                                         "collect with the top view")
                    ep.frames = {view: obs[view][()]}
                out.append(ep)
    return out


def episodes(roots: Roots, split: str | None, frames: bool = False, view: str = "top_rgb") -> list[fmt.EpisodeData]:
    """Every episode of ``split`` in the folders; with ``frames``, the ``view`` keyframes (required)."""
    out = []
    for root in _roots(roots):
        if not Path(root).is_dir() or not fmt.list_shards(root):
            raise ValueError(f"--data {root}: no dataset shards (make one with peria-bench collect)")
        try:
            out.extend(_read(root, split, view if frames else None))
        except (fmt.DatasetError, KeyError, OSError) as exc:
            raise ValueError(f"--data {root}: not a readable PERIA dataset ({exc})") from None
    return out


def plans(roots: Roots, split: str | None) -> list[tuple[str, list[str]]]:
    """(instruction, sub-instructions) of every episode."""
    return [(ep.instruction, list(ep.subinstructions)) for ep in episodes(roots, split)]


def _derived(kind: str, roots: Roots, split: str | None, **kw) -> list[dict]:
    out = []
    for root in _roots(roots):
        try:
            out.extend(derived.build(kind, root, split, **kw))
        except (KeyError, TypeError, fmt.DatasetError) as exc:
            raise ValueError(f"--data {root}: cannot derive {kind} captions (annotations missing? {exc})") from None
    return out


def documents(roots: Roots, split: str | None, vqa_per_frame: int | None = 2,
              limit_episodes: int | None = None) -> list[str]:
    """Every non-plan text: scene, action and demonstration captions, ``question <sep> answer`` VQA
    pairs (``limit_episodes``: only of the first N episodes, in :func:`episodes` order)."""
    keep = None
    if limit_episodes is not None:
        keep = {(ep.env_id, ep.episode_id) for ep in episodes(roots, split)[:limit_episodes]}
    ok = lambda d: keep is None or (d["env_id"], d["episode_id"]) in keep  # noqa: E731
    docs = [d["text"] for k in ("scene", "action", "demonstration") for d in _derived(k, roots, split) if ok(d)]
    docs += [f"{q['question']}<sep>{q['answer']}" for q in _derived("vqa", roots, split, per_frame=vqa_per_frame) if ok(q)]
    return docs


def all_text(roots: Roots, split: str = "train") -> list[str]:
    """What the tokenizer is trained on: every instruction, sub-instruction, caption, question and answer."""
    out: list[str] = []
    for ins, steps in plans(roots, split):
        out += [ins, *steps]
    return out + [t for d in documents(roots, split, vqa_per_frame=None) for t in d.split("<sep>")]


def pool_frames(frames: np.ndarray, size: tuple[int, int]) -> torch.Tensor:
    """uint8 ``[T, H, W, 3]`` -> uint8 ``[T, 3, h, w]`` at ``size`` (W, H), average-pooled by an integer factor."""
    x = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float()
    w, h = size
    H, W = x.shape[-2:]
    if (W, H) != (w, h):
        if W % w or H % h or W // w != H // h:
            raise ValueError(f"dataset keyframes are {W}x{H}; the model takes {w}x{h} or an integer multiple")
        x = F.avg_pool2d(x, W // w)
    return x.round().clamp(0, 255).to(torch.uint8)


@dataclass
class Keyframes:
    """Pooled keyframes of every episode, and where each episode's start."""

    images: torch.Tensor  # uint8 [N, 3, h, w]
    start: dict[tuple[str, int], int]  # (env_id, episode_id) -> index of its first keyframe
    eps: list[fmt.EpisodeData]
    frame_size: tuple[int, int] = (0, 0)  # (W, H) of the stored frames (the annotations' pixel boxes)


def keyframes(roots: Roots, split: str | None, size: tuple[int, int], view: str = "top_rgb",
              limit_episodes: int | None = None) -> Keyframes:
    eps = episodes(roots, split, frames=True, view=view)[:limit_episodes]
    if not eps:
        raise ValueError(f"--data {','.join(_roots(roots))}: no {split or 'stored'} episodes")
    start, chunks, n = {}, [], 0
    frame_size = (int(eps[0].frames[view].shape[2]), int(eps[0].frames[view].shape[1]))
    for ep in eps:
        start[(ep.env_id, ep.episode_id)] = n
        chunks.append(pool_frames(ep.frames[view], size))
        n += chunks[-1].shape[0]
        ep.frames = {}
    return Keyframes(torch.cat(chunks), start, eps, frame_size)


#: what covers a patch, most visible first (a block sits in a bowl or a zone)
_COVER_ORDER = {"block": 0, "letter": 0, "bowl": 1, "zone": 2}


#: the object fields a patch label is made of, by default (``--dense-fields``)
LABEL_FIELDS = ("size", "color", "letter", "kind")


def patch_label(obj: dict, fields: Sequence[str] = LABEL_FIELDS) -> str:
    """The class of a scene object for :func:`patch_labels`: its ``fields`` that it has, e.g. kind,
    colour and (blocks) size, or only the glyph of a letter (``fields=("letter",)``)."""
    return " ".join(str(obj[f]) for f in fields if obj.get(f)) or obj["kind"]


def patch_labels(kf: Keyframes, grid: tuple[int, int], classes: Sequence[str] | None = None,
                 min_cover: float = 0.3, fields: Sequence[str] = LABEL_FIELDS) -> tuple[torch.Tensor, list[str]]:
    """(labels [N, gw * gh] int64, classes): for every keyframe of ``kf`` and every patch of a
    ``grid`` (gw, gh) over the stored image (``kf.frame_size``), the privileged class (:func:`patch_label`)
    of the object that covers it: one whose ``pixel_box`` overlaps the patch by at least ``min_cover``
    of the box, the most visible kind first, then the largest overlap; ``"table"`` where none does.
    ``classes`` (the training split's) fixes the ids; a class it lacks is -100 (ignored by a loss)."""
    gw, gh = grid
    pw, ph = kf.frame_size[0] / gw, kf.frame_size[1] / gh
    if classes is None:
        found = {patch_label(o, fields) for ep in kf.eps for a in ep.annotations for o in a["objects"]}
        classes = ["table", *sorted(found - {"table"})]
    classes = list(classes)
    ids = {c: i for i, c in enumerate(classes)}
    rows = []
    for ep in kf.eps:
        for a in ep.annotations:
            best = [(9, 0.0, "table")] * (gw * gh)
            for o in a["objects"]:
                u0, v0, u1, v1 = o["pixel_box"]
                area = max(1e-6, (u1 - u0) * (v1 - v0))
                rank = _COVER_ORDER.get(o["kind"], 0)
                for j in range(int(v0 // ph), min(gh, int(v1 // ph) + 1)):
                    for i in range(int(u0 // pw), min(gw, int(u1 // pw) + 1)):
                        ov = max(0.0, min(u1, (i + 1) * pw) - max(u0, i * pw)) * max(0.0, min(v1, (j + 1) * ph) - max(v0, j * ph))
                        k = j * gw + i
                        if ov / area >= min_cover and (rank, -ov) < best[k][:2]:
                            best[k] = (rank, -ov, patch_label(o, fields))
            rows.append([ids.get(b[2], -100) for b in best])
    labels = torch.tensor(rows, dtype=torch.long)
    if labels.shape[0] != kf.images.shape[0]:
        raise ValueError(f"{labels.shape[0]} annotated keyframes but {kf.images.shape[0]} images")
    return labels, classes


def keyframe_pairs(roots: Roots, split: str | None, size: tuple[int, int], limit_episodes: int | None = None,
                   kf: Keyframes | None = None) -> tuple[torch.Tensor, list[int], list[str], list[str]]:
    """(keyframes, image index per pair, text per pair, kind per pair): scene captions and
    sub-instructions (``kf``: keyframes already read with these arguments)."""
    kf = kf if kf is not None else keyframes(roots, split, size, limit_episodes=limit_episodes)
    idx, texts, kinds = [], [], []
    for ep in kf.eps:
        s = kf.start[(ep.env_id, ep.episode_id)]
        for t, sub in enumerate(ep.subinstructions):
            idx.append(s + t)
            texts.append(sub)
            kinds.append("subinstruction")
    for c in _derived("scene", roots, split):
        key = (c["env_id"], c["episode_id"])
        if key in kf.start:
            idx.append(kf.start[key] + c["frame"])
            texts.append(c["text"])
            kinds.append("caption")
    return kf.images, idx, texts, kinds


def edits(roots: Roots, split: str | None, size: tuple[int, int],
          limit_episodes: int | None = None) -> tuple[torch.Tensor, torch.Tensor, list[str]]:
    """(keyframe_t [N, 3, h, w] uint8, keyframe_t+1, sub-instruction_t) of every primitive."""
    kf = keyframes(roots, split, size, limit_episodes=limit_episodes)
    before, after, texts = [], [], []
    for ep in kf.eps:
        s = kf.start[(ep.env_id, ep.episode_id)]
        for t, sub in enumerate(ep.subinstructions):
            before.append(s + t)
            after.append(s + t + 1)
            texts.append(sub)
    return kf.images[before], kf.images[after], texts
