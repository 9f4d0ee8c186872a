"""BlobShuffleAgent: picks a random object it sees in the top-down image and drops it at a random spot.

It shows the parts of the interface a real agent uses: a declared ``spec`` (the harness builds the
env to match), the instruction at ``reset``, the image in ``obs``, the top camera's calibration for
pixel -> table coordinates, and an optional ``plan`` (here a trivial sub-instruction, which the
harness scores against the ground truth).  It is not meant to solve tasks.
"""

from __future__ import annotations

import zlib

import numpy as np

from peria_agents import Agent, AgentSpec, Plan


class BlobShuffleAgent(Agent):
    name = "blob-shuffle"
    spec = AgentSpec(views=("top",), image_size=(128, 96), depth=False)

    def __init__(self, seed: int = 0, checkpoint: str | None = None):
        self.seed = seed
        self.checkpoint = checkpoint  # a real agent would load weights here
        self.rng = np.random.default_rng(seed)

    def reset(self, instruction, obs, info) -> None:
        self.rng = np.random.default_rng([self.seed, zlib.crc32(instruction.encode())])

    def _target(self, obs) -> tuple[float, float]:
        from peria_agents import TopCamera

        img = np.asarray(obs["top_rgb"]).astype(np.int16)
        table = np.median(img.reshape(-1, 3), axis=0)  # the table covers most of the image
        vs, us = np.nonzero(np.abs(img - table).max(axis=-1) > 40)
        if len(us) == 0:
            return (-0.11, 0.0)
        i = int(self.rng.integers(len(us)))
        cam = TopCamera(img.shape[1], img.shape[0])
        return cam.pixel_to_table(us[i] + 0.5, vs[i] + 0.5, z=0.02)

    def plan(self, obs, info) -> Plan:
        return Plan(subinstruction="pick up the block and place it on a free spot of the table")

    def act(self, obs, info) -> np.ndarray:
        from peria_envs import workspace as W

        px, py = self._target(obs)
        qx, qy = self.rng.uniform(W.X_MIN + 0.03, W.X_MAX - 0.03), self.rng.uniform(W.Y_MIN + 0.03, W.Y_MAX - 0.03)
        return np.array([px, py, 0.0, qx, qy, 0.0], dtype=np.float32)
