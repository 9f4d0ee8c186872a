"""The cost of running the agent out of the env's process (``peria_bench.harness.agent_process``).

A trivial agent (it reads the observation and returns a constant action) is called ``--calls``
times with 128x96 RGB-D observations, in this process (what ``--workers 0`` does) and through the
message protocol to its own process (what every worker does); the report gives ms per call both
ways and their ratio.  Each ``act`` carries what a real step carries: the observation, and an
``info`` with the instruction, the primitive outcome and the agent's past keyframes.

    .venv/bin/python benchmarks/agent_ipc.py --calls 500 [--keyframes 6] [--out docs/performance.md]

``--out`` replaces this script's section of that file (between ``<!-- agent_ipc:begin -->`` and
``<!-- agent_ipc:end -->``), leaving the rest as it is.
"""

from __future__ import annotations

import argparse
import os
import pickle
import platform
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from peria_agents import Agent, AgentSpec  # noqa: E402

BEGIN, END = "<!-- agent_ipc:begin -->", "<!-- agent_ipc:end -->"


class TrivialAgent(Agent):
    name = "trivial"
    spec = AgentSpec(depth=True)

    def act(self, obs, info):
        return np.array([float(obs["top_rgb"][0, 0, 0]) * 0.0, 0.0, 0.0, 0.1, 0.1, 0.0], dtype=np.float32)


def _inputs(keyframes: int, rng) -> tuple[dict, dict]:
    obs = {"top_rgb": rng.integers(0, 255, (96, 128, 3), dtype=np.uint8),
           "top_depth": rng.random((96, 128, 1), dtype=np.float32)}
    info = {"instruction": "stack all the blocks", "elapsed_steps": 3,
            "primitive": {"grasped": True, "ik_failed": False, "sim_steps": 598},
            "keyframes": [rng.integers(0, 255, (96, 128, 3), dtype=np.uint8) for _ in range(keyframes)]}
    return obs, info


def _time(agent: Agent, calls: int, obs: dict, info: dict) -> list[float]:
    agent.reset(info["instruction"], obs, info)
    for _ in range(10):  # warm-up
        agent.act(obs, info)
    out = []
    for _ in range(calls):
        t0 = time.perf_counter()
        agent.act(obs, info)
        out.append(time.perf_counter() - t0)
    return out


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main(argv: list[str] | None = None) -> int:
    from peria_bench.harness.agent_process import AgentProcess

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--calls", type=int, default=500, help="act calls timed each way")
    p.add_argument("--keyframes", type=int, default=6, help="past keyframes in info (a mid-episode step)")
    p.add_argument("--primitive-ms", type=float, default=90.0, help="a primitive's cost, for the comparison")
    p.add_argument("--out", default=None, help="markdown file whose agent_ipc section to replace")
    args = p.parse_args(argv)

    obs, info = _inputs(args.keyframes, np.random.default_rng(0))
    load = os.getloadavg()[0]
    local = _time(TrivialAgent(), args.calls, obs, info)
    proxy = AgentProcess(pickle.dumps(TrivialAgent()), timeout=60)
    try:
        remote = _time(proxy, args.calls, obs, info)
    finally:
        proxy.close()
    load_after = os.getloadavg()[0]
    msg = len(pickle.dumps(("act", obs, info), protocol=pickle.HIGHEST_PROTOCOL))
    ms = {k: 1000 * statistics.median(v) for k, v in (("in-process", local), ("agent process", remote))}
    mean = {k: 1000 * statistics.fmean(v) for k, v in (("in-process", local), ("agent process", remote))}
    over = ms["agent process"] - ms["in-process"]
    cmd = "python benchmarks/agent_ipc.py " + " ".join(argv if argv is not None else sys.argv[1:])
    lines = [
        BEGIN,
        "## Agent out of the env's process (`benchmarks/agent_ipc.py`)",
        "",
        f"`{cmd.strip()}`: {args.calls} `act` calls of a trivial agent with a 128x96 RGB-D observation and "
        f"{args.keyframes} past keyframes in `info` (one request of {msg / 1024:.0f} KiB pickled), in the "
        "calling process (`--workers 0`) and through the agent-process protocol (every worker); "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {_cpu()}, {os.cpu_count()} cores, "
        f"shared with other jobs (load average {load:.2f} before, {load_after:.2f} after), so the figures are noisy.",
        "",
        "| | median ms per call | mean ms per call |",
        "|---|---:|---:|",
        *[f"| {k} | {ms[k]:.3f} | {mean[k]:.3f} |" for k in ms],
        "",
        f"The protocol adds {over:.2f} ms per call (median; {ms['agent process'] / max(ms['in-process'], 1e-9):.0f}x a "
        f"direct call of this trivial agent), {100 * over / args.primitive_ms:.1f}% of the ~{args.primitive_ms:.0f} ms "
        "a pick-and-place primitive costs (`env.step`, (b) above, measured in another run).  A step of an agent "
        "that exposes `plan` makes two such calls; the request grows with the episode's keyframes "
        "(`--keyframes`).",
        END,
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    print(f"ratio agent process / in-process: {ms['agent process'] / max(ms['in-process'], 1e-9):.1f}x; "
          f"overhead {over:.3f} ms per call")
    if args.out:
        old = open(args.out).read() if os.path.exists(args.out) else ""
        if BEGIN in old and END in old:
            new = old[: old.index(BEGIN)] + text.rstrip("\n") + old[old.index(END) + len(END):]
        else:
            new = old.rstrip("\n") + ("\n\n" if old else "") + text
        with open(args.out, "w") as f:
            f.write(new)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
