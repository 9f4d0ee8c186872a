"""PyTorch datasets over a PERIA dataset folder: policy steps, captioning pairs, VQA pairs.

HDF5 handles are not shared across processes safely, so none is opened when a dataset is built or
pickled: each process opens a shard the first time one of its items is read and keeps it open
(:func:`shard_file`, a per-process cache keyed on the process id), so DataLoader workers
(``num_workers > 0``, fork or spawn) each open every file at most once and never per item.
Indexes come from the JSON sidecars (steps) or from the stored annotations (captions, VQA, built
once in the constructing process).

Images come back as ``uint8`` tensors ``[3, H, W]`` (``float=True``: ``float32`` in [0, 1]),
resized to ``image_size=(W, H)`` when given; every text field goes through ``tokenizer`` when one
is given (any callable, e.g. a Hugging Face tokenizer's ``__call__`` wrapped to return tensors).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from peria_data import derived
from peria_data import format as fmt

Tokenizer = Callable[[str], Any]

# ---------------------------------------------------------------------- per-process file cache
_FILES: dict[str, Any] = {}
_FILES_PID: int | None = None
_INHERITED: list[Any] = []  # handles from a parent process: kept referenced, never used
#: Number of HDF5 opens in this process (tests check that items never reopen files).
OPEN_COUNT = 0


def shard_file(path: str | os.PathLike):
    """The open ``h5py.File`` of a shard for this process (opened on first use, then reused)."""
    global _FILES_PID, OPEN_COUNT
    pid = os.getpid()
    if _FILES_PID != pid:
        _INHERITED.extend(_FILES.values())
        _FILES.clear()
        _FILES_PID = pid
    key = str(path)
    f = _FILES.get(key)
    if f is None:
        f = fmt.open_shard(path)
        _FILES[key] = f
        OPEN_COUNT += 1
    return f


def close_files() -> None:
    """Close this process's cached shards (e.g. before the dataset folder is rewritten)."""
    for f in _FILES.values():
        f.close()
    _FILES.clear()
    _EPISODES.clear()


class _Episode:
    """Handles and small arrays of one ``traj_*`` group, looked up once per process: h5py group and
    attribute lookups cost more than reading a frame chunk, so items must not repeat them."""

    __slots__ = ("group", "obs", "instruction", "subinstructions", "actions", "steps")

    def __init__(self, g):
        self.group = g
        self.obs = {k: v for k, v in g["obs"].items()}
        self.instruction = fmt.scalar(g, "instruction")
        self.subinstructions = [s.decode() for s in g["subinstructions"][()]]
        self.actions = g["actions"][()].astype(np.float32)
        self.steps = int(g.attrs["steps"])


_EPISODES: dict[tuple[str, str], _Episode] = {}
_EPISODES_PID: int | None = None


def episode_handles(path: str | os.PathLike, traj: str) -> _Episode:
    """The cached :class:`_Episode` of ``traj`` in shard ``path`` for this process."""
    global _EPISODES_PID
    if _EPISODES_PID != os.getpid():
        _EPISODES.clear()
        _EPISODES_PID = os.getpid()
    key = (str(path), traj)
    e = _EPISODES.get(key)
    if e is None:
        e = _EPISODES[key] = _Episode(shard_file(path)[traj])
    return e


# ---------------------------------------------------------------------- helpers
def _image(arr: np.ndarray, image_size: tuple[int, int] | None, as_float: bool) -> torch.Tensor:
    if image_size is not None and (arr.shape[1], arr.shape[0]) != tuple(image_size):
        import cv2

        w, h = image_size
        interp = cv2.INTER_AREA if w < arr.shape[1] else cv2.INTER_LINEAR
        arr = cv2.resize(arr, (w, h), interpolation=interp)
        if arr.ndim == 2:
            arr = arr[..., None]
    t = torch.from_numpy(np.ascontiguousarray(arr)).permute(2, 0, 1)
    return t.float() / 255.0 if as_float else t


def _text(s: str, tokenizer: Tokenizer | None) -> Any:
    return tokenizer(s) if tokenizer is not None else s


class _Base(Dataset):
    """Shared options and lazy access to frames of ``traj_*`` groups."""

    def __init__(
        self,
        root: str | os.PathLike,
        split: str | None = "train",
        tasks: Sequence[str] | None = None,
        image_size: tuple[int, int] | None = None,
        tokenizer: Tokenizer | None = None,
        float_images: bool = False,
    ):
        if split not in (None, "train", "test"):
            raise ValueError(f"split must be 'train', 'test' or None, got {split!r}")
        self.root = Path(root)
        self.split = split
        self.tasks = None if tasks is None else {t if t.startswith("PERIA/") else f"PERIA/{t}" for t in tasks}
        self.image_size = None if image_size is None else (int(image_size[0]), int(image_size[1]))
        self.tokenizer = tokenizer
        self.float_images = float_images
        self.shards = [s for s in fmt.list_shards(self.root) if self.tasks is None or s.env_id in self.tasks]
        if self.tasks is not None and not self.shards:
            raise fmt.DatasetError(f"{self.root}: no shard of {sorted(self.tasks)}")

    def _group(self, h5: str, traj: str) -> _Episode:
        return episode_handles(self.root / h5, traj)

    def _frame(self, g: _Episode, key: str, t: int) -> torch.Tensor:
        ds = g.obs.get(key)
        if ds is None:
            raise KeyError(f"{key!r} not stored (have {', '.join(g.obs)})")
        return _image(ds[t], self.image_size, self.float_images)

    def _keep(self, item: dict[str, Any]) -> bool:
        return (self.split is None or item["split"] == self.split) and (
            self.tasks is None or item["env_id"] in self.tasks
        )


