"""Fingerprints of every env's episodes, to check that a refactor changes no episode.

For each registered env x seed x level: reset, and record the instruction, horizon, slots, the
prompt (template and a digest of each asset's images and object info), the reset ``info`` (the
privileged annotations in full, success, progress), a digest of the observation images and the
oracle's first planned step.  For the (env, seed, level) combinations chosen with
``--rollout`` the oracle is then run to the end of the episode (``plan_next`` / ``step`` until
it has no step or the step limit): each step's action, sub-instruction and a digest of the
step's ``info`` and observation, and the final success.

Usage::

    python scripts/env_snapshots.py --out /tmp/snap_before.json               # every env, seeds 0-2, 4 levels
    python scripts/env_snapshots.py --out /tmp/a.json --envs 'Stack*' --seeds 0 --levels L1
    python scripts/env_snapshots.py --out /tmp/a.json --rollout all            # oracle episodes for every reset
    python scripts/env_snapshots.py --compare /tmp/snap_before.json /tmp/snap_after.json

``--rollout`` is ``none``, ``all`` or a list of ``seed:level`` pairs (default ``0:L1``).  The
compare mode prints every key whose value differs and exits 1 when anything does.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from typing import Any

import numpy as np


def _digest_array(a: np.ndarray) -> str:
    a = np.ascontiguousarray(a)
    h = hashlib.sha256(f"{a.dtype}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()[:16]


def plain(obj: Any) -> Any:
    """``obj`` as JSON-able data: arrays become digests, floats keep their exact repr."""
    if isinstance(obj, np.ndarray):
        return {"array": _digest_array(obj)}
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return repr(float(obj))
    if isinstance(obj, (np.integer, np.bool_)):
        return obj.item()
    if hasattr(obj, "__dataclass_fields__"):
        return {type(obj).__name__: plain(obj.__dict__)}
    if obj is None or isinstance(obj, (str, int, bool)):
        return obj
    return repr(obj)


def digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(plain(obj), sort_keys=True).encode()).hexdigest()[:16]


def prompt_record(prompt: Any) -> Any:
    if prompt is None:
        return None
    return {"template": prompt.template, "assets": {k: digest(a.__dict__) for k, a in prompt.assets.items()}}


def step_record(step: Any) -> Any:
    if step is None:
        return None
    return {"action": [repr(float(v)) for v in step.action], "subinstruction": step.subinstruction,
            "pick_id": getattr(step, "pick_id", None), "target": getattr(step, "target", None)}


def info_record(info: dict) -> dict:
    rest = {k: v for k, v in info.items() if k != "keyframes"}
    return {"info": plain(rest), "keyframes": digest(info.get("keyframes"))}


def snapshot(env: Any, seed: int, rollout: bool) -> dict:
    """The fingerprint of ``env``'s episode ``seed`` (an env of the level wanted)."""
    u = env.unwrapped
    obs, info = env.reset(seed=seed)
    first = u.plan_next()
    rec: dict[str, Any] = {
        "instruction": u.instruction,
        "horizon": int(u.horizon),
        "step_limit": int(u.step_limit),
        "slots": plain(dict(u.slots)),
        "prompt": prompt_record(u.prompt),
        "reset": info_record(info),
        "obs": digest(obs),
        "first_step": step_record(first),
    }
    if rollout:
        steps = []
        step = first
        while step is not None and len(steps) < u.step_limit:
            obs, reward, terminated, truncated, info = env.step(step.action)
            steps.append({"step": step_record(step), "reward": repr(float(reward)), "terminated": bool(terminated),
                          "truncated": bool(truncated), "info": digest(info_record(info)), "obs": digest(obs)})
            if terminated or truncated:
                break
            step = u.plan_next()
        rec["rollout"] = {"steps": steps, "success": bool(info["success"]), "n_steps": len(steps),
                          "final_info": info_record(info)["info"]}
    return rec


def run(args: argparse.Namespace) -> None:
    import gymnasium as gym

    import peria_envs

    peria_envs.registration.load_all()  # every task module now: later edits of the tree cannot mix into this run
    envs = peria_envs.registration.select(args.envs)
    seeds = [int(s) for s in args.seeds.split(",")]
    levels = args.levels.split(",")
    if args.rollout == "all":
        rollouts = {(s, lv) for s in seeds for lv in levels}
    elif args.rollout == "none":
        rollouts = set()
    else:
        rollouts = {(int(p.split(":")[0]), p.split(":")[1]) for p in args.rollout.split(",")}
    out: dict[str, Any] = {}
    t0 = time.time()
    for env_id in envs:
        for level in levels:
            env = gym.make(env_id, level=level)
            for seed in seeds:
                key = f"{env_id}|{level}|{seed}"
                try:
                    out[key] = snapshot(env, seed, (seed, level) in rollouts)
                except Exception as e:  # recorded, so that a change in failures shows up too
                    out[key] = {"error": f"{type(e).__name__}: {e}"}
                r = out[key].get("rollout")
                print(f"{time.time() - t0:7.1f}s {key}" + (f" rollout {r['n_steps']} steps success={r['success']}" if r else ""),
                      flush=True)
        with open(args.out, "w") as f:  # after each env, so that a cut-off run keeps what it made
            json.dump(out, f, indent=1, sort_keys=True)
    print(f"{len(out)} snapshots, {sum('rollout' in v for v in out.values())} rollouts -> {args.out}")


def _diff(a: Any, b: Any, path: str, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'B' if k not in a else 'A'}")
            else:
                _diff(a[k], b[k], f"{path}/{k}", out)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            _diff(x, y, f"{path}[{i}]", out)
    elif a != b:
        out.append(f"{path}: {json.dumps(a)[:200]} != {json.dumps(b)[:200]}")


def compare(path_a: str, path_b: str) -> int:
    with open(path_a) as f:
        a = json.load(f)
    with open(path_b) as f:
        b = json.load(f)
    diffs: list[str] = []
    _diff(a, b, "", diffs)
    common = set(a) & set(b)
    same = sum(a[k] == b[k] for k in common)
    ra = sum("rollout" in a[k] and a[k] == b[k] for k in common)
    for d in diffs:
        print(d)
    print(f"{len(a)} snapshots in A, {len(b)} in B, {len(common)} common, {same} identical "
          f"({ra} of them with a rollout); {len(diffs)} differences")
    return 1 if diffs else 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", help="JSON file to write")
    p.add_argument("--envs", default="*", help="comma-separated task names, globs or suites (default: every env)")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--levels", default="train,L1,L2,L3")
    p.add_argument("--rollout", default="0:L1", help="'all', 'none' or seed:level pairs, comma-separated")
    p.add_argument("--compare", nargs=2, metavar=("A", "B"), help="compare two snapshot files")
    args = p.parse_args(argv)
    if args.compare:
        return compare(*args.compare)
    if not args.out:
        p.error("--out is required unless --compare is given")
    run(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
