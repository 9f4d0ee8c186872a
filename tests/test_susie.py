"""SuSIE on tiny models and the sample dataset: sampling shapes, fine-tuning (overfits a tiny set,
deterministic, resumable, one-line refusals), round trip, the oracle sub-instruction it needs, and
one episode through the harness under ``--planner oracle-language``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from baselines.susie import train as susie_train
from baselines.susie.agent import MissingSubinstruction, SuSIEAgent
from baselines.susie.model import SuSIEPlanner, SuSIESampling
from peria_agents.base import AGENT_INFO_KEYS, Plan
from peria_agents.components import corpora, train_loop
from peria_agents.components.image_editor import EditorConfig, ImageEditor
from peria_agents.components.text_tokenizer import TextTokenizer

torch.set_num_threads(1)
SAMPLE = Path(__file__).parent / "data" / "sample"
BOWLS = "PERIA/PutBlockInMatchingBowl-v0"


@pytest.fixture(scope="module")
def editor_ck(tmp_path_factory) -> Path:
    """A tiny untrained editor on a tokenizer of the sample's plans: SuSIE's starting point."""
    texts = [t for ins, subs in corpora.plans(SAMPLE, None) for t in (ins, *subs)]
    tok = TextTokenizer.train(texts * 2, vocab_size=300, max_len=48)
    torch.manual_seed(0)
    return ImageEditor(EditorConfig.tiny(len(tok)), tok).save(tmp_path_factory.mktemp("susie") / "editor")


def _train(out: Path, editor: Path, *extra: str) -> Path:
    argv = ["--data", str(SAMPLE), "--out", str(out), "--editor", str(editor), "--steps", "4", "--batch", "4",
            "--log-every", "2", "--save-every", "2", "--val-every", "4", "--val-limit", "2", "--sample-steps", "2",
            "--warmup", "1", "--quiet", *extra]
    return susie_train.TRAINER.train(susie_train.add_arguments(argparse.ArgumentParser()).parse_args(argv))


def test_sampling_settings_and_subgoal_shape(editor_ck):
    planner = SuSIEPlanner.load(editor_ck)
    assert (planner.sampling.text_scale, planner.sampling.image_scale) == (7.5, 2.5)  # SuSIE's prompt_w, context_w
    obs = np.random.default_rng(0).integers(0, 255, (96, 128, 3), dtype=np.uint8)
    planner.sampling.steps = 2
    out = planner.subgoal(obs, "put the red block in the red bowl", seed=3)
    assert out.shape == (12, 16, 3) and 0 <= out.min() and out.max() <= 1
    assert np.array_equal(out, planner.subgoal(obs, "put the red block in the red bowl", seed=3))  # deterministic
    with pytest.raises(ValueError, match="needs a sub-instruction"):
        planner.subgoal(obs, "")
    with pytest.raises(ValueError, match="steps must be"):
        SuSIESampling(steps=0)


def test_the_mask_setting_reaches_the_sampler_and_keeps_the_background(editor_ck, monkeypatch):
    agent = SuSIEAgent(checkpoint=str(editor_ck), mask_threshold=0.5)
    planner = agent.load_planner(str(editor_ck))
    assert planner.sampling.mask_threshold == 0.5 and planner.settings()["mask_threshold"] == 0.5
    assert SuSIEPlanner.load(editor_ck).sampling.mask_threshold is None  # the checkpoint's default: SuSIE's sampler
    planner.sampling.steps = 2
    half = torch.zeros(1, 1, 12, 16)
    half[..., :, 8:] = 1.0
    asked = []

    def mask(before, texts, text_scale, image_scale, seed, states, threshold, reference):
        asked.append((texts, text_scale, image_scale, threshold, reference))
        return half

    monkeypatch.setattr(planner.editor, "edit_mask", mask)
    obs = np.random.default_rng(1).integers(0, 255, (96, 128, 3), dtype=np.uint8)
    out = planner.subgoal(obs, "put the red block in the red bowl")
    # SuSIE's guidance, the agent's cut, the default contrast
    assert asked == [(["put the red block in the red bowl"], 7.5, 2.5, 0.5, "unchanged")]
    kept = (planner.editor.images(torch.from_numpy(obs).permute(2, 0, 1)[None])[0].permute(1, 2, 0).numpy() + 1) / 2
    assert np.allclose(out[:, :8], kept[:, :8], atol=1e-5)
    assert not np.allclose(out[:, 8:], kept[:, 8:], atol=1e-2)
    with pytest.raises(ValueError, match="mask_threshold"):
        SuSIEAgent(checkpoint=str(editor_ck), mask_threshold=1.0)
    with pytest.raises(ValueError, match="mask_threshold"):
        SuSIESampling(mask_threshold=0.0)


def test_finetuning_reports_is_deterministic_resumes_and_round_trips(editor_ck, tmp_path, monkeypatch):
    a = _train(tmp_path / "a", editor_ck)
    rows = [json.loads(line) for line in (a / "train_log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if r["kind"] == "train"] == [2, 4]
    val = [r for r in rows if r["kind"] == "val"][-1]
    assert {"editor_ssim", "copy_ssim", "editor_psnr", "seconds_per_sample"} <= set(val)
    assert (a / "loss_curves.png").stat().st_size > 1000
    cfg = json.loads((a / "config.json").read_text())
    ex = cfg["extras"]
    assert ex["training"]["examples"] == 16 and ex["method"] == "susie" and ex["susie"]["text_scale"] == 7.5
    assert cfg["drop"] == 0.0 and "pretrained" in ex
    real, calls = train_loop._save, []

    def crash_in_second_save(*args, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        real(*args, **kw)

    monkeypatch.setattr(train_loop, "_save", crash_in_second_save)
    with pytest.raises(KeyboardInterrupt):
        _train(tmp_path / "b", editor_ck)
    monkeypatch.setattr(train_loop, "_save", real)
    _train(tmp_path / "b", editor_ck)  # resumed at step 2
    wa, wb = load_file(str(a / "model.safetensors")), load_file(str(tmp_path / "b" / "model.safetensors"))
    assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)
    w0 = load_file(str(editor_ck / "model.safetensors"))
    assert any(not torch.equal(w0[k], wa[k]) for k in wa)  # it did fine-tune
    with pytest.raises(ValueError, match="other settings"):
        _train(tmp_path / "b", editor_ck, "--lr", "0.5")
    back = SuSIEPlanner.load(a)  # round trip: the settings travel with the checkpoint
    assert back.sampling.steps == 2 and back.editor.cfg.extras["susie"] == ex["susie"]


@pytest.mark.parametrize("extra, message", [
    (("--data", "/nonexistent"), "no dataset folder"),
    (("--editor", "/nonexistent/editor"), "--editor"),
    (("--drop", "0.5"), "--drop must be"),
])
def test_bad_input_is_refused_in_one_line(editor_ck, tmp_path, extra, message):
    with pytest.raises(ValueError, match=message) as exc:
        _train(tmp_path / "x", editor_ck, *extra)
    assert "\n" not in str(exc.value)
    assert not (tmp_path / "x").exists()


def test_a_tiny_set_overfits(editor_ck, tmp_path):
    """Two edits, many steps: the loss falls and the sampled subgoal moves toward the true next keyframe."""
    before, after, texts = corpora.edits(SAMPLE, "train", (16, 12), limit_episodes=1)
    planner = SuSIEPlanner.load(editor_ck)
    planner.sampling.steps = 10

    def err(p):
        return float((p.edit(before, texts, seed=0) - after.float() / 255).abs().mean())

    e0 = err(planner)
    ck = _train(tmp_path / "o", editor_ck, "--limit-episodes", "1", "--steps", "80", "--lr", "3e-3", "--save-every", "80",
                "--val-every", "1000", "--log-every", "10", "--sample-steps", "10")
    rows = [json.loads(line) for line in (ck / "train_log.jsonl").read_text().splitlines() if '"train"' in line]
    assert np.mean([r["loss"] for r in rows[-3:]]) < 0.5 * np.mean([r["loss"] for r in rows[:3]])
    assert err(SuSIEPlanner.load(ck)) < 0.7 * e0


def _info(plan: Plan | None) -> dict:
    info = {"instruction": "Put the blocks in the bowls with matching colors.", "domain": "blocks_bowls"}
    if plan is not None:
        info["plan"] = plan
    return info


def test_the_agent_refuses_without_the_oracle_subinstruction(editor_ck):
    agent = SuSIEAgent(checkpoint=str(editor_ck))
    obs = {"top_rgb": np.zeros((96, 128, 3), np.uint8)}
    agent.reset("x", obs, _info(None))
    with pytest.raises(MissingSubinstruction, match="--planner oracle-language"):
        agent.plan(obs, _info(None))
    with pytest.raises(MissingSubinstruction, match="oracle-image"):
        agent.plan(obs, _info(Plan(subgoal_image=obs["top_rgb"], extras={"source": "oracle-image"})))
    plan = agent.plan(obs, _info(Plan(subinstruction="put the red block in the red bowl", extras={"source": "oracle-language"})))
    assert plan.subgoal_image.shape == (96, 128, 3) and plan.subinstruction is None  # its plan is the image only
    assert plan.extras["given_subinstruction"] == "put the red block in the red bowl"


class RecordingDict(dict):
    """An info dict that remembers which keys were read."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.read: set[str] = set()

    def get(self, key, default=None):
        self.read.add(key)
        return super().get(key, default)

    def __getitem__(self, key):
        self.read.add(key)
        return super().__getitem__(key)


