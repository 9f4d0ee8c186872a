"""Derived captions of a multimodal prompt's pictures: pure functions of the stored prompt assets.

A VIMA-BENCH prompt shows its objects and goals as pictures (``peria_envs.prompts.PromptAsset``:
``obj_info`` and the top view's segmentation).  A method that reads the prompt as text (PAR's
reporter, ``baselines/par``) learns to say what each picture shows; these are its targets, as
``derived.scene_captions`` are the keyframes':

* an object placeholder: the object's name as the oracle's steps say it, ``"the tiles container"``;
* a scene placeholder: each object visible from the top, in ``obj_info`` order, with the 3x3 grid
  cell and the quadrant of its visible pixels' centre (:func:`peria_envs.workspace.grid_words`,
  :func:`~peria_envs.workspace.quadrant_of`, through the top camera's model):
  ``"the yellow ring at the bottom left in the bottom left area and the tiger letter G at ..."``.

A top view says where objects are, not which stands on which: a stack order shown only by
pictures (StackObjFollow) is not in these words.
"""

from __future__ import annotations

from typing import Any

import numpy as np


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
    """The caption of one ``PromptAsset`` (see the module docstring)."""
    from peria_envs.captions.words import join

    if asset.placeholder_type == "object":
        return object_words(asset.obj_info)
    seg = np.asarray(asset.segm["top"])
    parts = [f"{object_words(i)} {_where(seg == int(i['obj_id']))}" for i in asset.obj_info if (seg == int(i["obj_id"])).any()]
    return join(parts) if parts else "an empty table"


def captions(prompt: Any) -> list[str]:
    """The caption of every placeholder occurrence of a ``MultimodalPrompt``, in reading order
    (``[]`` for ``None`` or a text prompt)."""
    from peria_envs.prompts import PLACEHOLDER

    if prompt is None:
        return []
    return [picture_caption(prompt.assets[n]) for n in PLACEHOLDER.findall(prompt.template)]
