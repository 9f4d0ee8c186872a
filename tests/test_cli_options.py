"""Bad options fail fast: one line, a non-zero exit, nothing written; ``run`` defaults to held-out L1."""

from __future__ import annotations

import gymnasium as gym
import pytest

import peria_envs  # noqa: F401  (registers the envs)
from peria_bench import cli


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "--agent", "random", "--level", "L9"], "unknown level 'L9'"),
        (["run", "--agent", "random", "--workers", "-1"], "--workers must be >= 0"),
        (["run", "--agent", "random", "--episode-timeout", "0"], "--episode-timeout must be > 0"),
        (["run", "--agent", "random", "--tasks", "NoSuchTask"], "no task matches 'NoSuchTask'"),
        (["run", "--agent", "nobody"], "unknown agent 'nobody'"),
        (["run", "--agent", "random", "--episodes", "0"], "--episodes must be >= 1"),
        (["run", "--agent", "random", "--ray-address", "127.0.0.1:1"], "--ray-address needs --backend ray"),
        (["collect", "--level", "L9"], "unknown level"),
        (["collect", "--image-size", "0", "0"], "two positive integers"),
        (["collect", "--obs-mode", "depth"], "unknown --obs-mode 'depth'"),
        (["collect", "--shard-size", "0"], "--shard-size must be >= 1"),
    ],
)
def test_bad_options_fail_before_anything_runs(tmp_path, argv, message):
    out = tmp_path / "out"
    with pytest.raises(SystemExit, match=message) as exc:
        cli.main([*argv, "--out", str(out)])
    text = str(exc.value)
    assert text.startswith("error: ") and "\n" not in text
    assert not out.exists()


def test_run_evaluates_held_out_layouts_unless_told():
    args = cli.build_parser().parse_args(["run", "--agent", "random"])
    assert args.level == "L1"
    assert cli.build_parser().parse_args(["collect"]).level == "train"  # demonstrations come from training layouts


@pytest.mark.parametrize("size", [(0, 0), (128, -1), (12.5, 96), (128,), "128x96"])
def test_env_refuses_a_bad_image_size(size):
    with pytest.raises(ValueError, match="two positive integers"):
        gym.make("PERIA/PutBlockInMatchingBowl-v0", image_size=size)
