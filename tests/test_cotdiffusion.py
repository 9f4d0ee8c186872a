"""CoTDiffusion on tiny models and the sample dataset: keyframe chains, the condition's shapes and
gradient, both training stages (overfit a tiny set, deterministic, resumable, one-line refusals),
round trip, no sub-instruction read, one episode through the harness, and VIMA's multimodal prompts
(the pictures are read; a text-prompt model computes exactly what it did before)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from baselines.cotdiffusion import train as cot_train
from baselines.cotdiffusion.agent import CoTDiffusionAgent
from baselines.cotdiffusion.data import chains
from baselines.cotdiffusion.model import CoTDiffusion, picture_batch
from peria_agents.base import AGENT_INFO_KEYS, Plan
from peria_agents.components import corpora, prompt_images, train_loop
from peria_agents.components.image_editor import EditorConfig, ImageEditor
from peria_agents.components.text_tokenizer import TextTokenizer
from peria_agents.components.vision import VisionConfig, VisionEncoder

torch.set_num_threads(1)
SAMPLE = Path(__file__).parent / "data" / "sample"
SAMPLE_VIMA = Path(__file__).parent / "data" / "sample_vima"
BOWLS = "PERIA/PutBlockInMatchingBowl-v0"


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory) -> tuple[Path, Path]:
    """Tiny untrained editor and vision encoder on one tokenizer: CoTDiffusion's starting point."""
    texts = [t for ins, subs in corpora.plans(SAMPLE, None) for t in (ins, *subs)]
    tok = TextTokenizer.train(texts * 2, vocab_size=300, max_len=48)
    root = tmp_path_factory.mktemp("cot")
    torch.manual_seed(0)
    ed = ImageEditor(EditorConfig.tiny(len(tok)), tok).save(root / "editor")
    vi = VisionEncoder(VisionConfig.tiny(len(tok)), tok).save(root / "vision")
    return ed, vi


def _model(pretrained, **kw) -> CoTDiffusion:
    ed, vi = pretrained
    torch.manual_seed(0)
    return CoTDiffusion.from_pretrained(ImageEditor.load(ed), VisionEncoder.load(vi), n_align=4, heads=2, sample_steps=2, **kw)


def _train(out: Path, pretrained, *extra: str) -> Path:
    ed, vi = pretrained
    argv = ["--data", str(SAMPLE), "--out", str(out), "--editor", str(ed), "--vision", str(vi), "--steps", "4",
            "--batch", "4", "--align-steps", "4", "--align-batch", "8", "--backward-batch", "2", "--n-align", "4",
            "--log-every", "2", "--save-every", "2", "--val-every", "4", "--val-limit", "2", "--sample-steps", "2",
            "--warmup", "1", "--quiet", *extra]
    return cot_train.TRAINER.train(cot_train.add_arguments(argparse.ArgumentParser()).parse_args(argv))


def test_chains_and_condition_shapes_and_gradient(pretrained):
    m = _model(pretrained)
    ch = chains(SAMPLE, "train", (16, 12), (32, 24))
    eps = corpora.episodes(SAMPLE, "train")
    assert len(ch) == sum(e.steps for e in eps) and ch.editor_images.shape[1:] == (3, 12, 16)
    assert ch.vision_images.shape[1:] == (3, 24, 32) and int(ch.step.max()) == max(e.steps for e in eps) - 1
    assert torch.equal(ch.next, ch.current + 1) and all(int(ch.first[i]) <= int(ch.current[i]) for i in range(len(ch)))
    b = [0, 1, 2]
    tok = m.features(ch.vision_images)[0]
    out = m.condition(m.instruction_ids([ch.instructions[i] for i in b]), tok[ch.first[b]], tok[ch.current[b]])
    assert out["states"].shape == (3, m.cfg.instr_len + 4, m.editor.cfg.text_dim) and out["progress"].shape == (3, 16)
    loss = m.editor.loss(ch.editor_images[ch.current[b]], None, ch.editor_images[ch.next[b]], torch.Generator().manual_seed(0),
                         states=out["states"])["loss"]
    loss.backward()
    grads = {n: p.grad for n, p in m.align.named_parameters() if not n.startswith(("progress.", "embed."))}  # heads: stage 1
    assert all(g is not None and float(g.abs().sum()) > 0 for g in grads.values()), [n for n, g in grads.items() if g is None]
    assert all(p.grad is None for p in m.vision.parameters())  # V is frozen
    obs = np.random.default_rng(0).integers(0, 255, (96, 128, 3), dtype=np.uint8)
    img = m.subgoal(obs, obs, "Stack all the blocks of the same color.", seed=1)
    assert img.shape == (12, 16, 3) and 0 <= img.min() and img.max() <= 1
    assert np.array_equal(img, m.subgoal(obs, obs, "Stack all the blocks of the same color.", seed=1))


