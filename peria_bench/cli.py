"""``peria-bench``: run agents on tasks, make leaderboards, list what exists, check the renderer."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _env_ids(pattern: str) -> list[str]:
    from peria_envs import registration

    try:
        return registration.select(pattern)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None


def _seeds(args: argparse.Namespace) -> list[int]:
    if args.seeds:
        try:
            return [int(x) for x in args.seeds.split(",") if x.strip()]
        except ValueError:
            raise SystemExit(f"error: --seeds takes comma-separated integers, got {args.seeds!r}") from None
    return [args.seed]


def _agent_kwargs(pairs: list[str]) -> dict:
    import json

    out = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep:
            raise SystemExit(f"error: --agent-arg takes key=value, got {pair!r}")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def _check_level(level: str) -> str:
    from peria_envs import splits

    try:
        return splits.check_level(level)
    except ValueError as exc:
        raise SystemExit(f"error: --level: {exc}") from None


def _check_run_options(args: argparse.Namespace) -> None:
    """Every option of ``run`` checked before an agent is built or an episode starts."""
    _check_level(args.level)
    if args.workers < 0:
        raise SystemExit(f"error: --workers must be >= 0, got {args.workers}")
    if args.episode_timeout is not None and args.episode_timeout <= 0:
        raise SystemExit(f"error: --episode-timeout must be > 0 seconds, got {args.episode_timeout}")
    for name in ("agent_timeout", "agent_memory_mb"):
        if getattr(args, name) is not None and getattr(args, name) <= 0:
            raise SystemExit(f"error: --{name.replace('_', '-')} must be > 0, got {getattr(args, name)}")
    if args.ray_address and args.backend != "ray":
        raise SystemExit("error: --ray-address needs --backend ray")


def _check_collect_options(args: argparse.Namespace) -> None:
    """Every option of ``collect`` checked before a worker starts."""
    from peria_envs.base_env import PeriaTabletopEnv, check_image_size

    _check_level(args.level)
    try:
        check_image_size(args.image_size)
    except ValueError as exc:
        raise SystemExit(f"error: --image-size: {exc}") from None
    if args.obs_mode not in PeriaTabletopEnv.SUPPORTED_OBS_MODES:
        raise SystemExit(f"error: unknown --obs-mode {args.obs_mode!r}; choose from {', '.join(PeriaTabletopEnv.SUPPORTED_OBS_MODES)}")
    for name in ("workers", "shard_size"):
        if getattr(args, name) < 1:
            raise SystemExit(f"error: --{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.ray_address and args.backend != "ray":
        raise SystemExit("error: --ray-address needs --backend ray")


def cmd_run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from peria_bench import agents, harness

    _check_run_options(args)
    env_ids = _env_ids(args.tasks)
    seeds = _seeds(args)
    try:
        agents.resolve(args.agent)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    ref = agents.AgentRef(args.agent, args.checkpoint, _agent_kwargs(args.agent_arg))
    if args.workers == 0:
        try:
            agent = ref.build()
        except (ValueError, TypeError) as exc:
            raise SystemExit(f"error: {exc}") from None
    else:
        agent = ref
    command = "peria-bench " + " ".join(sys.argv[1:]) if args.record_command else None
    try:
        summary, results = harness.evaluate(
            agent, env_ids, args.episodes, seeds, Path(args.out), save_images=args.save_images,
            env_kwargs={"level": args.level}, progress=not args.quiet, workers=args.workers, backend=args.backend,
            planner=args.planner, video=args.video, resume=not args.fresh, retry_errors=args.retry_errors,
            episode_timeout=args.episode_timeout, agent_timeout=args.agent_timeout,
            agent_memory_mb=args.agent_memory_mb, ray_address=args.ray_address, command=command,
        )
    except (ValueError, RuntimeError) as exc:
        raise SystemExit(f"error: {exc}") from None
    seed_text = f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {','.join(map(str, seeds))}"
    planner = f" · planner {args.planner}" if args.planner else ""
    table = Table(title=f"{args.agent} · {args.episodes} episodes per task · {seed_text} · level {args.level}{planner}")
    cols = ["task", "success", "95% CI", "± seeds", "progress", "steps", "horizon", "errors", "s/episode"]
    for col in cols:
        table.add_column(col, justify="left" if col == "task" else "right")
    for env_id, s in summary.items():
        lo, hi = s["success_ci95"]
        table.add_row(
            harness.task_name(env_id),
            f"{100 * s['success_rate']:.1f}%",
            f"{100 * lo:.0f}-{100 * hi:.0f}",
            f"{100 * s['success_std_over_seeds']:.1f}" if len(seeds) > 1 else "-",
            f"{100 * s['mean_progress']:.1f}",
            f"{s['mean_steps']:.1f}",
            f"{s['mean_horizon']:.1f}",
            str(s["errors"]),
            f"{s['seconds_per_episode']:.2f}",
        )
    Console(width=None if sys.stdout.isatty() else 160).print(table)
    print(f"results: {Path(args.out) / 'results.json'}")
    for r in results:
        if r.error:
            print(f"episode {r.env_id} seed {r.run_seed} #{r.index} failed with an error: {r.error.splitlines()[0]}",
                  file=sys.stderr)
    return 0


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from peria_bench import leaderboard

    try:
        written = leaderboard.write(args.results, Path(args.out))
    except (OSError, ValueError, KeyError) as exc:
        raise SystemExit(f"error: {exc}") from None
    for path in written:
        print(path)
    return 0


def cmd_collect(args: argparse.Namespace) -> int:
    from peria_data import collect

    _check_collect_options(args)
    return collect.main(args)


def _list_agents() -> None:
    from peria_bench import agents

    rows = [agents.describe(name) for name in agents.available()]
    print(f"{'agent':14s} {'plans in':9s} {'privileged':10s} {'default checkpoint':22s} {'source':22s} target")
    for r in rows:
        if r.error:
            print(f"{r.name:14s} {'?':9s} {'?':10s} {'-':22s} {r.source:22s} {r.target}  (cannot load: {r.error})")
            continue
        print(f"{r.name:14s} {r.plans_in or '?':9s} {'yes' if r.privileged else 'no':10s} {r.default_checkpoint or '-':22s} "
              f"{r.source:22s} {r.target}")


def cmd_list(args: argparse.Namespace) -> int:
    if args.what == "agents":
        _list_agents()
    elif args.what == "trainers":
        from peria_bench import trainers

        for name, target in trainers.available().items():
            print(f"{name:14s} {target}")
    elif args.what == "checkpoints":
        from peria_agents import checkpoints

        for name, path in checkpoints.available().items():
            print(f"{name:28s} {path}")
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


def cmd_reproduce(args: argparse.Namespace) -> int:
    from peria_bench import reproduce

    return reproduce.main(args)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="peria-bench", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="evaluate an agent on tasks")
    run.add_argument("--agent", required=True, help="registered agent name (peria-bench list agents) or package.module:Class")
    run.add_argument("--checkpoint", default=None, help="passed to the agent as checkpoint=PATH; its sha256 goes into the results")
    run.add_argument("--agent-arg", action="append", default=[], metavar="KEY=VALUE",
                     help="extra agent constructor argument (JSON value or string); repeatable")
    run.add_argument("--tasks", default="*", help="comma-separated task names, globs or suites (default: all)")
    run.add_argument("--episodes", type=int, default=10, help="episodes per task and seed")
    run.add_argument("--seeds", default=None, help="comma-separated run seeds, e.g. 0,1,2,3,4 (Table 1 uses 5)")
    run.add_argument("--seed", type=int, default=0, help="a single run seed (alias of --seeds N)")
    run.add_argument("--level", default="L1",
                     help="L1 (default: held-out placements), L2, L3, or train (the training layouts; docs/levels.md)")
    run.add_argument("--planner", choices=("oracle-language", "oracle-image", "oracle-both"), default=None,
                     help="feed ground-truth sub-instructions and/or subgoal keyframes to the agent as info['plan']")
    run.add_argument("--workers", type=int, default=1,
                     help="worker processes or Ray actors (0: run in this process, without crash isolation)")
    run.add_argument("--backend", choices=("local", "ray"), default="local")
    run.add_argument("--ray-address", default=None, help="Ray cluster address (default: a local cluster)")
    run.add_argument("--episode-timeout", type=float, default=900.0, help="seconds before a hanging episode's worker is killed")
    run.add_argument("--agent-timeout", type=float, default=300.0,
                     help="seconds one agent call (reset, plan, act) may take in the agent's process (--workers >= 1)")
    run.add_argument("--agent-memory-mb", type=float, default=None,
                     help="MiB the agent process may allocate once built (--workers >= 1; default: no cap)")
    run.add_argument("--out", default="runs/latest")
    run.add_argument("--fresh", action="store_true", help="discard episodes already logged in --out instead of resuming")
    run.add_argument("--retry-errors", action="store_true", help="when resuming, rerun episodes that failed with an error")
    run.add_argument("--save-images", action="store_true", help="save top-down and front keyframe strips of episode 0")
    run.add_argument("--video", action="store_true", help="write an mp4 per episode: front view, plan, subgoal vs keyframe")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--no-record-command", dest="record_command", action="store_false", help=argparse.SUPPRESS)
    run.set_defaults(func=cmd_run)

    col = sub.add_parser("collect", help="collect oracle demonstrations into an HDF5 dataset (docs/datasets.md)")
    col.add_argument("--tasks", default="*", help="comma-separated task names, globs or suites (default: all)")
    col.add_argument("--episodes", type=int, default=10, help="episodes per task (failed oracle episodes are counted, not kept)")
    col.add_argument("--seed", type=int, default=0)
    col.add_argument("--level", default="train", help="train (default), L1, L2 or L3 (docs/levels.md)")
    col.add_argument("--workers", type=int, default=1, help="processes (local) or Ray actors")
    col.add_argument("--backend", choices=("local", "ray"), default="local")
    col.add_argument("--ray-address", default=None, help="Ray cluster address (default: RAY_ADDRESS or a local cluster)")
    col.add_argument("--out", default="data/demos")
    col.add_argument("--shard-size", type=int, default=10, help="episodes per HDF5 file (the unit of resume and parallelism)")
    col.add_argument("--image-size", type=int, nargs=2, default=(128, 96), metavar=("W", "H"))
    col.add_argument("--obs-mode", default="rgb", help="rgb, rgbd or rgb+depth+segmentation")
    col.add_argument("--compression", choices=("gzip", "lzf"), default="gzip")
    col.set_defaults(func=cmd_collect)

    lb = sub.add_parser("leaderboard", help="markdown tables (paper Tables 1-3) from results.json files")
    lb.add_argument("results", nargs="+", help="results.json files (or run folders holding one)")
    lb.add_argument("--out", default="leaderboards/")
    lb.set_defaults(func=cmd_leaderboard)

    # its options depend on the trainer (--agent NAME): parsed by peria_bench.trainers.main
    sub.add_parser("train", help="train a learned agent on a dataset folder (peria-bench train --agent NAME --help)",
                   add_help=False)

    lst = sub.add_parser("list", help="list agents, trainers, checkpoints, tasks or suites")
    lst.add_argument("what", choices=("agents", "trainers", "checkpoints", "tasks", "suites"))
    lst.set_defaults(func=cmd_list)

    from peria_bench.reproduce import add_arguments as add_reproduce_arguments

    rep = sub.add_parser("reproduce", help="data -> shared parts -> every method -> every evaluation -> boards (docs/reproduce.md)")
    add_reproduce_arguments(rep).set_defaults(func=cmd_reproduce)

    doc = sub.add_parser("doctor", help="check the renderer and simulator")
    doc.set_defaults(func=cmd_doctor)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "train":
        from peria_bench import trainers

        return trainers.main(argv[1:])
    args = build_parser().parse_args(argv)
    if getattr(args, "episodes", 1) < 1:
        raise SystemExit("error: --episodes must be >= 1")
    return int(args.func(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
