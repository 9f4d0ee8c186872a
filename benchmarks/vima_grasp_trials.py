"""Simulated grasp trials of the VIMA shapes: which geometric grasp candidates really hold.

    .venv/bin/python benchmarks/vima_grasp_trials.py --trials 6 --workers 2 --out results/vima_grasp_trials

Why: ``shapes.grasps`` ranks a shape's grasps by geometry (flat contacts near the centroid), and
geometry alone is not enough: a regular pentagon's two top-scored grasps close on nothing at some
poses (the pads meet slanted edges and squeeze it out), which made strict-order episodes fail.
The letters were measured the same way (``grasping.GRASP_TRIALS``).

Each trial puts one object alone on the table at a random pose of the workspace (random yaw),
picks it with the candidate grasp through the real executor (the strict VIMA tasks' wrist-exact
``LetterExecutor``), and puts it down at another random pose.  A trial succeeds when the fingers
closed on the object and it ends within 8 mm and 0.15 rad (modulo its symmetry) of the target,
lying flat.  The trial poses come from ``--seed`` and the shape name, so a rerun gives the same table.

Output: ``results.json`` (every trial) and ``trials.py`` with the ``GRASP_TRIALS`` table that
``peria_envs/vima/shapes.py`` holds (paste it there; ``tests/test_vima_grasps.py`` checks that the
committed table names exactly the current candidates).  ``--shapes NAME --update`` re-runs some
shapes and replaces only their trials in an existing ``results.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
import zlib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from peria_bench import provenance

POS_TOL = 0.008
YAW_TOL = 0.15
TILT_TOL = 0.1
MIN_MOVE = 0.1


def _trial_env_class():
    from peria_envs.tasks.vima.base import VimaObjectSpec
    from peria_envs.tasks.vima.rearrange import StrictVimaEnv

    class GraspTrialEnv(StrictVimaEnv):
        """One VIMA object alone on the table; the trials drive the executor directly."""

        TASK_NAME = "GraspTrial"
        TEMPLATE = "grasp trial"
        SHAPE = "block"

        def _sample_objects(self, rng):
            return [VimaObjectSpec("dragged", self.SHAPE, "red")]

        def _sample(self, rng):
            self.put(0, -0.1, 0.0, 0.0)
            self.slots, self.horizon = {}, 1

        def _check_success(self):
            return False, 0.0

        def plan_next(self):
            return None

    return GraspTrialEnv


def _symmetric_error(a: float, b: float, symmetry: float) -> float:
    if symmetry <= 1e-9:
        return 0.0
    d = (a - b) % symmetry
    return min(d, symmetry - d)


def trial_shape(shape: str, trials: int, seed: int) -> list[dict]:
    """Every candidate of ``shape`` tried ``trials`` times; one row per trial."""
    import sapien

    from peria_envs import vulkan

    vulkan.configure()
    from peria_envs import workspace
    from peria_envs.letters import grasping
    from peria_envs.oracles import geometry
    from peria_envs.scene_objects import yaw_quat
    from peria_envs.vima import shapes

    cls = _trial_env_class()
    cls.SHAPE = shape
    env = cls(obs_mode="rgb", control_mode="pick_place", image_size=(128, 96))
    env.reset(seed=0)
    obj = env.objects[0]
    ex = env._executor
    symmetry = shapes.spec(shape).symmetry
    rng = np.random.default_rng([seed, zlib.crc32(shape.encode())])
    rows = []
    w = workspace.WORKSPACE

    def random_pose():
        while True:
            yaw = float(rng.uniform(-math.pi, math.pi))
            x, y = float(rng.uniform(w.x_min, w.x_max)), float(rng.uniform(w.y_min, w.y_max))
            fp = shapes.footprint(shape, x, y, yaw)
            bx0, by0, bx1, by1 = fp.bounds
            if bx0 > w.x_min + 0.005 and bx1 < w.x_max - 0.005 and by0 > w.y_min + 0.005 and by1 < w.y_max - 0.005:
                return x, y, yaw

    for g in shapes.grasp_candidates(shape):
        for t in range(trials):
            sx, sy, syaw = random_pose()
            while True:
                gx, gy, gyaw = random_pose()
                if math.hypot(gx - sx, gy - sy) > MIN_MOVE:
                    break
            obj.actor.set_pose(sapien.Pose(p=[sx, sy, 0.0005], q=yaw_quat(syaw)))
            obj.actor.set_linear_velocity([0, 0, 0])
            obj.actor.set_angular_velocity([0, 0, 0])
            env._settle_objects(20)
            (x0, y0), yaw0 = obj.xy(), obj.yaw()
            px, py, pyaw = grasping.tcp_pose(g, float(x0), float(y0), yaw0)
            qx, qy, qyaw = grasping.tcp_pose(g, gx, gy, gyaw)
            action = geometry.pick_place_action((px, py), geometry.wrap_angle(pyaw), (qx, qy), geometry.wrap_angle(qyaw))
            env._render_top()
            res = ex.pick_place(action[:3], action[3:], env._heightmap)
            env._heightmap = None
            (x1, y1), yaw1 = obj.xy(), obj.yaw()
            q = obj.pose().q  # wxyz; tilt from the z axis
            tilt = 2 * math.asin(min(1.0, math.hypot(float(q[1]), float(q[2]))))
            pos_err = math.hypot(float(x1) - gx, float(y1) - gy)
            yaw_err = _symmetric_error(yaw1, gyaw, symmetry)
            ok = bool(res.grasped) and pos_err < POS_TOL and yaw_err < YAW_TOL and tilt < TILT_TOL
            rows.append({
                "shape": shape, "grasp": grasping.grasp_key(g), "trial": t, "success": ok,
                "grasped": bool(res.grasped), "pos_err": round(pos_err, 4), "yaw_err": round(yaw_err, 3),
                "tilt": round(tilt, 3), "start": [round(sx, 3), round(sy, 3), round(syaw, 3)],
                "goal": [round(gx, 3), round(gy, 3), round(gyaw, 3)], "events": list(res.events),
            })
    env.close()
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", type=int, default=6)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--shapes", nargs="*", default=None, help="shape names (default: every non-letter shape)")
    p.add_argument("--out", type=Path, default=Path("results/vima_grasp_trials"))
    p.add_argument("--update", action="store_true",
                   help="with --shapes: replace only those shapes' trials in --out/results.json (recorded in meta.reruns)")
    args = p.parse_args()
    if args.update and not args.shapes:
        p.error("--update needs --shapes")

    from peria_envs.vima import shapes

    names = args.shapes or [n for n in shapes.DRAGGED_SHAPES if not n.startswith("letter_")]
    unknown = [n for n in names if n not in shapes.DRAGGED_SHAPES]
    if unknown:
        p.error(f"unknown shapes {unknown}; choose from {sorted(shapes.DRAGGED_SHAPES)}")
    t0 = time.time()
    rows: list[dict] = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = {n: pool.submit(trial_shape, n, args.trials, args.seed) for n in names}
        for n, f in futures.items():
            shape_rows = f.result()
            rows += shape_rows
            table = _table(shape_rows)[n]
            print(f"{n:10s} " + " ".join(f"{k}={v}" for k, v in table.items()), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    command = "benchmarks/vima_grasp_trials.py " + " ".join(
        f"--{k} {v}" for k, v in (("trials", args.trials), ("seed", args.seed)))
    seconds = round(time.time() - t0, 1)
    if args.update:
        rows, meta = _merge(args.out / "results.json", names, rows, {
            "shapes": names, "command": f"{command} --shapes {' '.join(names)} --update", "seconds": seconds,
            "date": time.strftime("%Y-%m-%d", time.gmtime()), "cpu": provenance.machine()["cpu"]})
    else:
        meta = {"command": command, "seconds": seconds}
    table = _table(rows)
    (args.out / "results.json").write_text(json.dumps({"meta": meta, "table": table, "trials": rows}, indent=1))
    lines = [f"#: Measured by {meta['command']} ({args.trials} trials per candidate)", "GRASP_TRIALS = {"]
    lines += [f"    {n!r}: {table[n]!r}," for n in table]
    lines.append("}")
    (args.out / "trials.py").write_text("\n".join(lines) + "\n")
    print(f"{len(rows)} trials ({seconds} s this run) -> {args.out}")


def _merge(path: Path, names: list[str], rows: list[dict], rerun: dict) -> tuple[list[dict], dict]:
    """The trials of ``path`` with those of ``names`` replaced by ``rows``, and its meta with
    ``rerun`` appended to ``meta.reruns`` (a shape re-run keeps the other shapes' trials)."""
    if not path.exists():
        raise SystemExit(f"--update: no {path} to update")
    old = json.loads(path.read_text())
    kept = [r for r in old["trials"] if r["shape"] not in names]
    meta = dict(old["meta"])
    meta["reruns"] = [r for r in meta.get("reruns", []) if set(r["shapes"]) - set(names)] + [rerun]
    return kept + rows, meta


def _table(rows: list[dict]) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for r in rows:
        out.setdefault(r["shape"], {}).setdefault(r["grasp"], 0)
        out[r["shape"]][r["grasp"]] += int(r["success"])
    return out


if __name__ == "__main__":
    main()
