"""What PAR trains on, from PERIA dataset folders: keyframes with their scene captions and prompt
pictures with theirs (reporter), and (instruction, caption of keyframe t, steps before t) -> step t
or ``<done>`` (planner).

Captions are ``peria_data.derived.scene_captions`` (pure functions of the stored annotations) and
``baselines.par.pictures.captions`` (of the stored prompt assets).  A multimodal (VIMA) episode's
instruction is its prompt's template with each picture's caption in place
(``pictures.text_prompt``), as the planner reads it in the loop with the reporter's captions.  A
folder without annotations, frames or episodes raises a one-line ``ValueError``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from baselines.par import pictures
from peria_agents.components import corpora, prompt_images
from peria_data import derived
from peria_data import format as fmt


@dataclass
class Episodes:
    """Keyframes then prompt pictures (uint8 ``[N, 3, h, w]``, or ``None`` without frames) and per
    episode its instruction (the text the planner reads), steps, first keyframe index, one caption per
    keyframe, its prompt's template (its instruction for a text prompt), and the image index and
    caption of each prompt picture (none for a text prompt)."""

    images: torch.Tensor | None
    instructions: list[str]
    steps: list[list[str]]
    start: list[int]
    captions: list[list[str]]
    templates: list[str]
    pictures: list[list[int]]
    picture_captions: list[list[str]]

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
    captions, instructions, templates, pics, pic_caps, extra = [], [], [], [], [], []
    n = 0 if images is None else len(images)
    for e in eps:
        mine = caps.get((e.env_id, e.episode_id), {})
        if len(mine) != e.steps + 1:
            raise ValueError(f"--data {roots}: episode {e.env_id} #{e.episode_id} has {len(mine)} captions for {e.steps + 1} keyframes")
        captions.append([mine[t] for t in range(e.steps + 1)])
        prompt = prompt_images.episode_prompt(e)
        pic_caps.append(pictures.captions(prompt))  # [] for a text prompt
        instructions.append(pictures.fill(prompt.template, pic_caps[-1]) if pic_caps[-1] else e.instruction)
        templates.append(prompt.template if pic_caps[-1] else e.instruction)
        if images is not None and pic_caps[-1]:
            extra.append(prompt_images.images(prompt, size))
            pics.append(list(range(n, n + len(extra[-1]))))
            n += len(extra[-1])
        else:
            pics.append([])
    if extra:
        images = torch.cat([images, *extra])
    return Episodes(images, instructions, [list(e.subinstructions) for e in eps], start, captions, templates, pics, pic_caps)


def planner_cases(ep: Episodes, done: bool = True) -> list[tuple[str, str, list[str], str | None]]:
    """(instruction, caption_t, steps[:t], steps[t] or ``None`` for ``<done>``) for every t (``done``: t = T too)."""
    out = []
    for i in range(len(ep)):
        n = len(ep.steps[i])
        for t in range(n + (1 if done else 0)):
            out.append((ep.instructions[i], ep.captions[i][t], ep.steps[i][:t], ep.steps[i][t] if t < n else None))
    return out


def caption_items(ep: Episodes) -> tuple[list[int], list[str]]:
    """(image index, its caption) of every keyframe and then of every prompt picture (loaded with frames)."""
    idx, texts = [], []
    for i in range(len(ep)):
        for t, c in enumerate(ep.captions[i]):
            idx.append(ep.start[i] + t)
            texts.append(c)
    if ep.images is not None:
        for i in range(len(ep)):
            idx.extend(ep.pictures[i])
            texts.extend(ep.picture_captions[i])
    return idx, texts
