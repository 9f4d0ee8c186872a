"""The committed shared components a method starts from when it is not told otherwise, named once.

Checkpoint names (``peria_agents.checkpoints``) of each domain's parts (docs/components.md).
Changing which editor, encoder or language model is a domain's default (as ``editor`` ->
``editor_cw`` did on Blocks&Bowls) is one line of :data:`COMPONENTS`; every trainer and model
config reads it.  A trainer that is not given ``--vision`` / ``--lm`` / ``--editor`` takes the part of
its ``--data``'s domain (:func:`fill`), so a Letters run never starts from Blocks&Bowls parts by
accident.
"""

from __future__ import annotations

import argparse
from pathlib import Path

#: domain -> part -> checkpoint name
COMPONENTS: dict[str, dict[str, str]] = {
    "blocks_bowls": {
        "vision": "components/blocks_bowls/vision",  # the frozen CLIP stand-in
        "lm": "components/blocks_bowls/lm",  # the GPT-2 every LM planner fine-tunes
        # the change-weighted editor, whose subgoals the goal actor can act on (docs/components.md)
        "editor": "components/blocks_bowls/editor_cw",
    },
    "letters": {  # the same recipes on the Letters collection (docs/components.md, "Letters")
        "vision": "components/letters/vision",
        "lm": "components/letters/lm",
        "editor": "components/letters/editor",
    },
    "vima": {  # the same recipes on the VIMA-BENCH collection (docs/components.md, "VIMA-BENCH")
        "vision": "components/vima/vision",
        "lm": "components/vima/lm",
        "editor": "components/vima/editor",
    },
}
#: the Blocks&Bowls parts: the defaults of model configs written before parts were per domain
VISION = COMPONENTS["blocks_bowls"]["vision"]
LM = COMPONENTS["blocks_bowls"]["lm"]
EDITOR = COMPONENTS["blocks_bowls"]["editor"]


def domain_of(data: str) -> str:
    """The one domain of the tasks in ``data`` (comma-separated ``peria-bench collect`` folders)."""
    from peria_data.domains import collection_domains

    found = collection_domains(data)
    if len(found) != 1:
        what = "no PERIA task" if not found else f"tasks of {', '.join(sorted(found))}"
        raise ValueError(f"--data {data}: holds {what}, so no one domain's shared parts can be the default; "
                         "name them (--vision, --lm, --editor)")
    return found.pop()


def component(part: str, domain: str) -> str:
    """The committed ``part`` (``vision``, ``lm`` or ``editor``) of ``domain``."""
    if domain not in COMPONENTS:
        raise ValueError(f"no shared parts are committed for {domain} yet (only {', '.join(COMPONENTS)}); "
                         f"train them (docs/components.md) and name them (--{part})")
    return COMPONENTS[domain][part]


def fill(args: argparse.Namespace, **parts: str) -> argparse.Namespace:
    """Set each option of ``parts`` (attribute -> part, e.g. ``vision="vision"``) that is ``None`` to
    the committed part of ``args.data``'s domain; options given on the command line stay."""
    missing = {attr: part for attr, part in parts.items() if getattr(args, attr, None) is None}
    roots = [r for r in str(args.data).split(",") if r]
    if missing and roots and all(Path(r).is_dir() for r in roots):  # a missing folder: the trainer's own check says so
        domain = domain_of(args.data)
        for attr, part in missing.items():
            setattr(args, attr, component(part, domain))
    return args
