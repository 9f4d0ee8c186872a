"""The published CLIPort semantic stream: frozen CLIP ResNet-50 (via open_clip), from local files only.

There is no access to model hubs from this project's machines, so the weights are never
downloaded: they are looked up (1) at the path given in the config / ``--clip-weights``, (2) at
``$PERIA_CLIP_RN50``, (3) in the local Hugging Face cache that open_clip uses
(``timm/resnet50_clip.openai``).  If none exists, :class:`ClipWeightsNotFound` says where it looked.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch
from torch import nn

ENV_VAR = "PERIA_CLIP_RN50"
HF_REPO = "timm/resnet50_clip.openai"
HF_FILES = ("open_clip_model.safetensors", "open_clip_pytorch_model.bin")
MODEL_NAME = "RN50-quickgelu"  # OpenAI's RN50 was trained with QuickGELU
MEAN = (0.48145466, 0.4578275, 0.40821073)
STD = (0.26862954, 0.26130258, 0.27577711)


class ClipWeightsNotFound(FileNotFoundError):
    """No local CLIP RN50 weights; the message lists every place searched."""


def _import_open_clip():
    try:
        import open_clip
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("the clip_rn50 backbone needs open_clip: pip install 'peria-bench[clip]'") from exc
    return open_clip


def find_weights(path: str | os.PathLike | None = None) -> Path:
    """The local RN50 weights file, or :class:`ClipWeightsNotFound`."""
    tried: list[str] = []
    for cand, what in ((path, "config clip_weights / --clip-weights"), (os.environ.get(ENV_VAR), f"${ENV_VAR}")):
        if cand:
            p = Path(cand).expanduser()
            if p.is_file():
                return p
            tried.append(f"{what}: {p} (no such file)")
        else:
            tried.append(f"{what}: not set")
    try:
        from huggingface_hub import try_to_load_from_cache

        for name in HF_FILES:
            hit = try_to_load_from_cache(HF_REPO, name)
            if isinstance(hit, str) and Path(hit).is_file():
                return Path(hit)
        tried.append(f"Hugging Face cache: no {HF_REPO} ({', '.join(HF_FILES)})")
    except ImportError:
        tried.append("Hugging Face cache: huggingface_hub not installed")
    raise ClipWeightsNotFound(
        "CLIP ResNet-50 weights not found on this machine (they are never downloaded: there is no "
        "access to model hubs here). Searched:\n  - " + "\n  - ".join(tried) + "\nCopy an open_clip "
        f"RN50 (OpenAI) checkpoint here and pass --clip-weights PATH or set {ENV_VAR}; or use the "
        "CPU default backbone (--backbone tiny)."
    )


class ClipRN50(nn.Module):
    """Frozen CLIP RN50: visual maps at strides 4, 8, 16, 32 and text (sentence, tokens, mask).

    ``allow_random=True`` builds the architecture with random weights (tests, shape checks only).
    """

    channels = (256, 512, 1024, 2048)
    text_width = 512
    text_dim = 1024

    def __init__(self, weights: str | os.PathLike | None = None, allow_random: bool = False):
        super().__init__()
        open_clip = _import_open_clip()
        if allow_random:
            model = open_clip.create_model(MODEL_NAME, pretrained=None)
        else:
            model = open_clip.create_model(MODEL_NAME, pretrained=str(find_weights(weights)))
        self.model = model.eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.tokenizer = open_clip.get_tokenizer(MODEL_NAME)
        self.register_buffer("mean", torch.tensor(MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(STD).view(1, 3, 1, 1), persistent=False)

    def train(self, mode: bool = True) -> ClipRN50:
        super().train(mode)
        self.model.eval()  # frozen: BatchNorm statistics stay CLIP's
        return self

    def tokenize(self, texts: list[str]) -> torch.Tensor:
        return self.tokenizer(texts)

    def image_maps(self, rgb01: torch.Tensor) -> list[torch.Tensor]:
        v = self.model.visual
        x = (rgb01 - self.mean) / self.std
        x = v.stem(x)
        maps = []
        for layer in (v.layer1, v.layer2, v.layer3, v.layer4):
            x = layer(x)
            maps.append(x)
        return maps

    def text(self, ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        m = self.model
        x = m.token_embedding(ids) + m.positional_embedding
        x = m.ln_final(m.transformer(x, attn_mask=m.attn_mask))
        eot = ids.argmax(dim=-1)  # the EOT token has the largest id
        proj = m.text_projection
        tokens = proj(x) if isinstance(proj, nn.Linear) else x @ proj
        sentence = tokens[torch.arange(ids.shape[0]), eot]
        pad = torch.arange(ids.shape[1]).unsqueeze(0) > eot.unsqueeze(1)
        return sentence, tokens, pad
