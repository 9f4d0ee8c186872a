"""The InstructPix2Pix stand-in: a ``diffusers`` ``UNet2DConditionModel`` in pixel space.

As in InstructPix2Pix (``timothybrooks/instruct-pix2pix``, ``ddpm_edit.py`` / ``edit_cli.py``):

* the image condition (the current keyframe) is concatenated to the noisy target on the input
  channels (``in_channels = 6``); the text condition (the sub-instruction) enters through
  cross-attention, here the token states of a small text encoder trained jointly;
* training is DDPM (``prediction_type``: epsilon as IP2P, or v / x0; the trainer uses v); each condition is dropped independently: with ``r ~ U(0, 1)``
  the text is nulled if ``r < 2u`` and the image if ``u <= r < 3u`` (``u = drop``, IP2P's 0.05:
  5 % text only, 5 % both, 5 % image only).  Null text = zero token states (MiniGPT-5 style), null
  image = zeros (IP2P zeroes the latent);
* ``target="residual"`` (default) diffuses half the change ``(next - current) / 2`` rather than
  the next image: consecutive keyframes differ in a few blocks, so "copy the input" is the
  diffusion's zero and the UNet spends its capacity on what moves (``"image"`` is IP2P's own);
* sampling is DDIM (``steps`` <= 20) with two-way classifier-free guidance, the three branches in
  one UNet call: ``e = e(0, 0) + s_T (e(I, T) - e(I, 0)) + s_I (e(I, 0) - e(0, 0))``.

Pixel space at ``image_size`` (default 32x24, the 128x96 keyframes pooled 4x4; 64x48 is the
actor's resolution) rather than a latent: no autoencoder to pretrain, and the cost at 32x24 is
already small.  The full-scale pipeline (SD-based IP2P) loads through
:func:`peria_agents.components.pretrained.load_instruct_pix2pix`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F

from peria_agents.components import component_io as io
from peria_agents.components.encoders import TextEncoder, TextEncoderConfig
from peria_agents.components.vision import prepare_images

COMPONENT = "image-editor"


@dataclass
class EditorConfig:
    component: str = COMPONENT
    image_size: tuple[int, int] = (32, 24)  # (W, H); both multiples of 4
    block_out_channels: tuple[int, ...] = (32, 64, 64)
    layers_per_block: int = 1
    attention_head_dim: int = 8
    text_dim: int = 64
    text_layers: int = 2
    text_heads: int = 4
    max_len: int = 48
    vocab_size: int = 0
    train_timesteps: int = 1000
    drop: float = 0.05
    target: str = "residual"  # "residual": diffuse (next - current) / 2; "image": the next keyframe itself (IP2P)
    #: what the UNet predicts: "epsilon" (DDPM, IP2P), "v_prediction" (Salimans & Ho) or "sample" (x0).
    #: The trainer's default is v_prediction: with a sparse residual target, epsilon's x0 estimate at high
    #: noise is the noise error times sqrt(1 - abar) / sqrt(abar) (x150 at t = 999), and sampling failed
    #: (held-out SSIM 0.28 against copy-the-input 0.94 after 1000 steps, docs/components.md)
    prediction_type: str = "epsilon"
    #: a vision-encoder checkpoint (name or folder) whose frozen, image-aligned text tower encodes the
    #: sub-instruction (a trainable linear map takes its token states to ``text_dim``), as IP2P keeps
    #: SD's frozen CLIP text encoder; empty: the editor's own text encoder, trained from scratch
    text_tower: str = ""
    text_tower_sha: str = ""  # the tower's weights hash (``pinned.weights_sha``), checked on load
    #: the residual target is multiplied by this (and x0 clipped to +-it): a residual's std is ~0.02
    #: (most pixels do not change), so at scale 1 the change is buried in the noise until late steps
    residual_scale: float = 1.0
    #: the loss on the pixels that change between the keyframes (any channel by more than 0.05 in [0, 1],
    #: dilated by one pixel) is weighted ``1 + change_weight``: they are ~3 % of a 32x24 image, so an
    #: unweighted MSE is nearly minimised by copying the input
    change_weight: float = 0.0
    extras: dict = None

    def __post_init__(self):
        self.image_size = tuple(self.image_size)
        self.block_out_channels = tuple(self.block_out_channels)
        self.extras = dict(self.extras or {})
        if not self.residual_scale > 0:
            raise ValueError(f"residual_scale must be positive, got {self.residual_scale}")
        if not self.change_weight >= 0:
            raise ValueError(f"change_weight must be >= 0, got {self.change_weight}")
        if self.target not in ("residual", "image"):
            raise ValueError(f"target must be 'residual' or 'image', got {self.target!r}")
        if self.prediction_type not in ("epsilon", "v_prediction", "sample"):
            raise ValueError(f"prediction_type must be epsilon, v_prediction or sample, got {self.prediction_type!r}")
        f = 2 ** (len(self.block_out_channels) - 1)
        if self.image_size[0] % f or self.image_size[1] % f:
            raise ValueError(f"image_size {self.image_size} must be a multiple of {f}")

    @classmethod
    def tiny(cls, vocab_size: int) -> EditorConfig:
        return cls(image_size=(16, 12), block_out_channels=(16, 32), attention_head_dim=8, text_dim=16, text_layers=1,
                   text_heads=2, max_len=32, vocab_size=vocab_size)

    def unet(self):
        from diffusers import UNet2DConditionModel

        n = len(self.block_out_channels)
        down = ("DownBlock2D",) + ("CrossAttnDownBlock2D",) * (n - 1)
        up = ("CrossAttnUpBlock2D",) * (n - 1) + ("UpBlock2D",)
        return UNet2DConditionModel(sample_size=(self.image_size[1], self.image_size[0]), in_channels=6, out_channels=3,
                                    down_block_types=down, up_block_types=up, block_out_channels=self.block_out_channels,
                                    layers_per_block=self.layers_per_block, cross_attention_dim=self.text_dim,
                                    attention_head_dim=self.attention_head_dim,
                                    norm_num_groups=min(8, self.block_out_channels[0]))


def frozen_text_tower(cfg: EditorConfig, tokenizer: Any) -> nn.Module:
    """The frozen text tower of the vision encoder ``cfg.text_tower`` (its weights must hash to
    ``cfg.text_tower_sha`` when that is set; it is set to theirs when empty)."""
    from peria_agents.components.pinned import load_frozen_vision, weights_sha

    vision = load_frozen_vision(cfg.text_tower, cfg.text_tower_sha or None)
    if vision.tokenizer.fingerprint() != tokenizer.fingerprint():
        raise ValueError(f"text tower {cfg.text_tower}: its tokenizer ({vision.tokenizer.fingerprint()}) is not the "
                         f"editor's ({tokenizer.fingerprint()})")
    if not cfg.text_tower_sha:
        from peria_agents import checkpoints

        cfg.text_tower_sha = weights_sha(checkpoints.resolve(cfg.text_tower, prefix="components"))
    tower = vision.text_tower.eval()
    for p in tower.parameters():
        p.requires_grad_(False)
    return tower


def change_mask(before: torch.Tensor, after: torch.Tensor, threshold: float = 0.1) -> torch.Tensor:
    """``[B, 1, H, W]`` 1.0 where any channel of two images in [-1, 1] differs by more than
    ``threshold`` (0.05 in [0, 1]), dilated by one pixel; else 0.0."""
    changed = ((after - before).abs().amax(1, keepdim=True) > threshold).float()
    return F.max_pool2d(changed, 3, stride=1, padding=1)


def cfg_drop_masks(n: int, drop: float, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """IP2P's independent drops: (text kept [n], image kept [n]) from one ``r ~ U(0, 1)`` per item."""
    r = torch.rand(n, generator=generator)
    keep_text = ~(r < 2 * drop)
    keep_image = ~((r >= drop) & (r < 3 * drop))
    return keep_text, keep_image


