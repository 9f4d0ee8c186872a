"""From demonstration steps to CLIPort tensors and labels (the transforms are the actor's own).

Labels follow Transporter/CLIPort: the pick pixel and the place pixel come from the oracle's
action through the top camera's calibration (``table_to_pixel`` on the observed surface height),
the pick yaw bin from the pick yaw, and the place rotation bin from the *relative* yaw
(place yaw - pick yaw), both modulo a half turn (the Panda's parallel fingers are symmetric).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.actor.object_heads import MAX_OBJECTS, object_classes, object_targets
from peria_agents.components.actor.transforms import action_labels, height_from_depth, pool_rgb
from peria_envs.camera import TopCamera


# ---------------------------------------------------------------------- dataset
class CLIPortSteps(torch.utils.data.Dataset):
    """Every step of a PERIA dataset folder as CLIPort tensors, preloaded into memory.

    Item: ``rgb`` uint8 [3, h, w], ``height`` float32 [1, h, w] (metres; zeros without depth),
    ``goal`` uint8 [3, h, w] (the next keyframe), ``text`` (the variant's text field), ``labels``
    int64 [6] (see :func:`action_labels`), at ``cfg.image_size``, and with ``cfg.object_fields``
    ``objects`` int16 [1, h, w] and ``object_table`` int16 [M, F], the object heads' targets of the
    step's annotations (``object_heads.object_targets``; the classes come from the training split
    when ``cfg.object_classes`` is empty, and are written into ``cfg``).  Everything is computed once:
    the whole Blocks&Bowls set at 64x48 fits in ~100 MB.
    """

    def __init__(self, root: str | os.PathLike | Sequence[str | os.PathLike], cfg: CLIPortConfig,
                 split: str | None = "train", tasks: Sequence[str] | None = None, limit: int | None = None,
                 progress: bool = False):
        from peria_data.torch_datasets import DemoStepDataset

        self.cfg = cfg
        roots = [root] if isinstance(root, (str, os.PathLike)) else list(root)
        views = ("top_rgb", "top_depth") if cfg.depth else ("top_rgb",)
        sources = []
        for r in roots:
            ds = DemoStepDataset(r, split=split, tasks=tasks, views=views)
            if cfg.depth and ds.shards:
                obs_mode = ds.shards[0].meta.get("env_info", {}).get("env_kwargs", {}).get("obs_mode", "rgb")
                if "depth" not in obs_mode and obs_mode != "rgbd":
                    raise ValueError(f"{r}: collected with obs_mode={obs_mode!r}, no depth; collect with "
                                     "--obs-mode rgb+depth+segmentation or train with --no-depth")
            sources.extend((ds, j) for j in range(len(ds)))
        self.steps = _Concat([s for s, _ in sources], sources)
        cam = TopCamera(*cfg.image_size)
        n = len(sources) if limit is None else min(limit, len(sources))
        w, h = cfg.image_size
        self.rgb = torch.zeros(n, 3, h, w, dtype=torch.uint8)
        self.goal = torch.zeros(n, 3, h, w, dtype=torch.uint8)
        self.height = torch.zeros(n, 1, h, w, dtype=torch.float32)
        self.labels = torch.zeros(n, 6, dtype=torch.int64)
        annotations = _annotations(roots, split) if cfg.object_fields else {}
        if cfg.object_fields and not cfg.object_classes:
            cfg.object_classes = object_classes((a for anns in annotations.values() for a in anns), cfg.object_fields)
            empty = [f for f, c in cfg.object_classes.items() if not c]
            if empty:
                raise ValueError(f"--data {','.join(map(str, roots))}: no object has the field(s) {', '.join(empty)}")
        m = n if cfg.object_fields else 0
        self.objects = torch.zeros(m, 1, h, w, dtype=torch.int16)
        self.object_table = torch.zeros(m, MAX_OBJECTS, len(cfg.object_fields), dtype=torch.int16)
        self.prompts: list[str] = []
        self.subinstructions: list[str] = []
        self.env_ids: list[str] = []
        it = range(n)
        if progress:
            from tqdm import tqdm

            it = tqdm(it, desc=f"load {','.join(Path(r).name for r in roots)} [{split}]", unit="step")
        for i in it:
            item = self.steps[i]
            obs, nxt = item["obs"], item["next_keyframe"]
            if tuple(obs["top_rgb"].shape[1:]) != (cfg.obs_size[1], cfg.obs_size[0]):
                raise ValueError(f"dataset images are {tuple(obs['top_rgb'].shape[1:])}, the config expects obs_size {cfg.obs_size}")
            self.rgb[i] = pool_rgb(obs["top_rgb"][None], cfg.pool)[0]
            self.goal[i] = pool_rgb(nxt["top_rgb"][None], cfg.pool)[0]
            if cfg.depth:
                depth_m = obs["top_depth"].to(torch.int32).float()[None] / 1000.0  # stored as uint16 mm
                self.height[i] = height_from_depth(depth_m, cam.camera_height, cfg.pool)[0]
            hmap = self.height[i, 0].numpy() if cfg.depth else None
            self.labels[i] = torch.from_numpy(action_labels(item["action"].tolist(), hmap, cam, cfg))
            if cfg.object_fields:
                ann = annotations[(str(sources[i][0].root), item["env_id"], int(item["episode_id"]))][int(item["step"])]
                self.objects[i], self.object_table[i] = object_targets(ann, cfg.object_classes, cfg.image_size, cfg.obs_size)
            self.prompts.append(item["prompt"])
            self.subinstructions.append(item["subinstruction"])
            self.env_ids.append(item["env_id"])

    def __len__(self) -> int:
        return self.rgb.shape[0]

    def texts(self) -> list[str]:
        """The text condition of every item (empty strings for the goal-image variant)."""
        field = self.cfg.text_field
        if field is None:
            return [""] * len(self)
        return list(self.prompts if field == "prompt" else self.subinstructions)

    def all_texts(self) -> list[str]:
        return self.prompts + self.subinstructions

    def __getitem__(self, i: int) -> dict[str, Any]:
        out = {"rgb": self.rgb[i], "height": self.height[i], "goal": self.goal[i], "labels": self.labels[i],
               "text": self.texts()[i] if self.cfg.text_field else ""}
        if self.cfg.object_fields:
            out["objects"], out["object_table"] = self.objects[i], self.object_table[i]
        return out


def _annotations(roots: Sequence[str | os.PathLike], split: str | None) -> dict[tuple[str, str, int], list[dict[str, Any]]]:
    """(root, env_id, episode_id) -> the episode's per-keyframe annotations (privileged; object heads only)."""
    from peria_data import format as fmt

    out = {}
    for r in roots:
        for ep in fmt.iter_episodes(r, split, frames=False):
            out[(str(Path(r)), ep.env_id, int(ep.episode_id))] = ep.annotations
    return out


class _Concat:
    """Items of several DemoStepDatasets in order (several dataset folders train one model)."""

    def __init__(self, datasets: list[Any], sources: list[tuple[Any, int]]):
        self.sources = sources

    def __len__(self) -> int:
        return len(self.sources)

    def __getitem__(self, i: int) -> dict[str, Any]:
        ds, j = self.sources[i]
        return ds[j]
