"""Shared components referenced by name and pinned by hash, not copied into a method's checkpoint.

A method that builds on a frozen shared part (the vision encoder) or starts from one (the language
model) records the part's name (``checkpoint_ref``) and the hash of its weights (``weights_sha``);
loading refuses a part whose weights changed since (``load_frozen_vision``).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from peria_agents import checkpoints
from peria_agents.components import component_io as io


def weights_sha(folder: str | os.PathLike, length: int = 16) -> str:
    """The sha256 (first ``length`` hex digits) of a checkpoint's ``model.safetensors``: a referenced
    frozen component must be this one."""
    h = hashlib.sha256()
    with open(Path(folder) / io.WEIGHTS_FILE, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:length]


def checkpoint_ref(folder: str | os.PathLike) -> str:
    """A checkpoint's name when it lies under a checkpoint root (portable), else its absolute folder."""
    path = Path(folder).resolve()
    for root in checkpoints.roots():
        try:
            return path.relative_to(root.resolve()).as_posix()
        except ValueError:
            continue
    return str(path)


def load_frozen_vision(ref: str, sha: str | None, device: str = "cpu"):
    """The vision encoder ``ref`` (name or folder), frozen; refused when its weights are not ``sha``."""
    from peria_agents.components.vision import VisionEncoder

    try:
        folder = checkpoints.resolve(ref, prefix="components")
    except checkpoints.CheckpointNotFound as exc:
        raise ValueError(f"vision encoder: {exc}") from None
    if sha and weights_sha(folder) != sha:
        raise ValueError(f"vision encoder {ref}: weights {weights_sha(folder)} are not the ones this model was trained on ({sha})")
    return VisionEncoder.load(folder, device).freeze()


def load_lm(ref: str | os.PathLike, device: str = "cpu"):
    """The shared language model (name or folder) to start from."""
    from peria_agents.components.language_model import LanguageModel

    try:
        folder = checkpoints.resolve(ref, prefix="components")
    except checkpoints.CheckpointNotFound as exc:
        raise ValueError(f"--lm: {exc}") from None
    return LanguageModel.load(folder, device)
