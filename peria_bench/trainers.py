"""Trainer registry behind ``peria-bench train --agent NAME``: entry points in ``peria_bench.trainers``.

Each entry point names a :class:`peria_agents.training.Trainer`; a third-party package registers
its trainer the way it registers its agent (``docs/agents.md``).
"""

from __future__ import annotations

import argparse
from importlib.metadata import entry_points
from pathlib import Path

from peria_agents.training import Trainer
from peria_bench.agents import import_target

ENTRY_POINT_GROUP = "peria_bench.trainers"


def available() -> dict[str, str]:
    """name -> "module:attr" of every registered trainer (nothing is imported)."""
    return {ep.name: ep.value for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name)}


def load(name: str) -> Trainer:
    """The trainer registered as ``name``; ``ValueError`` naming the known ones otherwise."""
    known = available()
    if name not in known:
        raise ValueError(f"unknown trainer {name!r}; available: {', '.join(known) or 'none'}")
    obj = import_target(known[name], "trainer", name)
    if not isinstance(obj, Trainer):
        raise ValueError(f"{known[name]} is not a peria_agents.training.Trainer")
    return obj


def parser_for(trainer: Trainer) -> argparse.ArgumentParser:
    """``peria-bench train --agent NAME``'s full option parser for one trainer."""
    p = argparse.ArgumentParser(prog=f"peria-bench train --agent {trainer.name}", description=trainer.description)
    p.add_argument("--agent", required=True, help="the trainer (peria-bench list trainers)")
    return trainer.add_arguments(p)


def main(argv: list[str]) -> int:
    """``peria-bench train``: pick the trainer from ``--agent``, then parse its own options."""
    pre = argparse.ArgumentParser(prog="peria-bench train", add_help=False)
    pre.add_argument("--agent")
    pre.add_argument("-h", "--help", action="store_true")
    ns, _ = pre.parse_known_args(argv)
    if ns.agent is None:
        listing = ", ".join(available()) or "none"
        if ns.help:
            print(f"usage: peria-bench train --agent NAME --data DIR --out CKPT [options]\n\ntrainers: {listing}\n"
                  "peria-bench train --agent NAME --help lists a trainer's options")
            return 0
        raise SystemExit(f"error: peria-bench train needs --agent NAME; trainers: {listing}")
    try:
        trainer = load(ns.agent)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    args = parser_for(trainer).parse_args(argv)
    try:
        out: Path = trainer.train(args)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    print(f"trained: {out}")
    return 0
