"""PERIA's MLLM at CPU scale: perceive (image -> text), reason (next sub-instruction), imagine (K ``[IMG]``
tokens -> the image editor's condition -> the subgoal image).

* **Perceive.** The shared vision encoder (frozen) gives 48 patch tokens x 128 per 64x48 keyframe;
  an MLP input projector ``W`` maps them to the LM width (256) and they replace the ``<img>``
  placeholders of the prompt (one ``<img>`` id per visual token, LLaVA-style).  A multimodal
  (VIMA) prompt's pictures go where its ``{placeholders}`` stand, each pooled 2 x 2 to 12 tokens
  (``prompt_pool``, :mod:`peria_agents.components.prompt_images`).
* **Reason.** The shared GPT-2 (``components/<domain>/lm``, 3.4M parameters, *fully* fine-tuned:
  LoRA exists, :meth:`LanguageModel.add_lora`, but adapters on a 3.4M model save nothing) reads
  ``<bos> <img>x48 instruction <sep> step_1 <sep> ... step_t <sep>`` and generates step t+1.
* **Imagine.** After the sub-instruction the model emits ``[IMG0] .. [IMG{K-1}]`` (forced at
  inference, GILL); their last-layer hidden states plus their input embeddings (GILL's ``w + h``)
  go through the output projector ``R`` (a small encoder-decoder transformer with L learnable
  queries, GILL / MiniGPT-5) to ``U`` [B, L, editor.cfg.text_dim], which replaces the editor's
  text condition (``editor.loss(..., states=U)``, ``editor.edit(..., states=U)``).
* **Losses** (stage 2, :meth:`PERIA.plan_loss`): LM cross-entropy on the sub-instruction and the
  ``[IMG]`` tokens; the editor's denoising loss back-propagated through ``R`` into the LM; the
  consistency loss ``1 - cos`` between the frozen vision encoder's embedding of the editor's
  one-step ``pred_image`` and its text tower's embedding of the sub-instruction (weighted by
  ``alpha_bar_t``, where the one-step estimate means something, methods.md 7.4); and GILL's
  alignment MSE between ``U`` and the frozen editor's own text states of the sub-instruction.

The vision encoder and the image editor stay frozen and are *referenced* by the checkpoint (name or
folder, with a digest of their weights that loading checks), not copied: the checkpoint holds the
fine-tuned LM, ``W`` and ``R`` (``config.json`` tagged ``peria``, ``model.safetensors``,
``tokenizer.json``).  ``img_tokens = 0`` is the language-only ablation (no ``[IMG]``, no editor).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from peria_agents.components import component_io as io
from peria_agents.components import defaults, prompt_images
from peria_agents.components.image_editor import ImageEditor
from peria_agents.components.language_model import LanguageModel, LMConfig, pad_batch
from peria_agents.components.pinned import weights_sha
from peria_agents.components.vision import VisionEncoder

COMPONENT = "peria"
MAX_IMG_TOKENS = 32  # GILL and the paper use 8


@dataclass
class PERIAConfig:
    component: str = COMPONENT
    vision: str = defaults.VISION  # the frozen vision encoder (checkpoint name or folder)
    editor: str = defaults.EDITOR  # the frozen image editor; "" with img_tokens = 0
    vision_digest: str = ""  # sha256[:16] of its model.safetensors (checked on load)
    editor_digest: str = ""
    lm: dict = None  # LMConfig fields of the fine-tuned GPT-2
    proj_hidden: int = 256  # W: Linear(vision dim -> hidden) - GELU - Linear(hidden -> LM width)
    #: W reads each patch token as [LN(token - image mean), LN(image mean)] (2 x vision dim) instead
    #: of the raw token, whose image-level part is ~99 % of it (cos 0.987 between two patches of a
    #: keyframe): the spatial residual and the scene each get a unit scale (False: the checkpoints
    #: before 2026-12-21, eighth session)
    visual_split: bool = False
    img_tokens: int = 4  # K (0: language only); beyond the shared tokenizer's [IMG0..3] PERIA appends its own
    out_dim: int = 128  # R: width, heads, encoder = decoder layers; queries = L = editor.cfg.max_len
    out_heads: int = 4
    out_layers: int = 2
    queries: int = 48
    image_weight: float = 1.0  # stage-2 loss weights (PERIA sums its losses unweighted)
    consistency_weight: float = 1.0
    align_weight: float = 1.0
    max_new_tokens: int = 40
    edit_steps: int = 10  # DDIM steps of the subgoal image at inference
    text_scale: float = 5.0
    image_scale: float = 1.5
    prompt_pool: int = 2  # a prompt picture's patch tokens are average-pooled this many per side
    #: positions kept for the answer when planning: older steps of the history are left out beyond
    #: that (0, the checkpoints before 2026-12-21: never, a full prompt plans nothing)
    plan_room: int = 0
    extras: dict = None

    def __post_init__(self):
        self.lm = dict(self.lm or {})
        self.extras = dict(self.extras or {})
        if not 0 <= self.img_tokens <= MAX_IMG_TOKENS:
            raise ValueError(f"img_tokens must be 0 (language only) .. {MAX_IMG_TOKENS}, got {self.img_tokens}")
        if self.img_tokens and not self.editor:
            raise ValueError("img_tokens > 0 needs an image editor")


def resolve_component(ref: str) -> Path:
    from peria_agents.checkpoints import resolve

    return resolve(ref, prefix="components")


class OutputProjector(nn.Module):
    """R: K states [B, K, in_dim] -> U [B, L, out] through an encoder-decoder transformer whose
    decoder input is L learnable queries (GILL's ``gill_mapper``, MiniGPT-5's mapping)."""

    def __init__(self, in_dim: int, d: int, heads: int, layers: int, queries: int, out: int):
        super().__init__()
        self.inp = nn.Linear(in_dim, d)
        enc = nn.TransformerEncoderLayer(d, heads, 4 * d, 0.0, batch_first=True, norm_first=True, activation="gelu")
        dec = nn.TransformerDecoderLayer(d, heads, 4 * d, 0.0, batch_first=True, norm_first=True, activation="gelu")
        self.encoder = nn.TransformerEncoder(enc, layers, norm=nn.LayerNorm(d), enable_nested_tensor=False)
        self.decoder = nn.TransformerDecoder(dec, layers, norm=nn.LayerNorm(d))
        self.queries = nn.Parameter(torch.randn(1, queries, d) * 0.02)
        self.out = nn.Linear(d, out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        memory = self.encoder(self.inp(x))
        return self.out(self.decoder(self.queries.expand(x.shape[0], -1, -1), memory))


class PERIA(nn.Module):
    """The MLLM; trainable modules are ``lm``, ``in_proj`` and ``out_proj``, the frozen vision encoder
    and editor are held outside the module tree (not saved, not optimised)."""

    def __init__(self, cfg: PERIAConfig, lm: LanguageModel, vision: VisionEncoder, editor: ImageEditor | None):
        super().__init__()
        tok = lm.tokenizer
        for name, other in (("vision encoder", vision), ("image editor", editor)):
            if other is not None and not tok.extends(other.tokenizer):
                raise ValueError(f"the {name} reads another tokenizer than the language model")
        if cfg.img_tokens > tok.n_img:
            raise ValueError(f"img_tokens {cfg.img_tokens} > the tokenizer's {tok.n_img} [IMG] tokens")
        if cfg.img_tokens and editor is None:
            raise ValueError("img_tokens > 0 needs an image editor")
        self.cfg, self.tokenizer = cfg, tok
        cfg.lm = asdict(lm.cfg)
        self.lm = lm
        d = lm.cfg.n_embd
        w_in = vision.cfg.dim * (2 if cfg.visual_split else 1)
        self.in_proj = nn.Sequential(nn.Linear(w_in, cfg.proj_hidden), nn.GELU(), nn.Linear(cfg.proj_hidden, d))
        if cfg.img_tokens:
            cfg.queries = editor.cfg.max_len
            self.out_proj = OutputProjector(d, cfg.out_dim, cfg.out_heads, cfg.out_layers, cfg.queries, editor.cfg.text_dim)
        object.__setattr__(self, "vision", vision.freeze())
        if editor is not None:
            editor.requires_grad_(False)
            editor.eval()
        object.__setattr__(self, "editor", editor)
        self.n_patches = vision.image_tower.n_patches
        w_, h_ = vision.cfg.image_size
        self.grid = (w_ // vision.cfg.patch, h_ // vision.cfg.patch)
        pw, ph = prompt_images.pooled_grid(self.grid, cfg.prompt_pool)
        self.asset_slots = pw * ph
        self.img_ids = tok.img_ids[: cfg.img_tokens]

    # ------------------------------------------------------------------ building and files
    @classmethod
    def build(cls, cfg: PERIAConfig, lm: str | Path | LanguageModel, device: str = "cpu") -> PERIA:
        """A fresh model: ``lm`` (a pretrained LM folder/name or model) and the components ``cfg`` names."""
        if not isinstance(lm, LanguageModel):
            lm = LanguageModel.load(resolve_component(str(lm)), device)
        if cfg.img_tokens > lm.tokenizer.n_img:  # K = 8: [IMG4..7] appended to PERIA's copy (GILL's way)
            lm = lm.with_tokenizer(lm.tokenizer.with_img_tokens(cfg.img_tokens))
        vision = VisionEncoder.load(resolve_component(cfg.vision), device)
        cfg.vision_digest = weights_sha(resolve_component(cfg.vision))
        editor = None
        if cfg.img_tokens:
            editor = ImageEditor.load(resolve_component(cfg.editor), device)
            cfg.editor_digest = weights_sha(resolve_component(cfg.editor))
        return cls(cfg, lm, vision, editor).to(device)

    def save(self, folder: str | Path, metadata: dict[str, str] | None = None) -> Path:
        return io.save_checkpoint(folder, self.cfg, self, self.tokenizer, metadata)

    @classmethod
    def load(cls, folder: str | Path, device: str = "cpu", editor: str | None = None) -> PERIA:
        """A saved model; ``editor``: another frozen editor of the same shape (stage 2 may start from a
        stage-1 checkpoint trained before the final editor existed; stage 1 never uses the editor)."""
        d, fp = io.split_config(io.read_config(folder, COMPONENT))
        cfg = io.config_from_dict(PERIAConfig, d)
        if editor is not None and cfg.img_tokens:
            cfg.editor, cfg.editor_digest = editor, weights_sha(resolve_component(editor))
        lm_cfg = io.config_from_dict(LMConfig, cfg.lm)
        tok = io.load_tokenizer(folder, fp, lm_cfg.n_positions)
        parts = [("vision", cfg.vision, cfg.vision_digest)] + ([("editor", cfg.editor, cfg.editor_digest)] if cfg.img_tokens else [])
        for what, ref, want in parts:
            got = weights_sha(resolve_component(ref))
            if want and got != want:
                raise ValueError(f"{folder}: the {what} {ref} has changed since PERIA was trained ({got} != {want})")
        vision = VisionEncoder.load(resolve_component(cfg.vision), device)
        editor = ImageEditor.load(resolve_component(cfg.editor), device) if cfg.img_tokens else None
        model = cls(cfg, LanguageModel(lm_cfg, tok), vision, editor)
        return io.load_weights(model, folder, device).to(device)

    @property
    def device(self) -> torch.device:
        return self.lm.device

    # ------------------------------------------------------------------ token sequences
    def slots(self, n_images: int) -> list[int]:
        return [self.tokenizer.img_id] * (n_images * self.n_patches)

    def perceive_ids(self, n_images: int, prompt: str, target: str) -> tuple[list[int], int]:
        """(``<bos> <img>.. prompt <sep> target <eos>``, where the target starts), truncated to the LM's length."""
        tok = self.tokenizer
        head = [tok.bos_id, *self.slots(n_images), *tok.encode(prompt, bos=False, eos=False), tok.sep_id]
        ids = (head + tok.encode(target, bos=False, eos=True))[: self.lm.cfg.n_positions]
        return ids, len(head)

    def plan_prompt(self, instruction: str, previous: Sequence[str], room: int = 0) -> list[int]:
        """``<bos> <img>x48 instruction <sep> step_1 <sep> ... step_t <sep>``; each ``{placeholder}`` of
        a multimodal instruction becomes ``asset_slots`` ``<img>`` slots (its picture's tokens).  The
        oldest steps are left out until ``room`` positions remain for the answer (a long VIMA prompt
        with eight pictures and eight steps; Blocks&Bowls and Letters plans always fit)."""
        tok = self.tokenizer
        ids = [tok.bos_id, *self.slots(1)]
        for piece in prompt_images.pieces(instruction):
            ids += [tok.img_id] * self.asset_slots if piece is None else tok.encode(piece, bos=False, eos=False)
        ids.append(tok.sep_id)
        steps = [tok.encode(s, bos=False, eos=False) + [tok.sep_id] for s in previous]
        while steps and len(ids) + sum(map(len, steps)) + room > self.lm.cfg.n_positions:
            steps.pop(0)
        return ids + [i for s in steps for i in s]

    def plan_ids(self, instruction: str, previous: Sequence[str], target: str) -> tuple[list[int], int]:
        """(prompt + ``target [IMG0..K-1] <eos>``, where the target starts); refuses a prompt that
        leaves no room for the target even without history."""
        answer = self.tokenizer.encode(target, bos=False, eos=False) + self.img_ids + [self.tokenizer.eos_id]
        head = self.plan_prompt(instruction, previous, room=len(answer))
        ids = head + answer
        if len(ids) > self.lm.cfg.n_positions:
            raise ValueError(f"plan prompt of {len(ids)} tokens > the LM's {self.lm.cfg.n_positions}")
        return ids, len(head)

    def collate(self, seqs: Sequence[tuple[list[int], int]]) -> dict[str, torch.Tensor]:
        """ids, attention mask and labels (-100 outside the targets) of (ids, target start) pairs."""
        ids, mask = pad_batch([s for s, _ in seqs], self.lm.cfg.n_positions)
        labels = ids.masked_fill(mask == 0, -100)
        for i, (_, start) in enumerate(seqs):
            labels[i, :start] = -100
        return {"ids": ids.to(self.device), "mask": mask.to(self.device), "labels": labels.to(self.device)}

    # ------------------------------------------------------------------ forward
    @torch.no_grad()
    def visual(self, images: torch.Tensor) -> torch.Tensor:
        """Frozen patch tokens [B, 48, 128] of keyframes (uint8 or [0, 1], [B, 3, H, W]); with
        ``visual_split`` [B, 48, 256]: each token's residual from its image's mean, and that mean,
        each layer-normed (no parameters: still the frozen side)."""
        v = self.vision.encode_image(images)[0]
        if not self.cfg.visual_split:
            return v
        g = v.mean(1, keepdim=True)
        shape = v.shape[-1:]
        return torch.cat([nn.functional.layer_norm(v - g, shape), nn.functional.layer_norm(g, shape).expand_as(v)], -1)

    def plan_visual(self, keyframe: torch.Tensor, assets: torch.Tensor | None = None) -> torch.Tensor:
        """One plan row's visual tokens [48 + n * asset_slots, d], in slot order: the keyframe's
        [48, d], then each prompt picture's [48, d] pooled (``assets`` [n, 48, d], occurrence order)."""
        if assets is None or assets.shape[0] == 0:
            return keyframe
        pooled = prompt_images.pool(assets, self.grid, self.cfg.prompt_pool)
        return torch.cat([keyframe, pooled.reshape(-1, keyframe.shape[-1])])

    def forward_tokens(self, ids: torch.Tensor, mask: torch.Tensor, visual: torch.Tensor | None
                       ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(logits, last hidden states, input embeddings); ``visual`` [N, 48, dim] fills the ``<img>``
        slots in row-major order (N = the number of images of the batch); any [..., dim] whose
        tokens are as many as the slots, in that order, does too (rows of :meth:`plan_visual`)."""
        emb = self.lm.embed(ids)
        slot = ids == self.tokenizer.img_id
        if int(slot.sum()):
            if visual is None or visual[..., 0].numel() != int(slot.sum()):
                raise ValueError(f"{int(slot.sum())} <img> slots but visual tokens {None if visual is None else tuple(visual.shape)}")
            vis = self.in_proj(visual.to(self.device)).reshape(-1, emb.shape[-1])
            emb = emb.masked_scatter(slot.unsqueeze(-1), vis)
        out = self.lm.lm(inputs_embeds=emb, attention_mask=mask, output_hidden_states=True)
        return out.logits, out.hidden_states[-1], emb

    @staticmethod
    def text_loss(logits: torch.Tensor, labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean next-token CE, token accuracy) over labelled targets."""
        lg, tg = logits[:, :-1], labels[:, 1:]
        ce = F.cross_entropy(lg.reshape(-1, lg.shape[-1]), tg.reshape(-1), ignore_index=-100)
        m = tg != -100
        acc = (lg.argmax(-1)[m] == tg[m]).float().mean() if int(m.sum()) else torch.zeros(())
        return ce, acc

    def condition(self, ids: torch.Tensor, hidden: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        """U [B, L, text_dim] from the K ``[IMG]`` positions of each row (GILL's ``h + w`` through R)."""
        first = (ids == self.img_ids[0]).float()
        if not bool((first.sum(1) == 1).all()):
            raise ValueError("every row needs exactly one [IMG0]")
        pos = first.argmax(1, keepdim=True) + torch.arange(len(self.img_ids), device=ids.device)
        rows = torch.arange(ids.shape[0], device=ids.device).unsqueeze(1)
        return self.out_proj(hidden[rows, pos] + emb[rows, pos])

    def plan_loss(self, batch: dict[str, torch.Tensor], visual: torch.Tensor, before: torch.Tensor, after: torch.Tensor,
                  subs: Sequence[str], draws: dict[str, torch.Tensor] | None = None) -> dict[str, torch.Tensor]:
        """Stage 2: LM CE + editor denoising (through R into the LM) + consistency + alignment (see the module docstring)."""
        logits, hidden, emb = self.forward_tokens(batch["ids"], batch["mask"], visual)
        ce, acc = self.text_loss(logits, batch["labels"])
        out = {"ce": ce, "token_acc": acc}
        loss = ce
        if self.cfg.img_tokens:
            u = self.condition(batch["ids"], hidden, emb)
            ed = self.editor
            if draws is None:
                draws = ed.draws(u.shape[0], torch.Generator().manual_seed(0))
            res = ed.loss(before, None, after, draws=draws, states=u)
            with torch.no_grad():
                target = ed.text_states(list(subs))
            out["image"], out["align"] = res["loss"], F.mse_loss(u, target)
            out["consistency"] = self.consistency(res["pred_image"], subs, draws["t"])
            loss = (loss + self.cfg.image_weight * out["image"] + self.cfg.align_weight * out["align"]
                    + self.cfg.consistency_weight * out["consistency"])
        out["loss"] = loss
        return out

    def consistency(self, pred_image: torch.Tensor, subs: Sequence[str], t: torch.Tensor) -> torch.Tensor:
        """``sum_i abar_i (1 - cos(V_img(pred_i), V_txt(sub_i))) / sum_i abar_i`` in the frozen encoder's space."""
        w_, h_ = self.vision.cfg.image_size
        img = F.interpolate(pred_image, size=(h_, w_), mode="bilinear", align_corners=False)
        ie = self.vision.image_embedding(img)
        with torch.no_grad():
            te = self.vision.text_embedding(list(subs))
        w = self.editor.scheduler.alphas_cumprod.to(ie.device)[t.to(ie.device)]
        return (w * (1 - (ie * te).sum(-1))).sum() / w.sum().clamp_min(1e-8)

    # ------------------------------------------------------------------ inference
    @torch.no_grad()
    def generate(self, ids: list[int], visual: torch.Tensor, stop: Sequence[int], max_new: int) -> list[int]:
        """Greedy continuation of ``ids`` until a ``stop`` id (not returned) or ``max_new`` tokens."""
        out: list[int] = []
        for _ in range(min(max_new, self.lm.cfg.n_positions - len(ids) - len(self.img_ids) - 1)):
            x = torch.tensor([ids + out], device=self.device)
            logits, _, _ = self.forward_tokens(x, torch.ones_like(x), visual)
            nxt = int(logits[0, -1].argmax())
            if nxt in stop:
                break
            out.append(nxt)
        return out

    @torch.no_grad()
    def plan(self, image: np.ndarray | torch.Tensor, instruction: str, previous: Sequence[str], seed: int = 0,
             assets: torch.Tensor | None = None) -> tuple[str, np.ndarray | None]:
        """(next sub-instruction, subgoal image HxWx3 uint8 at the editor's size or ``None``) for one
        keyframe (HxWx3 uint8); ``""`` when the model says the plan is done.  ``assets``: the prompt's
        pictures (uint8 [n, 3, h, w], one per ``{placeholder}`` of ``instruction``, in reading order)."""
        tok = self.tokenizer
        x = torch.as_tensor(np.asarray(image)).permute(2, 0, 1)[None] if not torch.is_tensor(image) else image
        x = x[None] if x.dim() == 3 else x
        n = len(prompt_images.occurrences(instruction))
        if n != (0 if assets is None else assets.shape[0]):
            raise ValueError(f"{n} picture placeholders in {instruction!r} but "
                             f"{0 if assets is None else assets.shape[0]} pictures")
        visual = self.plan_visual(self.visual(x)[0], self.visual(assets) if n else None)[None]
        ids = self.plan_prompt(instruction, previous, room=self.cfg.plan_room)
        stop = [tok.sep_id, tok.done_id, tok.eos_id, *self.img_ids[:1]]
        gen = self.generate(ids, visual, stop, self.cfg.max_new_tokens)
        text = tok.decode(gen)
        if not self.cfg.img_tokens:
            return text, None
        seq = torch.tensor([ids + gen + self.img_ids], device=self.device)
        _, hidden, emb = self.forward_tokens(seq, torch.ones_like(seq), visual)
        u = self.condition(seq, hidden, emb)
        img = self.editor.edit(x, steps=self.cfg.edit_steps, text_scale=self.cfg.text_scale,
                               image_scale=self.cfg.image_scale, seed=seed, states=u)
        return text, (img[0].permute(1, 2, 0).numpy() * 255).round().clip(0, 255).astype(np.uint8)


def tiny_lm_config(vocab_size: int) -> LMConfig:
    """A test-sized LM (LMConfig.tiny, long enough for 48 visual tokens and a plan)."""
    cfg = LMConfig.tiny(vocab_size)
    cfg.n_positions = 256
    return cfg


def describe(model: PERIA) -> str:
    n = {k: sum(p.numel() for p in m.parameters()) for k, m in model.named_children()}
    return ", ".join(f"{k} {v / 1e6:.2f}M" for k, v in n.items())


__all__ = ["COMPONENT", "PERIA", "OutputProjector", "PERIAConfig", "describe", "tiny_lm_config"]

