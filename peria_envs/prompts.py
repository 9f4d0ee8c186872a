"""Multimodal prompts: a template that keeps ``{placeholder}`` tokens, plus one rendered asset each.

Every PERIA env has a prompt.  Blocks&Bowls and Letters prompts are text only (no placeholders);
VIMA-BENCH prompts interleave text and images, e.g. ``"Put all objects with the same texture as
{base_obj} into it."`` with ``assets["base_obj"]`` an image of that object alone.

The layout is VIMA-Bench's (``vima_bench/tasks/task_suite/base.py``, ``generate_prompt``), and so
are the placeholder names of the VIMA tasks' prompts (``{dragged_obj}``, ``{base_obj}``,
``{swept_obj}``, ``{frame_0}`` ...: ``docs/prompts.md``), so VIMA-style prompt tokenizers work
unchanged on ``prompt.to_vima()``::

    assets[name] = {
        "rgb": {"top": CHW uint8, "front": CHW uint8},
        "segm": {"top": HW int, "front": HW int, "obj_info": {...} or [{...}, ...]},
        "placeholder_type": "object" | "scene",
    }

``obj_info`` is ``{"obj_id", "obj_name", "obj_color"}`` for an object placeholder (the id is the
segmentation value of the object) and a list of those for a scene placeholder.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

PLACEHOLDER = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)\}")
#: A frame placeholder of the paper's prompts (counted from 1; VIMA-Bench counts from 0).
FRAME = re.compile(r"frame_([0-9]+)")
PLACEHOLDER_TYPES = ("object", "scene")
VIEWS = ("top", "front")


@dataclass
class PromptAsset:
    """The rendered views of one placeholder (HWC images here; ``to_vima`` gives CHW)."""

    placeholder_type: str
    rgb: dict[str, np.ndarray]
    segm: dict[str, np.ndarray]
    obj_info: dict[str, Any] | list[dict[str, Any]]

    def __post_init__(self) -> None:
        if self.placeholder_type not in PLACEHOLDER_TYPES:
            raise ValueError(f"placeholder_type must be one of {PLACEHOLDER_TYPES}, got {self.placeholder_type!r}")
        for view in VIEWS:
            if view not in self.rgb or view not in self.segm:
                raise ValueError(f"a prompt asset needs rgb and segm for the views {VIEWS}; missing {view!r}")
            img, seg = self.rgb[view], self.segm[view]
            if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
                raise ValueError(f"rgb[{view!r}] must be HxWx3 uint8, got {img.shape} {img.dtype}")
            if seg.shape != img.shape[:2]:
                raise ValueError(f"segm[{view!r}] shape {seg.shape} does not match rgb {img.shape[:2]}")
        if self.placeholder_type == "object" and not isinstance(self.obj_info, dict):
            raise ValueError("an object placeholder's obj_info is one dict")
        if self.placeholder_type == "scene" and not isinstance(self.obj_info, list):
            raise ValueError("a scene placeholder's obj_info is a list of dicts")

    def to_vima(self) -> dict[str, Any]:
        return {
            "rgb": {v: np.ascontiguousarray(self.rgb[v].transpose(2, 0, 1)) for v in VIEWS},
            "segm": {**{v: self.segm[v] for v in VIEWS}, "obj_info": self.obj_info},
            "placeholder_type": self.placeholder_type,
        }

    def object_mask(self, view: str = "top") -> np.ndarray:
        """Boolean mask of the placeholder's object(s) in ``view``."""
        infos = self.obj_info if isinstance(self.obj_info, list) else [self.obj_info]
        return np.isin(self.segm[view], [int(i["obj_id"]) for i in infos])


