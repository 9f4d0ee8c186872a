"""One checkpoint resolver for every agent: a committed name, a folder, or ``$PERIA_CHECKPOINTS/<name>``.

A checkpoint is a folder holding ``config.json`` (and its weights).  A *name* is its path relative
to a checkpoint root, e.g. ``cliport/vima/goal``.  The roots, searched in order:

1. every folder in ``$PERIA_CHECKPOINTS`` (``os.pathsep``-separated);
2. ``checkpoints/`` of the source tree this package runs from (a clone, or an editable install).

A non-editable ``pip install .`` ships no checkpoints (they are tens of MB and grow with every
method); there, point ``PERIA_CHECKPOINTS`` at a clone's ``checkpoints/`` folder, or pass a folder.
"""

from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "PERIA_CHECKPOINTS"
MARKER = "config.json"
#: ``checkpoints/`` beside the package, present in a clone or an editable install
SOURCE_ROOT = Path(__file__).resolve().parent.parent / "checkpoints"


class CheckpointNotFound(FileNotFoundError):
    """No folder and no known checkpoint of that name (the message lists what exists)."""


def roots() -> list[Path]:
    """The checkpoint roots that exist, in search order."""
    out = [Path(p).expanduser() for p in os.environ.get(ENV_VAR, "").split(os.pathsep) if p]
    out.append(SOURCE_ROOT)
    seen: list[Path] = []
    for r in out:
        if r.is_dir() and r.resolve() not in [s.resolve() for s in seen]:
            seen.append(r)
    return seen


def available(prefix: str = "") -> dict[str, Path]:
    """name -> folder of every checkpoint under the roots (the first root wins a name), optionally
    only names under ``prefix`` (e.g. ``"cliport"``)."""
    found: dict[str, Path] = {}
    for root in roots():
        base = root / prefix if prefix else root
        if not base.is_dir():
            continue
        for marker in sorted(base.rglob(MARKER)):
            name = marker.parent.relative_to(root).as_posix()
            found.setdefault(name, marker.parent)
    return found


def resolve(ref: str | os.PathLike, prefix: str = "") -> Path:
    """The folder of a checkpoint given as a folder path or as a name.

    A name is looked up as given and, with ``prefix``, also under it (``resolve("vima/goal",
    prefix="cliport")`` finds ``cliport/vima/goal``).  An existing folder holding ``config.json``
    always wins over a name.
    """
    path = Path(ref).expanduser()
    if (path / MARKER).is_file():
        return path
    known = available()
    name = str(ref).strip("/")
    for candidate in (name, f"{prefix}/{name}" if prefix else None):
        if candidate and candidate in known:
            return known[candidate]
    if path.exists():
        raise CheckpointNotFound(f"{path} is not a checkpoint folder (it has no {MARKER})")
    listed = sorted(n for n in known if not prefix or n.startswith(prefix + "/")) or sorted(known)
    where = ", ".join(str(r) for r in roots()) or "none"
    raise CheckpointNotFound(
        f"unknown checkpoint {str(ref)!r}; known: {', '.join(listed) or 'none'} (searched: {where}). "
        f"Pass a checkpoint folder, or set {ENV_VAR} to a folder of checkpoints (e.g. a clone's checkpoints/)"
    )
