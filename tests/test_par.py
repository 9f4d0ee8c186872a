"""PAR on tiny models and the sample dataset: shapes, overfitting, round trip, the trainer's contract,
the planner's lack of any path to the image, and one episode through the harness."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from baselines.par import data
from baselines.par.model import STEP_ROOM, Planner, Reporter, planner_prompt
from baselines.par.train import TRAINER
from peria_agents.base import AGENT_INFO_KEYS

torch.set_num_threads(1)
SAMPLE = Path(__file__).parent / "data" / "sample"


@pytest.fixture(scope="module")
def parts(tmp_path_factory) -> dict[str, Path]:
    """A tiny shared LM (512 positions: the sample's captions are long in a 400-piece BPE) and vision encoder."""
    from peria_agents.components import corpora
    from peria_agents.components.language_model import LanguageModel, LMConfig
    from peria_agents.components.text_tokenizer import TextTokenizer
    from peria_agents.components.vision import VisionConfig, VisionEncoder

    root = tmp_path_factory.mktemp("par_parts")
    from peria_data import derived

    texts = [t for i, s in corpora.plans(str(SAMPLE), "train") for t in (i, *s)]
    texts += [c["text"] for c in derived.scene_captions(SAMPLE, "train")]
    tok = TextTokenizer.train(texts, vocab_size=400, max_len=512)
    torch.manual_seed(0)
    LanguageModel(LMConfig(n_layer=1, n_embd=32, n_head=2, n_positions=512, vocab_size=len(tok)), tok).save(root / "lm")
    VisionEncoder(VisionConfig(vocab_size=len(tok), dim=32, depth=1, heads=2, text_dim=32, text_layers=1, text_heads=2,
                               embed_dim=32), tok).save(root / "vision")
    return {"lm": root / "lm", "vision": root / "vision"}


def _lm(parts):
    from peria_agents.components.language_model import LanguageModel

    return LanguageModel.load(parts["lm"])


def test_data_cases_and_prompt_layout(parts):
    ep = data.load(str(SAMPLE), "train", (64, 48))
    assert ep.images.shape[1:] == (3, 48, 64) and len(ep.captions[0]) == len(ep.steps[0]) + 1
    cases = data.planner_cases(ep)
    assert len(cases) == sum(len(s) + 1 for s in ep.steps) and cases[len(ep.steps[0])][3] is None  # t = T: <done>
    tok = _lm(parts).tokenizer
    ids, kept, total = planner_prompt(tok, 512, "do it", "a b c " * 400, ["s1", "s2"])
    assert len(ids) <= 512 - STEP_ROOM and kept < total  # a caption that does not fit is cut at the end
    assert ids[0] == tok.bos_id and ids.count(tok.sep_id) == 4 and tok.decode(ids[-3:]).endswith("s2")


def test_reporter_shapes_overfits_and_round_trips(parts, tmp_path):
    torch.manual_seed(0)
    model = Reporter.from_pretrained(_lm(parts), str(parts["vision"]), max_caption=40)
    ep = data.load(str(SAMPLE), "train", model.vision.cfg.image_size)
    idx, texts = data.caption_items(ep)
    tails = [" ".join(t.split()[:10]) for t in texts]  # short captions: the starts of two that differ early
    pick = [0, next(i for i, t in enumerate(tails) if t.split()[:6] != tails[0].split()[:6])]
    caps = [tails[i] for i in pick]
    patches = model.patch_tokens(ep.images[[idx[i] for i in pick]])
    assert patches.shape == (2, 48, 32) and model.visual_tokens(patches).shape == (2, 12, 32)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    for _ in range(150):
        loss = model.loss(patches, caps)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert [model.caption_patches(patches[i:i + 1]) for i in range(2)] == caps  # grounded in the image
    assert all(not p.requires_grad for p in model.vision.parameters())
    model.save(tmp_path / "rep")
    assert not any(k.startswith("vision.") for k in load_file(str(tmp_path / "rep" / "model.safetensors")))
    back = Reporter.load(tmp_path / "rep")
    assert back.caption(ep.images[idx[pick[1]]]) == caps[1]


def test_planner_overfits_round_trips_and_reads_only_text(parts, tmp_path):
    torch.manual_seed(0)
    model = Planner.from_pretrained(_lm(parts))
    cases = [("stack them", "cap one", [], "pick up the red block"), ("stack them", "cap two", [], "pick up the blue block"),
             ("stack them", "cap two", ["pick up the blue block"], None)]
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    for _ in range(120):
        loss = model.loss(cases)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert [model.next_step(i, c, p) for i, c, p, _ in cases] == ["pick up the red block", "pick up the blue block", ""]
    model.save(tmp_path / "pl")
    assert Planner.load(tmp_path / "pl").next_step(*cases[1][:3]) == "pick up the blue block"
    # no path to the image: the planner takes strings only and holds no vision module
    assert not any("vision" in n for n, _ in model.named_modules())
    with pytest.raises(TypeError, match="text only"):
        model.next_step("stack them", torch.zeros(3, 48, 64), [])


def _train(parts, out: Path, *extra: str) -> Path:
    import argparse

    argv = ["--data", str(SAMPLE), "--out", str(out), "--lm", str(parts["lm"]), "--vision", str(parts["vision"]),
            "--steps", "4", "--reporter-steps", "2", "--batch", "4", "--log-every", "2", "--save-every", "2", "--val-every", "4",
            "--val-limit", "2", "--caption-val", "1", "--max-caption", "16", "--quiet", *extra]
    return TRAINER.train(TRAINER.add_arguments(argparse.ArgumentParser()).parse_args(argv))


def test_trainer_reports_is_deterministic_and_resumes(parts, tmp_path, monkeypatch):
    from peria_agents.components import train_loop

    a = _train(parts, tmp_path / "a")
    cfg = json.loads((a / "config.json").read_text())
    assert cfg["component"] == "par" and cfg["training"]["planner"]["examples"] == 16
    assert cfg["training"]["reporter"]["steps"] == 2 and cfg["training"]["planner"]["seed"] == 0
    for part in ("reporter", "planner"):
        rows = [json.loads(x) for x in (a / part / "train_log.jsonl").read_text().splitlines()]
        assert any(r["kind"] == "val" for r in rows) and (a / part / "loss_curves.png").stat().st_size > 1000
    real, calls = train_loop._save, []

    def crash_in_second_save(*args, **kw):
        calls.append(1)
        if len(calls) == 3:  # the planner's first save went through, its second one dies
            raise KeyboardInterrupt
        real(*args, **kw)

    monkeypatch.setattr(train_loop, "_save", crash_in_second_save)
    with pytest.raises(KeyboardInterrupt):
        _train(parts, tmp_path / "b")
    monkeypatch.setattr(train_loop, "_save", real)
    _train(parts, tmp_path / "b")
    for part in ("reporter", "planner"):
        wa, wb = (load_file(str(d / part / "model.safetensors")) for d in (a, tmp_path / "b"))
        assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa), part
    with pytest.raises(ValueError, match="other settings"):
        _train(parts, tmp_path / "b", "--lr", "0.5")


