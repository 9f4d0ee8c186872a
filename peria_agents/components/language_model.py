"""The LLM stand-in: a ``transformers`` GPT-2 built from a config (a few M parameters) over the shared BPE.

Text formats (one tokenizer, specials as single ids, never spelled out):

* a plan: ``<bos> instruction <sep> step_1 <sep> ... step_n <sep> <done> <eos>`` (:func:`plan_ids`):
  every step is closed by ``<sep>``, so the prompt ``instruction <sep> step_1 <sep> ... step_t <sep>``
  asks for step t+1 or ``<done>``; :meth:`LanguageModel.next_step` generates it greedily, up to
  the next ``<sep>``, ``<done>`` or ``<eos>``;
* any other document (captions, VQA ``question <sep> answer``): ``<bos> text <eos>``.

Checkpoints hold this module's ``config.json`` (tagged ``language-model``), ``model.safetensors``
and ``tokenizer.json``; the full-scale counterpart loads through
:func:`peria_agents.components.pretrained.load_causal_lm`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from peria_agents.components import component_io as io

COMPONENT = "language-model"


@dataclass
class LMConfig:
    component: str = COMPONENT
    n_layer: int = 4
    n_embd: int = 256
    n_head: int = 4
    n_positions: int = 256
    vocab_size: int = 0
    lora_r: int = 0  # > 0: the GPT-2 is wrapped in a peft LoRA of this rank on c_attn (LanguageModel.add_lora)
    lora_alpha: int = 16
    extras: dict = None

    def __post_init__(self):
        self.extras = dict(self.extras or {})

    @classmethod
    def tiny(cls, vocab_size: int) -> LMConfig:
        return cls(n_layer=1, n_embd=32, n_head=2, n_positions=128, vocab_size=vocab_size)

    def gpt2(self):
        from transformers import GPT2Config

        return GPT2Config(vocab_size=self.vocab_size, n_positions=self.n_positions, n_embd=self.n_embd,
                          n_layer=self.n_layer, n_head=self.n_head, resid_pdrop=0.0, embd_pdrop=0.0, attn_pdrop=0.0,
                          bos_token_id=1, eos_token_id=2, pad_token_id=0)


def plan_ids(tok: Any, instruction: str, steps: Sequence[str], done: bool = True) -> list[int]:
    """``<bos> instruction <sep> s1 <sep> ... sn <sep> <done> <eos>`` (``done=False``: the prompt, up to the last ``<sep>``)."""
    ids = tok.encode(instruction, eos=False) + [tok.sep_id]
    for s in steps:
        ids += tok.encode(s, bos=False, eos=False) + [tok.sep_id]
    return ids + ([tok.done_id, tok.eos_id] if done else [])


def pad_batch(seqs: Sequence[Sequence[int]], max_len: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(ids [B, L], attention mask [B, L]) right-padded with 0, truncated to ``max_len``."""
    n = min(max_len, max(len(s) for s in seqs))
    ids = torch.zeros(len(seqs), n, dtype=torch.long)
    mask = torch.zeros(len(seqs), n, dtype=torch.long)
    for i, s in enumerate(seqs):
        s = list(s)[:n]
        ids[i, : len(s)] = torch.tensor(s, dtype=torch.long)
        mask[i, : len(s)] = 1
    return ids, mask


