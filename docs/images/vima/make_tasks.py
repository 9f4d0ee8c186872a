"""Gallery of the VIMA-BENCH tasks: each task's rendered prompt above its first top-down keyframe.

    .venv/bin/python docs/images/vima/make_tasks.py   # writes docs/images/vima/tasks.png
"""

from __future__ import annotations

from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

import peria_envs  # noqa: F401  (registers the envs)
from peria_envs import registration

OUT = Path(__file__).with_name("tasks.png")
WIDTH = 1000


def panel(env_id: str, seed: int = 0) -> np.ndarray:
    env = gym.make(env_id, image_size=(256, 192))
    try:
        obs, info = env.reset(seed=seed)
        prompt = info["prompt"].render(view="top", height=96, width=WIDTH - 270)
        top = obs["top_rgb"]
        h = max(prompt.shape[0], top.shape[0]) + 28
        out = np.full((h, WIDTH, 3), 255, np.uint8)
        out[28 : 28 + top.shape[0], : top.shape[1]] = top
        out[28 : 28 + prompt.shape[0], 270 : 270 + prompt.shape[1]] = prompt
        cv2.putText(out, env_id, (4, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
        return out
    finally:
        env.close()


def main() -> None:
    ids = [i for i, c in registration.TASKS.items() if c.DOMAIN == "vima"]
    panels = [panel(i) for i in ids]
    sheet = np.concatenate([np.pad(p, ((0, 8), (0, 0), (0, 0)), constant_values=255) for p in panels], axis=0)
    cv2.imwrite(str(OUT), sheet[..., ::-1])
    print(f"wrote {OUT} ({len(ids)} tasks)")


if __name__ == "__main__":
    main()
