"""``peria-bench train --agent cliport ...``: the hook for the harness CLI.

``peria_bench/cli.py`` registers it with one line in ``build_parser`` (after the other
subcommands)::

    from baselines.cliport.cli import add_train_parser; add_train_parser(sub)
"""

from __future__ import annotations

import argparse

TRAINERS = {"cliport": "baselines.cliport.train"}


def cmd_train(args: argparse.Namespace) -> int:
    from baselines.cliport import train

    train.train(args)
    return 0


def add_train_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``train`` subcommand (CLIPort's options; ``--agent`` names the trainer)."""
    from baselines.cliport.train import add_train_arguments

    p = subparsers.add_parser("train", help="train a learned agent on a dataset folder (docs/cliport.md)")
    p.add_argument("--agent", choices=tuple(TRAINERS), default="cliport", help="which agent to train")
    add_train_arguments(p)
    p.set_defaults(func=cmd_train)
    return p
