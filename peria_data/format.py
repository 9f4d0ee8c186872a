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


# ====================================================================== writing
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


# ====================================================================== comparison, card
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


__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "DatasetError",
    "EpisodeData",
    "FailedEpisode",
    "Shard",
    "content_digest",
    "dataset_card",
    "iter_episodes",
    "list_shards",
    "open_shard",
    "read_episode",
    "read_sidecar",
    "split_of",
    "verify_checksum",
    "write_shard_h5",
]

if __name__ == "__main__":  # python -m peria_data.format DIR: print the dataset card
    import sys

    print(dataset_card(sys.argv[1] if len(sys.argv) > 1 else "."), end="")
