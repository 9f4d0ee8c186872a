"""CLIPort: shapes, label geometry, overfitting, resumable deterministic training, safetensors
checkpoints, the CLIP error path, and one episode through the harness.  Tiny models, < 1 minute."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from baselines.cliport import train as cliport_train
from baselines.cliport.data import CLIPortSteps
from peria_agents.components.actor.config import VARIANTS, CLIPortConfig
from peria_agents.components.actor.model import CLIPort
from peria_agents.components.actor.nets import correlate, rotated_crops
from peria_agents.components.actor.transforms import action_labels, decode_action, shift_batch
from peria_agents.components.tokenizer import WordTokenizer
from peria_envs.camera import TopCamera

SAMPLE = Path(__file__).parent / "data" / "sample"
torch.set_num_threads(1)


def _args(out: Path, *extra: str) -> argparse.Namespace:
    base = ["--data", str(SAMPLE), "--out", str(out), "--size", "tiny", "--no-depth", "--quiet",
            "--val-every", "1000", "--save-every", "1000", "--log-every", "5"]
    return cliport_train.add_train_arguments(argparse.ArgumentParser()).parse_args(base + list(extra))


@pytest.fixture(scope="module")
def tok() -> WordTokenizer:
    return WordTokenizer.build(["pick up the red block and place it in the blue bowl", "Stack all the blocks."], max_len=24)


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_shapes(variant, tok):
    cfg = CLIPortConfig.tiny(variant)
    model = CLIPort(cfg, tok if cfg.uses_text else None)
    w, h = cfg.image_size
    b = 2
    rgb = torch.randint(0, 255, (b, 3, h, w), dtype=torch.uint8)
    height = torch.rand(b, 1, h, w) * 0.1
    ids = model.tokenize(["pick up the red block", "stack all the blocks"])
    goal = torch.randint(0, 255, (b, 3, h, w), dtype=torch.uint8)
    att, trans = model.net(rgb, height, ids, goal, torch.tensor([[3, 4], [10, 20]]))
    assert att.shape == (b, cfg.pick_rotations, h, w)
    assert trans.shape == (b, cfg.place_rotations, h, w)
    labels = torch.tensor([[3, 4, 1, 20, 10, 2], [10, 20, 0, 0, 0, 3]])
    out = model.losses(rgb, height, ids, goal, labels)
    assert torch.isfinite(out["loss"]) and out["loss"] > 0


def test_default_config_shapes():
    cfg = CLIPortConfig("goal")
    net = CLIPort(cfg).net
    w, h = cfg.image_size
    att, trans = net(torch.zeros(1, 3, h, w, dtype=torch.uint8), torch.zeros(1, 1, h, w), None,
                     torch.zeros(1, 3, h, w, dtype=torch.uint8), torch.tensor([[5, 5]]))
    assert att.shape == (1, 8, 48, 64) and trans.shape == (1, 16, 48, 64)


def test_rotated_crop_convention():
    """A feature one pixel to the image right (table -y) of the pick, after a +90 deg table
    rotation (counter-clockwise seen from above), lies one pixel up (table +x)."""
    feat = torch.zeros(1, 1, 16, 16)
    feat[0, 0, 8, 9] = 1.0  # (u=9, v=8): right of the pick (8, 8)
    crops = rotated_crops(feat, torch.tensor([[8, 8]]), crop=8, n_rot=2)  # 0 and 90 degrees
    c = 4  # crop centre index
    assert crops[0, 0, 0, c, c + 1] == pytest.approx(1.0)
    assert crops[0, 1, 0, c - 1, c] == pytest.approx(1.0)  # rotated: above the centre
    # check it against the table geometry: rotate the table offset by +90 deg and project
    dx, dy = 0.0, -1.0  # right in the image is -y
    rx, ry = -dy, dx  # CCW 90 deg
    du, dv = -ry, -rx
    assert (du, dv) == (0.0, -1.0)
    # correlation: the kernel centred on the pick reproduces the map there
    key = feat.clone()
    logits = correlate(key, crops[:, :1])
    assert tuple(logits.shape) == (1, 1, 16, 16)
    assert int(logits[0, 0].flatten().argmax()) == 8 * 16 + 8


def test_labels_round_trip():
    cfg = CLIPortConfig(depth=True)
    cam = TopCamera(*cfg.image_size)
    h, w = cfg.image_size[1], cfg.image_size[0]
    height = np.zeros((h, w), np.float32)
    height[10:20, 10:20] = 0.06  # a tall block seen at a shifted pixel
    for action in ([-0.2, 0.1, 0.3, 0.0, -0.1, 1.2], [0.05, 0.2, -1.4, -0.3, -0.25, 3.0]):
        labels = action_labels(action, height, cam, cfg)
        back = decode_action(labels[:3], labels[3:], height, cam, cfg)
        px = 0.42 / w  # ~4.6 mm pixels
        assert abs(back[0] - action[0]) <= px and abs(back[1] - action[1]) <= px
        assert abs(back[3] - action[3]) <= px and abs(back[4] - action[4]) <= px
        err = lambda a, b, period: abs((a - b + period / 2) % period - period / 2)  # noqa: E731
        assert err(back[2], action[2], math.pi) <= math.pi / cfg.pick_rotations / 2 + 1e-6
        rel_true, rel = action[5] - action[2], back[5] - back[2]
        assert err(rel, rel_true, math.pi) <= math.pi / cfg.place_rotations / 2 + 1e-6
        assert -math.pi <= back[5] <= math.pi
    for b1 in range(cfg.pick_rotations):  # every bin decodes to yaws the env accepts
        for b2 in range(cfg.place_rotations):
            a = decode_action([3, 3, b1], [5, 5, b2], None, cam, cfg)
            assert -math.pi / 2 <= a[2] < math.pi / 2 and -math.pi <= a[5] <= math.pi


def test_shift_keeps_labels_inside():
    rgb = torch.zeros(1, 3, 10, 10, dtype=torch.uint8)
    rgb[0, :, 2, 3] = 255
    labels = torch.tensor([[3, 2, 0, 9, 9, 0]])
    r, _, _, lab = shift_batch(rgb, torch.zeros(1, 1, 10, 10), rgb.clone(), labels, torch.tensor([[4, -5]]))
    assert lab[0, 3] == 9 and lab[0, 1] == 0  # du clipped to 0 (place at the edge), dv clipped to -2
    assert r[0, 0, lab[0, 1], lab[0, 0]] == 255


def test_dataset_labels_match_actions():
    cfg = CLIPortConfig.tiny("language", depth=False)
    ds = CLIPortSteps(SAMPLE, cfg, split="train")
    assert len(ds) > 0 and ds.rgb.shape[1:] == (3, 24, 32)
    cam = TopCamera(*cfg.image_size)
    for i in range(len(ds)):
        action = ds.steps[i]["action"].numpy()
        back = decode_action(ds.labels[i, :3].tolist(), ds.labels[i, 3:].tolist(), None, cam, cfg)
        assert np.abs(back[[0, 1, 3, 4]] - action[[0, 1, 3, 4]]).max() < 0.42 / 32 * 1.5


def test_overfits_tiny_dataset(tmp_path):
    cliport_train.train(_args(tmp_path / "ck", "--variant", "language", "--steps", "50", "--limit", "4", "--batch-size", "4",
                              "--shift", "0", "--lr", "3e-3", "--warmup", "1"))
    hist = [h for h in json.loads((tmp_path / "ck" / "train_state" / "state.json").read_text())["history"] if h["kind"] == "train"]
    assert hist[0]["loss"] > 5.0
    assert hist[-1]["loss"] < 0.1, hist[-1]
    assert hist[-1]["pick_acc"] == 1.0 and hist[-1]["place_acc"] == 1.0
    assert (tmp_path / "ck" / "loss_curves.png").stat().st_size > 1000


def test_resume_is_deterministic_and_checkpoint_round_trips(tmp_path, monkeypatch):
    common = ["--variant", "both", "--steps", "6", "--batch-size", "2", "--save-every", "3"]
    cliport_train.train(_args(tmp_path / "a", *common))  # straight through

    class Stop(Exception):
        pass

    real = cliport_train.save_optimizer
    calls = {"n": 0}

    def crash_in_second_save(opt, path):  # killed in the middle of the step-6 save
        calls["n"] += 1
        if calls["n"] == 2:
            raise Stop
        real(opt, path)

    monkeypatch.setattr(cliport_train, "save_optimizer", crash_in_second_save)
    with pytest.raises(Stop):
        cliport_train.train(_args(tmp_path / "b", *common))
    monkeypatch.setattr(cliport_train, "save_optimizer", real)
    assert json.loads((tmp_path / "b" / "train_state" / "state.json").read_text())["step"] == 3
    cliport_train.train(_args(tmp_path / "b", *common))  # resumed from step 3 to step 6
    assert json.loads((tmp_path / "b" / "train_state" / "state.json").read_text())["step"] == 6
    a, b = CLIPort.load(tmp_path / "a").trainable_state(), CLIPort.load(tmp_path / "b").trainable_state()
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    # round trip: same weights, same predictions, tokenizer and config restored
    m = CLIPort.load(tmp_path / "a")
    w, h = m.cfg.image_size
    rgb = torch.randint(0, 255, (1, 3, h, w), dtype=torch.uint8, generator=torch.Generator().manual_seed(0))
    p1 = m.predict(rgb, None, "pick up the red block", rgb)
    m.save(tmp_path / "e")
    m2 = CLIPort.load(tmp_path / "e")
    assert m2.cfg == m.cfg and m2.tokenizer.vocab == m.tokenizer.vocab
    p2 = m2.predict(rgb, None, "pick up the red block", rgb)
    assert all(np.array_equal(x, y) for x, y in zip(p1, p2))
    from safetensors import safe_open

    with safe_open(str(tmp_path / "e" / "model.safetensors"), "pt") as f:
        assert f.metadata()["format"] == "peria-cliport/1"


def test_resume_refuses_other_settings(tmp_path):
    cliport_train.train(_args(tmp_path / "a", "--variant", "goal", "--steps", "2", "--batch-size", "2"))
    with pytest.raises(ValueError, match="other settings"):
        cliport_train.train(_args(tmp_path / "a", "--variant", "goal", "--steps", "2", "--batch-size", "2", "--lr", "1e-3"))


def test_clip_weights_missing_is_a_clear_error(tmp_path, monkeypatch):
    from peria_agents.components.actor import clip_backbone

    monkeypatch.delenv(clip_backbone.ENV_VAR, raising=False)
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "hf" / "hub"))
    with pytest.raises(clip_backbone.ClipWeightsNotFound, match="never downloaded") as exc:
        clip_backbone.find_weights(tmp_path / "nope.safetensors")
    assert "nope.safetensors" in str(exc.value) and clip_backbone.ENV_VAR in str(exc.value)
    with pytest.raises(clip_backbone.ClipWeightsNotFound):
        CLIPort(CLIPortConfig.published("e2e", clip_weights=str(tmp_path / "nope.pt")))
    hit = tmp_path / "rn50.bin"
    hit.write_bytes(b"x")
    monkeypatch.setenv(clip_backbone.ENV_VAR, str(hit))
    assert clip_backbone.find_weights(None) == hit


def test_agent_runs_through_harness(tmp_path, tok):
    from baselines.cliport.agent import CLIPortAgent
    from peria_bench import harness

    CLIPort(CLIPortConfig.tiny("language", depth=True), tok).save(tmp_path / "ck")  # untrained, RGB-D
    agent = CLIPortAgent(checkpoint=str(tmp_path / "ck"))
    assert agent.spec.image_size == (128, 96) and agent.spec.depth
    summary, results = harness.evaluate(agent, ["PERIA/PutBlockInMatchingBowl-v0"], 1, [0], tmp_path / "run",
                                        progress=False, planner="oracle-language")
    (r,) = results
    assert r.error is None, r.error
    assert r.steps >= 1 and "PERIA/PutBlockInMatchingBowl-v0" in summary
    assert agent.last["text"] and agent.last["text"].startswith("pick up")  # the oracle's sub-instruction
    # without a planner a low-level actor says what it needs
    obs = {"top_rgb": np.zeros((96, 128, 3), np.uint8), "top_depth": np.full((96, 128, 1), 2.0, np.float32)}
    with pytest.raises(RuntimeError, match="oracle-language"):
        agent.act(obs, {})
    # a planner with nothing to say (no next step) gets an empty condition, counted
    from peria_agents.base import Plan

    n = agent.fallbacks
    assert agent.act(obs, {"plan": Plan(subinstruction=None)}).shape == (6,)
    assert agent.fallbacks == n + 1


def test_peria_bench_train_trains_through_the_registry(tmp_path):
    from peria_bench import cli

    argv = ["train", "--agent", "cliport", "--variant", "goal", "--data", str(SAMPLE), "--out", str(tmp_path / "ck"),
            "--size", "tiny", "--no-depth", "--steps", "4", "--batch", "2", "--log-every", "2", "--quiet"]
    assert cli.main(argv) == 0
    ck = tmp_path / "ck"
    assert (ck / "model.safetensors").is_file() and (ck / "loss_curves.png").stat().st_size > 1000
    rows = [json.loads(line) for line in (ck / "train_log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if r["kind"] == "train"] == [2, 4]
    training = json.loads((ck / "config.json").read_text())["extras"]["training"]
    assert training["steps"] == 4 and training["batch"] == 2 and training["examples"] == 8
    assert training["device"] == "cpu" and training["cpu_seconds"] > 0 and training["wall_seconds"] > 0
    assert cli.main(argv) == 0  # the same command again resumes at the end: nothing to do, nothing changed
    assert len((ck / "train_log.jsonl").read_text().splitlines()) == len(rows)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"--agent": "nonsense"}, "unknown trainer 'nonsense'"),
        ({"--data": "/nonexistent/data"}, "no dataset folder"),
        ({"--data": str(Path(__file__).parent)}, "no training steps .*peria-bench collect"),
        ({"--no-depth": None}, "no depth"),  # the sample was collected without depth: the RGB-D actor cannot use it
        ({"--device": "cuda:7"} if not torch.cuda.is_available() else {"--device": "tpu"}, "device"),
        ({"--steps": "0"}, "--steps must be >= 1"),
    ],
)
def test_train_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, change, message):
    from peria_bench import cli

    opts = {"--agent": "cliport", "--variant": "goal", "--data": str(SAMPLE), "--out": str(tmp_path / "ck"), "--steps": "2"}
    opts.update({"--no-depth": ""})
    opts.update(change)
    argv = ["train"] + [x for kv in opts.items() if kv[1] is not None for x in kv if x] + ["--size", "tiny", "--quiet"]
    with pytest.raises(SystemExit, match=message) as exc:
        cli.main(argv)
    assert str(exc.value).startswith("error: ") and "\n" not in str(exc.value)
    assert not (tmp_path / "ck").exists()


def test_train_refuses_a_folder_that_is_not_its_checkpoint(tmp_path):
    from peria_bench import cli

    (tmp_path / "ck").mkdir()
    (tmp_path / "ck" / "notes.txt").write_text("mine")
    with pytest.raises(SystemExit, match="not a resumable checkpoint"):
        cli.main(["train", "--agent", "cliport", "--variant", "goal", "--data", str(SAMPLE), "--out", str(tmp_path / "ck"),
                  "--size", "tiny", "--no-depth", "--steps", "2", "--quiet"])
    assert sorted(p.name for p in (tmp_path / "ck").iterdir()) == ["notes.txt"]



def test_offline_eval(tmp_path, tok):
    from baselines.cliport import offline_eval

    CLIPort(CLIPortConfig.tiny("e2e", depth=False), WordTokenizer.build(["stack all the blocks"], 24)).save(tmp_path / "ck")
    assert offline_eval.main([str(tmp_path / "ck"), "--data", str(SAMPLE), "--out", str(tmp_path / "r.json")]) == 0
    res = json.loads((tmp_path / "r.json").read_text())["results"]
    assert res["all"]["steps"] == sum(r["steps"] for t, r in res.items() if t != "all") > 0
    assert 0.0 <= res["all"]["pick"] <= 1.0


REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_committed_checkpoints_load(variant):
    from baselines.cliport.agent import CLIPortAgent

    path = REPO / "checkpoints" / "cliport" / variant
    assert (path / "model.safetensors").stat().st_size < 20 * 2**20
    agent = CLIPortAgent(checkpoint=variant)  # a variant name means the committed checkpoint
    assert agent.cfg.variant == variant and agent.spec.depth and agent.spec.image_size == (128, 96)


@pytest.mark.parametrize("suite", ["letters", "vima"])
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_committed_suite_checkpoints_load_by_name(suite, variant):
    from baselines.cliport.agent import CLIPortAgent

    path = REPO / "checkpoints" / "cliport" / suite / variant
    assert (path / "model.safetensors").stat().st_size < 20 * 2**20
    agent = CLIPortAgent(checkpoint=f"{suite}/{variant}")
    assert agent.checkpoint == str(path)
    assert agent.cfg.variant == variant and agent.spec.depth


def test_unknown_checkpoint_names_the_committed_ones():
    from baselines.cliport.agent import CLIPortAgent

    with pytest.raises(FileNotFoundError, match="known: .*cliport/vima/goal"):
        CLIPortAgent(checkpoint="vima/nonsense")


# the CLIPort boards are regenerated with every other board: tests/test_harness.py::test_every_committed_board_regenerates_byte_identically


def test_word_analysis_types_phrases_and_measures_sensitivity(tok):
    from baselines.cliport import word_analysis as wa

    text = "pick up the small red block in the top left area and place it in the blue bowl"
    pick, place = wa.phrases(text)
    assert wa.word_types(pick) == ("colour", "size", "position") and wa.word_types(place) == ("colour",)
    assert wa.word_types("place it on a free spot of the table") == ("none",)
    assert wa.swap_word(pick, "colour") == "pick up the small green block in the top left area"
    assert wa.swap_word(place, "position") is None
    cfg = CLIPortConfig.tiny("language", depth=False)
    ds = CLIPortSteps(SAMPLE, cfg, split=None)
    torch.manual_seed(0)
    res = wa.analyse(CLIPort(cfg, WordTokenizer.build(ds.all_texts(), 24)).eval(), ds)
    assert sum(r["steps"] for r in res["pick"].values()) >= len(ds)  # every step counted under each of its types
    rows = [r for stage in res.values() for r in stage.values()]
    assert any("colour_sensitivity" in r for r in rows)
    assert all(0.0 <= r.get("colour_sensitivity", 0.0) <= 1.0 and 0.0 <= r["accuracy"] <= 1.0 for r in rows)
    with pytest.raises(ValueError, match="reads no words"):
        wa.analyse(CLIPort(CLIPortConfig.tiny("goal", depth=False)), ds)


@pytest.mark.parametrize("name", ["letters/language_prior", "letters/both_prior"])
def test_committed_prior_checkpoints_load_and_act(name):
    """The Letters actors with the object prior (issue 17) load by name and act on a plain frame."""
    from baselines.cliport.agent import CLIPortAgent

    agent = CLIPortAgent(checkpoint=name)
    assert agent.cfg.object_prior and agent.cfg.object_fields == ("color", "letter")
    obs = {"top_rgb": np.full((96, 128, 3), 120, np.uint8), "top_depth": np.full((96, 128, 1), 1000, np.uint16)}
    goal = obs["top_rgb"] if agent.cfg.uses_goal else None
    action = agent.policy.act(obs, "move the cyan letter e to the right of the red letter b", goal)
    assert np.isfinite(action).all()
