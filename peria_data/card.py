"""What a dataset folder holds, for people and for comparisons: a content digest independent of HDF5's byte
layout, and the Markdown dataset card (``python -m peria_data.card DIR``)."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from peria_data.format import CONFIG_FILE, FORMAT, FORMAT_VERSION, TEST_PERCENT, Shard, dumps, list_shards, open_shard


def content_digest(root: str | os.PathLike) -> dict[str, str]:
    """SHA-256 of every shard's datasets, attributes and sidecar, keyed by relative path.

    Compares datasets by content (names, dtypes, shapes, values, attributes), independent of how
    HDF5 laid the bytes out, so two collections can be compared even across library versions.
    """

    root = Path(root)
    out: dict[str, str] = {}
    for s in list_shards(root):
        h = hashlib.sha256()
        with open_shard(s.h5, s.meta) as f:
            h.update(_h5_content_hash(f).encode())
        meta = dict(s.meta)
        meta["peria"] = {k: v for k, v in meta["peria"].items() if k not in ("h5_bytes", "h5_sha256")}
        h.update(dumps(meta).encode())
        out[str(s.h5.relative_to(root))] = h.hexdigest()
    return out


def _h5_content_hash(f) -> str:
    import h5py

    h = hashlib.sha256()

    def visit(name: str, obj) -> None:
        h.update(name.encode())
        for k in sorted(obj.attrs):
            h.update(f"@{k}={obj.attrs[k]!r}".encode())
        if isinstance(obj, h5py.Dataset):
            v = obj[()]
            h.update(f"{obj.dtype}{obj.shape}".encode())
            if obj.dtype.kind in "OS":
                h.update(repr(v.tolist() if isinstance(v, np.ndarray) else v).encode())
            else:
                h.update(np.ascontiguousarray(v).tobytes())

    for k in sorted(f.attrs):
        h.update(f"@{k}={f.attrs[k]!r}".encode())
    f.visititems(visit)
    return h.hexdigest()


def dataset_card(root: str | os.PathLike) -> str:
    """A Markdown dataset card: configuration, counts per task and split, horizons, sizes on disk."""
    root = Path(root)
    shards = list_shards(root)
    cfg_path = root / CONFIG_FILE
    cfg = (
        json.loads(cfg_path.read_text()) if cfg_path.exists() else (shards[0].meta["peria"]["config"] if shards else {})
    )
    by_env: dict[str, list[Shard]] = {}
    for s in shards:
        by_env.setdefault(s.env_id, []).append(s)
    lines = [
        f"# Dataset card: `{root.name}`",
        "",
        f"- format: {FORMAT} v{FORMAT_VERSION} (HDF5 + JSON sidecars, see docs/datasets.md)",
        f"- collection seed: {cfg.get('seed')}, level: {cfg.get('env_kwargs', {}).get('level')}, "
        f"image size: {cfg.get('env_kwargs', {}).get('image_size')}, views: {cfg.get('env_kwargs', {}).get('views')}, "
        f"obs mode: {cfg.get('env_kwargs', {}).get('obs_mode')}",
        f"- split: {100 - TEST_PERCENT}/{TEST_PERCENT} train/test by a hash of the layout seed",
        "",
        "| task | demos | train | test | failed (excluded) | steps min/mean/max | keyframes | size on disk |",
        "|---|---:|---:|---:|---:|---|---:|---:|",
    ]
    tot = {"demos": 0, "train": 0, "test": 0, "failed": 0, "frames": 0, "bytes": 0}
    for env_id, ss in by_env.items():
        eps = [e for s in ss for e in s.episodes]
        steps = [e["elapsed_steps"] for e in eps]
        n_train = sum(e["split"] == "train" for e in eps)
        n_failed = sum(len(s.failed) for s in ss)
        size = sum(s.h5.stat().st_size + s.json.stat().st_size for s in ss)
        frames = sum(e["elapsed_steps"] + 1 for e in eps)
        rng = f"{min(steps)}/{np.mean(steps):.1f}/{max(steps)}" if steps else "-"
        lines.append(
            f"| `{env_id}` | {len(eps)} | {n_train} | {len(eps) - n_train} | {n_failed} | {rng} | {frames} | {_mb(size)} |"
        )
        for k, v in (
            ("demos", len(eps)),
            ("train", n_train),
            ("test", len(eps) - n_train),
            ("failed", n_failed),
            ("frames", frames),
            ("bytes", size),
        ):
            tot[k] += v
    lines.append(
        f"| **all** | {tot['demos']} | {tot['train']} | {tot['test']} | {tot['failed']} | | {tot['frames']} | {_mb(tot['bytes'])} |"
    )
    return "\n".join(lines) + "\n"


def _mb(n: int) -> str:
    return f"{n / 1e6:.2f} MB" if n >= 1e5 else f"{n / 1e3:.1f} kB"


if __name__ == "__main__":  # python -m peria_data.card DIR: print the dataset card
    import sys

    print(dataset_card(sys.argv[1] if len(sys.argv) > 1 else "."), end="")
