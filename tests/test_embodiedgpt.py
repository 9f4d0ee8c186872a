"""EmbodiedGPT on tiny models and the sample dataset: shapes, overfitting (grounded in the image),
round trip, the trainer's contract, and one episode through the harness without privileged keys."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from baselines.embodiedgpt.model import EmbodiedGPT
from baselines.embodiedgpt.train import TRAINER, examples, patches_of
from peria_agents.base import AGENT_INFO_KEYS
from peria_agents.components import corpora

torch.set_num_threads(1)
SAMPLE = Path(__file__).parent / "data" / "sample"
SAMPLE_VIMA = Path(__file__).parent / "data" / "sample_vima"


@pytest.fixture(scope="module")
def parts(tmp_path_factory) -> dict[str, Path]:
    """A tiny shared LM and vision encoder over a tokenizer of the sample's plans."""
    from peria_agents.components.language_model import LanguageModel, LMConfig
    from peria_agents.components.text_tokenizer import TextTokenizer
    from peria_agents.components.vision import VisionConfig, VisionEncoder

    root = tmp_path_factory.mktemp("egpt_parts")
    texts = [t for i, s in corpora.plans(str(SAMPLE), "train") for t in (i, *s)]
    tok = TextTokenizer.train(texts * 2, vocab_size=300, max_len=256)
    torch.manual_seed(0)
    LanguageModel(LMConfig(n_layer=1, n_embd=32, n_head=2, n_positions=256, vocab_size=len(tok)), tok).save(root / "lm")
    VisionEncoder(VisionConfig(vocab_size=len(tok), dim=32, depth=1, heads=2, text_dim=32, text_layers=1, text_heads=2,
                               embed_dim=32), tok).save(root / "vision")
    return {"lm": root / "lm", "vision": root / "vision"}


def _model(parts, **kw) -> EmbodiedGPT:
    from peria_agents.components.language_model import LanguageModel

    torch.manual_seed(0)
    return EmbodiedGPT.from_pretrained(LanguageModel.load(parts["lm"]), str(parts["vision"]), queries=4, dim=32, heads=2, **kw)


def test_shapes_and_sequence_layout(parts):
    model = _model(parts)
    kf = corpora.keyframes(str(SAMPLE), "train", model.vision.cfg.image_size)
    idx, ex, pics = examples(kf)
    assert all(len(p) == 0 for p in pics)  # text prompts: no pictures
    assert len(ex) == sum(len(e.subinstructions) + 1 for e in kf.eps) and ex[0][1] == [] and ex[len(kf.eps[0].subinstructions)][2] == []
    patches = patches_of(model, kf.images, idx[:3])
    assert patches.shape == (3, 48, 32)
    prefix = model.former(patches, model.text_ids([e[0] for e in ex[:3]]))
    assert prefix.shape == (3, 4, model.lm.cfg.n_embd)
    tok = model.tokenizer
    ids, labels = model.sequence("do it", ["s1"], ["s2", "s3"])
    assert ids[0] == tok.bos_id and ids[1:5] == [tok.img_id] * 4 and ids[-2:] == [tok.done_id, tok.eos_id]
    assert labels.count(-100) == len(model.sequence("do it", ["s1"], None)[0])  # only the remaining plan is scored
    # the instruction conditions the queries (EmbodiedGPT's instruction-aware embodied-former)
    other = model.former(patches, model.text_ids(["a different instruction"] * 3))
    assert not torch.allclose(prefix, other)


def test_overfits_grounded_in_the_image_and_round_trips(parts, tmp_path):
    model = _model(parts)
    kf = corpora.keyframes(str(SAMPLE), "train", model.vision.cfg.image_size)
    images = torch.stack([kf.images[0], 255 - kf.images[0]])  # a keyframe and its negative: two different views
    patches = model.patch_tokens(images)
    # the same text prompt, two keyframes, two different plans: only the image can tell them apart
    cases = [("Put the blocks in the bowls.", [], ["pick up the red block", "pick up the blue block"]),
             ("Put the blocks in the bowls.", [], ["pick up the green block"])]
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    for _ in range(150):
        loss = model.loss(patches, cases)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert model.plan_patches(patches[:1], cases[0][0], [], 5) == cases[0][2]  # the whole remaining chain
    assert model.plan_patches(patches[1:2], cases[1][0], [], 5) == cases[1][2]
    assert all(not p.requires_grad for p in model.vision.parameters())
    model.save(tmp_path / "m")
    assert not any(k.startswith("vision.") for k in load_file(str(tmp_path / "m" / "model.safetensors")))
    back = EmbodiedGPT.load(tmp_path / "m")
    assert back.next_step(images[1], cases[1][0], []) == "pick up the green block"


