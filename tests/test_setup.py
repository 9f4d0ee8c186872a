"""Vulkan driver selection, the doctor, and the CLI's first job."""

from __future__ import annotations

import json
import subprocess
import sys

from peria_envs import vulkan


def test_user_value_is_never_overridden():
    env = {"VK_ICD_FILENAMES": "/opt/my_icd.json"}
    assert vulkan.configure(env) == "user"
    assert env["VK_ICD_FILENAMES"] == "/opt/my_icd.json"


def test_sapien_default_is_replaced_by_lavapipe(monkeypatch):
    monkeypatch.setattr(vulkan, "nvidia_driver_present", lambda: False)
    monkeypatch.setattr(vulkan, "find_icd", lambda names, dirs=vulkan.ICD_DIRS: "/usr/share/vulkan/icd.d/lvp_icd.json")
    env = {"VK_ICD_FILENAMES": "/x/site-packages/sapien/vulkan_library/nvidia_icd.json"}
    assert vulkan.configure(env) == "lavapipe"
    assert env["VK_ICD_FILENAMES"].endswith("lvp_icd.json")
    env = {}
    assert vulkan.configure(env) == "lavapipe"


def test_gpu_driver_is_left_alone(monkeypatch):
    monkeypatch.setattr(vulkan, "nvidia_driver_present", lambda: True)
    env: dict[str, str] = {}
    assert vulkan.configure(env) == "nvidia"
    assert "VK_ICD_FILENAMES" not in env


def test_no_driver_reported(monkeypatch):
    monkeypatch.setattr(vulkan, "nvidia_driver_present", lambda: False)
    monkeypatch.setattr(vulkan, "find_icd", lambda names, dirs=vulkan.ICD_DIRS: None)
    assert vulkan.configure({}) == "none"


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "peria_bench.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_doctor_renders():
    out = _cli("doctor")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "test render    : ok" in out.stdout


def test_run_oracle_writes_results(tmp_path):
    out = _cli("run", "--agent", "oracle", "--tasks", "PutBlockInMatchingBowl", "--episodes", "2", "--seed", "3",
               "--out", str(tmp_path), "--save-images")
    assert out.returncode == 0, out.stdout + out.stderr
    results = json.loads((tmp_path / "results.json").read_text())
    r = results["PERIA/PutBlockInMatchingBowl-v0"]
    assert r["episodes"] == 2 and r["success_rate"] == 1.0
    assert results["provenance"]["agent"] == "oracle"
    assert (tmp_path / "images" / "PutBlockInMatchingBowl_top.png").stat().st_size > 0
    assert (tmp_path / "images" / "PutBlockInMatchingBowl_front.png").stat().st_size > 0
    lines = (tmp_path / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 2 and all(json.loads(x)["success"] for x in lines)


def test_cli_rejects_bad_input(tmp_path):
    out = _cli("run", "--agent", "oracle", "--tasks", "NoSuchTask", "--episodes", "1", "--out", str(tmp_path))
    assert out.returncode != 0 and "no task matches" in out.stderr
    out = _cli("run", "--agent", "nobody", "--tasks", "StackAllBlocks", "--episodes", "1", "--out", str(tmp_path))
    assert out.returncode != 0 and "unknown agent" in out.stderr


def test_random_agent_fails_honestly(tmp_path):
    out = _cli("run", "--agent", "random", "--tasks", "StackAllBlocks", "--episodes", "1", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    r = json.loads((tmp_path / "results.json").read_text())["PERIA/StackAllBlocks-v0"]
    assert r["episodes"] == 1 and r["errors"] == 0
    assert r["successes"] == 0 and r["mean_steps"] == r["mean_horizon"] + 2  # it ran to the step limit and failed


def test_doctor_explains_a_missing_renderer():
    import os

    env = dict(os.environ, VK_ICD_FILENAMES="/nonexistent/icd.json")
    out = subprocess.run([sys.executable, "-m", "peria_bench.cli", "doctor"], capture_output=True, text=True, env=env)
    assert out.returncode == 1
    assert "FAILED" in out.stdout and "mesa-vulkan-drivers" in out.stdout
