"""LISA: the skill selector + VQ codebook + skill-conditioned actor (tiny models, tests/data/sample)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from baselines.lisa import train as lisa_train
from baselines.lisa.analysis import Features, alignment, assign_codes, nearest_subtask
from baselines.lisa.data import LISASteps, subtask_factors
from baselines.lisa.model import LISA, LISAConfig, SkillActorNet, code_stats

SAMPLE = Path(__file__).parent / "data" / "sample"
BOWLS = "PERIA/PutBlockInMatchingBowl-v0"


@pytest.fixture(autouse=True)
def one_thread():
    """One torch thread: on the shared 2-core machine two threads contend and run ~10x slower."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def vision_dir(tmp_path_factory) -> Path:
    """A tiny random (frozen) vision encoder over the shared tokenizer, saved like the committed one."""
    from peria_agents import checkpoints
    from peria_agents.components.text_tokenizer import TextTokenizer
    from peria_agents.components.vision import VisionConfig, VisionEncoder

    tok = TextTokenizer.load(checkpoints.resolve("components/blocks_bowls/tokenizer"))
    torch.manual_seed(0)
    out = tmp_path_factory.mktemp("vision") / "vision"
    VisionEncoder(VisionConfig.tiny(len(tok)), tok).save(out)
    return out


def _model(vision_dir: Path, codes: int = 4) -> LISA:
    from baselines.lisa.model import load_vision

    vision, sha = load_vision(str(vision_dir))
    torch.manual_seed(0)
    return LISA(LISAConfig.tiny(str(vision_dir), vision_sha256=sha, codebook_size=codes), vision)


def _argv(out: Path, vision_dir: Path, *extra: str) -> list[str]:
    return ["--data", str(SAMPLE), "--out", str(out), "--vision", str(vision_dir), "--size", "tiny", "--no-depth",
            "--codes", "4", "--batch", "4", "--log-every", "2", "--val-every", "4", "--save-every", "4",
            "--init-batch", "15", "--quiet", *extra]


def _train(argv: list[str]) -> Path:
    return lisa_train.train(lisa_train.add_train_arguments(__import__("argparse").ArgumentParser()).parse_args(argv))


def test_subtask_factors():
    assert subtask_factors("pick up the small red block and place it in the blue bowl") == \
        {"kind": "bowl", "pick": "red", "target": "blue bowl"}
    assert subtask_factors("pick up the cyan block and place it on the big gray block")["kind"] == "block"
    assert subtask_factors("pick up the red block and place it in the top left area")["target"] == "top left area"
    assert subtask_factors("pick up the gray block and place it in the left side")["kind"] == "side"
    a = alignment(np.array([0, 0, 1, 1]), ["x", "x", "y", "y"])
    assert a["nmi"] == pytest.approx(1.0) and a["purity"] == 1.0
    assert alignment(np.array([0, 0, 0, 0]), ["x", "x", "y", "y"])["nmi"] == pytest.approx(0.0)
    assert nearest_subtask({"kind": "bowl", "pick": "red", "pick_share": 0.8}) == "pick up the red block and place it in a bowl"
    assert nearest_subtask({"kind": "area", "pick": "red", "pick_share": 0.2}).endswith("in an area")
    assert nearest_subtask({"kind": "block", "pick": "red", "pick_share": 0.2}) == "pick up a block and place it on a block"
    assert code_stats(np.array([0, 1, 2, 3]), 8) == {"perplexity": pytest.approx(4.0), "codes_used": 4}


def test_shapes_and_skill_conditioning(vision_dir):
    m = _model(vision_dir)
    ds = LISASteps(SAMPLE, m.actor_cfg, "train")
    feats = Features(m, ds)
    assert feats.patches.shape == (len(ds), 12, 32) and feats.pooled.shape == (len(ds), 32)
    m.init_codebook(*feats.get(list(range(len(ds)))))
    skill, idx, commit = m.skills(*feats.get([0, 1, 2]))
    assert skill.shape == (3, m.cfg.option_dim) and idx.shape == (3,) and int(idx.max()) < 4 and commit.ndim == 0
    # the quantized skill is one of the codebook's vectors: the actor sees a discrete code, never text
    assert isinstance(m.net, SkillActorNet) and m.net.text_encoder is None
    out = m.losses(ds.rgb[:3], None, feats.get([0, 1, 2]), ds.labels[:3])
    assert out["loss"].ndim == 0 and torch.isfinite(out["loss"])
    # a different skill vector changes the actor's pick map (the code conditions the policy)
    x, enc, cond = m.net.encode(ds.rgb[:1], None, skill[:1])
    a1 = m.net.attention_logits(x, enc, cond)
    x, enc, cond = m.net.encode(ds.rgb[:1], None, skill[:1] * 0 + 3.0)
    assert not torch.allclose(a1, m.net.attention_logits(x, enc, cond))
    with pytest.raises(ValueError, match="skill vector"):
        m.net.encode(ds.rgb[:1], None, None)


