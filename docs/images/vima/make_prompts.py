"""One picture per VIMA-BENCH task: its multimodal prompt as ``MultimodalPrompt.render()`` draws it.

Loops over every registered VIMA env (``registration.TASKS`` with ``DOMAIN == "vima"``) and writes
``docs/images/vima/prompt_<Task>.png`` from the prompt of ``reset(seed=SEED)`` at level L1::

    .venv/bin/python docs/images/vima/make_prompts.py            # every VIMA task
    .venv/bin/python docs/images/vima/make_prompts.py PutSameTextfromGoal PutSameShapefromGoal
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import gymnasium as gym

import peria_envs  # noqa: F401  (registers the envs)
from peria_envs import registration

OUT_DIR = Path(__file__).resolve().parent
SEED = 0
LEVEL = "L1"


def bare(env_id: str) -> str:
    return env_id.split("/", 1)[-1].rsplit("-v", 1)[0]


def render_prompt(env_id: str, seed: int = SEED) -> Path:
    """Write the prompt picture of ``env_id`` and return its path."""
    env = gym.make(env_id, level=LEVEL)
    try:
        _, info = env.reset(seed=seed)
        img = info["prompt"].render(view="top", height=96, width=900)
    finally:
        env.close()
    path = OUT_DIR / f"prompt_{bare(env_id)}.png"
    cv2.imwrite(str(path), img[..., ::-1])
    return path


def main(names: list[str]) -> None:
    ids = [i for i, c in registration.TASKS.items() if getattr(c, "DOMAIN", "") == "vima"]
    if names:
        ids = [i for i in ids if bare(i) in names]
    for env_id in ids:
        print("wrote", render_prompt(env_id).relative_to(OUT_DIR.parents[2]))


if __name__ == "__main__":
    main(sys.argv[1:])