@pytest.mark.parametrize(("change", "message"), [
    ({"--data": "EMPTY"}, "no dataset shards"),
    ({"--lm": "no/such/lm"}, "unknown checkpoint"),
    ({"--vision": "no/such/vision"}, "unknown checkpoint"),
    ({"--out": "FOREIGN"}, "is not a PAR checkpoint"),
])
def test_bad_input_is_one_line_and_writes_nothing(parts, change, message, tmp_path):
    from baselines.par.train import main

    (tmp_path / "EMPTY").mkdir()
    (tmp_path / "FOREIGN").mkdir()
    (tmp_path / "FOREIGN" / "weights.bin").write_text("x")
    opts = {"--data": str(SAMPLE), "--out": str(tmp_path / "ck"), "--lm": str(parts["lm"]), "--vision": str(parts["vision"])}
    for k, v in change.items():
        opts[k] = str(tmp_path / v) if v in ("EMPTY", "FOREIGN") else v
    with pytest.raises(SystemExit, match=message) as exc:
        main([x for kv in opts.items() for x in kv] + ["--steps", "1", "--quiet"])
    assert str(exc.value).startswith("error: ") and "\n" not in str(exc.value)
    assert not (tmp_path / "ck").exists()


class KeyLog(dict):
    """An info dict that records every key read."""

    read: set = set()

    def __getitem__(self, k):
        KeyLog.read.add(k)
        return super().__getitem__(k)

    def get(self, k, default=None):
        KeyLog.read.add(k)
        return super().get(k, default)


def test_agent_runs_an_episode_through_the_harness_without_privileged_keys(parts, tmp_path):
    from baselines.par.agent import PARAgent
    from peria_bench import harness

    ck = _train(parts, tmp_path / "ck")

    class Logged(PARAgent):
        def reset(self, instruction, obs, info):
            super().reset(instruction, obs, KeyLog(info))

        def plan(self, obs, info):
            return super().plan(obs, KeyLog(info))

        def act(self, obs, info):
            return super().act(obs, KeyLog(info))

    KeyLog.read = set()
    agent = Logged(checkpoint=str(ck))
    _, results = harness.evaluate(agent, ["PERIA/PutBlockInMatchingBowl-v0"], 1, [0], progress=False, workers=0,
                                  env_kwargs={"level": "L1"})
    r = results[0]
    assert r.error is None, r.error
    assert r.steps >= 1 and len(r.plan_steps) == r.steps
    assert KeyLog.read <= set(AGENT_INFO_KEYS) and "annotations" not in KeyLog.read
    plan = agent.plan({"top_rgb": np.zeros((96, 128, 3), np.uint8)}, {})
    assert isinstance(plan.extras["report"], str) and plan.subinstruction is not None
    # the planner sees the scene only through the report: with the report fixed, the image changes nothing
    agent.planner.report = lambda img: "There are 2 blocks on the table."
    plans = []
    for fill in (0, 255):
        agent.reset("Stack all the blocks.", {}, {"domain": "blocks_bowls"})
        plans.append(agent.plan({"top_rgb": np.full((96, 128, 3), fill, np.uint8)}, {}).subinstruction)
    assert plans[0] == plans[1]
    assert agent.actor.cfg.variant == "language"


