"""Provenance and the shared run machinery: the env hash covers every file that changes episodes
(``splits.yaml`` included), a dirty tree's diff is hashed into results.json and marked on the board,
and ``peria-bench run`` and ``peria-bench collect`` share one env cache and one worker pool."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
from pathlib import Path

import pytest

from peria_bench import provenance

REPO = Path(__file__).resolve().parent.parent
BOWLS = "PERIA/PutBlockInMatchingBowl-v0"


def _envs_copy(tmp_path: Path) -> Path:
    import peria_envs

    root = tmp_path / "peria_envs"
    shutil.copytree(Path(peria_envs.__file__).parent, root, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return root


def test_env_hash_covers_yaml_and_data_but_not_bytecode(tmp_path):
    root = _envs_copy(tmp_path)
    assert (root / "data" / "splits.yaml").exists()
    base = provenance.env_code_hash(root)
    assert base == provenance.env_code_hash(root)
    (root / "__pycache__").mkdir(exist_ok=True)
    (root / "__pycache__" / "x.cpython-311.pyc").write_bytes(b"bytecode")
    (root / "stale.pyc").write_bytes(b"bytecode")
    assert provenance.env_code_hash(root) == base  # compiled files never change episodes
    yaml = root / "data" / "splits.yaml"
    yaml.write_text(yaml.read_text() + "\n# one more line\n")
    changed = provenance.env_code_hash(root)
    assert changed != base
    (root / "data" / "words" / "english.txt").write_text("cat\n")
    assert provenance.env_code_hash(root) not in (base, changed)


def test_env_hash_of_the_package_is_its_directory():
    import peria_envs

    assert provenance.env_code_hash() == provenance.env_code_hash(Path(peria_envs.__file__).parent)


def _git(repo: Path, *args: str) -> bytes:
    return subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=repo,
                          check=True, capture_output=True).stdout


@pytest.fixture
def dirty_repo(tmp_path) -> tuple[Path, str]:
    repo = tmp_path / "repo"
    repo.mkdir()
    _git(repo, "init", "-q")
    (repo / "a.py").write_text("x = 1\n")
    _git(repo, "add", "a.py")
    _git(repo, "commit", "-q", "-m", "one")
    clean = provenance.git_state(repo)
    assert clean["dirty"] is False and clean["diff_sha256"] is None
    (repo / "a.py").write_text("x = 2\n")
    (repo / "untracked.py").write_text("ignored\n")  # untracked files are not part of the diff
    diff = _git(repo, "diff", "HEAD", "--binary", "--no-color", "--no-ext-diff")
    assert b"x = 2" in diff
    return repo, hashlib.sha256(diff).hexdigest()


def test_dirty_tree_records_the_diff_hash(dirty_repo):
    repo, want = dirty_repo
    state = provenance.git_state(repo)
    assert state["dirty"] is True and state["diff_sha256"] == want
    (repo / "a.py").write_text("x = 3\n")
    assert provenance.git_state(repo)["diff_sha256"] != want  # another change, another hash


def test_a_runs_own_folder_does_not_make_the_tree_dirty(dirty_repo):
    repo, want = dirty_repo
    (repo / "a.py").write_text("x = 1\n")  # code clean again
    out = repo / "results" / "run"
    out.mkdir(parents=True)
    (out / "results.json").write_text("{}\n")
    _git(repo, "add", "results")
    _git(repo, "commit", "-q", "-m", "a committed result")
    (out / "results.json").write_text('{"rerun": true}\n')  # a rerun rewrites its own folder
    assert provenance.git_state(repo)["dirty"] is True
    assert provenance.git_state(repo, exclude=out) == {"revision": provenance.git_state(repo)["revision"],
                                                        "dirty": False, "diff_sha256": None}
    (repo / "a.py").write_text("x = 2\n")  # but a change of code still does, and only it is hashed
    state = provenance.git_state(repo, exclude=out)
    assert state["dirty"] is True and state["diff_sha256"] == want
    assert provenance.git_state(repo, exclude=repo.parent / "elsewhere")["diff_sha256"] != want  # outside: all changes


def test_results_of_a_dirty_tree_carry_the_diff_hash_and_the_board_marks_them(dirty_repo, tmp_path, monkeypatch):
    from peria_bench import agents, harness, leaderboard

    repo, want = dirty_repo
    monkeypatch.setattr(provenance, "REPO", repo)
    out = tmp_path / "run"
    harness.evaluate(agents.load("oracle"), [BOWLS], 1, 0, out, progress=False)
    res = json.loads((out / "results.json").read_text())
    prov = res["provenance"]
    assert prov["git_dirty"] is True and prov["git_diff_sha256"] == want
    assert prov["invocations"][-1]["git_diff_sha256"] == want
    files = leaderboard.render([out / "results.json"], "board/")
    assert "oracle (train) †dirty" in files["table1_success.md"] and want[:12] in files["table1_success.md"]
    assert "uncommitted changes" in files["table1_success.md"] and "oracle (train) †dirty" in files["tasks.md"]
    # a clean tree's results carry no mark (as every committed board shows)
    monkeypatch.setattr(provenance, "git_state", lambda repo=None, exclude=None: {"revision": "0" * 40, "dirty": False,
                                                                    "diff_sha256": None})
    clean = tmp_path / "clean"
    harness.evaluate(agents.load("oracle"), [BOWLS], 1, 0, clean, progress=False)
    text = leaderboard.render([clean / "results.json"], "board/")["table1_success.md"]
    assert "†dirty" not in text and "uncommitted" not in text


def test_collect_and_the_harness_share_one_env_cache_and_one_pool():
    from peria_bench import harness
    from peria_bench.harness import local, ray_workers, runner
    from peria_data import collect, ray_backend
    from peria_envs import env_cache, workers

    assert harness.EnvCache is collect.EnvCache is env_cache.EnvCache
    assert isinstance(collect._PROCESS_ENVS, env_cache.EnvCache)
    assert isinstance(runner.EpisodeRunner(agent=None, config=harness.RunConfig()).cache, env_cache.EnvCache)
    assert isinstance(collect._Worker(collect.CollectConfig("x", (BOWLS,), 1)).envs, env_cache.EnvCache)
    assert local.WorkerPool is collect.WorkerPool is workers.WorkerPool
    src = [Path(m.__file__).read_text() for m in (ray_workers, ray_backend)]
    assert all("RayPool" in s for s in src)
    assert not hasattr(harness, "INPROCESS_ENVS")  # no module-level env handle an agent could reach


def test_evaluate_reuses_a_cache_of_the_caller():
    from peria_bench import agents, harness

    cache = harness.EnvCache(max_envs=2)
    _, first = harness.evaluate(agents.load("oracle"), [BOWLS], 1, 0, progress=False, envs=cache)
    env = next(iter(cache.envs.values()))
    _, again = harness.evaluate(agents.load("oracle"), [BOWLS], 1, 0, progress=False, envs=cache)
    assert next(iter(cache.envs.values())) is env and len(cache.envs) == 1
    assert (first[0].steps, first[0].success) == (again[0].steps, again[0].success)
    cache.close()