def test_both_stages_report_are_deterministic_resume_and_round_trip(pretrained, tmp_path, monkeypatch):
    a = _train(tmp_path / "a", pretrained)
    s1 = cot_train.stage1_folder(a)
    rows1 = [json.loads(line) for line in (s1 / "train_log.jsonl").read_text().splitlines()]
    assert {"nce", "progress", "progress_acc"} <= set(rows1[0]) and (s1 / "loss_curves.png").is_file()
    rows = [json.loads(line) for line in (a / "train_log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if r["kind"] == "train"] == [2, 4] and {"forward", "backward"} <= set(rows[0])
    val = [r for r in rows if r["kind"] == "val"][-1]
    assert {"editor_ssim", "copy_ssim", "progress_acc"} <= set(val)
    cfg = json.loads((a / "config.json").read_text())
    assert cfg["component"] == "cotdiffusion" and cfg["extras"]["training"]["examples"] == 16
    assert cfg["extras"]["alignment_training"]["examples"] == 32 and "pretrained" in cfg["extras"]
    real, calls = train_loop._save, []

    def crash_in_fourth_save(*args, **kw):  # stage 1 saves twice, stage 2 crashes in its second
        calls.append(1)
        if len(calls) == 4:
            raise KeyboardInterrupt
        real(*args, **kw)

    monkeypatch.setattr(train_loop, "_save", crash_in_fourth_save)
    with pytest.raises(KeyboardInterrupt):
        _train(tmp_path / "b", pretrained)
    monkeypatch.setattr(train_loop, "_save", real)
    _train(tmp_path / "b", pretrained)  # stage 1 done, stage 2 resumed at step 2
    wa, wb = load_file(str(a / "model.safetensors")), load_file(str(tmp_path / "b" / "model.safetensors"))
    assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)
    with pytest.raises(ValueError, match="other settings"):
        _train(tmp_path / "b", pretrained, "--backward-weight", "0.9")
    back = CoTDiffusion.load(a)
    obs = np.random.default_rng(1).integers(0, 255, (96, 128, 3), dtype=np.uint8)
    again = CoTDiffusion.load(a)
    assert np.array_equal(back.subgoal(obs, obs, "x y", seed=2), again.subgoal(obs, obs, "x y", seed=2))


@pytest.mark.parametrize("extra, message", [
    (("--data", "/nonexistent"), "no dataset folder"),
    (("--vision", "/nonexistent/vision"), "--vision"),
    (("--align-steps", "0"), "--align-steps must be"),
    (("--drop", "0.5"), "--drop must be"),
])
def test_bad_input_is_refused_in_one_line(pretrained, tmp_path, extra, message):
    with pytest.raises(ValueError, match=message) as exc:
        _train(tmp_path / "x", pretrained, *extra)
    assert "\n" not in str(exc.value)
    assert not (tmp_path / "x").exists() and not cot_train.stage1_folder(tmp_path / "x").exists()


def test_a_tiny_set_overfits(pretrained, tmp_path):
    """Two transitions of one chain: the diffusion loss falls and the sampled subgoals approach the truth."""
    m = _model(pretrained)
    ch = chains(SAMPLE, "train", (16, 12), (32, 24), limit_episodes=1)
    idx = list(range(len(ch)))

    def err(model):
        model.cfg.sample_steps = 10
        pred = model.edit(ch.vision_images[ch.current[idx]], ch.vision_images[ch.first[idx]], ch.instructions, seed=0)
        return float((pred - ch.editor_images[ch.next[idx]].float() / 255).abs().mean())

    e0 = err(m)
    ck = _train(tmp_path / "o", pretrained, "--limit-episodes", "1", "--steps", "80", "--lr", "3e-3", "--align-steps", "20",
                "--save-every", "80", "--val-every", "1000", "--log-every", "10")
    rows = [json.loads(line) for line in (ck / "train_log.jsonl").read_text().splitlines() if '"train"' in line]
    assert np.mean([r["forward"] for r in rows[-3:]]) < 0.5 * np.mean([r["forward"] for r in rows[:3]])
    assert err(CoTDiffusion.load(ck)) < 0.7 * e0


def test_the_agent_reads_no_subinstruction(pretrained, tmp_path):
    ck = _model(pretrained).save(tmp_path / "ck")
    obs = {"top_rgb": np.random.default_rng(2).integers(0, 255, (96, 128, 3), dtype=np.uint8)}
    outs = []
    for text in ("put the red block in the red bowl", "stack the green block on the blue block"):
        agent = CoTDiffusionAgent(checkpoint=str(ck))
        info = {"instruction": "Put the blocks in the bowls with matching colors.", "domain": "blocks_bowls",
                "plan": Plan(subinstruction=text, extras={"source": "oracle-language"})}
        agent.reset(info["instruction"], obs, info)
        outs.append(agent.plan(obs, info).subgoal_image)
    assert outs[0].shape == (96, 128, 3) and np.array_equal(outs[0], outs[1])  # the oracle's text changes nothing


@pytest.mark.slow  # a SAPIEN episode with the ground-truth shadow env: about half a minute
def test_one_episode_through_the_harness_reads_no_privileged_key(pretrained, tmp_path):
    from peria_bench import harness

    ck = _model(pretrained).save(tmp_path / "ck")
    reads: set[str] = set()

    class Watched(CoTDiffusionAgent):
        def propose(self, planner, obs, info):
            class Rec(dict):
                def get(self, k, d=None):
                    reads.add(k)
                    return super().get(k, d)

                def __getitem__(self, k):
                    reads.add(k)
                    return super().__getitem__(k)

            return super().propose(planner, obs, Rec(info))

    agent = Watched(checkpoint=str(ck))
    _, results = harness.evaluate(agent, [BOWLS], 1, [0], progress=False, workers=0, env_kwargs={"level": "L1"})
    r = results[0]
    assert r.error is None, r.error
    assert r.planner is None and len(r.plan_steps) == r.steps >= 1 and all("ssim" in s for s in r.plan_steps)
    assert reads <= set(AGENT_INFO_KEYS) and "plan" not in reads
    assert agent.actor.cfg.variant == "goal"


def test_an_editor_on_a_frozen_text_tower_conditions_the_chain(pretrained, tmp_path):
    """An editor whose words come from a frozen text tower (``EditorConfig.text_tower``) encodes the
    general instruction through that tower too (the trainable map gets the gradient, the tower none)."""
    ed, vi = pretrained
    vision = VisionEncoder.load(vi)
    cfg = EditorConfig.tiny(len(vision.tokenizer))
    cfg.text_tower = str(vi)
    torch.manual_seed(0)
    editor = ImageEditor(cfg, vision.tokenizer)
    m = CoTDiffusion.from_pretrained(editor, vision, n_align=4, heads=2, sample_steps=2)
    ids = m.instruction_ids(["Stack all the blocks of the same color."])
    states = m.instruction_states(ids)
    assert states.shape == (1, m.cfg.instr_len, cfg.text_dim)
    assert torch.allclose(editor.token_states(editor.tokenizer(["a red block"], max_len=cfg.max_len)),
                          editor.text_states(["a red block"]))
    states.sum().backward()
    assert m.editor.text.weight.grad is not None and all(p.grad is None for p in m.editor._tower[0].parameters())


# ---------------------------------------------------------------------- multimodal (VIMA) prompts
def _old_condition(m: CoTDiffusion, ids, first, current) -> tuple[torch.Tensor, ...]:
    """The condition as it was computed before prompt pictures (the reference for text-prompt models)."""
    a = m.align
    instr = m.instruction_states(ids)
    memory = torch.cat([instr + a.kind[0], a.vis_proj(first) + a.kind[1], a.vis_proj(current) + a.kind[2]], 1)
    z = a.norm(a.fusion(a.cross(a.queries.expand(len(ids), -1, -1), memory)))
    return torch.cat([instr, z], 1), a.progress(z.mean(1)), a.embed(z.mean(1))


@pytest.mark.parametrize("which", ["tiny", "committed"])
def test_a_text_prompt_model_is_unchanged(pretrained, which):
    committed = Path(__file__).parents[1] / "checkpoints" / "cotdiffusion" / "blocks_bowls"
    m = _model(pretrained) if which == "tiny" else CoTDiffusion.load(committed).eval()
    assert m.cfg.prompt_pictures == 0 and m.align.kind.shape == (3, m.editor.cfg.text_dim)
    assert not [k for k in m.state_dict() if "picture" in k]
    w, h = m.cfg.vision_config().image_size
    imgs = torch.randint(0, 255, (2, 3, h, w), generator=torch.Generator().manual_seed(0)).to(torch.uint8)
    ids = m.instruction_ids(["Stack all the blocks of the same color.", "Put the blocks in the bowls."])
    first, cur = m.features(imgs)[0], m.features(imgs.flip(0))[0]
    with torch.no_grad():
        out, ref = m.condition(ids, first, cur), _old_condition(m, ids, first, cur)
    for k, r in zip(("states", "progress", "embedding"), ref):
        assert torch.equal(out[k], r), k
    one = torch.randint(0, 255, (1, 3, h, w), dtype=torch.uint8)
    with pytest.raises(ValueError, match="text prompts only") as exc:
        m.subgoal(imgs[0].permute(1, 2, 0).numpy(), imgs[1].permute(1, 2, 0).numpy(), "x {a}", pictures=one)
    assert "\n" not in str(exc.value)


def test_vima_chains_train_and_the_pictures_are_read(pretrained, tmp_path):
    ch = chains(SAMPLE_VIMA, "train", (16, 12), (32, 24))
    eps = corpora.episodes(SAMPLE_VIMA, "train")
    prompts = [prompt_images.episode_prompt(e) for e in eps]
    assert ch.max_pictures == 1 and ch.pictures.shape == (len(eps), 3, 24, 32) < (len(ch), 3, 24, 32)  # once per episode
    assert ch.instructions[0] == prompts[0].template and "{" in ch.instructions[0]
    assert torch.equal(ch.item_pictures(len(ch) - 1), prompt_images.images(prompts[-1], (32, 24)))
    ck = _train(tmp_path / "v", pretrained, "--data", str(SAMPLE_VIMA), "--steps", "2", "--align-steps", "2",
                "--val-every", "2", "--save-every", "2")
    m = CoTDiffusion.load(ck).eval()
    assert m.cfg.prompt_pictures == 1 and m.align.picture_slot.shape == (1, m.editor.cfg.text_dim)
    assert {r["kind"] for r in map(json.loads, (ck / "train_log.jsonl").read_text().splitlines())} >= {"train", "val"}
    b = [0, 1]
    tok = m.features(ch.vision_images)[0]
    ptok = m.picture_tokens(ch.pictures)
    ids, first, cur = m.instruction_ids([ch.instructions[i] for i in b]), tok[ch.first[b]], tok[ch.current[b]]

    def cond(*pics):
        with torch.no_grad():
            return m.condition(ids, first, cur, *pics)["states"]

    pics, pad = m.picture_slots(ptok, *ch.picture_rows(b))
    assert pics.shape == (2, 1, 2, m.cfg.vision_config().dim) and not pad.any()
    real = cond(pics, pad)
    other = m.picture_slots(m.picture_tokens(255 - ch.pictures), *ch.picture_rows(b))  # each picture inverted
    assert not torch.allclose(real, cond(*other))  # another picture, another condition
    assert not torch.allclose(real, cond(None, None))
    garbage = torch.randn_like(pics) * 100
    assert torch.allclose(cond(garbage, torch.ones_like(pad)), cond(None, None), atol=1e-6)  # padding is never read
    # a model with spare slots: order matters, what fills the empty slots does not
    m3 = _model(pretrained, prompt_pictures=3).eval()
    two = m3.picture_tokens(ch.pictures[:2])[None]
    c3 = lambda p, pad=None: m3.condition(ids[:1], first[:1], cur[:1], p, pad)["states"]  # noqa: E731
    with torch.no_grad():
        assert not torch.allclose(c3(two), c3(two.flip(1)))
        filled = torch.cat([two[:, :1], torch.randn_like(two)], 1)
        padded = torch.tensor([[False, True, True]])
        assert torch.allclose(c3(two[:, :1]), c3(filled, padded), atol=1e-6)
        assert torch.isfinite(c3(None)).all()


def test_too_many_prompt_pictures_are_refused_in_one_line(pretrained):
    m = _model(pretrained, prompt_pictures=1)
    pics = torch.randint(0, 255, (2, 3, 24, 32), dtype=torch.uint8)
    obs = np.zeros((96, 128, 3), np.uint8)
    d, v = m.editor.cfg.text_dim, m.cfg.vision_config().dim
    for call in (lambda: m.subgoal(obs, obs, "{a} then {b}", pictures=pics),
                 lambda: picture_batch(torch.zeros(2, 2, v), torch.tensor([0]), torch.tensor([2]), 1),
                 lambda: m.align(torch.zeros(1, 3, d), torch.zeros(1, 12, v), torch.zeros(1, 12, v), torch.zeros(1, 2, 2, v))):
        with pytest.raises(ValueError, match="picture slots") as exc:
            call()
        assert "\n" not in str(exc.value)


def test_the_agent_reads_a_vima_prompts_pictures(pretrained, tmp_path, monkeypatch):
    ck = _model(pretrained, prompt_pictures=1).save(tmp_path / "ck")
    ep = corpora.episodes(SAMPLE_VIMA, "test", frames=True, view="top_rgb")[0]
    prompt = prompt_images.episode_prompt(ep)
    seen, real = [], CoTDiffusion.subgoal

    def recorded(self, first, current, instruction, seed=0, pictures=None):
        seen.append((instruction, pictures))
        return real(self, first, current, instruction, seed, pictures)

    monkeypatch.setattr(CoTDiffusion, "subgoal", recorded)
    obs = {"top_rgb": np.ascontiguousarray(ep.frames["top_rgb"][0])}
    agent = CoTDiffusionAgent(checkpoint=str(ck))
    outs = []
    text = corpora.episodes(SAMPLE, "train")[0]  # a Blocks&Bowls episode: a text-only MultimodalPrompt
    for info in ({"instruction": ep.instruction, "domain": "vima", "prompt": prompt},
                 {"instruction": text.instruction, "domain": "blocks_bowls", "prompt": prompt_images.episode_prompt(text)},
                 {"instruction": text.instruction, "domain": "blocks_bowls"}):
        agent.reset(info["instruction"], obs, info)
        outs.append(agent.plan(obs, info).subgoal_image)
    (words, pics), *texts = seen
    assert words == prompt.template and torch.equal(pics, prompt_images.images(prompt, (32, 24)))
    assert texts == [(text.instruction, None)] * 2 and np.array_equal(outs[1], outs[2])  # text prompts: as before
    assert outs[0].shape == (96, 128, 3)