SAMPLE_VIMA = Path(__file__).parent / "data" / "sample_vima"


def test_picture_captions_say_what_the_oracle_steps_need():
    """Object pictures are named as the oracle's steps name them; a goal scene's quadrants (through the
    top camera's model) are the ones its 'to its goal in the ... area' steps go to."""
    import re

    from baselines.par import pictures
    from peria_agents.components import corpora, prompt_images

    checked = 0
    for ep in corpora.episodes(str(SAMPLE_VIMA), None):
        prompt = prompt_images.episode_prompt(ep)
        words = pictures.text_prompt(prompt, ep.instruction)
        assert "{" not in words and len(pictures.captions(prompt)) == len(prompt_images.occurrences(prompt.template))
        if ep.env_id == "PERIA/PutSameTextfromGoal-v0":
            base = pictures.captions(prompt)[0]
            assert all(s.endswith(f"into {base}") for s in ep.subinstructions), (base, ep.subinstructions)
            checked += 1
        for s in ep.subinstructions:
            m = re.match(r"put (the .+) to its goal in the (.+ area)$", s)
            if m:
                assert f"{m.group(1)} at " in words and re.search(re.escape(m.group(1)) + r" at the [a-z ]+ in the " + m.group(2), words), (s, words)
                checked += 1
    assert checked >= 3
    assert pictures.text_prompt(None, "Stack all the blocks.") == "Stack all the blocks."
    with pytest.raises(ValueError, match="has 1 pictures, got 2"):
        pictures.fill("Put it into {bowl}.", ["a", "b"])


def test_vima_data_adds_the_prompt_pictures_to_the_reporter_and_fills_the_instructions():
    from baselines.par import pictures
    from peria_agents.components import prompt_images

    ep = data.load(str(SAMPLE_VIMA), "train", (64, 48))
    n_frames = sum(len(c) for c in ep.captions)
    n_pics = sum(map(len, ep.pictures))
    assert n_pics > 0 and ep.images.shape[0] == n_frames + n_pics
    idx, texts = data.caption_items(ep)
    assert len(idx) == n_frames + n_pics and min(i for js in ep.pictures for i in js) >= n_frames
    i = next(k for k, js in enumerate(ep.pictures) if js)
    assert ep.instructions[i] == pictures.fill(ep.templates[i], ep.picture_captions[i])
    assert ep.instructions[i] in {c[0] for c in data.planner_cases(ep)}
    j = ep.pictures[i][0]
    first = prompt_images.images(pictures_prompt(i), (64, 48))[0]
    assert torch.equal(ep.images[j], first)  # the picture itself, pooled as the keyframes are
    bb = data.load(str(SAMPLE), "train", None)
    assert not any(bb.pictures) and bb.instructions == bb.templates  # text prompts: unchanged


def pictures_prompt(i: int):
    from peria_agents.components import corpora, prompt_images

    return prompt_images.episode_prompt(corpora.episodes(str(SAMPLE_VIMA), "train")[i])


def test_agent_reads_a_multimodal_prompt_through_the_reporter(parts, tmp_path):
    from baselines.par import pictures
    from baselines.par.agent import PARAgent

    agent = PARAgent(checkpoint=str(_train(parts, tmp_path / "ck")))
    prompt = pictures_prompt(0)
    agent.reset(prompt.template, {}, {"domain": "vima", "prompt": prompt})
    seen = []
    agent.planner.reporter.caption = lambda img: f"picture of mean {int(img.float().mean())}"
    real = agent.planner.planner.next_step
    agent.planner.planner.next_step = lambda ins, cap, prev: seen.append(ins) or real(ins, cap, prev)
    agent.reset(prompt.template, {}, {"domain": "vima", "prompt": prompt})
    plan = agent.plan({"top_rgb": np.zeros((96, 128, 3), np.uint8)}, {})
    from peria_agents.components import prompt_images

    pics = prompt_images.images(prompt, agent.planner.reporter.vision.cfg.image_size)
    want = pictures.fill(prompt.template, [f"picture of mean {int(p.float().mean())}" for p in pics])
    assert plan.extras["prompt_report"] == want and seen == [want] and "{" not in want
    later = agent.propose(agent.planner, {"top_rgb": np.zeros((96, 128, 3), np.uint8)}, {})  # the next primitive's plan
    assert seen == [want, want] and "prompt_report" not in later.extras  # read once per episode
