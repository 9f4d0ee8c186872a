"""On-disk format of PERIA demonstration datasets: HDF5 shards plus ManiSkill-style JSON sidecars.

One dataset is a folder; every (task, shard) pair is one ``<Task>-v0/shard_NNNNN.h5`` file with a
``shard_NNNNN.json`` sidecar of the same stem, laid out like ManiSkill3's trajectory files
(``env_info``, ``episodes[]``, groups ``traj_{episode_id}`` with ``actions``, ``terminated``,
``truncated``, ``success``, ``obs/...``) so ManiSkill's tools and loaders find what they expect,
with the PERIA keys (instruction, sub-instructions, privileged annotations, split) added.  The
sidecar is renamed into place last: it is the commit marker of a shard.  The full specification
is ``docs/datasets.md``; every reader in this package goes through :func:`open_shard` so that a
truncated, foreign or mismatched file fails with a clear :class:`DatasetError`.
"""

from __future__ import annotations

import hashlib
import json
import os
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "peria-demos"
FORMAT_VERSION = 2
#: Versions this reader accepts.  v1 (the first days of the format) stored ``instruction``,
#: ``slots`` and ``split`` as scalar datasets instead of attributes; it is still read.
READABLE_VERSIONS = (1, 2)
#: Percentage of layouts that go to the test split (the paper's 80/20 split).
TEST_PERCENT = 20
CONFIG_FILE = "collection.json"
INDEX_FILE = "dataset.json"
RUN_LOG = "runs.jsonl"
SHARD_PREFIX = "shard_"


class DatasetError(Exception):
    """A file is not a readable PERIA demonstration shard (truncated, foreign or mismatched)."""


# ====================================================================== split
def split_of(layout_seed: int, test_percent: int = TEST_PERCENT) -> str:
    """``"train"`` or ``"test"`` from a hash of the layout seed alone.

    Hashing (rather than taking the first 80 % of episodes) keeps the split fixed whatever the
    number of episodes collected, and the same layout can never land in both splits.
    """
    h = zlib.crc32(f"peria-split/{int(layout_seed)}".encode()) % 100
    return "test" if h < test_percent else "train"


# ====================================================================== records
@dataclass
class EpisodeData:
    """One oracle demonstration, as written to (and read back from) ``traj_{episode_id}``.

    ``frames`` maps an observation key (``top_rgb``, ``front_rgb``, optionally ``top_depth`` ...)
    to an array with ``steps + 1`` keyframes: before the first primitive and after each one.
    """

    env_id: str
    episode_id: int
    seed: int
    layout_seed: int
    instruction: str
    slots: dict[str, Any]
    actions: np.ndarray  # [T, 6] float32
    frames: dict[str, np.ndarray]  # key -> [T + 1, H, W, C]
    subinstructions: list[str]  # [T], info["annotations"]["next_subinstruction"] before each step
    annotations: list[dict[str, Any]]  # [T + 1]
    terminated: np.ndarray  # [T] bool
    truncated: np.ndarray  # [T] bool
    success: np.ndarray  # [T] bool
    progress: np.ndarray  # [T] float32
    rewards: np.ndarray  # [T] float32
    primitive: dict[str, np.ndarray] = field(default_factory=dict)  # grasped / ik_failed / sim_steps, [T]
    horizon: int = 0
    step_limit: int = 0
    split: str = "train"
    #: multimodal prompts (VIMA-BENCH): arrays keyed "<placeholder>/rgb_top", ".../rgb_front",
    #: ".../segm_top", ".../segm_front"; ``prompt_meta[placeholder]`` holds placeholder_type, obj_info
    prompt_assets: dict[str, np.ndarray] | None = None
    prompt_text: str | None = None  # the prompt template with {placeholder} tokens
    prompt_meta: dict[str, Any] | None = None

    @property
    def steps(self) -> int:
        return int(len(self.actions))

    @property
    def outcome(self) -> dict[str, Any]:
        return {
            "success": bool(self.success[-1]) if self.steps else False,
            "progress": float(self.progress[-1]) if self.steps else 0.0,
            "steps": self.steps,
            "horizon": int(self.horizon),
            "step_limit": int(self.step_limit),
        }


