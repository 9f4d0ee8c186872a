"""Full-scale counterparts of the shared components, loaded from local folders only.

Nothing here downloads: every ``from_pretrained`` runs with ``local_files_only=True`` (and
``HF_HUB_OFFLINE=1`` is set for the call), from a folder that ``save_pretrained`` wrote (a hub
snapshot copied in by hand works the same).  A folder that lacks a file a loader needs fails with a
:class:`MissingWeights` naming the folder and the missing files.

* :func:`load_clip`: ``transformers.CLIPModel`` + its tokenizer (CLIP ViT-B/32 in the paper);
* :func:`load_causal_lm`: ``AutoModelForCausalLM`` + ``AutoTokenizer`` (Vicuna / LLaMA-class);
* :func:`load_instruct_pix2pix`: ``diffusers.StableDiffusionInstructPix2PixPipeline`` (UNet, VAE,
  CLIP text encoder, tokenizer, scheduler; no safety checker).

``device``: ``cpu``, ``cuda``, ``cuda:N`` or ``auto`` (checked by
:func:`peria_agents.training.resolve_device`).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

TOKENIZER_FILES = ("tokenizer.json", "vocab.json", "tokenizer.model", "vocab.txt")
WEIGHT_FILES = ("model.safetensors", "model.safetensors.index.json", "pytorch_model.bin", "pytorch_model.bin.index.json")
PIPELINE_PARTS = ("unet", "vae", "text_encoder", "tokenizer", "scheduler")


class MissingWeights(FileNotFoundError):
    """A local model folder lacks what a loader needs (the message names it)."""


@contextlib.contextmanager
def _offline() -> Iterator[None]:
    old = {k: os.environ.get(k) for k in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE")}
    os.environ.update({k: "1" for k in old})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _require(folder: str | os.PathLike, what: str, all_of: Sequence[str] = (), any_of: Sequence[Sequence[str]] = ()) -> Path:
    path = Path(folder).expanduser()
    if not path.is_dir():
        raise MissingWeights(f"{what}: no folder {path} (copy a save_pretrained/hub snapshot there; nothing is downloaded)")
    missing = [f for f in all_of if not (path / f).exists()]
    missing += [" or ".join(group) for group in any_of if not any((path / f).exists() for f in group)]
    if missing:
        raise MissingWeights(f"{what} at {path}: missing {', '.join(missing)}")
    return path


def _device(device: str) -> str:
    from peria_agents.training import resolve_device

    return resolve_device(device)


def load_clip(folder: str | os.PathLike, device: str = "cpu") -> tuple[Any, Any]:
    """(``CLIPModel`` in eval mode on ``device``, its tokenizer) from a local folder."""
    from transformers import AutoTokenizer, CLIPModel

    dev = _device(device)
    path = _require(folder, "CLIP", ["config.json"], [WEIGHT_FILES, TOKENIZER_FILES])
    with _offline():
        model = CLIPModel.from_pretrained(path, local_files_only=True)
        tok = AutoTokenizer.from_pretrained(path, local_files_only=True)
    return model.to(dev).eval(), tok


def load_causal_lm(folder: str | os.PathLike, device: str = "cpu", dtype: Any = None) -> tuple[Any, Any]:
    """(``AutoModelForCausalLM`` in eval mode on ``device``, ``AutoTokenizer``) from a local folder."""
    from transformers import AutoModelForCausalLM, AutoTokenizer

    dev = _device(device)
    path = _require(folder, "causal LM", ["config.json"], [WEIGHT_FILES, TOKENIZER_FILES])
    kw = {} if dtype is None else {"dtype": dtype}
    with _offline():
        model = AutoModelForCausalLM.from_pretrained(path, local_files_only=True, **kw)
        tok = AutoTokenizer.from_pretrained(path, local_files_only=True)
    return model.to(dev).eval(), tok


def load_instruct_pix2pix(folder: str | os.PathLike, device: str = "cpu", dtype: Any = None) -> Any:
    """``StableDiffusionInstructPix2PixPipeline`` on ``device`` from a local folder (no safety checker)."""
    from diffusers import StableDiffusionInstructPix2PixPipeline

    dev = _device(device)
    path = _require(folder, "InstructPix2Pix pipeline", ["model_index.json", *PIPELINE_PARTS])
    kw = {} if dtype is None else {"torch_dtype": dtype}
    with _offline():
        pipe = StableDiffusionInstructPix2PixPipeline.from_pretrained(
            path, local_files_only=True, safety_checker=None, feature_extractor=None, requires_safety_checker=False, **kw)
    pipe.set_progress_bar_config(disable=True)
    return pipe.to(dev)
