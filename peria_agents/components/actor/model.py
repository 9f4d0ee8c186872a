"""CLIPort = network + tokenizer + config: losses, prediction, safetensors checkpoints.

A checkpoint is a folder: ``model.safetensors`` (trainable weights; frozen CLIP weights are not
copied, they come from the CLIP file), ``config.json`` (:class:`CLIPortConfig`) and, for the tiny
text encoder, ``tokenizer.json``.  No pickle is involved anywhere, so loading a checkpoint cannot
run code.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.actor.nets import CLIPortNet, flat_index, unravel
from peria_agents.components.tokenizer import WordTokenizer

MODEL_FILE, CONFIG_FILE, TOKENIZER_FILE = "model.safetensors", "config.json", "tokenizer.json"
#: frozen towers whose weights come from their own files, never copied into an actor checkpoint
FROZEN = ("net.clip.", "net.shared.")


class CLIPort(torch.nn.Module):
    """The trainable agent model; ``tokenizer`` is required for the tiny text encoder."""

    def __init__(self, cfg: CLIPortConfig, tokenizer: WordTokenizer | None = None, clip_allow_random: bool = False):
        super().__init__()
        if cfg.backbone == "shared":
            tokenizer = None  # the shared encoder's own tokenizer
        elif cfg.backbone == "tiny" and cfg.uses_text:
            if tokenizer is None:
                raise ValueError("a text-conditioned tiny CLIPort needs a WordTokenizer")
            cfg.vocab_size, cfg.max_len = len(tokenizer), tokenizer.max_len
        self.cfg, self.tokenizer = cfg, tokenizer
        self.net = CLIPortNet(cfg, clip_allow_random=clip_allow_random)

    # ------------------------------------------------------------------ text
    def tokenize(self, texts: list[str]) -> torch.Tensor | None:
        if not self.cfg.uses_text:
            return None
        if self.net.clip is not None:
            return self.net.clip.tokenize(texts)
        if self.net.shared is not None:
            return self.net.shared.tokenize(texts)
        return self.tokenizer(texts)

    # ------------------------------------------------------------------ training
    def losses(self, rgb: torch.Tensor, height: torch.Tensor, text_ids: torch.Tensor | None, goal: torch.Tensor | None,
               labels: torch.Tensor, objects: tuple[torch.Tensor, torch.Tensor] | None = None) -> dict[str, torch.Tensor]:
        """Cross-entropy of the attention (pixel x pick-yaw) and of the transport (pixel x rotation),
        the transport being evaluated at the ground-truth pick pixel (as in CLIPort); with object
        heads (``cfg.object_fields``) and ``objects`` = (instance maps [B, 1, H, W], class tables
        [B, M, F]) (``object_heads.object_targets``), their loss is added with weight
        ``cfg.object_weight``; they read the image encoder's map ``cfg.object_level`` (0: stride 2)."""
        x, enc, cond = self.net.encode(rgb, height, text_ids, goal)
        aux: dict[str, torch.Tensor] = {}
        if self.net.object_heads is not None:
            if objects is None:
                raise ValueError("this CLIPort has object heads: pass the object targets (CLIPortSteps.objects, .object_table)")
            aux = self.net.object_heads.losses(enc[self.cfg.object_level], *objects)
        att = self.net.attention_logits(x, enc, cond)
        b, _, h, w = att.shape
        pick_t = flat_index(labels[:, 0], labels[:, 1], labels[:, 2], h, w)
        trans = self.net.transport_logits(x, enc, cond, labels[:, :2])
        place_t = flat_index(labels[:, 3], labels[:, 4], labels[:, 5], h, w)
        la = F.cross_entropy(att.reshape(b, -1), pick_t)
        lt = F.cross_entropy(trans.reshape(b, -1), place_t)
        with torch.no_grad():
            pa, pt = unravel(att), unravel(trans)
            pick_ok = ((pa[:, :2] - labels[:, :2]).abs().amax(1) <= 1).float()
            place_ok = ((pt[:, :2] - labels[:, 3:5]).abs().amax(1) <= 1).float()
            n_p, n_q = self.cfg.pick_rotations, self.cfg.place_rotations
            prot = torch.minimum((pa[:, 2] - labels[:, 2]) % n_p, (labels[:, 2] - pa[:, 2]) % n_p) <= max(1, n_p // 16)
            qrot = torch.minimum((pt[:, 2] - labels[:, 5]) % n_q, (labels[:, 5] - pt[:, 2]) % n_q) <= max(1, n_q // 16)
        loss = la + lt
        for f in self.cfg.object_fields if aux else ():
            loss = loss + self.cfg.object_weight * aux[f"obj_{f}"]
        return {"loss": loss, "attention": la, "transport": lt, "pick_acc": pick_ok.mean(), "place_acc": place_ok.mean(),
                "pick_rot_acc": prot.float().mean(), "place_rot_acc": qrot.float().mean(), **aux}

    # ------------------------------------------------------------------ inference
    @torch.no_grad()
    def predict(self, rgb: torch.Tensor, height: torch.Tensor | None, text: str | None, goal: torch.Tensor | None) -> tuple[np.ndarray, np.ndarray]:
        """(pick u, v, yaw bin), (place u, v, rotation bin) for one image [1, 3, h, w]."""
        ids = self.tokenize([text or ""]) if self.cfg.uses_text else None
        att, trans = self.net(rgb, height, ids, goal)
        return unravel(att)[0].numpy(), unravel(trans)[0].numpy()

    # ------------------------------------------------------------------ checkpoints
    def trainable_state(self) -> dict[str, torch.Tensor]:
        return {k: v.detach().cpu().contiguous() for k, v in self.state_dict().items() if not k.startswith(FROZEN)}

    def save(self, folder: str | os.PathLike, metadata: dict[str, str] | None = None) -> Path:
        from peria_agents.components.component_io import save_weights

        out = Path(folder)
        out.mkdir(parents=True, exist_ok=True)
        save_weights(out / MODEL_FILE, self.trainable_state(), metadata={"format": "peria-cliport/1", **(metadata or {})})
        (out / CONFIG_FILE).write_text(self.cfg.to_json())
        if self.tokenizer is not None:
            self.tokenizer.save(out / TOKENIZER_FILE)
        return out

    @classmethod
    def load(cls, folder: str | os.PathLike, clip_weights: str | None = None) -> CLIPort:
        from safetensors.torch import load_file

        p = Path(folder)
        if not (p / MODEL_FILE).is_file() or not (p / CONFIG_FILE).is_file():
            raise FileNotFoundError(f"{p}: not a CLIPort checkpoint (needs {MODEL_FILE} and {CONFIG_FILE})")
        cfg = CLIPortConfig.from_dict(json.loads((p / CONFIG_FILE).read_text()))
        if clip_weights is not None:
            cfg.clip_weights = clip_weights
        tok = WordTokenizer.load(p / TOKENIZER_FILE) if (p / TOKENIZER_FILE).is_file() else None
        model = cls(cfg, tok)
        state = load_file(str(p / MODEL_FILE))
        missing, unexpected = model.load_state_dict(state, strict=False)
        missing = [k for k in missing if not k.startswith(FROZEN)]
        if missing or unexpected:
            raise ValueError(f"{p}: checkpoint does not match its config (missing {missing[:5]}, unexpected {unexpected[:5]})")
        return model.eval()
