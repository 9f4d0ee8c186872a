"""The harness: registry and plugins, privileged-data enforcement, oracle planners, crash isolation,
resume after a kill, seeding independent of worker count (local processes and Ray), metrics, the
SB3 adapter, and the committed leaderboards (golden files)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from peria_agents import AGENT_INFO_KEYS, Plan
from peria_bench import agents, harness, leaderboard, metrics

REPO = Path(__file__).resolve().parent.parent
TESTS = Path(__file__).resolve().parent
PY = sys.executable
BOWLS = "PERIA/PutBlockInMatchingBowl-v0"
STACK = "PERIA/StackAllBlocks-v0"
COMPARED = ("seed", "success", "progress", "steps", "horizon", "instruction", "subinstructions", "error")


def _env(**extra):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), env.get("PYTHONPATH", "")])
    env.update(extra)
    return env


def _cli(*args, **kw):
    return subprocess.run([PY, "-m", "peria_bench.cli", *args], capture_output=True, text=True, env=_env(), cwd=REPO, **kw)


def _log(out: Path) -> list[dict]:
    return [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines() if x.strip()]


def _by_key(records) -> dict:
    out = {}
    for r in records:
        r = r if isinstance(r, dict) else r.__dict__
        out[(r["env_id"], r["run_seed"], r["index"])] = {k: r[k] for k in COMPARED}
    return out


# ----------------------------------------------------------------------------- registry, plugins
def test_listing_agents_imports_no_model_code():
    """Listing reads class attributes (agent modules import torch and weights lazily), never model code."""
    code = (
        "import sys\n"
        "from peria_bench import cli\n"
        "cli.main(['list', 'agents'])\n"
        "heavy = [m for m in ('torch', 'stable_baselines3', 'sapien', 'mani_skill', 'peria_envs', 'ray',"
        " 'peria_agents.components.actor.model') if m in sys.modules]\n"
        "print('HEAVY', heavy)\n"
    )
    out = subprocess.run([PY, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0, out.stderr
    assert "HEAVY []" in out.stdout, out.stdout
    rows = {line.split()[0]: line.split() for line in out.stdout.splitlines()[1:] if line.strip() and not line.startswith("HEAVY")}
    # name, plans in, privileged, default checkpoint, source
    assert rows["oracle"][1:4] == ["language", "yes", "-"] and rows["oracle"][4] == "built-in"
    assert rows["cliport"][1:5] == ["nothing", "no", "cliport/e2e", "built-in"]
    for name in ("random", "goal-diff", "sb3"):
        assert rows[name][1:3] == ["nothing", "no"] and rows[name][4] == "built-in"


def test_registry_resolves_names_and_targets():
    assert type(agents.load("random")).__name__ == "RandomAgent"
    assert agents.load("harness_agents:ConstantAgent").name == "constant"
    assert agents.load("random", seed=3).seed == 3
    with pytest.raises(ValueError, match="unknown agent"):
        agents.load("nobody")
    with pytest.raises(ValueError, match="cannot load"):
        agents.load("harness_agents:Missing")
    with pytest.raises(TypeError, match="not a peria_agents.Agent"):
        agents.load("harness_agents:NotAnAgent")
    with pytest.raises(ValueError, match="cannot build"):
        agents.load("random", checkpoint="x.zip")  # RandomAgent takes no checkpoint


def test_plugin_package_through_entry_point(tmp_path):
    pkg = REPO / "examples" / "peria_plugin_example"
    pip = [PY, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(pip + ["install", "--no-deps", "--no-build-isolation", "-e", str(pkg)], check=True, capture_output=True)
    try:
        listed = _cli("list", "agents")
        assert "blob-shuffle" in listed.stdout and "plugin" in listed.stdout, listed.stdout
        out = _cli("run", "--agent", "blob-shuffle", "--tasks", "PutBlockInMatchingBowl", "--episodes", "1",
                   "--workers", "0", "--quiet", "--out", str(tmp_path))
        assert out.returncode == 0, out.stderr[-2000:]
        res = json.loads((tmp_path / "results.json").read_text())
        assert res["provenance"]["agent"] == "blob-shuffle"
        assert res["config"]["agent_target"] == "peria_plugin_example.agent:BlobShuffleAgent"
        assert res[BOWLS]["episodes"] == 1 and res[BOWLS]["errors"] == 0
        assert res[BOWLS]["plans"]["steps"] >= 1  # its plans are scored against the ground truth
    finally:
        subprocess.run(pip + ["uninstall", "-y", "peria-plugin-example"], capture_output=True)
    assert "blob-shuffle" not in _cli("list", "agents").stdout


# ----------------------------------------------------------------------------- what agents see
def test_non_privileged_agents_never_see_annotations_and_get_their_spec():
    from harness_agents import RecordingAgent, RecordingOracle

    agent = RecordingAgent()
    _, results = harness.evaluate(agent, [BOWLS], 1, 0, progress=False)
    assert results[0].error is None, results[0].error
    assert agent.seen and all(set(keys) <= set(AGENT_INFO_KEYS) for _, keys, _ in agent.seen)
    assert all("annotations" not in keys and "success" not in keys for _, keys, _ in agent.seen)
    shapes = agent.seen[0][2]  # the env was built from the spec: two views, 64x48, depth
    assert shapes == {"top_rgb": (48, 64, 3), "top_depth": (48, 64, 1), "front_rgb": (48, 64, 3), "front_depth": (48, 64, 1)}
    oracle = RecordingOracle()
    _, results = harness.evaluate(oracle, [BOWLS], 1, 0, progress=False)
    assert results[0].success and all(a is not None for a in oracle.annotations)


def test_oracle_planner_feeds_ground_truth_plans():
    from harness_agents import RecordingOracle

    agent = RecordingOracle()  # acts like the oracle, so the subgoal must equal the next observation
    summary, results = harness.evaluate(agent, [STACK], 1, 0, progress=False, planner="oracle-both")
    r = results[0]
    assert r.success and r.error is None and r.plan_desync == 0
    assert len(agent.plans) == r.steps
    for t, plan in enumerate(agent.plans):
        assert isinstance(plan, Plan) and plan.extras["source"] == "oracle-both"
        assert plan.subinstruction == agent.annotations[t]["next_subinstruction"] == r.subinstructions[t]
        if t + 1 < len(agent.obs):
            assert np.array_equal(plan.subgoal_image, agent.obs[t + 1])
    plans = summary[STACK]["plans"]  # the oracle's own plans are scored too (trivially perfect)
    assert plans["token_accuracy"] == 1.0 and plans["semantic_similarity"] == pytest.approx(1.0)

    agent = RecordingOracle()
    harness.evaluate(agent, [STACK], 1, 0, progress=False, planner="oracle-language")
    assert all(p.subgoal_image is None and p.subinstruction for p in agent.plans)


def test_a_crashing_episode_is_a_recorded_failure(tmp_path):
    from harness_agents import CrashingAgent

    summary, results = harness.evaluate(CrashingAgent(), [BOWLS], 3, 0, tmp_path, progress=False)
    assert [r.error is not None for r in results] == [False, True, False]
    assert "RuntimeError: boom" in results[1].error
    assert summary[BOWLS]["errors"] == 1 and summary[BOWLS]["episodes"] == 3
    assert len(_log(tmp_path)) == 3


# ----------------------------------------------------------------------------- processes
@pytest.mark.slow
def test_worker_death_kill_resume_and_worker_count_independence(tmp_path):
    """An agent process that dies costs one episode; a killed run resumes; 2, 1 and 0 workers agree."""
    out, marker = tmp_path / "run", tmp_path / "marker"
    args = ["run", "--agent", "harness_agents:DyingOnceOracle", "--agent-arg", f"marker={marker}",
            "--tasks", "PutBlockInMatchingBowl", "--episodes", "3", "--seeds", "0,1", "--level", "train", "--quiet",
            "--out", str(out)]
    proc = subprocess.Popen([PY, "-m", "peria_bench.cli", *args, "--workers", "2"], cwd=REPO, env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    log = out / "episodes.jsonl"
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if log.exists() and len(log.read_text().splitlines()) >= 2:
            break
        time.sleep(0.1)
    assert proc.poll() is None, "the run finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its workers, mid-run
    proc.wait()
    first = _log(out)
    assert 2 <= len(first) < 6

    resumed = _cli(*args, "--workers", "1")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    records = _log(out)
    keys = [(r["env_id"], r["run_seed"], r["index"]) for r in records]
    assert len(keys) == len(set(keys)) == 6, "finished episodes must not be rerun"
    res = json.loads((out / "results.json").read_text())
    assert res["timing"]["episodes_resumed"] == len(first)
    died = [r for r in records if r["error"]]
    assert len(died) == 1 and "agent process died during act (exit code 3)" in died[0]["error"]  # its worker lives on

    _, inproc = harness.evaluate(agents.load("oracle"), [BOWLS], 3, [0, 1], progress=False)
    expected = _by_key(inproc)
    got = _by_key(records)
    for k, v in got.items():
        if v["error"] is None:
            assert v == expected[k], k
    assert all(v["success"] for v in expected.values())


def test_resume_refuses_episodes_of_changed_env_code(tmp_path, monkeypatch):
    from peria_bench import provenance

    out = tmp_path / "run"
    harness.evaluate(agents.load("oracle"), [BOWLS], 1, 0, out, progress=False)
    assert json.loads((out / "run.json").read_text())["env_code_sha256"] == provenance.env_code_hash()
    monkeypatch.setattr(provenance, "env_code_hash", lambda: "0" * 64)  # the envs changed since
    with pytest.raises(ValueError, match="env code changed"):
        harness.evaluate(agents.load("oracle"), [BOWLS], 2, 0, out, progress=False)
    _, results = harness.evaluate(agents.load("oracle"), [BOWLS], 2, 0, out, progress=False, resume=False)
    assert len(results) == 2 and len(_log(out)) == 2  # --fresh reran both episodes


@pytest.mark.slow
def test_ray_backend_matches_local_and_survives_a_dead_actor(tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": str(TESTS)}})
    try:
        ref = agents.AgentRef("harness_agents:DyingOnceOracle", kwargs={"marker": str(tmp_path / "m")})
        # one actor: its agent process dies in the first episode and a fresh agent process runs the other two
        _, results = harness.evaluate(ref, [BOWLS], 3, 0, tmp_path / "ray", progress=False, workers=1, backend="ray")
    finally:
        ray.shutdown()
    errors = [r for r in results if r.error]
    assert len(errors) == 1 and "agent process died during act (exit code 3)" in errors[0].error
    _, local = harness.evaluate(agents.load("oracle"), [BOWLS], 3, 0, progress=False)
    expected = _by_key(local)
    for k, v in _by_key(results).items():
        if v["error"] is None:
            assert v == expected[k]
    assert json.loads((tmp_path / "ray" / "results.json").read_text())["config"]["backend"] == "ray"


# ----------------------------------------------------------------------------- metrics, seeds
def test_episode_seeds_depend_only_on_seed_task_and_index():
    a = harness.episode_seed(0, BOWLS, 3)
    assert a == harness.episode_seed(0, BOWLS, 3)
    assert len({a, harness.episode_seed(1, BOWLS, 3), harness.episode_seed(0, STACK, 3), harness.episode_seed(0, BOWLS, 4)}) == 4


def test_metrics():
    lo, hi = metrics.wilson_interval(0, 10)
    assert lo == 0.0 and 0.27 < hi < 0.28
    lo, hi = metrics.wilson_interval(10, 10)
    assert 0.72 < lo < 0.73 and hi == 1.0
    assert metrics.mean_std([0.5, 0.7]) == pytest.approx((0.6, 0.1414213), rel=1e-5)
    gt = "pick up the red block and place it on the blue block"
    assert metrics.token_accuracy(gt, gt) == 1.0
    assert metrics.token_accuracy("pick up the green block and place it on the blue block", gt) == pytest.approx(1 - 1 / 12)
    assert metrics.semantic_similarity(gt, gt) == pytest.approx(1.0)
    near = metrics.semantic_similarity("pick up the red block and place it in the blue bowl", gt)
    far = metrics.semantic_similarity("spell the word cat", gt)
    assert 0 <= far < near < 1
    img = np.random.default_rng(0).integers(0, 255, (96, 128, 3), dtype=np.uint8)
    assert metrics.ssim(img, img) == pytest.approx(1.0) and metrics.psnr(img, img) == 100.0
    noisy = np.clip(img.astype(int) + 20, 0, 255).astype(np.uint8)
    assert metrics.ssim(noisy, img) < 1.0 and metrics.psnr(noisy, img) < 40
    steps = [{"subinstruction": "a b", "gt_subinstruction": "a b", "image_ssim_row": [0.9, 0.2]},
             {"subinstruction": "c d", "gt_subinstruction": "c d", "image_ssim_row": [0.8, 0.3]}]
    assert metrics.retrieval_consistency(steps) == (1, 2)


def test_sb3_adapter(tmp_path):
    import gymnasium as gym
    from stable_baselines3 import PPO

    from peria_agents.sb3 import primitive_bounds

    class Spaces(gym.Env):
        observation_space = gym.spaces.Dict({"top_rgb": gym.spaces.Box(0, 255, (96, 128, 3), np.uint8)})
        action_space = gym.spaces.Box(-1.0, 1.0, (6,), np.float32)

    model = PPO("MultiInputPolicy", Spaces(), n_steps=8, batch_size=8, device="cpu", seed=0)
    ckpt = tmp_path / "model.zip"
    model.save(ckpt)
    agent = agents.load("sb3", checkpoint=str(ckpt))
    assert agent.spec.image_size == (128, 96) and agent.spec.views == ("top",)
    a = agent.act({"top_rgb": np.zeros((96, 128, 3), np.uint8)}, {})
    low, high = primitive_bounds()
    assert a.shape == (6,) and np.all(a >= low) and np.all(a <= high)
    summary, results = harness.evaluate(agent, [BOWLS], 1, 0, tmp_path / "eval", progress=False)
    assert results[0].error is None, results[0].error
    res = json.loads((tmp_path / "eval" / "results.json").read_text())
    assert res["provenance"]["checkpoint_sha256"] == agents.checkpoint_hash(ckpt)


# ----------------------------------------------------------------------------- leaderboards
def _board_commands() -> list[tuple[Path, list[str], str]]:
    """(board folder, results paths, --out) of every committed board, from the command its README states."""
    import re
    import shlex

    out = []
    for readme in sorted((REPO / "leaderboards").rglob("README.md")):
        m = re.search(r"Generated by `(peria-bench leaderboard [^`]+)`", readme.read_text())
        if m:
            args = shlex.split(m.group(1))[2:]
            i = args.index("--out")
            out.append((readme.parent, args[:i], args[i + 1]))
    return out


def test_every_committed_board_regenerates_byte_identically():
    """Issue 21 item 6: each board under leaderboards/ (the paper-shaped one, CLIPort's, each method's)
    is what `peria-bench leaderboard` makes of its committed results today."""
    boards = _board_commands()
    assert len(boards) >= 4
    cwd = os.getcwd()
    os.chdir(REPO)
    try:
        for folder, paths, out in boards:
            files = leaderboard.render(paths, out)
            for name, text in files.items():
                committed = folder / name
                assert committed.exists(), f"{committed.relative_to(REPO)} is not committed"
                assert committed.read_text() == text, f"{committed.relative_to(REPO)} differs; regenerate with: {text.splitlines()[2]}"
    finally:
        os.chdir(cwd)


def test_plan_extras_keep_small_json_scalars_only():
    from peria_bench.harness.episode import MAX_EXTRA_CHARS, plan_extras

    kept = plan_extras({"skill": np.int64(3), "nearest": "put it in a bowl", "p": np.float32(0.5), "ok": True,
                        "none": None, "source": "lisa", "image": np.zeros((2, 2)), "report": "x" * (MAX_EXTRA_CHARS + 1)})
    assert kept == {"skill": 3, "nearest": "put it in a bowl", "p": 0.5, "ok": True, "none": None}
    assert type(kept["skill"]) is int and json.loads(json.dumps(kept)) == kept
