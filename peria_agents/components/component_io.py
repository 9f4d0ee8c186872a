"""How a shared component is saved: ``config.json`` (a dataclass config tagged with its component),
``model.safetensors`` and the ``tokenizer.json`` it reads text with.

Loading checks the tag and the tokenizer: a folder of another component, or a model whose stored
tokenizer fingerprint differs from the tokenizer beside it, is refused with a one-line
``ValueError``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import struct
from pathlib import Path
from typing import Any, TypeVar

CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"
C = TypeVar("C")


def config_from_dict(cls: type[C], d: dict[str, Any]) -> C:
    """Build a dataclass config, refusing unknown keys; list-valued tuple fields come back as tuples."""
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - set(names))
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown config keys {unknown}")
    kw = {k: (tuple(v) if isinstance(v, list) and "tuple" in str(names[k].type) else v) for k, v in d.items()}
    return cls(**kw)


def read_config(folder: str | os.PathLike, component: str) -> dict[str, Any]:
    """The ``config.json`` of a checkpoint of ``component`` (a clear error for another component's)."""
    path = Path(folder) / CONFIG_FILE
    if not path.is_file():
        raise ValueError(f"{folder}: no {CONFIG_FILE}, not a checkpoint")
    d = json.loads(path.read_text())
    got = d.get("component", "cliport" if "variant" in d else None)
    if got != component:
        raise ValueError(f"{folder} is a checkpoint of {got or 'another model'}, not of the {component}")
    return d


def save_weights(path: str | os.PathLike, tensors: dict[str, Any] | None = None, model: Any | None = None,
                 metadata: dict[str, str] | None = None) -> Path:
    """Write ``tensors`` (or a module's state, shared tensors once) as safetensors, atomically and byte-stable.

    safetensors writes its metadata map in a per-process random order, so equal weights could give
    files of different bytes (and different digests); the header is rewritten with sorted metadata.
    """
    from safetensors.torch import save, save_model

    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    if model is not None:
        save_model(model, str(tmp), metadata=metadata)
        raw = tmp.read_bytes()
    else:
        raw = save(tensors or {}, metadata=metadata)
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    if "__metadata__" in header:
        header = {"__metadata__": dict(sorted(header["__metadata__"].items())),
                  **{k: v for k, v in header.items() if k != "__metadata__"}}
    text = json.dumps(header, separators=(",", ":"), ensure_ascii=False).encode()
    text += b" " * (-len(text) % 8)
    tmp.write_bytes(struct.pack("<Q", len(text)) + text + raw[8 + n:])
    os.replace(tmp, path)
    return path


def save_checkpoint(folder: str | os.PathLike, config: Any, model: Any, tokenizer: Any | None,
                    metadata: dict[str, str] | None = None) -> Path:
    """Write config.json (with the tokenizer's fingerprint), model.safetensors and tokenizer.json."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    d = dataclasses.asdict(config)
    if tokenizer is not None:
        d["tokenizer_fingerprint"] = tokenizer.fingerprint()
        tokenizer.save(out)
    save_weights(out / WEIGHTS_FILE, model=model, metadata=metadata)
    tmp = out / (CONFIG_FILE + ".tmp")
    tmp.write_text(json.dumps(d, indent=1))
    os.replace(tmp, out / CONFIG_FILE)
    return out


def split_config(d: dict[str, Any]) -> tuple[dict[str, Any], str | None]:
    """(config fields, stored tokenizer fingerprint)."""
    d = dict(d)
    return d, d.pop("tokenizer_fingerprint", None)


def load_tokenizer(folder: str | os.PathLike, fingerprint: str | None, max_len: int = 128):
    """The checkpoint's ``tokenizer.json``, refused when it is not the one the model was trained with."""
    from peria_agents.components.text_tokenizer import TextTokenizer

    tok = TextTokenizer.load(folder, max_len=max_len)
    if fingerprint is not None and tok.fingerprint() != fingerprint:
        raise ValueError(f"{folder}: tokenizer.json ({tok.fingerprint()}) is not the tokenizer this model was trained "
                         f"with ({fingerprint})")
    return tok


def load_weights(model: Any, folder: str | os.PathLike, device: str = "cpu") -> Any:
    from safetensors.torch import load_model

    path = Path(folder) / WEIGHTS_FILE
    if not path.is_file():
        raise ValueError(f"{folder}: no {WEIGHTS_FILE}")
    load_model(model, str(path), strict=True, device=device)
    return model


class Checkpointed:
    """``save`` / ``load`` of a component model holding ``cfg`` and ``tokenizer``: the class names its
    ``COMPONENT`` tag and its ``CONFIG`` dataclass; ``tokenizer_max_len`` says how long its texts are."""

    COMPONENT: str
    CONFIG: type

    @staticmethod
    def tokenizer_max_len(cfg: Any) -> int:
        return cfg.max_len

    def save(self, folder: str | os.PathLike, metadata: dict[str, str] | None = None) -> Path:
        return save_checkpoint(folder, self.cfg, self, self.tokenizer, metadata)

    @classmethod
    def load(cls, folder: str | os.PathLike, device: str = "cpu") -> Any:
        d, fp = split_config(read_config(folder, cls.COMPONENT))
        cfg = config_from_dict(cls.CONFIG, d)
        model = cls(cfg, load_tokenizer(folder, fp, cls.tokenizer_max_len(cfg)))
        return load_weights(model, folder, device).to(device)
