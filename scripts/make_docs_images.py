"""Render the pictures in docs/: the workspace areas, and one gallery image per task.

    .venv/bin/python scripts/make_docs_images.py --tasks blocks_bowls --out docs/images

Each gallery image is the first top-down keyframe (3x upscaled, arm hidden) beside the front view
(arm drawn), with the episode's instruction written under it; a second row shows the final
keyframe after the oracle solved the episode.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

import peria_envs  # noqa: F401
from peria_envs import registration, workspace

AREA_COLORS = {"area": (60, 60, 200), "side": (40, 150, 40), "corner": (200, 60, 60)}


def _label(img: np.ndarray, text: str, height: int = 26) -> np.ndarray:
    bar = np.full((height, img.shape[1], 3), 255, np.uint8)
    cv2.putText(bar, text, (6, height - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([img, bar], axis=0)


def _fit(img: np.ndarray, height: int) -> np.ndarray:
    w = int(round(img.shape[1] * height / img.shape[0]))
    return cv2.resize(img, (w, height), interpolation=cv2.INTER_NEAREST if img.shape[0] < height else cv2.INTER_AREA)


def areas_picture(out: Path) -> None:
    env = gym.make("PERIA/MoveBlocktoArea-v0", image_size=(512, 384))
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    panels = []
    for kind, names in (("area", workspace.QUADRANTS), ("side", workspace.SIDES), ("corner", workspace.CORNERS)):
        img = np.ascontiguousarray(obs["top_rgb"].copy())
        for name in names:
            a = workspace.AREAS[name]
            u0, v0 = u.table_to_pixel(a.x_max, a.y_max)
            u1, v1 = u.table_to_pixel(a.x_min, a.y_min)
            p0, p1 = (int(u0), int(v0)), (int(u1), int(v1))
            cv2.rectangle(img, p0, p1, AREA_COLORS[kind], 2)
            cx, cy = (p0[0] + p1[0]) // 2, (p0[1] + p1[1]) // 2
            cv2.putText(img, name, (cx - 48, cy), cv2.FONT_HERSHEY_SIMPLEX, 0.45, AREA_COLORS[kind], 1, cv2.LINE_AA)
        panels.append(_label(img, f"{kind}s (top = far from the robot, left = robot's left)"))
    env.close()
    cv2.imwrite(str(out / "workspace_areas.png"), cv2.cvtColor(np.concatenate(panels, axis=1), cv2.COLOR_RGB2BGR))


def gallery(env_id: str, out: Path, seed: int) -> Path:
    env = gym.make(env_id)
    obs, info = env.reset(seed=seed)
    u = env.unwrapped
    first_top, first_front = obs["top_rgb"], u.render_front()
    while (step := u.plan_next()) is not None:
        obs, _, terminated, truncated, info = env.step(step.action)
        if terminated or truncated:
            break
    last_top, last_front = obs["top_rgb"], u.render_front()
    h = 288
    rows = []
    for tag, top, front in (("start", first_top, first_front), ("oracle done" if info["success"] else "oracle FAILED", last_top, last_front)):
        row = np.concatenate([_fit(top, h), _fit(front, h)], axis=1)
        rows.append(_label(row, f"{tag}: {u.instruction}" if tag == "start" else f"{tag} after {u.elapsed_steps} steps"))
    env.close()
    name = env_id.split("/")[-1].rsplit("-v", 1)[0]
    path = out / f"{name}.png"
    cv2.imwrite(str(path), cv2.cvtColor(np.concatenate(rows, axis=0), cv2.COLOR_RGB2BGR))
    return path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--tasks", default="blocks_bowls", help="a suite (domain) name or a task glob")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="docs/images")
    args = p.parse_args()
    out = Path(args.out)
    (out / "gallery").mkdir(parents=True, exist_ok=True)
    areas_picture(out)
    ids = [i for i, c in registration.TASKS.items() if c.DOMAIN == args.tasks] or registration.env_ids(args.tasks)
    for env_id in ids:
        print(gallery(env_id, out / "gallery", args.seed))


if __name__ == "__main__":
    main()