def test_tiny_set_overfits_and_codes_are_used(vision_dir):
    m = _model(vision_dir).train()
    ds = LISASteps(SAMPLE, m.actor_cfg, "train")
    feats = Features(m, ds)
    everything = list(range(len(ds)))
    before = m.vq._codebook.embed.clone()
    m.init_codebook(*feats.get(everything))
    assert bool(m.vq._codebook.initted) and not torch.equal(before, m.vq._codebook.embed)  # k-means on the data
    assert code_stats(assign_codes(m, feats), 4)["codes_used"] >= 2  # after the init the steps spread over codes
    idx = list(range(8))
    opt = torch.optim.AdamW([p for p in m.parameters() if p.requires_grad], lr=3e-3)
    first, used = None, []
    for _ in range(40):
        out = m.losses(ds.rgb[idx], None, feats.get(idx), ds.labels[idx])
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        used.append(out["codes"])
        first = first if first is not None else float((out["attention"] + out["transport"]).detach())
    last = float((out["attention"] + out["transport"]).detach())
    assert last < 0.5 * first, (first, last)
    assert code_stats(torch.cat(used).numpy(), 4)["codes_used"] >= 2  # no collapse to one code during training
    # the EMA codebook moves in train mode only
    m.eval()
    frozen = m.vq._codebook.embed.clone()
    m.losses(ds.rgb[idx], None, feats.get(idx), ds.labels[idx])
    assert torch.equal(frozen, m.vq._codebook.embed)