@dataclass
class FailedEpisode:
    """An oracle episode that did not succeed: counted in the sidecar, kept out of the data."""

    env_id: str
    episode_id: int
    seed: int
    reason: str
    steps: int
    progress: float
    horizon: int
    subinstructions: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {
            "episode_id": self.episode_id,
            "reset_kwargs": {"seed": self.seed, "options": {}},
            "reason": self.reason,
            "steps": self.steps,
            "progress": self.progress,
            "horizon": self.horizon,
            "subinstructions": self.subinstructions,
        }


def dumps(obj: Any) -> str:
    """Canonical JSON (sorted keys, no whitespace): equal content gives equal bytes."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False)


# ====================================================================== reading
@dataclass(frozen=True)
class Shard:
    """A committed shard: its files and parsed sidecar."""

    h5: Path
    json: Path
    env_id: str
    index: int
    meta: dict[str, Any]

    @property
    def episodes(self) -> list[dict[str, Any]]:
        return self.meta["episodes"]

    @property
    def failed(self) -> list[dict[str, Any]]:
        return self.meta["peria"]["failed_episodes"]


def read_sidecar(path: str | os.PathLike) -> dict[str, Any]:
    """Parse and check a shard sidecar; :class:`DatasetError` if it is not a PERIA one."""
    path = Path(path)
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetError(
            f"{path}: sidecar missing (the shard was never committed; rerun the collection to finish it)"
        ) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DatasetError(f"{path}: not valid JSON ({exc}); the sidecar is corrupt") from None
    if not isinstance(meta, dict) or "env_info" not in meta or "episodes" not in meta:
        raise DatasetError(f"{path}: not a ManiSkill trajectory sidecar (no 'env_info'/'episodes')")
    p = meta.get("peria")
    if not isinstance(p, dict) or p.get("format") != FORMAT:
        raise DatasetError(
            f"{path}: a trajectory sidecar without the PERIA keys ('peria.format' != {FORMAT!r}); not a PERIA dataset"
        )
    if p.get("format_version") not in READABLE_VERSIONS:
        raise DatasetError(f"{path}: format version {p.get('format_version')} (this reader knows {READABLE_VERSIONS})")
    if meta["env_info"].get("env_id") != p.get("env_id"):
        raise DatasetError(
            f"{path}: env_info.env_id {meta['env_info'].get('env_id')!r} != peria.env_id {p.get('env_id')!r}"
        )
    return meta


def open_shard(h5_path: str | os.PathLike, meta: dict[str, Any] | None = None):
    """Open a shard's HDF5 read-only after checking it is a PERIA file matching its sidecar.

    Raises :class:`DatasetError` for a truncated or non-HDF5 file, an HDF5 file without the PERIA
    keys (e.g. a plain ManiSkill trajectory), or a sidecar that belongs to another env or shard.
    """
    import h5py

    h5_path = Path(h5_path)
    if meta is None:
        meta = read_sidecar(h5_path.with_suffix(".json"))
    try:
        f = h5py.File(h5_path, "r")
    except FileNotFoundError:
        raise DatasetError(f"{h5_path}: HDF5 file missing (its sidecar exists)") from None
    except OSError as exc:
        raise DatasetError(f"{h5_path}: cannot be opened as HDF5 - truncated or corrupt? ({exc})") from None
    try:
        if f.attrs.get("format") != FORMAT:
            raise DatasetError(
                f"{h5_path}: an HDF5 file without the PERIA keys (attribute format={FORMAT!r} missing); "
                "not a PERIA demonstration shard"
            )
        env_id = f.attrs.get("env_id")
        if env_id != meta["peria"]["env_id"] or int(f.attrs.get("shard", -1)) != int(meta["peria"]["shard"]):
            raise DatasetError(
                f"{h5_path}: sidecar is for {meta['peria']['env_id']} shard {meta['peria']['shard']}, "
                f"the HDF5 file for {env_id} shard {f.attrs.get('shard')}"
            )
        for ep in meta["episodes"]:
            key = f"traj_{ep['episode_id']}"
            if key not in f:
                raise DatasetError(f"{h5_path}: {key} listed in the sidecar is missing from the HDF5 file")
            for sub in ("actions", "subinstructions", "annotations", "obs"):
                if sub not in f[key]:
                    raise DatasetError(f"{h5_path}: {key} has no {sub!r} (not a PERIA episode)")
            if "instruction" not in f[key].attrs and "instruction" not in f[key]:
                raise DatasetError(f"{h5_path}: {key} has no 'instruction' attribute (not a PERIA episode)")
    except DatasetError:
        f.close()
        raise
    except Exception as exc:  # a damaged file can fail anywhere in its metadata
        f.close()
        raise DatasetError(f"{h5_path}: unreadable HDF5 metadata - truncated or corrupt? ({exc})") from None
    return f


def verify_checksum(shard: Shard) -> None:
    """Compare the HDF5 file's bytes with the size and SHA-256 its sidecar recorded."""
    p = shard.meta["peria"]
    size = shard.h5.stat().st_size
    if size != p["h5_bytes"]:
        raise DatasetError(f"{shard.h5}: {size} bytes, the sidecar recorded {p['h5_bytes']} (truncated?)")
    if hashlib.sha256(shard.h5.read_bytes()).hexdigest() != p["h5_sha256"]:
        raise DatasetError(f"{shard.h5}: SHA-256 differs from the sidecar's (the file was modified or damaged)")


