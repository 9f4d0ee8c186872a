"""What PAR's reporter says about a multimodal prompt's pictures, and the text prompt they make.

PAR's planner reads text only, so a VIMA-BENCH prompt (*"Rearrange objects to this setup*
{scene}*."*) reaches it through the reporter: every picture of the prompt is captioned and the
caption takes the ``{placeholder}``'s place in the template (:func:`fill`).  The reporter learns
these captions as it learns the keyframes' ones; their targets are pure functions of what each
stored asset holds (``peria_envs.prompts.PromptAsset``: ``obj_info`` and the top view's
segmentation):

* an object placeholder: the object's name as the oracle's steps say it, ``"the tiles container"``;
* a scene placeholder: each object visible from the top, in ``obj_info`` order, with the 3x3 grid
  cell and the quadrant of its visible pixels' centre (:func:`peria_envs.workspace.grid_words`,
  :func:`~peria_envs.workspace.quadrant_of`, through the top camera's model):
  ``"the yellow ring at the bottom left in the bottom left area and the tiger letter G at ..."``.

A picture of the scene says where objects are, not which stands on which: a stack order shown
only by pictures (StackObjFollow) is not in the words, as it would not be in an off-the-shelf
captioner's.  Blocks&Bowls and Letters prompts have no pictures; their text is unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from peria_agents.components import prompt_images


def object_words(info: dict[str, Any]) -> str:
    """``"the polka dot L-shaped block"``: an ``obj_info`` entry named as the VIMA oracle names it."""
    from peria_envs.captions.objects import shape_display

    return f"the {info['obj_color']} {shape_display(str(info['obj_name']))}"


def _where(mask: np.ndarray) -> str:
    from peria_envs import workspace
    from peria_envs.camera import TopCamera

    v, u = np.nonzero(mask)
    x, y = TopCamera(mask.shape[1], mask.shape[0]).pixel_to_table(float(u.mean()) + 0.5, float(v.mean()) + 0.5)
    return f"at {workspace.grid_words(x, y)} in the {workspace.quadrant_of(x, y)}"


def picture_caption(asset: Any) -> str:
    """The reporter's target for one ``PromptAsset`` (see the module docstring)."""
    if asset.placeholder_type == "object":
        return object_words(asset.obj_info)
    seg = np.asarray(asset.segm["top"])
    parts = [f"{object_words(i)} {_where(seg == int(i['obj_id']))}" for i in asset.obj_info if (seg == int(i["obj_id"])).any()]
    from peria_envs.captions.words import join

    return join(parts) if parts else "an empty table"


def captions(prompt: Any) -> list[str]:
    """The target caption of every placeholder occurrence of ``prompt``, in reading order."""
    if prompt is None:
        return []
    return [picture_caption(prompt.assets[n]) for n in prompt_images.occurrences(prompt.template)]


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
