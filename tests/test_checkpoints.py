"""The one checkpoint resolver: committed names, folders, ``$PERIA_CHECKPOINTS``, and a non-editable install."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from peria_agents import checkpoints

REPO = Path(__file__).resolve().parents[1]


def _ck(root: Path, name: str, text: str = "{}") -> Path:
    d = root / name
    d.mkdir(parents=True)
    (d / "config.json").write_text(text)
    return d


def test_committed_names_resolve_from_the_source_tree(monkeypatch):
    monkeypatch.delenv(checkpoints.ENV_VAR, raising=False)
    names = checkpoints.available()
    for name in ("cliport/e2e", "cliport/goal", "cliport/letters/both", "cliport/vima/goal"):
        assert names[name] == REPO / "checkpoints" / name
        assert checkpoints.resolve(name) == REPO / "checkpoints" / name
    assert checkpoints.resolve("vima/goal", prefix="cliport") == REPO / "checkpoints" / "cliport" / "vima" / "goal"


def test_a_folder_wins_and_env_var_roots_come_first(tmp_path, monkeypatch):
    mine = _ck(tmp_path / "elsewhere", "my_run")
    assert checkpoints.resolve(str(mine)) == mine
    root = tmp_path / "root"
    shadow = _ck(root, "cliport/e2e")
    extra = _ck(root, "peria/blocks_bowls")
    monkeypatch.setenv(checkpoints.ENV_VAR, str(root))
    assert checkpoints.resolve("cliport/e2e") == shadow  # $PERIA_CHECKPOINTS is searched first
    assert checkpoints.resolve("peria/blocks_bowls") == extra
    assert checkpoints.resolve("cliport/vima/goal") == REPO / "checkpoints" / "cliport" / "vima" / "goal"


def test_unknown_names_list_what_exists(tmp_path, monkeypatch):
    monkeypatch.delenv(checkpoints.ENV_VAR, raising=False)
    with pytest.raises(checkpoints.CheckpointNotFound, match=r"known: .*cliport/vima/goal.*PERIA_CHECKPOINTS"):
        checkpoints.resolve("cliport/vima/nonsense")
    (tmp_path / "empty").mkdir()
    with pytest.raises(checkpoints.CheckpointNotFound, match="not a checkpoint folder"):
        checkpoints.resolve(tmp_path / "empty")


def test_non_editable_install_finds_checkpoints_through_the_env_var(tmp_path):
    """``pip install .`` (not editable) ships no checkpoints: names then fail with a message saying
    how to point at them, and resolve once ``PERIA_CHECKPOINTS`` names a clone's folder."""
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--target",
                    str(target), str(REPO)], check=True, capture_output=True, cwd=tmp_path)
    assert (target / "peria_agents" / "checkpoints.py").is_file() and not (target / "checkpoints").exists()
    code = ("import peria_agents, peria_agents.checkpoints as c\n"
            "assert peria_agents.__file__.startswith(%r), peria_agents.__file__\n"
            "try:\n    print(c.resolve('cliport/vima/goal'))\n"
            "except c.CheckpointNotFound as e:\n    print('ERROR', e)\n").replace("%r", repr(str(target)))
    # -S: no site-packages processing, so the editable install of this tree is not on the path
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(target), sysconfig.get_paths()["purelib"]])}
    env.pop(checkpoints.ENV_VAR, None)
    out = subprocess.run([sys.executable, "-S", "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ERROR unknown checkpoint") and checkpoints.ENV_VAR in out.stdout
    env[checkpoints.ENV_VAR] = str(REPO / "checkpoints")
    out = subprocess.run([sys.executable, "-S", "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(REPO / "checkpoints" / "cliport" / "vima" / "goal")


def test_equal_weights_give_equal_bytes(tmp_path):
    """safetensors writes its metadata map in a random order; save_weights must not (digests pin files)."""
    import torch
    from safetensors.torch import load_file

    from peria_agents.components.component_io import save_weights

    meta = {f"key{i}": str(i) for i in range(12)}
    tensors = {"b": torch.arange(6.0).reshape(2, 3), "a": torch.ones(5, dtype=torch.int64)}
    files = [save_weights(tmp_path / f"w{i}.safetensors", tensors, metadata=meta) for i in range(6)]
    assert len({f.read_bytes() for f in files}) == 1
    back = load_file(str(files[0]))
    assert torch.equal(back["b"], tensors["b"]) and torch.equal(back["a"], tensors["a"])
    shared = torch.nn.Linear(3, 3)
    model = torch.nn.ModuleDict({"x": shared, "y": shared})  # tied weights: written once
    files = [save_weights(tmp_path / f"m{i}.safetensors", model=model, metadata=meta) for i in range(6)]
    assert len({f.read_bytes() for f in files}) == 1 and not list(tmp_path.glob("*.tmp"))
