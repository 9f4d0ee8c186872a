"""Seconds per plan step of the image planners: one subgoal image from one 128x96 keyframe, batch 1.

SuSIE (the committed ``susie/<domain>``, its own sampling settings), the same with DiffEdit's mask
(``mask_threshold``, docs/components.md "Keeping the background"), and CoTDiffusion
(``cotdiffusion/<domain>``, its features and alignment module included). CPU and wall seconds are
averaged over ``--n`` test keyframes after one warm-up call; each row is also given as a ratio to
SuSIE's plain sampler measured in the same run, which is what compares across machines.

    python benchmarks/image_planner_costs.py --data runs/data/blocks_bowls --n 5 --out runs/eval/image_planner_costs.json
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import torch


def timed(fn: Callable[[int], object], n: int) -> dict[str, float]:
    fn(0)  # warm-up: first-call allocations and lazy imports
    wall, cpu = time.perf_counter(), time.process_time()
    for i in range(1, n + 1):
        fn(i)
    return {"wall_s": (time.perf_counter() - wall) / n, "cpu_s": (time.process_time() - cpu) / n}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python benchmarks/image_planner_costs.py", description=__doc__.split("\n")[0])
    p.add_argument("--data", required=True, help="a PERIA dataset folder (its test keyframes are edited)")
    p.add_argument("--domain", default="blocks_bowls", help="which committed checkpoints (susie/<domain>, cotdiffusion/<domain>)")
    p.add_argument("--n", type=int, default=5, help="timed plan steps per planner (after one warm-up)")
    p.add_argument("--mask-threshold", type=float, default=0.5, help="DiffEdit mask cut for the masked SuSIE row")
    p.add_argument("--out", default=None, help="write the report as JSON here")
    a = p.parse_args(argv)
    if a.n < 1:
        p.error("--n must be at least 1")
    torch.set_num_threads(1)
    from baselines.cotdiffusion.model import CoTDiffusion
    from baselines.susie.model import SuSIEPlanner
    from peria_agents import checkpoints
    from peria_agents.components import corpora

    before, _, texts = corpora.edits(a.data, "test", (128, 96), limit_episodes=4)
    if len(texts) < a.n + 1:
        p.error(f"{a.data}: {len(texts)} test primitives in the first 4 episodes, need {a.n + 1}")
    imgs = [before[i].permute(1, 2, 0).numpy() for i in range(a.n + 1)]
    susie = SuSIEPlanner.load(checkpoints.resolve(f"susie/{a.domain}"))
    masked = SuSIEPlanner.load(checkpoints.resolve(f"susie/{a.domain}"))
    masked.sampling.mask_threshold = a.mask_threshold
    cot = CoTDiffusion.load(checkpoints.resolve(f"cotdiffusion/{a.domain}")).eval()
    instruction = "Move all blocks in the top right area to the bottom right area."
    rows = {
        "susie": timed(lambda i: susie.subgoal(imgs[i], texts[i], seed=i), a.n),
        f"susie_mask{a.mask_threshold}": timed(lambda i: masked.subgoal(imgs[i], texts[i], seed=i), a.n),
        "cotdiffusion": timed(lambda i: cot.subgoal(imgs[0], imgs[i], instruction, seed=i), a.n),
    }
    base = rows["susie"]["cpu_s"]
    for r in rows.values():
        r["cpu_ratio_to_susie"] = r["cpu_s"] / base
    from peria_bench.provenance import machine

    report = {"domain": a.domain, "n": a.n, "threads": 1, "machine": machine(), "loadavg": os.getloadavg(),
              "planners": rows}
    for name, r in rows.items():
        print(f"{name:22s} {r['cpu_s']:.2f} CPU-s  {r['wall_s']:.2f} s wall  x{r['cpu_ratio_to_susie']:.2f} of SuSIE")
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
