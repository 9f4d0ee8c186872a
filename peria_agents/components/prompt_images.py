"""Multimodal prompts for the planners: the words and the pictures of a prompt, in reading order.

A VIMA-BENCH prompt names its objects and goals by picture (*"Put all objects with the same texture
as* {base_obj} *into it."*, docs/prompts.md).  A planner that reads the prompt through the shared
language model gives each ``{placeholder}`` of the template a run of ``<img>`` slots and fills them
with the frozen vision encoder's patch tokens of that asset's top view, pooled ``pool`` x ``pool``
(VIMA and LLaVA interleave the same way).  A placeholder that appears twice gets its picture twice.
Blocks&Bowls and Letters prompts have no placeholders: their token sequences are unchanged.

The same helpers serve training (the prompt stored with each episode, ``peria_data.format.
prompt_from_fields``) and the closed loop (``info["prompt"]`` at reset), so both see one layout.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

#: an image placeholder of a template (``peria_envs.prompts``: ``{name}``)
PLACEHOLDER = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)\}")


def pieces(template: str) -> list[str | None]:
    """The template as text pieces and ``None`` for each image placeholder, in reading order."""
    out: list[str | None] = []
    pos = 0
    for m in PLACEHOLDER.finditer(template):
        if m.start() > pos:
            out.append(template[pos:m.start()])
        out.append(None)
        pos = m.end()
    if pos < len(template):
        out.append(template[pos:])
    return out


def occurrences(template: str) -> list[str]:
    """The placeholder names in reading order, once per occurrence."""
    return PLACEHOLDER.findall(template)


def images(prompt: Any, size: tuple[int, int] | None, view: str = "top") -> torch.Tensor:
    """uint8 ``[n, 3, h, w]``: the ``view`` picture of every placeholder occurrence of a
    ``MultimodalPrompt`` (``None`` or text only: ``n = 0``), pooled to ``size`` (W, H); ``None``
    keeps the stored size."""
    from peria_agents.components.corpora import pool_frames

    names = occurrences(prompt.template) if prompt is not None else []
    if not names:
        w, h = size or (0, 0)
        return torch.zeros((0, 3, h, w), dtype=torch.uint8)
    missing = [n for n in names if n not in prompt.assets]
    if missing:
        raise ValueError(f"prompt {prompt.template!r}: no picture for {', '.join(missing)}")
    frames = np.stack([np.asarray(prompt.assets[n].rgb[view], np.uint8) for n in names])
    if size is None:
        return torch.from_numpy(frames).permute(0, 3, 1, 2).contiguous()
    return pool_frames(frames, size)


def template(prompt: Any, instruction: str) -> str:
    """What a planner reads as the prompt's words: the template (``{name}`` where a picture goes),
    or ``instruction`` when there is no prompt."""
    return prompt.template if prompt is not None else instruction


def episode_prompt(ep: Any) -> Any:
    """The ``MultimodalPrompt`` an episode was collected with."""
    from peria_data import format as fmt

    return fmt.prompt_from_fields(ep)


def pooled_grid(grid: tuple[int, int], factor: int) -> tuple[int, int]:
    """The (w, h) token grid of a ``grid`` pooled by ``factor`` (at least 1 x 1)."""
    return max(1, grid[0] // factor), max(1, grid[1] // factor)


def pool(tokens: torch.Tensor, grid: tuple[int, int], factor: int) -> torch.Tensor:
    """``[n, gw * gh, d]`` patch tokens (row-major over a ``grid`` of (gw, gh)) average-pooled to
    :func:`pooled_grid` -> ``[n, pw * ph, d]`` (the 8 x 6 grid by 2: 12 tokens); ``factor`` 1 keeps them."""
    gw, gh = grid
    if tokens.shape[1] != gw * gh:
        raise ValueError(f"{tokens.shape[1]} tokens are not a {gw}x{gh} grid")
    if factor == 1:
        return tokens
    pw, ph = pooled_grid(grid, factor)
    x = tokens.reshape(tokens.shape[0], gh, gw, -1).permute(0, 3, 1, 2)
    return F.adaptive_avg_pool2d(x, (ph, pw)).flatten(2).transpose(1, 2)
