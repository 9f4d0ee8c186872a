"""Summaries of episode results: per env id, and per family and domain (what results.json holds)."""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from peria_bench import learned_metrics, metrics
from peria_bench.harness.episode import EpisodeResult


def _plan_summary(rs: list[EpisodeResult]) -> dict[str, Any] | None:
    steps = [s for r in rs for s in r.plan_steps if s.get("gt_subinstruction")]
    if not steps:
        return None
    out: dict[str, Any] = {"steps": len(steps)}
    if any(s.get("subinstruction") for s in steps):
        out["token_accuracy"] = float(np.mean([metrics.token_accuracy(s.get("subinstruction"), s["gt_subinstruction"]) for s in steps]))
        out["semantic_similarity"] = float(np.mean([metrics.semantic_similarity(s.get("subinstruction"), s["gt_subinstruction"]) for s in steps]))
        slot = [x for x in (metrics.slot_accuracy(s.get("subinstruction"), s["gt_subinstruction"]) for s in steps) if x is not None]
        if slot:
            out["slot_accuracy"] = float(np.mean(slot))
        out["floors"] = metrics.plan_floors([(r.instruction, [s["gt_subinstruction"] for s in r.plan_steps if s.get("gt_subinstruction")])
                                             for r in rs])
    img = [s for s in steps if "ssim" in s]
    if img:
        out["image_steps"] = len(img)
        out["subgoal_ssim"] = float(np.mean([s["ssim"] for s in img]))
        out["subgoal_psnr"] = float(np.mean([s["psnr"] for s in img]))
    for key in ("text_cosine", "image_text_cosine"):
        vals = [s[key] for s in steps if key in s]
        if vals:
            out[key] = float(np.mean(vals))
    frechet = learned_metrics.frechet_of_steps(steps)
    if frechet is not None:
        out["encoder_frechet"] = frechet
    encoders = sorted({s["encoder"] for s in steps if "encoder" in s})
    if encoders:
        out["encoder"] = ", ".join(encoders)
    agree = scored = 0
    for r in rs:
        a, n = metrics.retrieval_consistency(r.plan_steps)
        agree, scored = agree + a, scored + n
    if scored:
        out["consistency"] = agree / scored
        out["consistency_steps"] = scored
    return out


def summarize(results: list[EpisodeResult]) -> dict[str, Any]:
    """Per env id: success rate (with a Wilson 95% interval), progress, per-seed numbers, mean ± std
    over seeds, success by horizon length, and plan metrics for agents that expose plans."""
    by_env: dict[str, list[EpisodeResult]] = defaultdict(list)
    for r in results:
        by_env[r.env_id].append(r)
    out: dict[str, Any] = {}
    for env_id, rs in by_env.items():
        k = sum(r.success for r in rs)
        lo, hi = metrics.wilson_interval(k, len(rs))
        per_seed: dict[str, Any] = {}
        for s in sorted({r.run_seed for r in rs}):
            sr = [r for r in rs if r.run_seed == s]
            per_seed[str(s)] = {
                "episodes": len(sr),
                "successes": sum(r.success for r in sr),
                "success_rate": float(np.mean([r.success for r in sr])),
                "mean_progress": float(np.mean([r.progress for r in sr])),
            }
        sm, ss = metrics.mean_std([v["success_rate"] for v in per_seed.values()])
        pm, ps = metrics.mean_std([v["mean_progress"] for v in per_seed.values()])
        by_h: dict[str, dict[str, int]] = {}
        for r in sorted(rs, key=lambda r: r.horizon):
            h = by_h.setdefault(str(r.horizon), {"episodes": 0, "successes": 0})
            h["episodes"] += 1
            h["successes"] += int(r.success)
        reasons: dict[str, int] = defaultdict(int)
        for r in rs:
            if r.error:
                reasons[r.error.splitlines()[0][:160]] += 1
        entry: dict[str, Any] = {
            "episodes": len(rs),
            "successes": k,
            "success_rate": k / len(rs),
            "success_ci95": [lo, hi],
            "success_mean_over_seeds": sm,
            "success_std_over_seeds": ss,
            "mean_progress": float(np.mean([r.progress for r in rs])),
            "progress_mean_over_seeds": pm,
            "progress_std_over_seeds": ps,
            "mean_steps": float(np.mean([r.steps for r in rs])),
            "mean_horizon": float(np.mean([r.horizon for r in rs])),
            "errors": sum(r.error is not None for r in rs),
            "error_reasons": dict(sorted(reasons.items())),
            "seconds_per_episode": float(np.mean([r.seconds for r in rs])),
            "seeds": per_seed,
            "by_horizon": by_h,
            "domain": next((r.domain for r in rs if r.domain), ""),
            "family": next((r.family for r in rs if r.family), ""),
            "level": next((r.level for r in rs), "train"),
            "planner": next((r.planner for r in rs), None),
        }
        plans = _plan_summary(rs)
        if plans is not None:
            entry["plans"] = plans
        out[env_id] = entry
    return out


def aggregate(summary: dict[str, Any], seeds: list[int]) -> dict[str, Any]:
    """Per family and domain: success averaged over its tasks for each seed, then mean ± std over seeds."""
    groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for s in summary.values():
        groups[f"{s['domain']}/{s['family']}"].append(s)
        groups[f"{s['domain']}/*"].append(s)
    out = {}
    for name, tasks in sorted(groups.items()):
        per_seed = []
        for seed in seeds:
            rates = [t["seeds"][str(seed)]["success_rate"] for t in tasks if str(seed) in t["seeds"]]
            if rates:
                per_seed.append(float(np.mean(rates)))
        m, sd = metrics.mean_std(per_seed)
        out[name] = {"tasks": len(tasks), "success_per_seed": per_seed, "success_mean": m, "success_std": sd}
    return out


__all__ = ["aggregate", "summarize"]
