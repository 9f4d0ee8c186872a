"""Keyframe chains for CoTDiffusion: per episode (instruction P, x_0, x_1 .. x_N), as transitions.

Every primitive i of an episode gives one item (P, x_0, x_i-1 -> x_i, step index i-1); no
sub-instruction is read.  Keyframes are pooled once per model size from the stored top view.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from peria_agents.components import corpora


@dataclass
class Chains:
    editor_images: torch.Tensor  # uint8 [F, 3, h, w] at the editor's size
    vision_images: torch.Tensor  # uint8 [F, 3, H, W] at the vision encoder's size
    first: torch.Tensor  # long [P]: the episode's first keyframe
    current: torch.Tensor  # long [P]: x_i-1
    next: torch.Tensor  # long [P]: x_i
    step: torch.Tensor  # long [P]: i-1
    instructions: list[str]  # [P]
    episode: torch.Tensor  # long [P]: index of the item's episode

    def __len__(self) -> int:
        return len(self.instructions)


def chains(roots: str | os.PathLike | Sequence[str], split: str, editor_size: tuple[int, int],
           vision_size: tuple[int, int], limit_episodes: int | None = None) -> Chains:
    """The chains of ``split`` (a one-line ``ValueError`` on folders without keyframes or primitives)."""
    eps = corpora.episodes(roots, split, frames=True, view="top_rgb")[:limit_episodes]
    if not eps:
        raise ValueError(f"--data {roots}: no {split}-split episodes")
    ed, vi = [], []
    first, cur, nxt, step, ins, epi = [], [], [], [], [], []
    n = 0
    for k, ep in enumerate(eps):
        frames = ep.frames["top_rgb"]
        if frames.shape[0] != ep.steps + 1:
            raise ValueError(f"--data {roots}: episode {ep.env_id} #{ep.episode_id} has {frames.shape[0]} keyframes for "
                             f"{ep.steps} primitives")
        if not ep.instruction:
            raise ValueError(f"--data {roots}: episode {ep.env_id} #{ep.episode_id} has no instruction")
        ed.append(corpora.pool_frames(frames, editor_size))
        vi.append(corpora.pool_frames(frames, vision_size))
        for i in range(1, ep.steps + 1):
            first.append(n)
            cur.append(n + i - 1)
            nxt.append(n + i)
            step.append(i - 1)
            ins.append(ep.instruction)
            epi.append(k)
        n += frames.shape[0]
        ep.frames = {}
    if not ins:
        raise ValueError(f"--data {roots}: no primitives in the {split} split")
    L = lambda v: torch.tensor(v, dtype=torch.long)  # noqa: E731
    return Chains(torch.cat(ed), torch.cat(vi), L(first), L(cur), L(nxt), L(step), ins, L(epi))