@dataclass
class MultimodalPrompt:
    """A prompt template and the assets of its image placeholders."""

    template: str
    assets: dict[str, PromptAsset] = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = self.placeholders()
        missing = [n for n in names if n not in self.assets]
        extra = [n for n in self.assets if n not in names]
        if missing or extra:
            raise ValueError(
                f"prompt {self.template!r}: placeholders without an asset {missing}, assets without a placeholder {extra}"
            )

    def placeholders(self) -> list[str]:
        """Placeholder names in order of first appearance."""
        seen: list[str] = []
        for name in PLACEHOLDER.findall(self.template):
            if name not in seen:
                seen.append(name)
        return seen

    @property
    def is_multimodal(self) -> bool:
        return bool(self.assets)

    def segments(self) -> list[str | PromptAsset]:
        """The prompt as interleaved text pieces and assets, in reading order."""
        out: list[str | PromptAsset] = []
        pos = 0
        for m in PLACEHOLDER.finditer(self.template):
            if m.start() > pos:
                out.append(self.template[pos : m.start()])
            out.append(self.assets[m.group(1)])
            pos = m.end()
        if pos < len(self.template):
            out.append(self.template[pos:])
        return out

    def to_vima(self) -> tuple[str, dict[str, dict[str, Any]]]:
        """``(prompt, prompt_assets)`` exactly as ``vima_bench`` envs return them."""
        return self.template, {k: a.to_vima() for k, a in self.assets.items()}

    def renamed(self, names: Mapping[str, str], wording: Iterable[tuple[str, str]] = ()) -> MultimodalPrompt:
        """The same prompt with placeholders renamed by ``names`` (others kept) and the text of
        ``wording`` pairs ``(old, new)`` replaced; the assets are the same objects, re-keyed."""
        new = {p: names.get(p, p) for p in self.placeholders()}
        if len(set(new.values())) != len(new):
            raise ValueError(f"renaming {new} merges placeholders of {self.template!r}")
        template = self.template
        for old, repl in wording:
            template = template.replace(old, repl)
        template = rename_placeholders(template, new)
        return MultimodalPrompt(template, {new[k]: a for k, a in self.assets.items()})

    def render(self, view: str = "top", height: int = 96, width: int = 900) -> np.ndarray:
        """The prompt drawn as one image, text and placeholder images in reading order (docs, videos)."""
        import cv2

        if view not in VIEWS:
            raise ValueError(f"view must be one of {VIEWS}")
        pad, font, scale = 6, cv2.FONT_HERSHEY_SIMPLEX, 0.5
        lines: list[list[np.ndarray]] = [[]]
        used = 0

        def add(tile: np.ndarray) -> None:
            nonlocal used
            if used + tile.shape[1] > width and lines[-1]:
                lines.append([])
                used = 0
            lines[-1].append(tile)
            used += tile.shape[1] + pad

        for seg in self.segments():
            if isinstance(seg, str):
                for word in seg.split():
                    (tw, th), _ = cv2.getTextSize(word, font, scale, 1)
                    tile = np.full((height, tw + 4, 3), 255, np.uint8)
                    cv2.putText(tile, word, (2, height // 2 + th // 2), font, scale, (0, 0, 0), 1, cv2.LINE_AA)
                    add(tile)
            else:
                img = seg.rgb[view]
                w = max(1, int(round(img.shape[1] * height / img.shape[0])))
                tile = cv2.resize(img, (w, height), interpolation=cv2.INTER_AREA)
                tile = cv2.copyMakeBorder(tile[2:-2, 2:-2], 2, 2, 2, 2, cv2.BORDER_CONSTANT, value=(40, 40, 40))
                add(tile)
        rows = []
        for line in lines:
            row = np.full((height, width, 3), 255, np.uint8)
            x = 0
            for tile in line:
                w = min(tile.shape[1], width - x)
                row[:, x : x + w] = tile[:, :w]
                x += tile.shape[1] + pad
            rows.append(row)
        return np.concatenate(rows, axis=0)


def rename_placeholders(template: str, names: Mapping[str, str]) -> str:
    """``template`` with every ``{name}`` of ``names`` written ``{names[name]}``; other text kept."""
    return PLACEHOLDER.sub(lambda m: "{" + names.get(m.group(1), m.group(1)) + "}", template)


def vima_placeholder(name: str, renames: Mapping[str, str]) -> str:
    """VIMA-Bench's name of the paper's placeholder ``name``: ``renames[name]`` when given, else
    ``frame_k`` becomes ``frame_{k-1}`` (VIMA-Bench numbers frames from ``{frame_0}``), else ``name``."""
    if name in renames:
        return renames[name]
    m = FRAME.fullmatch(name)
    return f"frame_{int(m.group(1)) - 1}" if m else name


def text_prompt(text: str) -> MultimodalPrompt:
    """A text-only prompt (Blocks&Bowls, Letters): no placeholders, no assets."""
    if PLACEHOLDER.search(text):
        raise ValueError(f"text prompt {text!r} contains a placeholder; give its asset")
    return MultimodalPrompt(text, {})


__all__ = ["PLACEHOLDER", "MultimodalPrompt", "PromptAsset", "rename_placeholders", "text_prompt", "vima_placeholder"]
