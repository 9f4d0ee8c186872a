"""Writing a shard of the :mod:`peria_data.format` format: the HDF5 file, its JSON sidecar, atomic commits."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

import numpy as np

from peria_data.format import FORMAT, FORMAT_VERSION, EpisodeData, FailedEpisode, dumps


def write_shard_h5(
    path: str | os.PathLike, meta: dict[str, Any], episodes: list[EpisodeData], compression: str = "gzip"
) -> None:
    """Write one shard's HDF5 file (a fresh file at ``path``; callers rename it into place)."""
    import h5py

    str_t = h5py.string_dtype()
    comp: dict[str, Any] = {"compression": compression}
    if compression == "gzip":
        comp["compression_opts"] = 4
    with h5py.File(path, "w", track_order=True) as f:
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["env_id"] = meta["env_id"]
        f.attrs["shard"] = int(meta["shard"])
        f.attrs["config"] = dumps(meta["config"])
        for ep in episodes:
            g = f.create_group(f"traj_{ep.episode_id}", track_order=True)
            T = ep.steps
            g.create_dataset("actions", data=np.asarray(ep.actions, np.float32).reshape(T, 6))
            for key in ("terminated", "truncated", "success"):
                g.create_dataset(key, data=np.asarray(getattr(ep, key), bool).reshape(T))
            g.create_dataset("rewards", data=np.asarray(ep.rewards, np.float32).reshape(T))
            g.create_dataset("progress", data=np.asarray(ep.progress, np.float32).reshape(T))
            obs = g.create_group("obs", track_order=True)
            for key, arr in ep.frames.items():
                arr = np.ascontiguousarray(arr)
                chunks = (1, *arr.shape[1:]) if arr.shape[0] else None
                obs.create_dataset(key, data=arr, chunks=chunks, **(comp if chunks else {}))
            prim = g.create_group("primitive", track_order=True)
            for key, arr in ep.primitive.items():
                prim.create_dataset(key, data=np.asarray(arr))
            g.create_dataset(
                "subinstructions", data=np.array(ep.subinstructions, dtype=object), dtype=str_t, shape=(T,)
            )
            g.create_dataset(
                "annotations",
                data=np.array([dumps(a) for a in ep.annotations], dtype=object),
                dtype=str_t,
                shape=(T + 1,),
            )
            if ep.prompt_assets or ep.prompt_text:
                pg = g.create_group("prompt", track_order=True)
                if ep.prompt_text:
                    pg.attrs["text"] = ep.prompt_text
                if ep.prompt_meta:
                    pg.attrs["meta"] = dumps(ep.prompt_meta)
                assets = pg.create_group("assets", track_order=True)
                for name, arr in (ep.prompt_assets or {}).items():
                    assets.create_dataset(name, data=np.asarray(arr), **comp)
            # scalars are attributes, not scalar datasets: ManiSkill's loaders slice every dataset
            g.attrs["instruction"] = ep.instruction
            g.attrs["slots"] = dumps(ep.slots)
            g.attrs["split"] = ep.split
            for key, value in {"seed": ep.seed, "layout_seed": ep.layout_seed, **ep.outcome}.items():
                g.attrs[key] = value


def sidecar(
    meta: dict[str, Any], episodes: list[EpisodeData], failed: list[FailedEpisode], h5_bytes: bytes
) -> dict[str, Any]:
    """The ManiSkill-style JSON sidecar of a shard (``env_info``, ``episodes[]``) plus ``peria``."""
    cfg = meta["config"]
    return {
        "env_info": {"env_id": meta["env_id"], "max_episode_steps": None, "env_kwargs": cfg["env_kwargs"]},
        "source_type": "oracle",
        "source_desc": "PERIA-Bench oracle (env.unwrapped.plan_next) rolled out by peria_data.collect",
        "episodes": [
            {
                "episode_id": ep.episode_id,
                "reset_kwargs": {"seed": ep.seed, "options": {}},
                "control_mode": meta.get("control_mode") or cfg["env_kwargs"].get("control_mode", "pick_place"),
                "elapsed_steps": ep.steps,
                "info": ep.outcome,
                "layout_seed": ep.layout_seed,
                "split": ep.split,
                "instruction": ep.instruction,
            }
            for ep in episodes
        ],
        "peria": {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "env_id": meta["env_id"],
            "shard": int(meta["shard"]),
            "episode_ids": list(meta["episode_ids"]),
            "config": cfg,
            "kept": len(episodes),
            "failed": len(failed),
            "failed_episodes": [f.to_json() for f in failed],
            "h5_bytes": len(h5_bytes),
            "h5_sha256": hashlib.sha256(h5_bytes).hexdigest(),
        },
    }


def commit_bytes(path: Path, data: bytes) -> None:
    """Atomically put ``data`` at ``path`` (temp file in the same folder, fsync, rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
