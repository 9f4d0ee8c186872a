"""The longest VIMA episodes the oracle solves: 8 objects packed into one base, a 9-slab stack.

    .venv/bin/python docs/images/vima/make_long_horizon.py   # writes docs/images/vima/long_horizon.png

Each row: the start (top view), then the end after the oracle's 8 steps (top and front views),
with the instruction and the outcome written above.  Level L1, the seeds named in EPISODES.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

import peria_envs  # noqa: F401  (registers the envs)

OUT = Path(__file__).with_name("long_horizon.png")
#: (task, L1 reset seed): episodes of horizon 8 (tests/test_vima_same.py, test_vima_rearrange_follow.py)
EPISODES = (("PutSameTextfromGoal", 3), ("PutSameShapefromGoal", 26), ("StackObjFollow", 16))


def row(task: str, seed: int) -> np.ndarray:
    env = gym.make(f"PERIA/{task}-v0", level="L1", image_size=(256, 192), views=("top", "front"))
    try:
        obs, info = env.reset(seed=seed)
        u = env.unwrapped
        start = obs["top_rgb"]
        steps = 0
        while (step := u.plan_next()) is not None and steps < u.step_limit:
            obs, _, _, _, info = env.step(step.action)
            steps += 1
        tiles = [start, obs["top_rgb"], obs["front_rgb"]]
        body = np.concatenate([np.pad(t, ((0, 0), (0, 6), (0, 0)), constant_values=255) for t in tiles], axis=1)
        out = np.full((body.shape[0] + 44, body.shape[1], 3), 255, np.uint8)
        out[44:] = body
        head = f"{task} (L1 seed {seed}): horizon {u.horizon}, {steps} oracle steps, success={bool(info['success'])}"
        cv2.putText(out, head, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(out, u.instruction[:110], (4, 36), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (60, 60, 60), 1, cv2.LINE_AA)
        return out
    finally:
        env.close()


def main() -> None:
    rows = [row(t, s) for t, s in EPISODES]
    sheet = np.concatenate([np.pad(r, ((0, 10), (0, 0), (0, 0)), constant_values=255) for r in rows], axis=0)
    cv2.imwrite(str(OUT), sheet[..., ::-1])
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
