"""``peria-bench``: run agents on tasks, list what exists, check the renderer."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _env_ids(pattern: str) -> list[str]:
    from peria_envs import registration

    ids: list[str] = []
    suites = {cls.DOMAIN for cls in registration.TASKS.values()}
    for part in pattern.split(","):
        part = part.strip()
        if part in suites:
            matched = [i for i, c in registration.TASKS.items() if c.DOMAIN == part]
        else:
            matched = registration.env_ids(part)
        if not matched:
            known = ", ".join(c.TASK_NAME for c in registration.TASKS.values())
            raise SystemExit(f"error: no task matches {part!r}; known tasks: {known}")
        ids.extend(m for m in matched if m not in ids)
    return ids


def cmd_run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from peria_bench import agents, harness

    env_ids = _env_ids(args.tasks)
    agent = agents.load(args.agent)
    env_kwargs = {"level": args.level}
    summary, results = harness.evaluate(
        agent, env_ids, args.episodes, args.seed, Path(args.out), save_images=args.save_images, env_kwargs=env_kwargs
    )
    table = Table(title=f"{agent.name} · {args.episodes} episodes per task · seed {args.seed} · level {args.level}")
    for col in ("task", "success", "progress", "steps", "horizon", "errors", "s/episode"):
        table.add_column(col, justify="left" if col == "task" else "right")
    for env_id, s in summary.items():
        table.add_row(
            env_id,
            f"{100 * s['success_rate']:.1f}%",
            f"{100 * s['mean_progress']:.1f}",
            f"{s['mean_steps']:.1f}",
            f"{s['mean_horizon']:.1f}",
            str(s["errors"]),
            f"{s['seconds_per_episode']:.2f}",
        )
    Console().print(table)
    print(f"results: {Path(args.out) / 'results.json'}")
    for r in results:
        if r.error:
            print(f"episode {r.env_id}#{r.index} crashed: {r.error.splitlines()[0]}", file=sys.stderr)
    return 0


def cmd_collect(args: argparse.Namespace) -> int:
    from peria_data import collect

    return collect.main(args)


def cmd_list(args: argparse.Namespace) -> int:
    if args.what == "agents":
        from peria_bench import agents

        for name, target in agents.available().items():
            print(f"{name:16s} {target}")
    elif args.what == "tasks":
        from peria_envs import registration

        for env_id, cls in registration.TASKS.items():
            print(f"{env_id:45s} {cls.DOMAIN:13s} {cls.FAMILY:9s} horizon {cls.HORIZON[0]}-{cls.HORIZON[1]}  {cls.TEMPLATE}")
    else:
        from peria_envs import registration

        suites: dict[str, list[str]] = {}
        for env_id, cls in registration.TASKS.items():
            suites.setdefault(cls.DOMAIN, []).append(env_id)
        for name, ids in suites.items():
            print(f"{name}: {len(ids)} tasks")
    return 0


def cmd_doctor(args: argparse.Namespace) -> int:
    from peria_bench import doctor

    return doctor.main()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="peria-bench", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="evaluate an agent on tasks")
    run.add_argument("--agent", required=True, help="registered agent name or package.module:Class")
    run.add_argument("--tasks", default="*", help="comma-separated task names, globs or suites (default: all)")
    run.add_argument("--episodes", type=int, default=10)
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--level", default="train", help="train, L1 or L2")
    run.add_argument("--out", default="runs/latest")
    run.add_argument("--save-images", action="store_true", help="save top-down and front keyframe strips of episode 0")
    run.set_defaults(func=cmd_run)

    col = sub.add_parser("collect", help="collect oracle demonstrations into an HDF5 dataset (docs/datasets.md)")
    col.add_argument("--tasks", default="*", help="comma-separated task names, globs or suites (default: all)")
    col.add_argument("--episodes", type=int, default=10, help="episodes per task (failed oracle episodes are counted, not kept)")
    col.add_argument("--seed", type=int, default=0)
    col.add_argument("--level", default="train", help="train, L1 or L2")
    col.add_argument("--workers", type=int, default=1, help="processes (local) or Ray actors")
    col.add_argument("--backend", choices=("local", "ray"), default="local")
    col.add_argument("--ray-address", default=None, help="Ray cluster address (default: RAY_ADDRESS or a local cluster)")
    col.add_argument("--out", default="data/demos")
    col.add_argument("--shard-size", type=int, default=10, help="episodes per HDF5 file (the unit of resume and parallelism)")
    col.add_argument("--image-size", type=int, nargs=2, default=(128, 96), metavar=("W", "H"))
    col.add_argument("--obs-mode", default="rgb", help="rgb, rgbd or rgb+depth+segmentation")
    col.add_argument("--compression", choices=("gzip", "lzf"), default="gzip")
    col.set_defaults(func=cmd_collect)

    lst = sub.add_parser("list", help="list agents, tasks or suites")
    lst.add_argument("what", choices=("agents", "tasks", "suites"))
    lst.set_defaults(func=cmd_list)

    doc = sub.add_parser("doctor", help="check the renderer and simulator")
    doc.set_defaults(func=cmd_doctor)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "episodes", 1) < 1:
        raise SystemExit("error: --episodes must be >= 1")
    return int(args.func(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
