"""LISA behind the harness's Agent interface (``peria-bench run --agent lisa``).

Closed loop, one skill per primitive: at every step the selector picks a code from the general
instruction and the current top keyframe, and the skill-conditioned actor executes one
pick-and-place.  ``plan()`` exposes the code (``extras["skill"]``) and the sub-task it stood for
most often on the training split (``extras["nearest"]``), with no sub-instruction: LISA plans in
latent skills (it is left out of the language-planning table, as in the paper).  Like the CLIPort
actors, it never stops an episode itself (oracle termination).  A multimodal (VIMA) prompt is read
as its template and its pictures (``info["prompt"]`` at reset).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import numpy as np

from peria_agents import checkpoints
from peria_agents.base import Agent, AgentSpec, Plan

if TYPE_CHECKING:
    import torch

DEFAULT_DOMAIN = "blocks_bowls"


class _Domain:
    """A loaded checkpoint: the model, its camera and its skills table."""

    def __init__(self, folder: str | os.PathLike):
        from baselines.lisa.model import LISA, load_skills
        from peria_envs.camera import TopCamera

        self.folder = str(folder)
        self.model = LISA.load(folder)
        self.cfg = self.model.actor_cfg
        self.cam = TopCamera(*self.cfg.image_size)
        self.skills = load_skills(folder).get("codes", {})
        self.text_cache: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}

    def text(self, instruction: str) -> tuple[torch.Tensor, torch.Tensor]:
        if instruction not in self.text_cache:
            self.text_cache[instruction] = self.model.text_features([instruction])
        return self.text_cache[instruction]


class LISAAgent(Agent):
    """LISA: skill selector + VQ codebook + skill-conditioned CLIPort actor.

    ``checkpoint``: a folder or name; default ``lisa/<domain>`` for the episode's domain.
    """

    name = "lisa"
    plans_in = "skills"
    default_checkpoint = "lisa/blocks_bowls"
    spec = AgentSpec(views=("top",), image_size=(128, 96), depth=True)

    def __init__(self, checkpoint: str | os.PathLike | None = None, threads: int = 1):
        import torch  # model code is imported when an agent is built, never when it is listed

        torch.set_num_threads(max(1, int(threads)))
        self.checkpoint_arg = checkpoint
        self._domains: dict[str, _Domain] = {}
        self.domain = DEFAULT_DOMAIN
        self.instruction = ""
        self.prompt: Any = None
        self._pictures: tuple[torch.Tensor, torch.Tensor] | None = None  # this episode's picture tokens, padding
        self.codes: list[int] = []  # the skill chosen at every step of this episode
        self._step = 0
        self._cached: tuple[int, Plan, np.ndarray] | None = None
        if checkpoint is not None:  # the spec follows the checkpoint (e.g. an RGB-only test model)
            d = self._load(str(checkpoints.resolve(checkpoint)))
            self.spec = AgentSpec(views=("top",), image_size=tuple(d.cfg.obs_size), depth=d.cfg.depth)

    def _load(self, folder: str) -> _Domain:
        key = folder if self.checkpoint_arg is None else "<given>"
        if key not in self._domains:
            self._domains[key] = _Domain(folder)
        return self._domains[key]

    @property
    def loaded(self) -> _Domain:
        if self.checkpoint_arg is not None:
            return self._load(str(checkpoints.resolve(self.checkpoint_arg)))
        return self._load(str(checkpoints.resolve(f"{self.name}/{self.domain}")))

    def reset(self, instruction: str, obs: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        self.domain = str(info.get("domain") or DEFAULT_DOMAIN)
        self.instruction = instruction
        self.prompt = info.get("prompt")
        self._pictures = None
        self.codes = []
        self._step = 0
        self._cached = None

    def _decide(self, obs: dict[str, np.ndarray]) -> tuple[Plan, np.ndarray]:
        import torch

        from peria_agents.components.actor.transforms import decode_action, height_from_depth, pool_rgb

        d = self.loaded
        cfg = d.cfg
        rgb = pool_rgb(torch.from_numpy(np.ascontiguousarray(obs["top_rgb"])).permute(2, 0, 1)[None], cfg.pool)
        height = None
        if cfg.depth:
            if "top_depth" not in obs:
                raise RuntimeError("this LISA actor needs top_depth (its spec asks the harness for depth)")
            dep = np.ascontiguousarray(obs["top_depth"], dtype=np.float32)
            height = height_from_depth(torch.from_numpy(dep).reshape(1, 1, *dep.shape[:2]), d.cam.camera_height, cfg.pool)
        feats = (*self._words_and_pictures(d), *d.model.image_features(rgb))
        if d.model.cfg.prompt_pictures:
            feats = (*feats, *self._pictures)
        pick, place, code = d.model.predict(rgb, height, feats)
        hmap = height[0, 0].numpy() if height is not None else None
        action = decode_action(pick, place, hmap, d.cam, cfg)
        entry = d.skills.get(str(code), {})
        plan = Plan(subinstruction=None, extras={"skill": code, "nearest": entry.get("nearest"), "source": "lisa"})
        return plan, action

    def _words_and_pictures(self, d: _Domain) -> tuple[torch.Tensor, torch.Tensor]:
        """The instruction's word tokens (a multimodal prompt's template) and, once per episode, the
        picture tokens the selector reads (``self._pictures``)."""

        from peria_agents.components import prompt_images

        names = prompt_images.occurrences(self.prompt.template) if self.prompt is not None else []
        words = self.prompt.template if names else self.instruction
        if self._pictures is None and d.model.cfg.prompt_pictures:
            tok, pad = d.model.picture_slots(prompt_images.images(self.prompt, None))
            self._pictures = (tok[None], pad[None])
        return d.text(words)

    def plan(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> Plan:
        if self._cached is None or self._cached[0] != self._step:
            plan, action = self._decide(obs)
            self._cached = (self._step, plan, action)
        return self._cached[1]

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        plan = self.plan(obs, info)
        action = self._cached[2]
        self.codes.append(int(plan.extras["skill"]))
        self._step += 1
        return action