# ---------------------------------------------------------------------- policy steps
class DemoStepDataset(_Base):
    """One item per primitive: (observation, prompt, sub-instruction, next keyframe, action).

    ``views``: the observation keys to return (``top_rgb``, ``front_rgb``; depth/segmentation
    when collected).  ``next_keyframe`` is the keyframe after the primitive: the subgoal image
    PERIA's imagination is trained to predict.
    """

    def __init__(self, root: str | os.PathLike, views: Sequence[str] = ("top_rgb",), **kw: Any):
        super().__init__(root, **kw)
        self.views = tuple(views)
        self.index: list[tuple[str, str, int, str, int]] = []
        for s in self.shards:
            rel = str(s.h5.relative_to(self.root))
            for e in s.episodes:
                if self.split is None or e["split"] == self.split:
                    for t in range(e["elapsed_steps"]):
                        self.index.append((rel, f"traj_{e['episode_id']}", t, s.env_id, e["episode_id"]))

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict[str, Any]:
        h5, traj, t, env_id, episode_id = self.index[i]
        g = self._group(h5, traj)
        return {
            "obs": {v: self._frame(g, v, t) for v in self.views},
            "prompt": _text(g.instruction, self.tokenizer),
            "subinstruction": _text(g.subinstructions[t], self.tokenizer),
            "next_keyframe": {v: self._frame(g, v, t + 1) for v in self.views},
            "action": torch.from_numpy(g.actions[t].copy()),
            "step": t,
            "steps": g.steps,
            "env_id": env_id,
            "episode_id": episode_id,
        }


# ---------------------------------------------------------------------- captions
class CaptionDataset(_Base):
    """Captioning pairs: ``kind="scene"`` (keyframe -> description), ``"action"`` (two consecutive
    keyframes -> what the robot did) or ``"demonstration"`` (all keyframes -> instruction, steps
    and outcome; variable length, batch it with :func:`pad_collate`)."""

    def __init__(self, root: str | os.PathLike, kind: str = "scene", view: str = "top_rgb", **kw: Any):
        if kind not in ("scene", "action", "demonstration"):
            raise ValueError(f"kind must be 'scene', 'action' or 'demonstration', got {kind!r}")
        super().__init__(root, **kw)
        self.kind, self.view = kind, view
        self.items = [i for i in derived.build(kind, self.root, self.split) if self._keep(i)]

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict[str, Any]:
        it = self.items[i]
        g = self._group(it["h5"], it["traj"])
        out: dict[str, Any] = {
            "text": _text(it["text"], self.tokenizer),
            "env_id": it["env_id"],
            "episode_id": it["episode_id"],
        }
        if self.kind == "scene":
            out["image"] = self._frame(g, self.view, it["frame"])
        elif self.kind == "action":
            out["image_before"] = self._frame(g, self.view, it["frame"])
            out["image_after"] = self._frame(g, self.view, it["frame_after"])
            out["subinstruction"] = _text(it["subinstruction"], self.tokenizer)
        else:
            out["frames"] = torch.stack([self._frame(g, self.view, t) for t in range(it["frames"])])
            out["length"] = it["frames"]
        return out


# ---------------------------------------------------------------------- VQA
class VQADataset(_Base):
    """Table 6 VQA pairs: keyframe (plus ``context_frames`` earlier keyframes, oldest first, the
    first one repeated at the start of an episode) -> question, answer, machine-readable value.

    ``per_frame``: questions sampled per keyframe (default: all ~20).  ``value`` is returned as a
    JSON string so the default collate works.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        view: str = "top_rgb",
        per_frame: int | None = None,
        context_frames: int = 0,
        seed: int = 0,
        **kw: Any,
    ):
        super().__init__(root, **kw)
        self.view, self.context_frames = view, int(context_frames)
        self.items = [
            i for i in derived.vqa_pairs(self.root, self.split, per_frame=per_frame, seed=seed) if self._keep(i)
        ]

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict[str, Any]:
        it = self.items[i]
        g = self._group(it["h5"], it["traj"])
        t = it["frame"]
        out = {
            "image": self._frame(g, self.view, t),
            "question": _text(it["question"], self.tokenizer),
            "answer": _text(it["answer"], self.tokenizer),
            "value": json.dumps(it["value"]),
            "category": it["category"],
            "answer_type": it["answer_type"],
            "env_id": it["env_id"],
            "episode_id": it["episode_id"],
            "frame": t,
        }
        if self.context_frames:
            ts = [max(0, t - k) for k in range(self.context_frames, 0, -1)]
            out["context"] = torch.stack([self._frame(g, self.view, s) for s in ts])
        return out


# ---------------------------------------------------------------------- batching
def pad_collate(batch: list[dict[str, Any]]) -> dict[str, Any]:
    """Default collate, except that ``frames`` of different lengths are zero-padded at the end
    (``length`` keeps the true number of frames)."""
    from torch.utils.data import default_collate

    if batch and "frames" in batch[0]:
        n = max(b["frames"].shape[0] for b in batch)
        padded = []
        for b in batch:
            f = b["frames"]
            if f.shape[0] < n:
                f = torch.cat([f, f.new_zeros((n - f.shape[0], *f.shape[1:]))])
            padded.append({**b, "frames": f})
        batch = padded
    return default_collate(batch)


__all__ = ["OPEN_COUNT", "CaptionDataset", "DemoStepDataset", "VQADataset", "close_files", "pad_collate", "shard_file"]
