"""The text PAR's planner reads for a multimodal prompt: the template with a caption per picture.

PAR's planner reads text only, so a VIMA-BENCH prompt (*"Rearrange objects to this setup*
{scene}*."*) reaches it through the reporter: every picture of the prompt is captioned and the
caption takes the ``{placeholder}``'s place in the template (:func:`fill`).  The reporter learns
these captions as it learns the keyframes' ones; their targets are the dataset's derived picture
captions (:mod:`peria_data.prompt_captions`: an object's name, or a scene's objects with their
grid cells and quadrants).  Blocks&Bowls and Letters prompts have no pictures; their text is
unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from peria_agents.components import prompt_images
from peria_data.prompt_captions import captions

__all__ = ["captions", "fill", "text_prompt"]


def fill(template: str, words: Sequence[str]) -> str:
    """``template`` with its ``{placeholder}`` occurrences replaced, in reading order, by ``words``."""
    pieces = prompt_images.pieces(template)
    holes = sum(p is None for p in pieces)
    if holes != len(words):
        raise ValueError(f"prompt {template!r} has {holes} pictures, got {len(words)} captions")
    it = iter(words)
    return "".join(p if p is not None else next(it) for p in pieces)


def text_prompt(prompt: Any, instruction: str, words: Sequence[str] | None = None) -> str:
    """What the planner reads as the instruction: ``instruction`` for a text prompt, else the
    template filled with ``words`` (default: the target captions, as in training)."""
    if prompt is None or not prompt_images.occurrences(prompt.template):
        return instruction
    return fill(prompt.template, captions(prompt) if words is None else words)
