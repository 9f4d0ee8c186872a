"""CLIPort configurations: the CPU-scale default and the published CLIP ResNet-50 one."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from typing import Any

#: What each variant is conditioned on (paper Appendix C/E): ``e2e`` is the end-to-end baseline
#: (general instruction, no planner); the others are the low-level actors fed by a planner.
VARIANTS: dict[str, tuple[str, ...]] = {
    "e2e": ("instruction",),
    "language": ("subinstruction",),
    "goal": ("subgoal_image",),
    "both": ("subinstruction", "subgoal_image"),
}
#: ``tiny``: image and text encoders trained with the actor; ``shared``: the project's frozen vision
#: encoder (``components/<domain>/vision``) gives the deepest semantic map (its patch tokens) and the
#: text (its text tower, aligned with images), the tiny image encoder the finer skips, as CLIPort
#: uses frozen CLIP; ``clip_rn50``: the published frozen CLIP RN50 (local weights).
BACKBONES = ("tiny", "shared", "clip_rn50")
#: how the words reach the semantic decoders: ``mult`` (CLIPort's ``lang_fusion_type: mult``) multiplies
#: one sentence vector into the first three stages; ``xattn`` also lets every pixel of the two deepest
#: stages attend to the word tokens, with its own image position (so "red" can select red pixels and
#: "top left" the top-left ones, and the pick and place heads can read different words)
TEXT_FUSIONS = ("mult", "xattn")


@dataclass
class CLIPortConfig:
    """Everything that fixes the network's shape; saved next to every checkpoint as JSON.

    Rotations: the pick yaw is a per-pixel bin over [0, pi) (a parallel gripper is symmetric under a
    half turn); the place rotation is Transporter's *relative* rotation (place yaw - pick yaw), a bin
    over [0, pi), obtained by rotating the query crop ``place_rotations`` times.
    """

    variant: str = "e2e"
    backbone: str = "tiny"
    image_size: tuple[int, int] = (64, 48)  # (W, H) the networks see (4.6 mm pixels)
    obs_size: tuple[int, int] = (128, 96)  # (W, H) of the env's top-down keyframe (2x2 average-pooled)
    depth: bool = True  # spatial stream sees RGB + height (RGB-D); False: RGB only
    pick_rotations: int = 8
    place_rotations: int = 16
    crop: int = 16  # transport crop side at image_size, pixels (even): 7.4 cm
    kernel_dim: int = 3  # transport key/query feature channels (CLIPort: 3)
    spatial_channels: tuple[int, ...] = (8, 16, 32, 64)
    semantic_channels: tuple[int, ...] = (16, 32, 64)  # tiny image encoder stages (strides 2, 4, 8)
    decoder_channels: tuple[int, ...] = (64, 32, 16, 8)
    text_dim: int = 64
    text_layers: int = 2
    text_heads: int = 4
    max_len: int = 32
    fusion_layers: int = 2  # "both": cross-attention layers (paper: 4)
    fusion_heads: int = 4  # (paper: 4)
    fusion_dim: int = 64  # (paper: 768)
    text_fusion: str = "mult"  # see TEXT_FUSIONS
    text_attn_stages: int = 2  # xattn: the decoder stages (deepest first) whose pixels attend to the words
    #: xattn: phrases that end a sub-instruction's pick phrase ("pick up X | and place it Y"); when one
    #: is found, the pick attention and the transport query attend only to the words before it and the
    #: transport key only to the words from it on; () or no match: every head reads every word
    role_split: tuple[str, ...] = ()
    vocab_size: int = 0  # set from the tokenizer (tiny text encoder)
    freeze_semantic: bool = False  # CLIP towers are frozen; the tiny ones are trained
    clip_weights: str | None = None  # clip_rn50: local open_clip RN50 weights file
    encoder: str | None = None  # shared: the vision-encoder checkpoint (name or folder), frozen
    #: training only: auxiliary heads on the trainable image encoder name each object by these
    #: annotation fields (e.g. ``("color", "letter")``), see ``object_heads.py``; () = none
    object_fields: tuple[str, ...] = ()
    object_classes: dict[str, list[str]] = field(default_factory=dict)  # set from the training split
    object_weight: float = 1.0  # the heads' loss weight beside attention + transport
    #: which trainable image-encoder map the heads read: 0 = stride 2 (the first version), 1 = stride 4
    #: (the map the word attention's stride-4 decoder stage takes as its skip), 2 = stride 8
    object_level: int = 0
    #: the heads, applied at every pixel, mark the object each phrase names: an extra input channel of
    #: the pick net's and the place key net's spatial streams (``grounding.py``); needs object_fields,
    #: a text variant and the shared backbone (its tokenizer spells the class names)
    object_prior: bool = False
    extras: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ValueError(f"unknown variant {self.variant!r}; choose from {', '.join(VARIANTS)}")
        if self.text_fusion not in TEXT_FUSIONS:
            raise ValueError(f"unknown text_fusion {self.text_fusion!r}; choose from {', '.join(TEXT_FUSIONS)}")
        self.role_split = tuple(str(r) for r in self.role_split)
        if self.role_split and self.text_fusion != "xattn":
            raise ValueError("role_split needs text_fusion='xattn' (the heads attend to word tokens)")
        if self.role_split and self.backbone != "shared":
            raise ValueError("role_split needs backbone='shared' (its tokenizer names the boundary words)")
        if self.backbone not in BACKBONES:
            raise ValueError(f"unknown backbone {self.backbone!r}; choose from {', '.join(BACKBONES)}")
        self.image_size = (int(self.image_size[0]), int(self.image_size[1]))
        self.obs_size = (int(self.obs_size[0]), int(self.obs_size[1]))
        if self.obs_size[0] % self.image_size[0] or self.obs_size[0] // self.image_size[0] != self.obs_size[1] // self.image_size[1]:
            raise ValueError(f"obs_size {self.obs_size} must be an integer multiple of image_size {self.image_size}")
        for name in ("spatial_channels", "semantic_channels", "decoder_channels"):
            setattr(self, name, tuple(int(c) for c in getattr(self, name)))
        w, h = self.image_size
        if w % 8 or h % 8:
            raise ValueError(f"image_size must be multiples of 8, got {self.image_size}")
        if self.crop % 2:
            raise ValueError("crop must be even")
        self.object_fields = tuple(str(f) for f in self.object_fields)
        if self.object_fields and self.backbone == "clip_rn50":
            raise ValueError("object_fields needs a trainable image encoder (backbone 'tiny' or 'shared')")
        self.text_attn_stages = int(self.text_attn_stages)
        if not 1 <= self.text_attn_stages <= len(self.decoder_channels):
            raise ValueError(f"text_attn_stages {self.text_attn_stages} must be 1 .. {len(self.decoder_channels)} "
                             f"(the decoder stages of decoder_channels {self.decoder_channels})")
        self.object_level = int(self.object_level)
        if not 0 <= self.object_level < len(self.semantic_channels):
            raise ValueError(f"object_level {self.object_level} is not a level of semantic_channels {self.semantic_channels} "
                             f"(0 .. {len(self.semantic_channels) - 1})")
        self.object_prior = bool(self.object_prior)
        if self.object_prior and not (self.object_fields and self.uses_text and self.backbone == "shared"):
            raise ValueError("object_prior needs object_fields, a text variant (language, both, e2e) and backbone='shared'")
        if self.object_classes and set(self.object_classes) != set(self.object_fields):
            raise ValueError(f"object_classes {sorted(self.object_classes)} do not match object_fields {list(self.object_fields)}")
        if self.object_classes:  # the fields' order (JSON stores the keys sorted)
            self.object_classes = {f: [str(c) for c in self.object_classes[f]] for f in self.object_fields}
        if self.backbone == "shared" and not self.encoder:
            raise ValueError("the shared backbone needs encoder= (a vision-encoder checkpoint, e.g. components/blocks_bowls/vision)")

    @property
    def pool(self) -> int:
        """Average-pooling factor from the env's image to the network's."""
        return self.obs_size[0] // self.image_size[0]

    @property
    def uses_text(self) -> bool:
        return self.variant in ("e2e", "language", "both")

    @property
    def uses_goal(self) -> bool:
        return self.variant in ("goal", "both")

    @property
    def text_field(self) -> str | None:
        """The dataset field the text condition comes from."""
        return {"e2e": "prompt", "language": "subinstruction", "both": "subinstruction"}.get(self.variant)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CLIPortConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown CLIPort config keys: {sorted(unknown)}")
        return cls(**d)

    @classmethod
    def published(cls, variant: str = "e2e", clip_weights: str | None = None, **kw: Any) -> CLIPortConfig:
        """Shridhar et al.'s CLIPort: frozen CLIP RN50 semantic stream, 36 place rotations, 64 px crop.

        The image is the env's 128x96 keyframe at full resolution (the original heightmap is
        320x160); the pick yaw head (8 bins) is this benchmark's addition for a two-finger gripper.
        """
        base = dict(
            image_size=(128, 96), variant=variant, backbone="clip_rn50", clip_weights=clip_weights,
            place_rotations=36, crop=64, kernel_dim=3, spatial_channels=(64, 128, 256, 512),
            decoder_channels=(1024, 512, 256, 128, 64, 32), text_dim=1024, fusion_layers=4,
            fusion_heads=4, fusion_dim=768, freeze_semantic=True,
        )
        base.update(kw)
        return cls(**base)

    @classmethod
    def tiny(cls, variant: str = "e2e", **kw: Any) -> CLIPortConfig:
        """A very small network for unit tests (seconds on one core)."""
        base = dict(
            variant=variant, image_size=(32, 24), pick_rotations=4, place_rotations=4, crop=8, spatial_channels=(4, 8, 8, 16),
            semantic_channels=(8, 8, 16), decoder_channels=(16, 8, 8, 4), text_dim=16, text_layers=1,
            text_heads=2, fusion_layers=1, fusion_heads=2, fusion_dim=16, max_len=24,
        )
        base.update(kw)
        return cls(**base)