def test_prompt_pictures_fill_their_placeholders_and_are_read(parts):
    model = _model(parts)
    tok = model.tokenizer
    vima = corpora.keyframes(str(SAMPLE_VIMA), "train", model.vision.cfg.image_size)
    idx, ex, pics = examples(vima)
    k = next(i for i, e in enumerate(ex) if "{" in e[0])
    assert len(pics[k]) == e_n(ex[k][0]) >= 1 and pics[k].dtype == torch.uint8
    ids, _ = model.sequence(ex[k][0], [], None)
    assert ids.count(tok.img_id) == model.cfg.queries + model.cfg.picture_queries * len(pics[k])
    # one keyframe, one template, two pictures, two plans: only the picture can tell them apart
    words = "Put all objects with the same texture as {base_obj} into it."
    frame = model.patch_tokens(vima.images[:1]).repeat(2, 1, 1)
    a, b = model.patch_tokens(vima.images[1:2]), model.patch_tokens(255 - vima.images[1:2])
    cases = [(words, [], ["pick up the red block"]), (words, [], ["pick up the green block"])]
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    for _ in range(150):
        loss = model.loss(frame, cases, [a, b])["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert model.plan_patches(frame[:1], words, [], 1, a) == ["pick up the red block"]
    assert model.plan_patches(frame[:1], words, [], 1, b) == ["pick up the green block"]
    with pytest.raises(ValueError, match="placeholders"):
        model.plan_patches(frame[:1], words, [], 1)


def e_n(template: str) -> int:
    from peria_agents.components import prompt_images

    return len(prompt_images.occurrences(template))


def _train(parts, out: Path, *extra: str) -> Path:
    import argparse

    argv = ["--data", str(SAMPLE), "--out", str(out), "--lm", str(parts["lm"]), "--vision", str(parts["vision"]),
            "--queries", "4", "--steps", "4", "--batch", "4", "--log-every", "2", "--save-every", "2", "--val-every", "4",
            "--val-limit", "2", "--quiet", *extra]
    return TRAINER.train(TRAINER.add_arguments(argparse.ArgumentParser()).parse_args(argv))


def test_trainer_reports_is_deterministic_and_resumes(parts, tmp_path, monkeypatch):
    from peria_agents.components import train_loop

    a = _train(parts, tmp_path / "a")
    cfg = json.loads((a / "config.json").read_text())
    assert cfg["component"] == "embodiedgpt" and cfg["extras"]["training"]["examples"] == 16 and cfg["queries"] == 4
    rows = [json.loads(x) for x in (a / "train_log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if r["kind"] == "train"] == [2, 4] and any(r["kind"] == "val" for r in rows)
    real, calls = train_loop._save, []

    def crash_in_second_save(*args, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        real(*args, **kw)

    monkeypatch.setattr(train_loop, "_save", crash_in_second_save)
    with pytest.raises(KeyboardInterrupt):
        _train(parts, tmp_path / "b")
    monkeypatch.setattr(train_loop, "_save", real)
    _train(parts, tmp_path / "b")
    wa, wb = (load_file(str(d / "model.safetensors")) for d in (a, tmp_path / "b"))
    assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)
    with pytest.raises(ValueError, match="other settings"):
        _train(parts, tmp_path / "b", "--lr", "0.5")


@pytest.mark.parametrize(("change", "message"), [
    ({"--data": "EMPTY"}, "no dataset shards"),
    ({"--vision": "no/such/vision"}, "unknown checkpoint"),
    ({"--lm": "VISION"}, "checkpoint of vision-encoder, not of the language-model"),
])
def test_bad_input_is_one_line_and_writes_nothing(parts, change, message, tmp_path):
    from baselines.embodiedgpt.train import main

    (tmp_path / "EMPTY").mkdir()
    opts = {"--data": str(SAMPLE), "--out": str(tmp_path / "ck"), "--lm": str(parts["lm"]), "--vision": str(parts["vision"])}
    for k, v in change.items():
        opts[k] = {"EMPTY": str(tmp_path / "EMPTY"), "VISION": str(parts["vision"])}.get(v, v)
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
    from baselines.embodiedgpt.agent import EmbodiedGPTAgent
    from peria_bench import harness

    ck = _train(parts, tmp_path / "ck")

    class Logged(EmbodiedGPTAgent):
        def reset(self, instruction, obs, info):
            super().reset(instruction, obs, KeyLog(info))

        def plan(self, obs, info):
            return super().plan(obs, KeyLog(info))

        def act(self, obs, info):
            return super().act(obs, KeyLog(info))

    KeyLog.read = set()
    agent = Logged(checkpoint=str(ck), full_plan=True, max_steps=2)
    _, results = harness.evaluate(agent, ["PERIA/PutBlockInMatchingBowl-v0"], 1, [0], progress=False, workers=0,
                                  env_kwargs={"level": "L1"})
    r = results[0]
    assert r.error is None, r.error
    assert r.steps >= 1 and len(r.plan_steps) == r.steps
    assert KeyLog.read <= set(AGENT_INFO_KEYS) and "annotations" not in KeyLog.read
    plan = agent.plan({"top_rgb": np.zeros((96, 128, 3), np.uint8)}, {})
    assert isinstance(plan.extras["remaining_plan"], list) and plan.extras["plan_seconds"] >= 0
    assert agent.actor.cfg.variant == "language"


def test_agent_reads_the_prompt_pictures(parts, tmp_path):
    from baselines.embodiedgpt.agent import EmbodiedGPTAgent
    from peria_agents.components import prompt_images

    _model(parts).save(tmp_path / "m")
    ep = corpora.episodes(str(SAMPLE_VIMA), "train")[0]
    prompt = prompt_images.episode_prompt(ep)
    agent = EmbodiedGPTAgent(checkpoint=str(tmp_path / "m"))
    obs = {"top_rgb": np.zeros((96, 128, 3), np.uint8)}
    agent.reset(ep.instruction, obs, {"domain": "vima", "prompt": prompt})
    plan = agent.propose(agent.planner, obs, {})
    assert isinstance(plan.subinstruction, str)
    assert agent._words == prompt.template and agent._pictures.shape[0] == len(prompt_images.occurrences(prompt.template))