@pytest.mark.slow  # two SAPIEN episodes with the ground-truth shadow env: about a minute
def test_one_episode_through_the_harness_reads_no_privileged_key(editor_ck):
    from peria_bench import harness

    class Watched(SuSIEAgent):
        reads: set[str] = set()

        def propose(self, planner, obs, info):
            rec = RecordingDict(info)
            out = super().propose(planner, obs, rec)
            Watched.reads |= rec.read
            return out

    agent = Watched(checkpoint=str(editor_ck))
    _, results = harness.evaluate(agent, [BOWLS], 1, [0], progress=False, workers=0, planner="oracle-language",
                                  env_kwargs={"level": "L1"})
    r = results[0]
    assert r.error is None, r.error
    assert r.planner == "oracle-language"  # the oracle access is in the results
    assert len(r.plan_steps) == r.steps >= 1 and all("ssim" in s for s in r.plan_steps)
    assert Watched.reads <= set(AGENT_INFO_KEYS) | {"plan"} and "plan" in Watched.reads
    assert agent.actor.cfg.variant == "goal"
    _, failed = harness.evaluate(SuSIEAgent(checkpoint=str(editor_ck)), [BOWLS], 1, [0], progress=False, workers=0,
                                 env_kwargs={"level": "L1"})
    assert failed[0].error and "--planner oracle-language" in failed[0].error and not failed[0].success
