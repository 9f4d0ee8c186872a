"""The one subword tokenizer every planner shares: byte-level BPE (``tokenizers``) with the planners' specials.

Why byte-level BPE and not a closed word vocabulary (``components/tokenizer.py``, which the
CLIPort actor keeps): the generalization levels put words in front of a model that training text
never contains.  At L2 the held-out colours (``orange purple pink white``), VIMA's held-out shapes
and textures (``diamond hexagon magma brick swirl`` ...) and one case of eight letters (``J Q X Z``
upper, ``f k w y`` lower) are novel; at L3 whole paraphrases are (``Relocate``, ``Gather`` ...).
A word vocabulary built on training text maps every one of them to the same ``<unk>``, so an
instruction about an orange block and one about a pink block become the same id sequence and no
model can tell them apart.  Byte-level BPE has all 256 bytes in its base alphabet, so it never
emits ``<unk>``: a novel word becomes a sequence of known pieces that differs from every other
word's, and the text tower / LM can at least read its spelling.  Nothing is lower-cased, because
the case of a letter glyph (``the red letter J`` vs ``j``) is what L2 Letters holds out.

Specials, in this order (ids 0..): ``<pad> <bos> <eos> <unk> <img> <sep> <done> [IMG0] .. [IMG{K-1}]``.
``<pad>`` is id 0 so that ``ids == 0`` is the padding mask the text encoders use.  ``<img>`` marks
where an observation's visual tokens are spliced in, ``[IMGk]`` are the K generation tokens
(GILL / PERIA), ``<sep>`` separates plan steps and ``<done>`` ends a plan.

The tokenizer is saved as ``tokenizer.json`` (the ``tokenizers`` format, loadable by
:class:`transformers.PreTrainedTokenizerFast`, see :meth:`TextTokenizer.to_hf`); its
:meth:`fingerprint` is stored in every model checkpoint that uses it, so a checkpoint refuses a
different tokenizer.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

PAD, BOS, EOS, UNK = "<pad>", "<bos>", "<eos>", "<unk>"
IMG, SEP, DONE = "<img>", "<sep>", "<done>"
BASE_SPECIALS = (PAD, BOS, EOS, UNK, IMG, SEP, DONE)
FILE = "tokenizer.json"


def img_tokens(k: int) -> list[str]:
    """The K image-generation tokens ``[IMG0] .. [IMG{K-1}]``."""
    return [f"[IMG{i}]" for i in range(k)]


class TextTokenizer:
    """A trained byte-level BPE ``tokenizers.Tokenizer`` with the planners' specials.

    ``encode(text)`` gives ``<bos> pieces <eos>`` ids; calling it on a batch gives an
    ``int64 [B, max_len]`` tensor, zero-padded (``<pad>`` = 0) and truncated.
    """

    def __init__(self, tokenizer: Any, max_len: int = 128):
        self.tok = tokenizer
        self.max_len = int(max_len)
        vocab = tokenizer.get_vocab()
        missing = [s for s in BASE_SPECIALS if s not in vocab]
        if missing or vocab.get(PAD) != 0:
            raise ValueError(f"not a PERIA tokenizer: specials {missing or [PAD]} missing or misplaced")
        self.n_img = sum(1 for t in vocab if t.startswith("[IMG") and t.endswith("]"))
        self.pad_id, self.bos_id, self.eos_id = vocab[PAD], vocab[BOS], vocab[EOS]
        self.unk_id, self.img_id, self.sep_id, self.done_id = vocab[UNK], vocab[IMG], vocab[SEP], vocab[DONE]
        self.img_ids = [vocab[t] for t in img_tokens(self.n_img)]

    # ------------------------------------------------------------------ building
    @classmethod
    def train(cls, texts: Iterable[str], vocab_size: int = 1000, n_img: int = 4, max_len: int = 128,
              min_frequency: int = 2) -> TextTokenizer:
        """Train the merges on ``texts`` (training-split text only); deterministic for the same texts."""
        from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers

        tok = Tokenizer(models.BPE(unk_token=UNK))
        tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=True)
        tok.decoder = decoders.ByteLevel()
        specials = list(BASE_SPECIALS) + img_tokens(n_img)
        trainer = trainers.BpeTrainer(vocab_size=vocab_size, min_frequency=min_frequency, special_tokens=specials,
                                      initial_alphabet=pre_tokenizers.ByteLevel.alphabet(), show_progress=False)
        tok.train_from_iterator(sorted(set(texts)), trainer=trainer)
        return cls(tok, max_len)

    def with_img_tokens(self, k: int) -> TextTokenizer:
        """This tokenizer with at least ``k`` generation tokens: the missing ``[IMG{n}] .. [IMG{k-1}]``
        are appended as specials after the vocabulary, as GILL adds its ``[IMG]`` tokens to a
        pretrained tokenizer.  Every text encodes to the same ids as before, so the parts trained on
        this tokenizer still read it (:meth:`extends`); only a model that emits the new tokens needs
        more embedding rows (:meth:`LanguageModel.with_tokenizer`)."""
        if k <= self.n_img:
            return self
        from tokenizers import AddedToken, Tokenizer

        tok = Tokenizer.from_str(self.to_json_str())
        tok.add_special_tokens([AddedToken(t, special=True, normalized=False) for t in img_tokens(k)[self.n_img:]])
        return TextTokenizer(tok, self.max_len)

    def extends(self, other: TextTokenizer) -> bool:
        """Is this ``other``, or ``other`` with ``[IMG]`` specials appended (:meth:`with_img_tokens`)?
        Then every id ``other`` gives is the same here."""
        if self.fingerprint() == other.fingerprint():
            return True
        mine, theirs = json.loads(self.to_json_str()), json.loads(other.to_json_str())
        added, base = mine.pop("added_tokens", []), theirs.pop("added_tokens", [])
        extra = added[len(base):]
        return (mine == theirs and added[: len(base)] == base and len(self) == len(other) + len(extra)
                and [t["content"] for t in extra] == img_tokens(self.n_img)[other.n_img:])

    def __len__(self) -> int:
        return self.tok.get_vocab_size()

    # ------------------------------------------------------------------ encoding
    def encode(self, text: str, bos: bool = True, eos: bool = True) -> list[int]:
        """Ids of ``[<bos>] pieces [<eos>]`` (specials written in the text, e.g. ``<sep>``, are kept as one id)."""
        ids = self.tok.encode(text, add_special_tokens=False).ids
        return ([self.bos_id] if bos else []) + ids + ([self.eos_id] if eos else [])

    def __call__(self, texts: str | Sequence[str], max_len: int | None = None, pad_to_longest: bool = False):
        """``[max_len]`` (one text) or ``[B, max_len]`` int64 ids, zero-padded, truncated
        (``pad_to_longest``: only as long as the batch's longest text, at most ``max_len``)."""
        import torch

        n = self.max_len if max_len is None else int(max_len)
        single = isinstance(texts, str)
        batch = [texts] if single else list(texts)
        encoded = [self.encode(t)[:n] for t in batch]
        if pad_to_longest:
            n = max(len(ids) for ids in encoded)
        out = torch.zeros(len(batch), n, dtype=torch.long)
        for i, ids in enumerate(encoded):
            out[i, : len(ids)] = torch.tensor(ids, dtype=torch.long)
        return out[0] if single else out

    def decode(self, ids: Sequence[int], skip_special: bool = True) -> str:
        return self.tok.decode([int(i) for i in ids], skip_special_tokens=skip_special).strip()

    def pieces(self, text: str) -> list[str]:
        return self.tok.encode(text, add_special_tokens=False).tokens

    # ------------------------------------------------------------------ identity and files
    def to_json_str(self) -> str:
        return self.tok.to_str()

    def fingerprint(self) -> str:
        """A short hash of the vocabulary and merges: checkpoints store it and refuse another tokenizer."""
        return hashlib.sha256(self.to_json_str().encode()).hexdigest()[:16]

    def save(self, folder: str | os.PathLike) -> Path:
        """``folder/tokenizer.json``."""
        path = Path(folder) / FILE
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.to_json_str())
        return path

    @classmethod
    def load(cls, path: str | os.PathLike, max_len: int = 128) -> TextTokenizer:
        """From ``tokenizer.json`` or a folder holding one; a clear error for anything else."""
        from tokenizers import Tokenizer

        p = Path(path)
        p = p / FILE if p.is_dir() else p
        if not p.is_file():
            raise ValueError(f"no {FILE} at {path}")
        try:
            raw = json.loads(p.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{p} is not a tokenizer file ({exc})") from None
        if raw.get("type") == "word" or "model" not in raw:
            raise ValueError(f"{p} is not a BPE tokenizer of this project (a word tokenizer or another file)")
        return cls(Tokenizer.from_str(p.read_text()), max_len)

    def to_hf(self):
        """A :class:`transformers.PreTrainedTokenizerFast` over the same tokenizer (for ``save_pretrained``)."""
        from transformers import PreTrainedTokenizerFast

        return PreTrainedTokenizerFast(tokenizer_object=self.tok, pad_token=PAD, bos_token=BOS, eos_token=EOS,
                                       unk_token=UNK, sep_token=SEP, model_max_length=self.max_len,
                                       additional_special_tokens=[IMG, DONE, *img_tokens(self.n_img)])
