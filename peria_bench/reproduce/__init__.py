"""``peria-bench reproduce``: data -> shared parts -> every method -> every evaluation -> boards, one command.

``pipeline`` declares the stages (one function per method, the commands a user would type),
``stages`` tells from each output's own settings file whether it is done, partial, or another
run's (refused), ``runner`` runs what is left as subprocesses and keeps the CPU-seconds ledger,
``cost`` sums the committed provenance into what a full run costs.  See ``docs/reproduce.md``.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from peria_bench.reproduce.pipeline import DOMAINS, Options, build
from peria_bench.reproduce.runner import Refused, dry_run, execute, load_ledger, select

DEFAULT_OUT = "runs/reproduce"
DEFAULT_QUICK_OUT = "runs/reproduce-quick"


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("--out", default=None, help=f"output root (default {DEFAULT_OUT}; {DEFAULT_QUICK_OUT} with --quick)")
    p.add_argument("--quick", action="store_true",
                   help="a tiny end-to-end pass: 2 tasks x 4 demos, 3 optimizer steps, test-sized networks, 1 episode")
    p.add_argument("--only", default=None, metavar="STAGE[,STAGE]",
                   help="run only these stages: names, short names (lisa, eval-*), globs or groups (data, shared, train, eval, board)")
    p.add_argument("--from", dest="start", default=None, metavar="STAGE", help="start at this stage and run every later one")
    p.add_argument("--dry-run", action="store_true", help="print every stage's command and status; run nothing")
    p.add_argument("--domains", default="blocks_bowls", help=f"comma-separated, of {', '.join(DOMAINS)} (default blocks_bowls)")
    p.add_argument("--workers", type=int, default=None, help="collect / run workers of every stage (default: each stage's committed value)")
    p.add_argument("--threads", type=int, default=None, help="torch threads of every trainer (default: each stage's committed value)")
    p.add_argument("--device", default="cpu", help="trainers' device: cpu (default), cuda, cuda:N or auto (evaluation stays on CPU)")
    return p


def canonical(root: Path) -> Path:
    """One spelling per folder (``./runs/x/``, ``runs/x`` and its absolute path give the same
    commands): relative to the working directory when inside it, else absolute."""
    full = root.resolve()
    try:
        return full.relative_to(Path.cwd().resolve())
    except ValueError:
        return full


def options(args: argparse.Namespace) -> Options:
    """The checked options; ``Refused`` (one line) on a bad one."""
    domains = tuple(d.strip() for d in args.domains.split(",") if d.strip())
    unknown = [d for d in domains if d not in DOMAINS]
    if unknown or not domains:
        raise Refused(f"--domains: unknown {', '.join(unknown) or 'empty list'}; choose from {', '.join(DOMAINS)}")
    for name in ("workers", "threads"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise Refused(f"--{name} must be >= 1, got {value}")
    if not re.fullmatch(r"cpu|auto|cuda(:\d+)?", args.device):
        raise Refused(f"unknown --device {args.device!r}; choose cpu, cuda, cuda:N or auto")
    root = canonical(Path(args.out or (DEFAULT_QUICK_OUT if args.quick else DEFAULT_OUT)))
    if root.exists() and not root.is_dir():
        raise Refused(f"--out {root} is a file")
    return Options(root=root, quick=args.quick, domains=tuple(dict.fromkeys(domains)), workers=args.workers,
                   threads=args.threads, device=args.device)


def main(args: argparse.Namespace) -> int:
    """``peria-bench reproduce`` (``args`` from ``peria_bench.cli``)."""
    try:
        opt = options(args)
        everything = build(opt)
        stages = select(everything, args.only, args.start)
        ledger = load_ledger(opt.root, opt.quick)
        if args.dry_run:
            return dry_run(opt, stages, ledger)
        return execute(opt, stages, everything, ledger)
    except Refused as exc:
        raise SystemExit(f"error: {exc}") from None


__all__ = ["DEFAULT_OUT", "DEFAULT_QUICK_OUT", "Options", "add_arguments", "build", "main", "options"]
