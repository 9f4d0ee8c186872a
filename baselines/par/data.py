"""What PAR trains on, from PERIA dataset folders: keyframes with their scene captions (reporter) and
(instruction, caption of keyframe t, steps before t) -> step t or ``<done>`` (planner).

Captions are ``peria_data.derived.scene_captions`` (pure functions of the stored annotations); a
folder without annotations, frames or episodes raises a one-line ``ValueError``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from peria_agents.components import corpora
from peria_data import derived
from peria_data import format as fmt


@dataclass
class Episodes:
    """Keyframes (uint8 ``[N, 3, h, w]``, or ``None`` without frames) and per episode its instruction,
    steps, first keyframe index and one caption per keyframe."""

    images: torch.Tensor | None
    instructions: list[str]
    steps: list[list[str]]
    start: list[int]
    captions: list[list[str]]

    def __len__(self) -> int:
        return len(self.instructions)


def _captions(roots: corpora.Roots, split: str) -> dict[tuple[str, int], dict[int, str]]:
    out: dict[tuple[str, int], dict[int, str]] = {}
    for root in [r for r in str(roots).split(",") if r]:
        try:
            items = derived.scene_captions(root, split)
        except (KeyError, TypeError, fmt.DatasetError) as exc:
            raise ValueError(f"--data {root}: cannot derive scene captions (annotations missing? {exc})") from None
        for c in items:
            out.setdefault((c["env_id"], c["episode_id"]), {})[c["frame"]] = c["text"]
    return out


def load(roots: str, split: str, size: tuple[int, int] | None, limit_episodes: int | None = None) -> Episodes:
    """The episodes of ``split``; with ``size`` (W, H), their top keyframes pooled to it."""
    if size is not None:
        kf = corpora.keyframes(roots, split, size, limit_episodes=limit_episodes)
        eps, images = kf.eps, kf.images
        start = [kf.start[(e.env_id, e.episode_id)] for e in eps]
    else:
        eps, images = corpora.episodes(roots, split)[:limit_episodes], None
        if not eps:
            raise ValueError(f"--data {roots}: no {split} episodes")
        start = [0] * len(eps)
    caps = _captions(roots, split)
    captions = []
    for e in eps:
        mine = caps.get((e.env_id, e.episode_id), {})
        if len(mine) != e.steps + 1:
            raise ValueError(f"--data {roots}: episode {e.env_id} #{e.episode_id} has {len(mine)} captions for {e.steps + 1} keyframes")
        captions.append([mine[t] for t in range(e.steps + 1)])
    return Episodes(images, [e.instruction for e in eps], [list(e.subinstructions) for e in eps], start, captions)


def planner_cases(ep: Episodes, done: bool = True) -> list[tuple[str, str, list[str], str | None]]:
    """(instruction, caption_t, steps[:t], steps[t] or ``None`` for ``<done>``) for every t (``done``: t = T too)."""
    out = []
    for i in range(len(ep)):
        n = len(ep.steps[i])
        for t in range(n + (1 if done else 0)):
            out.append((ep.instructions[i], ep.captions[i][t], ep.steps[i][:t], ep.steps[i][t] if t < n else None))
    return out


def caption_items(ep: Episodes) -> tuple[list[int], list[str]]:
    """(keyframe index, its caption) of every keyframe."""
    idx, texts = [], []
    for i in range(len(ep)):
        for t, c in enumerate(ep.captions[i]):
            idx.append(ep.start[i] + t)
            texts.append(c)
    return idx, texts
