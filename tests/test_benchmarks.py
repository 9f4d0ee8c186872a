"""Every script in ``benchmarks/`` runs to the end with a tiny setting (slow tier), so none rots.

Each runs in its own process, as a user would start it, with a timeout; the numbers are not
checked (they mean nothing at this size), only that the script finishes and prints its report.
Nothing is written inside the repository (every ``--out`` points into a temporary folder).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"

pytestmark = pytest.mark.slow


def _cases(tmp: Path) -> dict[str, tuple[list[str], str]]:
    """script -> (tiny arguments, a string its output must contain)."""
    return {
        "agent_ipc.py": (["--calls", "5", "--keyframes", "1"], "ratio agent process / in-process"),
        "peria_costs.py": (["--tiny", "--steps", "2"], "plan_step_seconds_median"),
        # no size knob: the default component configs, ~6 min on 2 busy cores (TIMEOUT below)
        "component_costs.py": (["--threads", "1"], "{"),
        "env_speed.py": (["--repeats", "1", "--frames", "2", "--oracle-episodes", "1",
                          "--oracle-tasks", "PERIA/PutBlockInMatchingBowl-v0", "--out", str(tmp / "performance.md")],
                         "wrote"),
        "dataset_speed.py": (["--episodes", "1", "--shard-size", "1", "--min-items", "8", "--batch-size", "4",
                              "--out", str(tmp / "performance.md")], "items"),
        "harness_scaling.py": (["--tasks", "PutBlockInMatchingBowl", "--episodes", "1", "--configs", "local:1",
                                "--json", str(tmp / "scaling.json")], "| local | 1 |"),
        "oracle_recovery.py": (["--tasks", "PutBlockInMatchingBowl", "--episodes", "1", "--perturb", "1",
                                "--workers", "1", "--out", str(tmp / "recovery")], "PutBlockInMatchingBowl"),
        "image_planner_costs.py": (["--data", str(ROOT / "tests" / "data" / "sample"), "--n", "1",
                                    "--out", str(tmp / "costs.json")], "of SuSIE"),
        "lisa_costs.py": (["--data", str(ROOT / "tests" / "data" / "sample"), "--n", "1", "--out", str(tmp / "lisa.json")],
                          "lisa decision"),
        "tall_stacks.py": (["--movers", "2", "--seeds", "0"], ""),
        "vima_base_capacity.py": (["--copies", "1"], "| shape (1 copies) |"),
        "vima_grasp_trials.py": (["--trials", "1", "--workers", "1", "--shapes", "pentagon", "--out", str(tmp / "grasps")],
                                 "trials"),
    }


#: seconds a script may take (generous: the machine may be shared); scripts not named get 420
TIMEOUT = {"component_costs.py": 900}


SCRIPTS = sorted(p.name for p in BENCH.glob("*.py"))


def test_every_benchmark_has_a_case(tmp_path):
    """A new script in benchmarks/ needs its tiny setting here."""
    missing = sorted(set(SCRIPTS) - set(_cases(tmp_path)))
    assert not missing, f"add a tiny setting for {missing} to tests/test_benchmarks.py"


@pytest.mark.parametrize("script", SCRIPTS)
def test_benchmark_runs_tiny(script, tmp_path):
    args, expect = _cases(tmp_path)[script]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, str(BENCH / script), *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT.get(script, 420))
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    assert expect in out, out[-4000:]
