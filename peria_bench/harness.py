"""The evaluation harness: runs agents on envs, the one place where the two meet.

Each episode's reset seed is derived from (run seed, env id, episode index), so results do not
depend on the order tasks or episodes run in.  Non-privileged agents never see
``info["annotations"]`` (the harness removes it before calling them).
"""

from __future__ import annotations

import json
import platform
import time
import traceback
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from peria_agents.base import Agent

PRIVILEGED_KEYS = ("annotations",)


def episode_seed(run_seed: int, env_id: str, index: int) -> int:
    """A reset seed that depends only on (run seed, env id, episode index)."""
    from peria_envs import splits

    return zlib.crc32(f"{run_seed}/{env_id}/{index}".encode()) % splits.TRAIN_SEED_LIMIT


@dataclass
class EpisodeResult:
    env_id: str
    index: int
    seed: int
    success: bool
    progress: float
    steps: int
    horizon: int
    instruction: str
    subinstructions: list[str] = field(default_factory=list)
    seconds: float = 0.0
    error: str | None = None


def visible_info(info: dict[str, Any], agent: Agent) -> dict[str, Any]:
    if agent.spec.privileged:
        return info
    return {k: v for k, v in info.items() if k not in PRIVILEGED_KEYS}


def run_episode(env: gym.Env, agent: Agent, env_id: str, index: int, seed: int, recorder=None) -> EpisodeResult:
    t0 = time.perf_counter()
    obs, info = env.reset(seed=seed)
    base = env.unwrapped
    result = EpisodeResult(env_id, index, seed, False, 0.0, 0, base.horizon, base.instruction)
    try:
        agent.reset(base.instruction, obs, visible_info(info, agent))
        if recorder is not None:
            recorder.frame(base, obs, None)
        done = False
        while not done:
            ann = info.get("annotations") or {}
            if ann.get("next_subinstruction"):
                result.subinstructions.append(ann["next_subinstruction"])
            action = agent.act(obs, visible_info(info, agent))
            obs, _, terminated, truncated, info = env.step(action)
            result.steps += 1
            if recorder is not None:
                recorder.frame(base, obs, result.subinstructions[-1] if result.subinstructions else None)
            done = terminated or truncated
    except Exception as exc:  # an episode that crashes is a failure with its reason, never a dead run
        result.error = f"{type(exc).__name__}: {exc}"
        result.error += "\n" + traceback.format_exc(limit=3)
    result.success = bool(info.get("success", False)) and result.error is None
    result.progress = float(info.get("progress", 0.0))
    result.seconds = time.perf_counter() - t0
    return result


def summarize(results: list[EpisodeResult]) -> dict[str, Any]:
    from collections import defaultdict

    by_env: dict[str, list[EpisodeResult]] = defaultdict(list)
    for r in results:
        by_env[r.env_id].append(r)
    out = {}
    for env_id, rs in by_env.items():
        out[env_id] = {
            "episodes": len(rs),
            "success_rate": float(np.mean([r.success for r in rs])),
            "mean_progress": float(np.mean([r.progress for r in rs])),
            "mean_steps": float(np.mean([r.steps for r in rs])),
            "mean_horizon": float(np.mean([r.horizon for r in rs])),
            "errors": sum(r.error is not None for r in rs),
            "seconds_per_episode": float(np.mean([r.seconds for r in rs])),
        }
    return out


def provenance(agent_name: str, seed: int) -> dict[str, Any]:
    import subprocess
    from importlib.metadata import version

    def _v(pkg: str) -> str:
        try:
            return version(pkg)
        except Exception:
            return "unknown"

    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        rev = ""
    return {
        "agent": agent_name,
        "seed": seed,
        "git_revision": rev or None,
        "packages": {p: _v(p) for p in ("peria-bench", "mani-skill", "sapien", "gymnasium", "torch", "numpy")},
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "processor": platform.processor()},
    }


class ImageRecorder:
    """Keeps the top-down keyframes and front views of one episode and writes labelled strips."""

    def __init__(self):
        self.tops: list[np.ndarray] = []
        self.fronts: list[np.ndarray] = []
        self.labels: list[str] = []

    def frame(self, base, obs, label: str | None) -> None:
        self.tops.append(np.asarray(obs["top_rgb"]))
        self.fronts.append(base.render_front())
        self.labels.append(label or "start")

    def save(self, out_dir: Path, stem: str) -> list[Path]:
        import cv2

        out_dir.mkdir(parents=True, exist_ok=True)
        paths = []
        for kind, frames, scale in (("top", self.tops, 3), ("front", self.fronts, 1)):
            tiles = []
            for i, f in enumerate(frames):
                tile = cv2.resize(f, (f.shape[1] * scale, f.shape[0] * scale), interpolation=cv2.INTER_NEAREST)
                tile = np.ascontiguousarray(tile)
                cv2.putText(tile, f"{i}", (6, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2, cv2.LINE_AA)
                tiles.append(tile)
            strip = np.concatenate(tiles, axis=1)
            path = out_dir / f"{stem}_{kind}.png"
            cv2.imwrite(str(path), cv2.cvtColor(strip, cv2.COLOR_RGB2BGR))
            paths.append(path)
        (out_dir / f"{stem}_steps.txt").write_text("\n".join(f"{i}: {t}" for i, t in enumerate(self.labels)) + "\n")
        return paths


def evaluate(
    agent: Agent,
    env_ids: list[str],
    episodes: int,
    seed: int,
    out: Path | None = None,
    save_images: bool = False,
    env_kwargs: dict[str, Any] | None = None,
    progress: bool = True,
) -> tuple[dict[str, Any], list[EpisodeResult]]:
    """Run ``episodes`` episodes of every env; write results.json and episodes.jsonl under ``out``."""
    from tqdm import tqdm

    import peria_envs  # noqa: F401  (registers the envs)

    results: list[EpisodeResult] = []
    log = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        log = open(out / "episodes.jsonl", "w")
    bar = tqdm(total=len(env_ids) * episodes, disable=not progress, desc=agent.name, unit="ep")
    try:
        for env_id in env_ids:
            env = gym.make(env_id, **(env_kwargs or {}))
            try:
                for i in range(episodes):
                    recorder = ImageRecorder() if (save_images and i == 0 and out is not None) else None
                    r = run_episode(env, agent, env_id, i, episode_seed(seed, env_id, i), recorder)
                    results.append(r)
                    if recorder is not None:
                        recorder.save(out / "images", env_id.split("/")[-1].rsplit("-v", 1)[0])
                    if log is not None:
                        log.write(json.dumps(asdict(r)) + "\n")
                        log.flush()
                    bar.set_postfix_str(f"{env_id.split('/')[-1]} {'ok' if r.success else 'fail'}")
                    bar.update(1)
            finally:
                env.close()
    finally:
        bar.close()
        if log is not None:
            log.close()
    summary = summarize(results)
    if out is not None:
        # one entry per env id (success_rate, episodes, ...) plus the run's provenance
        payload: dict[str, Any] = dict(summary)
        payload["provenance"] = provenance(agent.name, seed)
        (out / "results.json").write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n")
    return summary, results