class LanguageModel(io.Checkpointed, nn.Module):
    """``GPT2LMHeadModel`` + the shared tokenizer: causal-LM loss, perplexity, greedy next step."""

    COMPONENT = COMPONENT
    CONFIG = LMConfig

    @staticmethod
    def tokenizer_max_len(cfg: LMConfig) -> int:
        return cfg.n_positions

    def __init__(self, cfg: LMConfig, tokenizer: Any):
        super().__init__()
        from transformers import GPT2LMHeadModel

        if cfg.vocab_size != len(tokenizer):
            raise ValueError(f"config vocab_size {cfg.vocab_size} != tokenizer size {len(tokenizer)}")
        self.cfg, self.tokenizer = cfg, tokenizer
        self.lm = GPT2LMHeadModel(cfg.gpt2())
        if cfg.lora_r:
            self._wrap_lora()

    @property
    def device(self) -> torch.device:
        return next(self.lm.parameters()).device

    def encode_docs(self, docs: Sequence[str | Sequence[int]]) -> tuple[torch.Tensor, torch.Tensor]:
        seqs = [self.tokenizer.encode(d) if isinstance(d, str) else d for d in docs]
        ids, mask = pad_batch(seqs, self.cfg.n_positions)
        return ids.to(self.device), mask.to(self.device)

    def loss(self, ids: torch.Tensor, mask: torch.Tensor) -> dict[str, torch.Tensor]:
        """Mean next-token cross-entropy over non-pad targets."""
        labels = ids.masked_fill(mask == 0, -100)
        out = self.lm(input_ids=ids, attention_mask=mask, labels=labels)
        return {"loss": out.loss}

    @torch.no_grad()
    def perplexity(self, docs: Sequence[str | Sequence[int]], batch: int = 16) -> float:
        """exp(mean token NLL) over every predicted token of ``docs``."""
        nll, count = 0.0, 0
        for s in range(0, len(docs), batch):
            ids, mask = self.encode_docs(docs[s:s + batch])
            logits = self.lm(input_ids=ids, attention_mask=mask).logits[:, :-1]
            tgt, m = ids[:, 1:], mask[:, 1:].bool()
            lp = torch.nn.functional.cross_entropy(logits.reshape(-1, logits.shape[-1]), tgt.reshape(-1), reduction="none")
            nll += float(lp[m.reshape(-1)].sum())
            count += int(m.sum())
        return math.exp(nll / max(1, count))

    @torch.no_grad()
    def next_step(self, instruction: str, previous: Sequence[str], max_new_tokens: int = 48) -> str:
        """The next sub-instruction, greedy, up to ``<sep>``/``<done>``/``<eos>``; ``""`` when the model says done."""
        tok = self.tokenizer
        ids = torch.tensor([plan_ids(tok, instruction, previous, done=False)], device=self.device)
        room = self.cfg.n_positions - ids.shape[1]
        if room <= 0:
            return ""
        gen = self.lm.generate(input_ids=ids, attention_mask=torch.ones_like(ids), max_new_tokens=min(max_new_tokens, room),
                               do_sample=False, eos_token_id=[tok.sep_id, tok.done_id, tok.eos_id], pad_token_id=tok.pad_id)
        out = [i for i in gen[0, ids.shape[1]:].tolist() if i not in (tok.sep_id, tok.done_id, tok.eos_id, tok.pad_id)]
        return tok.decode(out)

    def add_lora(self, r: int = 8, alpha: int = 16) -> LanguageModel:
        """Wrap the GPT-2 in a ``peft`` LoRA on ``c_attn`` (methods.md 8.6; GPT-2's Conv1D needs
        ``fan_in_fan_out``): only the adapters train afterwards.  The rank goes into the config, so
        a saved LoRA'd model (base and adapters in one ``model.safetensors``) loads back as one."""
        if self.cfg.lora_r:
            raise ValueError("this language model already has a LoRA")
        self.cfg.lora_r, self.cfg.lora_alpha = int(r), int(alpha)
        return self._wrap_lora()

    def _wrap_lora(self) -> LanguageModel:
        from peft import LoraConfig, get_peft_model

        cfg = LoraConfig(r=self.cfg.lora_r, lora_alpha=self.cfg.lora_alpha, lora_dropout=0.0, target_modules=["c_attn"],
                         fan_in_fan_out=True)
        self.lm = get_peft_model(self.lm, cfg)
        return self

    def with_tokenizer(self, tokenizer: Any) -> LanguageModel:
        """This model reading ``tokenizer``, which :meth:`~TextTokenizer.extends` its own (more
        ``[IMG]`` specials): the embedding and output rows grow to the new vocabulary, the new rows
        start at the mean of the old ones (``transformers``' ``resize_token_embeddings``, deterministic
        here: no sampling), and every old row is kept."""
        if len(tokenizer) == self.cfg.vocab_size and tokenizer.fingerprint() == self.tokenizer.fingerprint():
            return self
        if not tokenizer.extends(self.tokenizer):
            raise ValueError("the new tokenizer does not extend this language model's own")
        if self.cfg.lora_r:
            raise ValueError("grow the vocabulary before adding a LoRA")
        old = self.cfg.vocab_size
        self.lm.resize_token_embeddings(len(tokenizer), mean_resizing=False)
        with torch.no_grad():
            emb = self.lm.get_input_embeddings().weight
            emb[old:] = emb[:old].mean(0, keepdim=True)
        self.cfg.vocab_size, self.tokenizer = len(tokenizer), tokenizer
        return self

    def embed(self, ids: torch.Tensor) -> torch.Tensor:
        """Input embeddings of ``ids`` (splice visual tokens into them at ``<img>`` and pass ``inputs_embeds``)."""
        return self.lm.get_input_embeddings()(ids.to(self.device))



def next_step_exact_match(model: LanguageModel, plans: Sequence[tuple[str, Sequence[str]]],
                          limit: int | None = None) -> float:
    """Over every (plan, t): does ``next_step(instruction, steps[:t])`` equal ``steps[t]`` exactly
    (whitespace-normalised)?  ``limit``: at most that many (plan, t) cases, in order."""
    cases = [(ins, steps[:t], steps[t]) for ins, steps in plans for t in range(len(steps))][:limit]
    if not cases:
        raise ValueError("no plan steps to evaluate")
    norm = lambda s: " ".join(s.split())  # noqa: E731
    hits = sum(norm(model.next_step(ins, prev)) == norm(gold) for ins, prev, gold in cases)
    return hits / len(cases)
