"""Demonstration steps for LISA: the actor's tensors and labels, the instruction, and (for the
analysis only, never for training) the step's sub-instruction and its sub-task type.

LISA is trained from (instruction, observation, action) only: the sub-instruction is kept beside
each step solely to measure afterwards which codes go with which sub-tasks (its interpretability
claim); :mod:`baselines.lisa.train` never puts it in the loss, it only writes the per-code
report (``skills.json``) from it.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

import torch

from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.actor.transforms import action_labels, height_from_depth, pool_rgb
from peria_data.format import DatasetError
from peria_envs.camera import TopCamera

_PLACE = re.compile(r"\band place it (on|in|into|at|to) the (.+)$")
_PICK = re.compile(r"^pick up the (?:(?:small|big) )?(\w+) (block|letter|object)")


def subtask_factors(sub: str) -> dict[str, str]:
    """The parts of a templated sub-instruction a skill could stand for: ``kind`` (where it goes:
    block / bowl / zone / area / corner / side / other), ``pick`` (the picked object's colour) and
    ``target`` (the place phrase, e.g. ``top left area``, ``red bowl``, ``block``)."""
    s = sub.strip().rstrip(".").lower()
    m = _PLACE.search(s)
    target = m.group(2) if m else ""
    kind = "other"
    for k in ("bowl", "zone", "corner", "area", "side"):
        if target.endswith(k):
            kind = k
            break
    else:
        if m and m.group(1) == "on":
            kind, target = "block", "block"
    p = _PICK.match(s)
    return {"kind": kind, "pick": p.group(1) if p else "?", "target": target or "?"}


def episode_prompts(roots: Sequence[str | os.PathLike], split: str) -> dict[tuple[str, int], tuple[str, torch.Tensor]]:
    """(env_id, episode_id) -> (the words the selector reads, the prompt's pictures uint8 [n, 3, H, W]) of
    every episode with a multimodal (VIMA) prompt: the template, its top-view pictures in reading order."""
    from peria_agents.components import corpora, prompt_images

    out = {}
    for ep in corpora.episodes([str(r) for r in roots], split):
        prompt = prompt_images.episode_prompt(ep)
        pics = prompt_images.images(prompt, None)
        if len(pics):
            out[(ep.env_id, int(ep.episode_id))] = (prompt.template, pics)
    return out


class LISASteps:
    """Every step of a dataset split, preloaded: ``rgb`` uint8 [N, 3, h, w] at the actor's size,
    ``height`` [N, 1, h, w] (zeros without depth), ``labels`` int64 [N, 6], ``prompts`` (a multimodal
    prompt's template), ``pictures`` (per episode with a multimodal prompt: its pictures),
    ``subinstructions`` (analysis only), ``env_ids``, ``episodes``, ``steps``."""

    def __init__(self, root: str | os.PathLike | Sequence[str | os.PathLike], cfg: CLIPortConfig, split: str = "train",
                 tasks: Sequence[str] | None = None, limit: int | None = None, every: int = 1, progress: bool = False):
        from peria_data.torch_datasets import DemoStepDataset

        roots = [root] if isinstance(root, (str, os.PathLike)) else list(root)
        views = ("top_rgb", "top_depth") if cfg.depth else ("top_rgb",)
        items = []
        for r in roots:
            try:
                ds = DemoStepDataset(r, split=split, tasks=tasks, views=views)
            except (DatasetError, KeyError) as exc:
                raise ValueError(f"{r}: not a dataset LISA can use ({exc})") from None
            items.extend((ds, j) for j in range(len(ds)))
        items = items[:: max(1, every)]
        try:
            self.pictures = episode_prompts(roots, split)
        except ValueError as exc:
            raise ValueError(f"{', '.join(map(str, roots))}: not a dataset LISA can use ({exc})") from None
        if limit is not None:
            items = items[:limit]
        n, (w, h) = len(items), cfg.image_size
        self.rgb = torch.zeros(n, 3, h, w, dtype=torch.uint8)
        self.height = torch.zeros(n, 1, h, w, dtype=torch.float32)
        self.labels = torch.zeros(n, 6, dtype=torch.int64)
        self.prompts: list[str] = []
        self.subinstructions: list[str] = []
        self.env_ids: list[str] = []
        self.episodes: list[int] = []
        self.steps: list[int] = []
        cam = TopCamera(*cfg.image_size)
        it = range(n)
        if progress:
            from tqdm import tqdm

            it = tqdm(it, desc=f"load {','.join(Path(r).name for r in roots)} [{split}]", unit="step")
        for i in it:
            ds, j = items[i]
            try:
                item = ds[j]
            except KeyError as exc:
                raise ValueError(f"{ds.root}: {exc.args[0]} (collected without depth? train with --no-depth)") from None
            obs = item["obs"]
            if tuple(obs["top_rgb"].shape[1:]) != (cfg.obs_size[1], cfg.obs_size[0]):
                raise ValueError(f"dataset images are {tuple(obs['top_rgb'].shape[1:])}, the config expects obs_size {cfg.obs_size}")
            self.rgb[i] = pool_rgb(obs["top_rgb"][None], cfg.pool)[0]
            if cfg.depth:
                depth_m = obs["top_depth"].to(torch.int32).float()[None] / 1000.0  # stored as uint16 mm
                self.height[i] = height_from_depth(depth_m, cam.camera_height, cfg.pool)[0]
            hmap = self.height[i, 0].numpy() if cfg.depth else None
            self.labels[i] = torch.from_numpy(action_labels(item["action"].tolist(), hmap, cam, cfg))
            key = (item["env_id"], int(item["episode_id"]))
            self.prompts.append(self.pictures[key][0] if key in self.pictures else item["prompt"])
            self.subinstructions.append(item["subinstruction"])
            self.env_ids.append(item["env_id"])
            self.episodes.append(int(item["episode_id"]))
            self.steps.append(int(item["step"]))

    def __len__(self) -> int:
        return self.rgb.shape[0]

    def most_pictures(self) -> int:
        """The most pictures one prompt of this split has (0: text prompts only)."""
        return max((len(p) for _, p in self.pictures.values()), default=0)
