"""Keyframe chains for CoTDiffusion: per episode (instruction P, x_0, x_1 .. x_N), as transitions.

Every primitive i of an episode gives one item (P, x_0, x_i-1 -> x_i, step index i-1); no
sub-instruction is read.  Keyframes are pooled once per model size from the stored top view.
A multimodal (VIMA) episode's P is its prompt's template and its prompt pictures (one per
``{placeholder}`` occurrence, :mod:`peria_agents.components.prompt_images`) are stored once per
episode at the vision encoder's size; text prompts have none.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from peria_agents.components import corpora, prompt_images


@dataclass
class Chains:
    editor_images: torch.Tensor  # uint8 [F, 3, h, w] at the editor's size
    vision_images: torch.Tensor  # uint8 [F, 3, H, W] at the vision encoder's size
    first: torch.Tensor  # long [P]: the episode's first keyframe
    current: torch.Tensor  # long [P]: x_i-1
    next: torch.Tensor  # long [P]: x_i
    step: torch.Tensor  # long [P]: i-1
    instructions: list[str]  # [P]: the instruction, or a multimodal prompt's template
    episode: torch.Tensor  # long [P]: index of the item's episode
    pictures: torch.Tensor  # uint8 [Q, 3, H, W]: every episode's prompt pictures at V's size, occurrence order
    picture_start: torch.Tensor  # long [E]: an episode's first row of ``pictures``
    picture_count: torch.Tensor  # long [E]: its number of pictures (0: a text prompt)

    def __len__(self) -> int:
        return len(self.instructions)

    @property
    def max_pictures(self) -> int:
        """The most picture occurrences of one episode's prompt (0: text prompts only)."""
        return int(self.picture_count.max()) if len(self.picture_count) else 0

    def picture_rows(self, items: torch.Tensor | Sequence[int]) -> tuple[torch.Tensor, torch.Tensor]:
        """(first row in ``pictures``, count) of each item's prompt pictures."""
        e = self.episode[torch.as_tensor(items, dtype=torch.long)]
        return self.picture_start[e], self.picture_count[e]

    def item_pictures(self, item: int) -> torch.Tensor:
        """uint8 ``[n, 3, H, W]``: the item's prompt pictures."""
        e = int(self.episode[item])
        s = int(self.picture_start[e])
        return self.pictures[s:s + int(self.picture_count[e])]


def chains(roots: str | os.PathLike | Sequence[str], split: str, editor_size: tuple[int, int],
           vision_size: tuple[int, int], limit_episodes: int | None = None) -> Chains:
    """The chains of ``split`` (a one-line ``ValueError`` on folders without keyframes or primitives)."""
    eps = corpora.episodes(roots, split, frames=True, view="top_rgb")[:limit_episodes]
    if not eps:
        raise ValueError(f"--data {roots}: no {split}-split episodes")
    ed, vi, pics, pstart, pcount = [], [], [], [], []
    first, cur, nxt, step, ins, epi = [], [], [], [], [], []
    n = q = 0
    for k, ep in enumerate(eps):
        frames = ep.frames["top_rgb"]
        if frames.shape[0] != ep.steps + 1:
            raise ValueError(f"--data {roots}: episode {ep.env_id} #{ep.episode_id} has {frames.shape[0]} keyframes for "
                             f"{ep.steps} primitives")
        if not ep.instruction:
            raise ValueError(f"--data {roots}: episode {ep.env_id} #{ep.episode_id} has no instruction")
        try:
            prompt = prompt_images.episode_prompt(ep)
            p = prompt_images.images(prompt, vision_size)
        except ValueError as exc:
            raise ValueError(f"--data {roots}: episode {ep.env_id} #{ep.episode_id}: {exc}") from None
        words = prompt_images.template(prompt if len(p) else None, ep.instruction)
        pics.append(p)
        pstart.append(q)
        pcount.append(len(p))
        q += len(p)
        ed.append(corpora.pool_frames(frames, editor_size))
        vi.append(corpora.pool_frames(frames, vision_size))
        for i in range(1, ep.steps + 1):
            first.append(n)
            cur.append(n + i - 1)
            nxt.append(n + i)
            step.append(i - 1)
            ins.append(words)
            epi.append(k)
        n += frames.shape[0]
        ep.frames = {}
    if not ins:
        raise ValueError(f"--data {roots}: no primitives in the {split} split")
    L = lambda v: torch.tensor(v, dtype=torch.long)  # noqa: E731
    return Chains(torch.cat(ed), torch.cat(vi), L(first), L(cur), L(nxt), L(step), ins, L(epi),
                  torch.cat(pics), L(pstart), L(pcount))