def shard_paths(root: str | os.PathLike, env_id: str, shard: int) -> tuple[Path, Path]:
    d = Path(root) / env_id.split("/")[-1]
    stem = f"{SHARD_PREFIX}{shard:05d}"
    return d / f"{stem}.h5", d / f"{stem}.json"


def list_shards(root: str | os.PathLike, verify: bool = False) -> list[Shard]:
    """Every committed shard under ``root`` (a sidecar is the commit marker), sorted by task and shard."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: no such dataset folder")
    out = []
    for js in sorted(root.glob(f"*/{SHARD_PREFIX}*.json")):
        meta = read_sidecar(js)
        h5 = js.with_suffix(".h5")
        if not h5.exists():
            raise DatasetError(f"{h5}: HDF5 file missing (its sidecar exists)")
        expect = shard_paths(root, meta["peria"]["env_id"], meta["peria"]["shard"])[1]
        if expect.resolve() != js.resolve():
            raise DatasetError(
                f"{js}: sidecar of {meta['peria']['env_id']} shard {meta['peria']['shard']} in the wrong place"
            )
        s = Shard(h5, js, meta["peria"]["env_id"], int(meta["peria"]["shard"]), meta)
        if verify:
            verify_checksum(s)
        out.append(s)
    return out


def scalar(g, name: str) -> str:
    """A string scalar of a ``traj_*`` group: an attribute (v2) or a scalar dataset (v1)."""
    if name in g.attrs:
        return str(g.attrs[name])
    v = g[name][()]
    return v.decode() if isinstance(v, bytes) else str(v)


def prompt_fields(prompt) -> dict[str, Any]:
    """``EpisodeData`` fields of an env's ``MultimodalPrompt`` (nothing for text-only prompts)."""
    if prompt is None or not prompt.assets:
        return {}
    arrays: dict[str, np.ndarray] = {}
    meta: dict[str, Any] = {}
    for name, asset in prompt.assets.items():
        for view in ("top", "front"):
            arrays[f"{name}/rgb_{view}"] = np.asarray(asset.rgb[view], np.uint8)
            arrays[f"{name}/segm_{view}"] = np.asarray(asset.segm[view], np.int16)
        meta[name] = {"placeholder_type": asset.placeholder_type, "obj_info": asset.obj_info}
    return {"prompt_assets": arrays, "prompt_text": prompt.template, "prompt_meta": meta}


