"""The SuSIE planner: a fine-tuned image editor and SuSIE's sampling settings.

A SuSIE checkpoint is an image-editor checkpoint (``ImageEditor.save``) whose config carries the
sampling settings under ``extras["susie"]`` (:class:`SuSIESampling`).  Any image-editor checkpoint
loads (the shared editor itself: SuSIE without fine-tuning), with SuSIE's defaults.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

import numpy as np
import torch

from peria_agents.components.image_editor import ImageEditor

EXTRAS_KEY = "susie"


@dataclass
class SuSIESampling:
    """How SuSIE samples a subgoal (``susie/sampling.py``: DDIM, eta 0, three-branch CFG)."""

    text_scale: float = 7.5  # SuSIE's prompt_w (IP2P's s_T)
    image_scale: float = 2.5  # SuSIE's context_w (IP2P's s_I)
    steps: int = 20  # DDIM steps (SuSIE: 50; methods.md §8.5: 10-20 on CPU)
    goal_horizon: int = 1  # primitives between the keyframe and its subgoal (SuSIE: 11-14 video frames)
    #: keep the keyframe outside DiffEdit's automatic mask cut at this level (``ImageEditor.edit_mask``);
    #: None: the plain sampler, as SuSIE
    mask_threshold: float | None = None
    mask_reference: str = "unchanged"  # the mask's contrast (``ImageEditor.edit_mask``): "unchanged" or "text" (DiffEdit's)
    ensemble: int = 1  # mean of this many draws (``ImageEditor.edit``; Marigold's test-time ensemble); 1: SuSIE's one draw

    def __post_init__(self):
        if int(self.ensemble) < 1:
            raise ValueError(f"ensemble must be >= 1, got {self.ensemble}")
        if not 1 <= int(self.steps) <= 1000:
            raise ValueError(f"sampling steps must be in 1..1000, got {self.steps}")
        if self.mask_threshold is not None and not 0 < float(self.mask_threshold) < 1:
            raise ValueError(f"mask_threshold must be in (0, 1) or None, got {self.mask_threshold}")
        if self.mask_reference not in ("text", "unchanged"):
            raise ValueError(f"mask_reference must be 'text' or 'unchanged', got {self.mask_reference!r}")
        if int(self.goal_horizon) != 1:
            raise ValueError(f"goal_horizon {self.goal_horizon}: only one primitive ahead is supported")


def image_tensor(img: np.ndarray) -> torch.Tensor:
    """An HxWx3 uint8 image as a ``[1, 3, H, W]`` uint8 tensor."""
    a = np.asarray(img)
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
        raise ValueError(f"expected an HxWx3 uint8 image, got {a.shape} {a.dtype}")
    return torch.from_numpy(np.ascontiguousarray(a)).permute(2, 0, 1)[None]


class SuSIEPlanner:
    """``subgoal(keyframe, sub-instruction)``: the imagined next keyframe (HxWx3 float in [0, 1])."""

    def __init__(self, editor: ImageEditor, sampling: SuSIESampling | None = None):
        self.editor = editor.eval()
        self.sampling = sampling or SuSIESampling(**editor.cfg.extras.get(EXTRAS_KEY, {}))

    @classmethod
    def load(cls, folder: str | os.PathLike, device: str = "cpu") -> SuSIEPlanner:
        return cls(ImageEditor.load(folder, device))

    def edit(self, before: torch.Tensor, texts: list[str], seed: int = 0) -> torch.Tensor:
        """Batched subgoals ``[B, 3, h, w]`` in [0, 1] at the editor's size."""
        s = self.sampling
        return self.editor.edit(before, texts, steps=s.steps, text_scale=s.text_scale, image_scale=s.image_scale,
                                seed=seed, mask_threshold=s.mask_threshold, mask_reference=s.mask_reference,
                                ensemble=int(s.ensemble))

    def subgoal(self, keyframe: np.ndarray, subinstruction: str, seed: int = 0) -> np.ndarray:
        if not subinstruction:
            raise ValueError("SuSIE needs a sub-instruction to edit the keyframe with")
        with torch.inference_mode():
            out = self.edit(image_tensor(keyframe), [subinstruction], seed)
        return out[0].permute(1, 2, 0).numpy()

    def settings(self) -> dict:
        return dataclasses.asdict(self.sampling)