class ImageEditor(io.Checkpointed, nn.Module):
    """(keyframe, sub-instruction) -> next keyframe; see the module docstring."""

    COMPONENT = COMPONENT
    CONFIG = EditorConfig

    def __init__(self, cfg: EditorConfig, tokenizer: Any):
        super().__init__()
        from diffusers import DDPMScheduler

        if cfg.vocab_size != len(tokenizer):
            raise ValueError(f"config vocab_size {cfg.vocab_size} != tokenizer size {len(tokenizer)}")
        self.cfg, self.tokenizer = cfg, tokenizer
        self.unet = cfg.unet()
        self._tower: list[nn.Module] = []  # the frozen text tower, held outside the module tree (not saved)
        if cfg.text_tower:
            tower = frozen_text_tower(cfg, tokenizer)
            self._tower.append(tower)
            self.text = nn.Linear(tower.dim, cfg.text_dim)
        else:
            self.text = TextEncoder(TextEncoderConfig(cfg.vocab_size, cfg.text_dim, cfg.text_layers, cfg.text_heads, cfg.max_len))
        self.scheduler = DDPMScheduler(num_train_timesteps=cfg.train_timesteps, beta_schedule="linear", clip_sample=True,
                                       clip_sample_range=self.bound,
                                       prediction_type=cfg.prediction_type)

    @property
    def device(self) -> torch.device:
        return next(self.unet.parameters()).device

    def images(self, x: torch.Tensor) -> torch.Tensor:
        return prepare_images(x, self.cfg.image_size).to(self.device)

    def text_states(self, texts: Sequence[str]) -> torch.Tensor:
        return self.token_states(self.tokenizer(list(texts), max_len=self.cfg.max_len))

    def token_states(self, ids: torch.Tensor) -> torch.Tensor:
        """``[B, L, text_dim]`` cross-attention states of token ids: the editor's own text encoder, or
        the frozen text tower followed by the trainable map (a planner's instruction ids too)."""
        ids = ids.to(self.device)
        if not self._tower:
            return self.text(ids)[1]
        tower = self._tower[0].to(self.device)
        with torch.no_grad():
            states = tower(ids)[1]
        return self.text(states)

    def condition(self, texts: Sequence[str] | None = None, states: torch.Tensor | None = None) -> torch.Tensor:
        """The cross-attention condition ``[B, L, text_dim]``: the sub-instruction's token states, or
        ``states`` given directly (a planner's own condition: PERIA's projected ``[IMG]`` states,
        CoTDiffusion's instruction + progress tokens)."""
        if (texts is None) == (states is None):
            raise ValueError("give exactly one of texts and states")
        if states is None:
            return self.text_states(texts)
        if states.dim() != 3 or states.shape[-1] != self.cfg.text_dim:
            raise ValueError(f"condition states must be [B, L, {self.cfg.text_dim}], got {tuple(states.shape)}")
        return states.to(self.device)

    def draws(self, n: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
        """One batch's randomness (drops, timesteps, noise) for ``n`` items, drawn in a fixed order from
        ``generator``; a data-parallel rank draws the global batch's and takes its rows."""
        keep_text, keep_image = cfg_drop_masks(n, self.cfg.drop, generator)
        t = torch.randint(0, self.cfg.train_timesteps, (n,), generator=generator)
        w, h = self.cfg.image_size
        noise = torch.randn((n, 3, h, w), generator=generator)
        return {"keep_text": keep_text, "keep_image": keep_image, "t": t, "noise": noise}

    def loss(self, before: torch.Tensor, texts: Sequence[str] | None, after: torch.Tensor,
             generator: torch.Generator | None = None, draws: dict[str, torch.Tensor] | None = None,
             states: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """DDPM epsilon MSE with the IP2P drops; randomness from ``draws`` or else ``generator`` (CPU).

        The condition is ``texts`` or ``states`` (:meth:`condition`); gradient flows into ``states``.
        Also returns ``pred_image``: the one-step estimate of the edited image in [0, 1] from the
        predicted noise (differentiable; what a consistency loss can score without sampling)."""
        before_img, after_img = self.images(before), self.images(after)
        x0 = self.to_target(after_img, before_img)
        d = draws if draws is not None else self.draws(x0.shape[0], generator)
        keep_text, keep_image, t, noise = d["keep_text"], d["keep_image"], d["t"], d["noise"].to(self.device)
        xt = self.scheduler.add_noise(x0, noise, t.to(self.device))
        cond = before_img * keep_image.to(self.device).view(-1, 1, 1, 1)
        states = self.condition(texts, states) * keep_text.to(self.device).view(-1, 1, 1)
        pred = self.unet(torch.cat([xt, cond], 1), t.to(self.device), encoder_hidden_states=states).sample
        abar = self.scheduler.alphas_cumprod.to(self.device)[t.to(self.device)].view(-1, 1, 1, 1)
        kind = self.cfg.prediction_type
        target = noise if kind == "epsilon" else abar.sqrt() * noise - (1 - abar).sqrt() * x0 if kind == "v_prediction" else x0
        x0_hat = self.x0_estimate(pred, xt, t.to(self.device))
        image = (self.from_target(x0_hat.clamp(-self.bound, self.bound), before_img).clamp(-1, 1) + 1) / 2
        if not self.cfg.change_weight:
            return {"loss": F.mse_loss(pred, target), "pred_image": image}
        weight = 1 + self.cfg.change_weight * change_mask(before_img, after_img)
        return {"loss": (weight * (pred - target) ** 2).mean(), "pred_image": image}

    def x0_estimate(self, pred: torch.Tensor, xt: torch.Tensor, t: torch.Tensor | int) -> torch.Tensor:
        """The clean target implied by the UNet's output ``pred`` at ``xt``, timestep(s) ``t``."""
        abar = self.scheduler.alphas_cumprod.to(self.device)[torch.as_tensor(t, device=self.device)]
        abar = abar.view(-1, 1, 1, 1) if abar.dim() else abar
        if self.cfg.prediction_type == "epsilon":
            return (xt - (1 - abar).sqrt() * pred) / abar.sqrt()
        if self.cfg.prediction_type == "v_prediction":
            return abar.sqrt() * xt - (1 - abar).sqrt() * pred
        return pred

    def _three(self, x: torch.Tensor, t: Any, c3: torch.Tensor, s3: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """The UNet's three branches (image + text, image, neither) in one call."""
        return self.unet(torch.cat([x.repeat(3, 1, 1, 1), c3], 1), t, encoder_hidden_states=s3).sample.chunk(3)

    def _guided(self, x: torch.Tensor, t: Any, c3: torch.Tensor, s3: torch.Tensor, text_scale: float,
                image_scale: float) -> torch.Tensor:
        """IP2P's two-way CFG over :meth:`_three`."""
        e_full, e_img, e_none = self._three(x, t, c3, s3)
        return e_none + text_scale * (e_full - e_img) + image_scale * (e_img - e_none)

    def _branches(self, cond: torch.Tensor, texts: Sequence[str] | None,
                  states: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        states = self.condition(texts, states)
        zeros_s, zeros_c = torch.zeros_like(states), torch.zeros_like(cond)
        return torch.cat([cond, cond, zeros_c]), torch.cat([states, zeros_s, zeros_s])

    @torch.no_grad()
    def edit_mask(self, before: torch.Tensor, texts: Sequence[str] | None = None, text_scale: float = 5.0,
                  image_scale: float = 1.5, seed: int = 0, states: torch.Tensor | None = None, threshold: float = 0.5,
                  samples: int = 4, strength: float = 0.5, reference: str = "unchanged") -> torch.Tensor:
        """DiffEdit's automatic mask (Couairon et al. 2022, §3.1), ``[B, 1, h, w]`` in {0, 1}: the
        unchanged keyframe's target is noised to ``strength`` of the schedule ``samples`` times; the
        mean over draws and channels of a contrast is scaled to [0, 1] per image and cut at
        ``threshold``.  ``reference="unchanged"`` (the default, measured best for the goal actor in
        docs/components.md) contrasts the guided estimate of the clean target with the unchanged
        target, i.e. everything the editor would alter; ``"text"`` is DiffEdit's own contrast, the noise estimate with the
        condition against the one without it (both given the keyframe: IP2P's ``e(I, T) - e(I, 0)``),
        i.e. where the words change the prediction."""
        if not 0 < strength < 1 or not 0 < threshold < 1 or samples < 1:
            raise ValueError(f"need 0 < strength, threshold < 1 and samples >= 1, got {strength}, {threshold}, {samples}")
        if reference not in ("text", "unchanged"):
            raise ValueError(f"reference must be 'text' or 'unchanged', got {reference!r}")
        cond = self.images(before)
        src = self.to_target(cond, cond)
        c3, s3 = self._branches(cond, texts, states)
        t = torch.tensor(int(strength * self.cfg.train_timesteps), device=self.device)
        g = torch.Generator().manual_seed(seed)
        diff = torch.zeros_like(cond[:, :1])
        for _ in range(samples):
            xt = self.scheduler.add_noise(src, torch.randn(cond.shape, generator=g).to(self.device), t)
            if reference == "text":
                e_full, e_img, _ = self._three(xt, t, c3, s3)
                change = e_full - e_img
            else:
                change = self.x0_estimate(self._guided(xt, t, c3, s3, text_scale, image_scale), xt, t).clamp(-self.bound, self.bound) - src
            diff += change.abs().mean(1, keepdim=True) / samples
        peak = diff.flatten(1).amax(1).clamp_min(1e-8).view(-1, 1, 1, 1)
        return (diff / peak > threshold).float()

    @torch.no_grad()
    def edit(self, before: torch.Tensor, texts: Sequence[str] | None = None, steps: int = 20, text_scale: float = 5.0,
             image_scale: float = 1.5, seed: int = 0, states: torch.Tensor | None = None,
             mask: torch.Tensor | None = None, mask_threshold: float | None = None,
             mask_reference: str = "unchanged", ensemble: int = 1) -> torch.Tensor:
        """DDIM sampling with two-way CFG; returns float images in [0, 1] at ``image_size``.
        The condition is ``texts`` or ``states`` (:meth:`condition`).  With a ``mask`` ``[B, 1, h, w]``,
        or ``mask_threshold`` (DiffEdit's own mask, :meth:`edit_mask` with ``mask_reference``, the
        same guidance and seed), the sample outside the mask is replaced after every step by the unchanged keyframe's
        target noised to that step, as DiffEdit and Blended Latent Diffusion do, so the result
        equals the keyframe outside the mask.  ``ensemble`` > 1 draws that many samples (seeds
        ``seed``, ``seed + 1``, ...; one mask for all) and returns their mean, as Marigold ensembles
        its diffusion depth maps: an estimate of the conditional mean, blurrier where the draws disagree."""
        if not 1 <= steps <= 1000:
            raise ValueError(f"steps must be in 1..1000, got {steps}")
        if ensemble < 1:
            raise ValueError(f"ensemble must be >= 1, got {ensemble}")
        if mask is None and mask_threshold is not None:
            mask = self.edit_mask(before, texts, text_scale, image_scale, seed, states, threshold=mask_threshold,
                                  reference=mask_reference)
        cond = self.images(before)
        if mask is not None and mask.shape != (cond.shape[0], 1, *cond.shape[2:]):
            raise ValueError(f"mask must be {(cond.shape[0], 1, *cond.shape[2:])}, got {tuple(mask.shape)}")
        c3, s3 = self._branches(cond, texts, states)
        x = torch.stack([self._sample(cond, c3, s3, steps, text_scale, image_scale, seed + k, mask)
                         for k in range(ensemble)]).mean(0)
        return ((self.from_target(x, cond).clamp(-1, 1) + 1) / 2).cpu()

    def _sample(self, cond: torch.Tensor, c3: Any, s3: Any, steps: int, text_scale: float, image_scale: float, seed: int,
                mask: torch.Tensor | None) -> torch.Tensor:
        """One DDIM draw of the target (clamped to +-:attr:`bound`), see :meth:`edit`."""
        from diffusers import DDIMScheduler

        ddim = DDIMScheduler.from_config(self.scheduler.config)
        ddim.set_timesteps(steps)
        g = torch.Generator().manual_seed(seed)
        x = torch.randn(cond.shape, generator=g).to(self.device)
        if mask is not None:
            mask, src, noise = mask.to(self.device), self.to_target(cond, cond), x.clone()
        for i, t in enumerate(ddim.timesteps):
            x = ddim.step(self._guided(x, t, c3, s3, text_scale, image_scale), t, x, eta=0.0).prev_sample
            if mask is not None:
                last = i + 1 == len(ddim.timesteps)
                keep = src if last else self.scheduler.add_noise(src, noise, ddim.timesteps[i + 1])
                x = mask * x + (1 - mask) * keep
        return x.clamp(-self.bound, self.bound)

    @property
    def bound(self) -> float:
        """The range of the diffused target: +-1 for images, +-``residual_scale`` for residuals."""
        return self.cfg.residual_scale if self.cfg.target == "residual" else 1.0

    def to_target(self, after: torch.Tensor, before: torch.Tensor) -> torch.Tensor:
        """What is diffused, within +-:attr:`bound`: the next image, or half its difference to the
        current one times ``residual_scale``."""
        return (after - before) * (self.cfg.residual_scale / 2) if self.cfg.target == "residual" else after

    def from_target(self, x: torch.Tensor, before: torch.Tensor) -> torch.Tensor:
        return before + x * (2 / self.cfg.residual_scale) if self.cfg.target == "residual" else x



@torch.no_grad()
def evaluate_edits(editor: ImageEditor, before: torch.Tensor, texts: Sequence[str], after: torch.Tensor,
                   steps: int = 20, batch: int = 16, encoder: Any = None, **guidance: float | str | None) -> dict[str, float]:
    """SSIM, PSNR (and, with a vision ``encoder``, the encoder Fréchet distance) of the edits and of
    the "copy the input" baseline, both against the ground-truth next keyframe, plus seconds per sample."""
    import time

    from peria_agents.components import metrics

    gt = (editor.images(after).cpu() + 1) / 2
    copy = (editor.images(before).cpu() + 1) / 2
    t0 = time.perf_counter()
    pred = torch.cat([editor.edit(before[s:s + batch], texts[s:s + batch], steps=steps, seed=s, **guidance)
                      for s in range(0, len(texts), batch)])
    sec = (time.perf_counter() - t0) / max(1, len(texts))
    out = {"seconds_per_sample": sec, "n": float(len(texts))}
    for name, imgs in (("editor", pred), ("copy", copy)):
        out[f"{name}_ssim"] = float(metrics.ssim(imgs, gt).mean())
        out[f"{name}_psnr"] = float(metrics.psnr(imgs, gt).mean())
        if encoder is not None:
            out[f"{name}_frechet"] = metrics.encoder_frechet_distance(encoder, imgs, gt)
    return out