def prompt_from_fields(ep: EpisodeData):
    """The ``MultimodalPrompt`` an episode was collected with (text-only when it had no assets)."""
    from peria_envs.prompts import MultimodalPrompt, PromptAsset

    if not ep.prompt_meta:
        return MultimodalPrompt(ep.prompt_text or ep.instruction, {})
    a = ep.prompt_assets or {}
    assets = {
        name: PromptAsset(
            m["placeholder_type"],
            {v: a[f"{name}/rgb_{v}"] for v in ("top", "front")},
            {v: a[f"{name}/segm_{v}"] for v in ("top", "front")},
            m["obj_info"],
        )
        for name, m in ep.prompt_meta.items()
    }
    return MultimodalPrompt(ep.prompt_text or ep.instruction, assets)


def read_episode(f, episode_id: int, frames: bool = True) -> EpisodeData:
    """Read ``traj_{episode_id}`` of an open shard back into an :class:`EpisodeData`."""
    g = f[f"traj_{episode_id}"]
    a = g.attrs
    prompt_assets = None
    prompt_text = None
    prompt_meta = None
    if "prompt" in g:
        pg = g["prompt"]
        prompt_text = str(pg.attrs["text"]) if "text" in pg.attrs else None
        prompt_meta = json.loads(pg.attrs["meta"]) if "meta" in pg.attrs else None
        prompt_assets = {}
        if "assets" in pg:
            pg["assets"].visititems(lambda k, v: prompt_assets.__setitem__(k, v[()]) if hasattr(v, "shape") else None)
    return EpisodeData(
        env_id=str(f.attrs["env_id"]),
        episode_id=int(episode_id),
        seed=int(a["seed"]),
        layout_seed=int(a["layout_seed"]),
        instruction=scalar(g, "instruction"),
        slots=json.loads(scalar(g, "slots")),
        actions=g["actions"][()],
        frames={k: v[()] for k, v in g["obs"].items()} if frames else {},
        subinstructions=[s.decode() for s in g["subinstructions"][()]],
        annotations=[json.loads(s) for s in g["annotations"][()]],
        terminated=g["terminated"][()],
        truncated=g["truncated"][()],
        success=g["success"][()],
        progress=g["progress"][()],
        rewards=g["rewards"][()],
        primitive={k: v[()] for k, v in g["primitive"].items()},
        horizon=int(a["horizon"]),
        step_limit=int(a["step_limit"]),
        split=scalar(g, "split"),
        prompt_assets=prompt_assets,
        prompt_text=prompt_text,
        prompt_meta=prompt_meta,
    )


def iter_episodes(root: str | os.PathLike, split: str | None = None, frames: bool = True) -> Iterator[EpisodeData]:
    """Every stored episode (optionally of one split), task by task, shard by shard."""
    for s in list_shards(root):
        with open_shard(s.h5, s.meta) as f:
            for ep in s.episodes:
                if split is None or ep["split"] == split:
                    yield read_episode(f, ep["episode_id"], frames=frames)


__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "DatasetError",
    "EpisodeData",
    "FailedEpisode",
    "Shard",
    "iter_episodes",
    "list_shards",
    "open_shard",
    "read_episode",
    "read_sidecar",
    "split_of",
    "verify_checksum",
]

if __name__ == "__main__":  # python -m peria_data.format DIR: the dataset card (peria_data.card)
    import sys

    from peria_data.card import dataset_card

    print(dataset_card(sys.argv[1] if len(sys.argv) > 1 else "."), end="")
