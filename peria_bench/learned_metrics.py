"""Plan metrics in the shared frozen vision encoder's space (issue 16 item 6), beside SSIM/PSNR/TF-IDF.

The paper scores plans with FID (Inception), CLIP image-text similarity and a sentence-embedding
similarity; none of those weights exist offline.  The project's own frozen encoder
(``components/<domain>/vision``, ``docs/components.md``) stands in, and the metrics are named for
what they are:

* ``text_cosine`` (Table 2): cosine of the text tower's embeddings of the planned and the
  ground-truth sub-instruction;
* ``image_text_cosine`` (Fig. 5a): cosine of the subgoal image's and the planned sub-instruction's
  embeddings (is the imagined picture what the words say?);
* ``encoder_frechet`` (Table 3): the Fréchet distance between Gaussians fitted to the encoder's
  pooled features of all planned subgoal images and of their ground-truth keyframes (``enc_pred`` /
  ``enc_gt`` per step, pooled over a task's steps by the summary).  Not FID: its values compare only
  under one encoder checkpoint, whose name and sha256 every scored step records (``encoder``).

A domain without a committed encoder is simply not scored this way (the keys are absent).
"""

from __future__ import annotations

import hashlib
from functools import lru_cache
from typing import Any

import numpy as np

FEATURE_DECIMALS = 4


@lru_cache(maxsize=4)
def encoder_for(domain: str) -> tuple[Any, str] | None:
    """The frozen encoder of a domain and its ``name@sha256[:12]``, or ``None`` when none is committed."""
    from peria_agents import checkpoints

    name = f"components/{domain}/vision"
    try:
        folder = checkpoints.resolve(name)
    except (FileNotFoundError, ValueError):
        return None
    import torch

    from peria_agents.components.vision import VisionEncoder

    torch.set_num_threads(1)
    enc = VisionEncoder.load(folder).freeze()
    sha = hashlib.sha256((folder / "model.safetensors").read_bytes()).hexdigest()[:12]
    return enc, f"{name}@{sha}"


def _image(img: np.ndarray):
    import torch

    a = np.ascontiguousarray(img)
    if a.dtype != np.uint8:
        a = np.clip(np.rint(a.astype(np.float32) * 255), 0, 255).astype(np.uint8)
    return torch.from_numpy(a).permute(2, 0, 1)[None]


def _fit(enc: Any, img: np.ndarray):
    """The image at the encoder's size (an integer multiple is pooled by the encoder itself)."""
    import torch.nn.functional as F

    x = _image(img)
    w, h = enc.cfg.image_size
    if x.shape[-1] % w or x.shape[-2] % h or x.shape[-1] // w != x.shape[-2] // h:
        x = F.interpolate(x.float() / 255.0, size=(h, w), mode="bilinear", align_corners=False)
    return x


def score_step(domain: str, subinstruction: str | None, gt_subinstruction: str | None,
               subgoal: np.ndarray | None, gt_image: np.ndarray | None) -> dict[str, Any]:
    """The learned metrics of one plan step (empty without a committed encoder for ``domain``)."""
    found = encoder_for(domain) if domain else None
    if found is None:
        return {}
    import torch

    enc, tag = found
    out: dict[str, Any] = {"encoder": tag}
    with torch.no_grad():
        text_emb = enc.text_embedding([subinstruction]) if subinstruction else None
        if text_emb is not None and gt_subinstruction:
            out["text_cosine"] = round(float((text_emb * enc.text_embedding([gt_subinstruction])).sum()), 6)
        if subgoal is not None:
            pooled = enc.encode_image(_fit(enc, subgoal))[1][0]
            out["enc_pred"] = [round(float(v), FEATURE_DECIMALS) for v in pooled]
            if text_emb is not None:
                img_emb = torch.nn.functional.normalize(enc.image_proj(pooled[None]), dim=-1)
                out["image_text_cosine"] = round(float((img_emb * text_emb).sum()), 6)
            if gt_image is not None:
                out["enc_gt"] = [round(float(v), FEATURE_DECIMALS) for v in enc.encode_image(_fit(enc, gt_image))[1][0]]
    return out


def frechet_of_steps(steps: list[dict[str, Any]]) -> float | None:
    """The encoder Fréchet distance of the steps that carry both feature vectors (``None`` under 2)."""
    pairs = [(s["enc_pred"], s["enc_gt"]) for s in steps if "enc_pred" in s and "enc_gt" in s]
    if len(pairs) < 2:
        return None
    import torch

    from peria_agents.components.metrics import frechet_distance

    a = torch.tensor([p for p, _ in pairs], dtype=torch.float64)
    b = torch.tensor([g for _, g in pairs], dtype=torch.float64)
    return float(frechet_distance(a, b))