def test_trainer_is_deterministic_and_round_trips(tmp_path, vision_dir):
    from safetensors.torch import load_file

    one = _train(_argv(tmp_path / "one", vision_dir, "--steps", "6"))
    two = _train(_argv(tmp_path / "two", vision_dir, "--steps", "6"))
    a, b = load_file(str(one / "model.safetensors")), load_file(str(two / "model.safetensors"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert any(k.startswith("vq.") for k in a) and not any(k.startswith("vision") for k in a)  # frozen encoder not copied
    cfg = json.loads((one / "config.json").read_text())
    assert cfg["component"] == "lisa" and cfg["extras"]["training"]["sub_instruction_labels"] is False
    assert cfg["extras"]["training"]["steps"] == 6 and cfg["vision_sha256"]
    skills = json.loads((one / "skills.json").read_text())
    assert skills["split"] == "train" and set(skills["codes"]) == {"0", "1", "2", "3"}
    rows = [json.loads(r) for r in (one / "train_log.jsonl").read_text().splitlines()]
    assert any(r["kind"] == "val" for r in rows) and all("perplexity" in r for r in rows)
    assert (one / "loss_curves.png").is_file()
    # checkpoint round trip: a reloaded model predicts exactly as the saved one
    m = LISA.load(one)
    ds = LISASteps(SAMPLE, m.actor_cfg, "train", limit=2)
    f = Features(m, ds)
    p1, p2 = m.predict(ds.rgb[:1], None, f.get([0])), LISA.load(one).predict(ds.rgb[:1], None, f.get([0]))
    assert all(np.array_equal(x, y) for x, y in zip(p1[:2], p2[:2])) and p1[2] == p2[2]
    with pytest.raises(ValueError, match="not the one"):
        LISA.load(_tamper(tmp_path, one))


def _tamper(tmp_path: Path, ck: Path) -> Path:
    import shutil

    bad = tmp_path / "tampered"
    shutil.copytree(ck, bad, ignore=shutil.ignore_patterns("train_state"))
    cfg = json.loads((bad / "config.json").read_text())
    cfg["vision_sha256"] = "0" * 64
    (bad / "config.json").write_text(json.dumps(cfg))
    return bad


def test_resume_after_a_kill_is_bitwise(tmp_path, vision_dir, monkeypatch):
    from safetensors.torch import load_file

    ref = _train(_argv(tmp_path / "ref", vision_dir, "--steps", "8"))
    real_step = lisa_train._Run.step

    def killed(self, step):
        if step == 5:
            raise KeyboardInterrupt
        return real_step(self, step)

    monkeypatch.setattr(lisa_train._Run, "step", killed)
    with pytest.raises(KeyboardInterrupt):
        _train(_argv(tmp_path / "cut", vision_dir, "--steps", "8"))
    monkeypatch.setattr(lisa_train._Run, "step", real_step)
    state = json.loads((tmp_path / "cut" / "train_state" / "state.json").read_text())
    assert state["step"] == 4
    _train(_argv(tmp_path / "cut", vision_dir, "--steps", "8"))
    a, b = load_file(str(ref / "model.safetensors")), load_file(str(tmp_path / "cut" / "model.safetensors"))
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_bad_options_are_one_line_errors(tmp_path, vision_dir):
    with pytest.raises(ValueError, match="codes"):
        _train(_argv(tmp_path / "x", vision_dir, "--steps", "2", "--codes", "1"))
    with pytest.raises(ValueError, match="dataset folder"):
        _train(["--data", str(tmp_path / "nope"), "--out", str(tmp_path / "y")])
    with pytest.raises(ValueError, match="depth"):
        _train([a for a in _argv(tmp_path / "z", vision_dir, "--steps", "2") if a != "--no-depth"])
    with pytest.raises(ValueError, match="other settings"):
        _train(_argv(tmp_path / "w", vision_dir, "--steps", "2"))
        _train(_argv(tmp_path / "w", vision_dir, "--steps", "2", "--lr", "1e-3"))


def test_agent_runs_an_episode_through_the_harness(tmp_path, vision_dir):
    from baselines.lisa.agent import LISAAgent
    from peria_agents.base import AGENT_INFO_KEYS
    from peria_bench import harness

    ck = _train(_argv(tmp_path / "ck", vision_dir, "--steps", "2"))
    agent = LISAAgent(checkpoint=str(ck))
    assert agent.name == "lisa" and agent.plans_in == "skills" and agent.default_checkpoint == "lisa/blocks_bowls"
    assert agent.spec.depth is False and not agent.spec.privileged

    seen: list[set[str]] = []
    act = agent.act

    def spy(obs, info):
        seen.append(set(info))
        return act(obs, info)

    agent.act = spy
    _, results = harness.evaluate(agent, [BOWLS], 1, [0], progress=False, workers=0, env_kwargs={"level": "L1"})
    r = results[0]
    assert r.error is None, r.error
    assert r.steps >= 1 and len(agent.codes) == r.steps and all(0 <= c < 4 for c in agent.codes)
    assert all(keys <= set(AGENT_INFO_KEYS) for keys in seen)  # no privileged key reaches the agent
    # each scored step records the code the agent chose (and its nearest sub-task) for the boards
    assert [s["extras"]["skill"] for s in r.plan_steps] == agent.codes
    assert all("nearest" in s["extras"] and "source" not in s["extras"] for s in r.plan_steps)
    plan = agent.plan({"top_rgb": np.zeros((96, 128, 3), np.uint8)}, {})
    assert plan.subinstruction is None and 0 <= plan.extras["skill"] < 4 and "nearest" in plan.extras


def test_prompt_pictures_reach_the_selector(tmp_path, vision_dir):
    from baselines.lisa.agent import LISAAgent
    from peria_agents.components import corpora, prompt_images

    vima = Path(__file__).parent / "data" / "sample_vima"
    argv = _argv(tmp_path / "v", vision_dir, "--steps", "2", "--init-batch", "8")
    argv[argv.index("--data") + 1] = str(vima)
    ck = _train(argv)
    assert json.loads((ck / "config.json").read_text())["prompt_pictures"] == 1  # one picture per prompt there
    m = LISA.load(ck).eval()
    ds = LISASteps(vima, m.actor_cfg, "train")
    assert all("{" in p for p in ds.prompts) and ds.most_pictures() == 1
    feats = Features(m, ds).get([0, 1])
    assert len(feats) == 6 and feats[4].shape[1] == m.selector.picture_slots == m.picture_tokens
    assert not feats[5].any()  # every slot holds a picture token
    other = (*feats[:4], torch.flip(feats[4], [0]), feats[5])
    if not torch.equal(feats[4][0], feats[4][1]):  # two episodes' pictures differ: so do the option vectors
        assert not torch.allclose(m.selector(*feats), m.selector(*other))
    # text prompts add no picture parameters (the committed checkpoints load unchanged)
    assert not any("picture" in k for k in _model(vision_dir).state_dict())
    ep = corpora.episodes(str(vima), "train")[0]
    agent = LISAAgent(checkpoint=str(ck))
    obs = {"top_rgb": np.zeros((96, 128, 3), np.uint8)}
    agent.reset(ep.instruction, obs, {"domain": "vima", "prompt": prompt_images.episode_prompt(ep)})
    plan = agent.plan(obs, {})
    assert 0 <= plan.extras["skill"] < 4 and not agent._pictures[1].any()
