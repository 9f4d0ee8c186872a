"""Derived sets built from a dataset's stored annotations: PERIA's three captioning tasks and VQA.

The captions and questions are pure functions of the privileged annotations
(``peria_envs.captions``, ``peria_envs.vqa``), so they are regenerated from the HDF5 files without
a simulator, and change whenever those generators improve, without recollecting.  Each item names
the keyframes it is about (shard file, ``traj_{episode_id}``, frame index), which the PyTorch
datasets load; each inherits its episode's split, so train and test never share a layout.

* scene captions: one per keyframe, ``describe_scene(ann)`` (perception pre-training, scene);
* action captions: one per primitive, ``describe_action(before, after)`` plus the oracle's
  ground-truth sub-instruction;
* demonstration captions: one per episode, ``describe_demonstration(anns, success)``;
* VQA: the Table 6 questions for every keyframe, with the earlier keyframes of the episode as
  history (``vqa.generate``), or ``k`` of them sampled per keyframe (``vqa.sample``); the random
  choices are seeded by (seed, env id, reset seed, frame) so the set is fixed.

``python -m peria_data.derived DIR`` writes them as JSON Lines under ``DIR/derived/``.
"""

from __future__ import annotations

import argparse
import json
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from peria_data import format as fmt

KINDS = ("scene", "action", "demonstration", "vqa")


def _episodes(root: str | Path, split: str | None) -> Iterator[tuple[str, fmt.EpisodeData]]:
    """(shard path relative to root, episode without frames) for every stored episode."""
    root = Path(root)
    for s in fmt.list_shards(root):
        with fmt.open_shard(s.h5, s.meta) as f:
            for e in s.episodes:
                if split is None or e["split"] == split:
                    yield str(s.h5.relative_to(root)), fmt.read_episode(f, e["episode_id"], frames=False)


def _base(h5: str, ep: fmt.EpisodeData) -> dict[str, Any]:
    return {
        "h5": h5,
        "traj": f"traj_{ep.episode_id}",
        "env_id": ep.env_id,
        "episode_id": ep.episode_id,
        "seed": ep.seed,
        "split": ep.split,
    }


def scene_captions(root: str | Path, split: str | None = None) -> list[dict[str, Any]]:
    """One ``describe_scene`` caption per keyframe."""
    from peria_envs import captions

    out = []
    for h5, ep in _episodes(root, split):
        for t, ann in enumerate(ep.annotations):
            out.append({**_base(h5, ep), "frame": t, "text": captions.describe_scene(ann)})
    return out


def action_captions(root: str | Path, split: str | None = None) -> list[dict[str, Any]]:
    """One ``describe_action`` caption per primitive, with the oracle's sub-instruction."""
    from peria_envs import captions

    out = []
    for h5, ep in _episodes(root, split):
        for t in range(ep.steps):
            text = captions.describe_action(ep.annotations[t], ep.annotations[t + 1])
            out.append(
                {
                    **_base(h5, ep),
                    "frame": t,
                    "frame_after": t + 1,
                    "text": text,
                    "subinstruction": ep.subinstructions[t],
                }
            )
    return out


def demonstration_captions(root: str | Path, split: str | None = None) -> list[dict[str, Any]]:
    """One ``describe_demonstration`` caption per episode (all its keyframes)."""
    from peria_envs import captions

    out = []
    for h5, ep in _episodes(root, split):
        text = captions.describe_demonstration(ep.annotations, success=bool(ep.outcome["success"]))
        out.append({**_base(h5, ep), "frames": ep.steps + 1, "text": text, "instruction": ep.instruction})
    return out


def vqa_rng(seed: int, env_id: str, reset_seed: int, frame: int) -> np.random.Generator:
    """The generator of one keyframe's VQA choices: fixed by what the keyframe is, not by order."""
    return np.random.default_rng(zlib.crc32(f"vqa/{seed}/{env_id}/{reset_seed}/{frame}".encode()))


def vqa_pairs(
    root: str | Path, split: str | None = None, per_frame: int | None = None, seed: int = 0
) -> list[dict[str, Any]]:
    """Table 6 question/answer pairs for every keyframe (all of them, or ``per_frame`` sampled)."""
    from peria_envs import vqa

    out = []
    for h5, ep in _episodes(root, split):
        for t, ann in enumerate(ep.annotations):
            rng = vqa_rng(seed, ep.env_id, ep.seed, t)
            history = ep.annotations[:t]
            items = vqa.generate(ann, history, rng) if per_frame is None else vqa.sample(ann, per_frame, rng, history)
            for q in items:
                out.append({**_base(h5, ep), "frame": t, **q})
    return out


def build(kind: str, root: str | Path, split: str | None = None, **kw: Any) -> list[dict[str, Any]]:
    """Items of one derived set by name (``scene``, ``action``, ``demonstration``, ``vqa``)."""
    fns = {
        "scene": scene_captions,
        "action": action_captions,
        "demonstration": demonstration_captions,
        "vqa": vqa_pairs,
    }
    if kind not in fns:
        raise ValueError(f"unknown derived set {kind!r}; choose from {', '.join(KINDS)}")
    return fns[kind](root, split, **kw)


def write_all(root: str | Path, out: str | Path | None = None, per_frame: int | None = None) -> dict[str, Path]:
    """Write every derived set, per split, as ``<kind>.<split>.jsonl`` (default ``root/derived``)."""
    out = Path(out) if out is not None else Path(root) / "derived"
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for kind in KINDS:
        for split in ("train", "test"):
            items = build(kind, root, split, **({"per_frame": per_frame} if kind == "vqa" else {}))
            p = out / f"{kind}.{split}.jsonl"
            p.write_text("".join(json.dumps(i, sort_keys=True) + "\n" for i in items))
            paths[f"{kind}.{split}"] = p
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m peria_data.derived", description="write captions and VQA of a dataset as JSON Lines"
    )
    ap.add_argument("root")
    ap.add_argument("--out", default=None)
    ap.add_argument("--per-frame", type=int, default=None, help="VQA questions sampled per keyframe (default: all)")
    a = ap.parse_args(argv)
    for name, p in write_all(a.root, a.out, a.per_frame).items():
        n = sum(1 for _ in open(p))
        print(f"{name:22s} {n:7d} items  {p}")
    return 0


__all__ = [
    "KINDS",
    "action_captions",
    "build",
    "demonstration_captions",
    "scene_captions",
    "vqa_pairs",
    "vqa_rng",
    "write_all",
]

if __name__ == "__main__":
    raise SystemExit(main())
