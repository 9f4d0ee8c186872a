"""The schema of ``results.json`` (``peria-bench-results/1``) and its validation.

Kept apart from the harness so that ``peria-bench leaderboard`` can check its inputs without
importing the envs.  ``problem(res)`` names the first thing wrong with a loaded file (or ``None``).
"""

from __future__ import annotations

from typing import Any

RESULTS_SCHEMA = "peria-bench-results/1"

#: top-level keys every results file holds besides its env ids (keys containing ``/``)
TOP_KEYS = ("schema", "config", "provenance", "aggregate")
#: keys of ``config`` the leaderboard reads
CONFIG_KEYS = ("agent", "env_ids", "episodes", "seeds", "level")
#: keys of each per-env entry the leaderboard reads
ENV_KEYS = ("episodes", "successes", "success_rate", "success_ci95", "seeds", "progress_mean_over_seeds",
            "progress_std_over_seeds", "by_horizon", "errors", "domain", "family")


def problem(res: Any) -> str | None:
    """What is wrong with ``res`` as a ``peria-bench-results/1`` file, in a few words; ``None`` if nothing."""
    if not isinstance(res, dict):
        return f"the top level is a JSON {type(res).__name__}, expected an object ({RESULTS_SCHEMA})"
    if res.get("schema") != RESULTS_SCHEMA:
        return f"schema is {res.get('schema')!r}, expected {RESULTS_SCHEMA!r}"
    missing = [k for k in TOP_KEYS if k not in res]
    if missing:
        return f"missing key(s) {', '.join(missing)}"
    for key, want in (("config", dict), ("provenance", dict), ("aggregate", dict)):
        if not isinstance(res[key], want):
            return f"{key} is a JSON {type(res[key]).__name__}, expected an object"
    missing = [k for k in CONFIG_KEYS if k not in res["config"]]
    if missing:
        return f"config lacks {', '.join(missing)}"
    envs = [k for k in res if "/" in k]
    if not envs:
        return "no per-task entries (keys like 'PERIA/<Task>-v0')"
    for e in envs:
        entry = res[e]
        if not isinstance(entry, dict):
            return f"{e} is a JSON {type(entry).__name__}, expected an object"
        missing = [k for k in ENV_KEYS if k not in entry]
        if missing:
            return f"{e} lacks {', '.join(missing)}"
        if not isinstance(entry["seeds"], dict) or not all(isinstance(s, dict) and "success_rate" in s
                                                            for s in entry["seeds"].values()):
            return f"{e}: seeds must map each run seed to an object with success_rate"
    return None


__all__ = ["CONFIG_KEYS", "ENV_KEYS", "RESULTS_SCHEMA", "TOP_KEYS", "problem"]
