"""The actor as a policy: an observation and a condition (text and/or subgoal image) -> an env action."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import torch

from peria_agents.base import AgentSpec
from peria_agents.components.actor.model import CLIPort
from peria_agents.components.actor.transforms import decode_action, height_from_depth, pool_rgb
from peria_envs.camera import TopCamera


class ActorPolicy:
    """Pick = argmax of the attention map, place = argmax of the transport volume at that pick.

    ``checkpoint`` is a checkpoint folder (see :mod:`peria_agents.checkpoints` for names).
    """

    def __init__(self, checkpoint: str | os.PathLike, clip_weights: str | None = None):
        self.model = CLIPort.load(checkpoint, clip_weights=clip_weights)
        self.cfg = self.model.cfg
        self.cam = TopCamera(*self.cfg.image_size)
        self.last: dict[str, Any] = {}

    @property
    def spec(self) -> AgentSpec:
        """What the actor needs from the env: the top view at its observation size, depth if it uses it."""
        return AgentSpec(views=("top",), image_size=tuple(self.cfg.obs_size), depth=self.cfg.depth)

    def _image(self, rgb: np.ndarray) -> torch.Tensor:
        return pool_rgb(torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None], self.cfg.pool)

    def act(self, obs: dict[str, np.ndarray], text: str | None, goal: np.ndarray | None) -> np.ndarray:
        """The pick-place action for ``obs`` under the condition (``text`` and/or the subgoal ``goal``)."""
        rgb = self._image(obs["top_rgb"])
        height = None
        if self.cfg.depth:
            if "top_depth" not in obs:
                raise RuntimeError("this actor needs top_depth (its spec asks the harness for depth)")
            d = np.ascontiguousarray(obs["top_depth"], dtype=np.float32)
            height = height_from_depth(torch.from_numpy(d).reshape(1, 1, *d.shape[:2]), self.cam.camera_height, self.cfg.pool)
        g = self._image(goal) if goal is not None else None
        pick, place = self.model.predict(rgb, height, text, g)
        hmap = height[0, 0].numpy() if height is not None else None
        self.last = {"pick": pick.tolist(), "place": place.tolist(), "text": text}
        return decode_action(pick, place, hmap, self.cam, self.cfg)
