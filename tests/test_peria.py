"""PERIA (peria_agents/peria): shapes of every stage, overfitting a tiny set, gradient of the image
loss into the [IMG] embeddings and the output projector, checkpoint round trip, determinism, the
trainer's stages and ablations, and the agent through the harness (tiny models on tests/data/sample)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from peria_agents.components.image_editor import EditorConfig, ImageEditor
from peria_agents.components.language_model import LanguageModel
from peria_agents.components.text_tokenizer import TextTokenizer
from peria_agents.components.vision import VisionConfig, VisionEncoder
from peria_agents.peria import data as pdata
from peria_agents.peria import evaluate
from peria_agents.peria.model import PERIA, PERIAConfig, tiny_lm_config

SAMPLE = Path(__file__).parent / "data" / "sample"
SAMPLE_VIMA = Path(__file__).parent / "data" / "sample_vima"  # multimodal prompts (docs/datasets.md)
TOKENIZER = Path(__file__).parent.parent / "checkpoints" / "components" / "blocks_bowls" / "tokenizer"


@pytest.fixture(scope="module")
def parts(tmp_path_factory) -> dict[str, str]:
    """Tiny random LM, vision encoder and editor over the committed tokenizer, saved as components."""
    root = tmp_path_factory.mktemp("peria_parts")
    tok = TextTokenizer.load(TOKENIZER)
    torch.manual_seed(0)
    LanguageModel(tiny_lm_config(len(tok)), tok).save(root / "lm")
    VisionEncoder(VisionConfig.tiny(len(tok)), tok).save(root / "vision")
    ImageEditor(EditorConfig.tiny(len(tok)), tok).save(root / "editor")
    ImageEditor(EditorConfig.tiny(len(tok)), tok).save(root / "editor2")  # other weights, same shape
    return {k: str(root / k) for k in ("lm", "vision", "editor", "editor2")}


@pytest.fixture(scope="module")
def sample() -> pdata.Split:
    return pdata.load(str(SAMPLE), "train")


def tiny(parts: dict[str, str], k: int = 4, seed: int = 0, **kw) -> PERIA:
    torch.manual_seed(seed)
    cfg = PERIAConfig(vision=parts["vision"], editor=parts["editor"] if k else "", img_tokens=k, out_dim=32,
                      out_layers=1, out_heads=2, proj_hidden=32, edit_steps=2, **kw)
    return PERIA.build(cfg, parts["lm"])


def plan_batch(model: PERIA, split: pdata.Split, n: int = 4) -> dict:
    visual = model.visual(split.images)
    return evaluate.plan_batch(model, split.plan[:n], split.images, visual)


def test_shapes_of_every_stage(parts, sample):
    model = tiny(parts)
    visual = model.visual(sample.images)
    assert visual.shape == (len(sample.images), model.n_patches, model.vision.cfg.dim)
    kinds = {e.kind for e in sample.perceive}
    assert kinds == {"scene", "action", "demonstration", "vqa"}
    pb = evaluate.perceive_batch(model, sample.perceive[:6], visual)
    logits, hidden, emb = model.forward_tokens(pb["ids"], pb["mask"], pb["visual"])
    assert logits.shape == (*pb["ids"].shape, len(model.tokenizer)) and hidden.shape == emb.shape
    # the projected patch tokens sit exactly at the <img> slots
    slot = pb["ids"] == model.tokenizer.img_id
    assert int(slot.sum()) == pb["visual"].shape[0] * model.n_patches
    b = plan_batch(model, sample)
    logits, hidden, emb = model.forward_tokens(b["ids"], b["mask"], b["visual"])
    u = model.condition(b["ids"], hidden, emb)
    assert u.shape == (4, model.editor.cfg.max_len, model.editor.cfg.text_dim)
    out = model.plan_loss(b, b["visual"], b["before"], b["after"], b["subs"])
    assert {"loss", "ce", "image", "consistency", "align"} <= set(out) and all(torch.isfinite(v) for v in out.values())
    text, img = model.plan(sample.images[0].permute(1, 2, 0).numpy(), sample.plan[0].prompt, [])
    w, h = model.editor.cfg.image_size
    assert isinstance(text, str) and img.shape == (h, w, 3) and img.dtype == np.uint8


def test_image_loss_reaches_img_embeddings_and_projectors(parts, sample):
    model = tiny(parts)
    b = plan_batch(model, sample)
    logits, hidden, emb = model.forward_tokens(b["ids"], b["mask"], b["visual"])
    u = model.condition(b["ids"], hidden, emb)
    draws = model.editor.draws(4, torch.Generator().manual_seed(0))
    draws["keep_text"][:] = True
    model.editor.loss(b["before"], None, b["after"], draws=draws, states=u)["loss"].backward()
    wte = model.lm.lm.get_input_embeddings().weight.grad
    assert all(float(wte[i].abs().sum()) > 0 for i in model.img_ids)  # every [IMG] row gets image gradient
    assert all(p.grad is not None and float(p.grad.abs().sum()) > 0 for p in model.out_proj.parameters())
    assert float(model.in_proj[0].weight.grad.abs().sum()) > 0
    model.zero_grad(set_to_none=True)
    res = model.editor.loss(b["before"], None, b["after"], draws=draws, states=model.condition(
        b["ids"], *model.forward_tokens(b["ids"], b["mask"], b["visual"])[1:]))
    model.consistency(res["pred_image"], b["subs"], draws["t"]).backward()
    assert float(model.out_proj.queries.grad.abs().sum()) > 0  # the consistency loss reaches R through the image
    assert all(p.grad is None for p in model.editor.parameters()) and all(p.grad is None for p in model.vision.parameters())


def test_a_tiny_set_overfits(parts, sample):
    # without the alignment MSE (which pulls U to the editor's own text states) the image loss alone drives U
    model = tiny(parts, align_weight=0.0, consistency_weight=0.0)
    split = pdata.Split(sample.images, [], sample.plan[:2])
    b = plan_batch(model, split, 2)
    draws = model.editor.draws(2, torch.Generator().manual_seed(1))
    draws["keep_text"][:], draws["keep_image"][:] = True, True
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=3e-3)
    first = None
    for _ in range(100):
        out = model.plan_loss(b, b["visual"], b["before"], b["after"], b["subs"], draws)
        first = float(out["image"].detach()) if first is None else first
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
    assert float(out["image"].detach()) < 0.95 * first
    for e in split.plan:
        text, _ = model.plan(sample.images[e.images[0]], e.prompt, e.previous)
        assert text == e.target


def test_multimodal_prompt_pictures_sit_at_their_placeholders(parts):
    from peria_agents.components import prompt_images

    vima = pdata.load(str(SAMPLE_VIMA), "train")
    model = tiny(parts)
    tok = model.tokenizer
    e = next(x for x in vima.plan if x.previous)
    assert "{" in e.prompt and len(e.images) == 1 + len(prompt_images.occurrences(e.prompt))
    ids = model.plan_prompt(e.prompt, e.previous)
    assert ids.count(tok.img_id) == model.n_patches + model.asset_slots * (len(e.images) - 1)
    assert model.asset_slots == (model.grid[0] // 2) * (model.grid[1] // 2) < model.n_patches  # pooled 2 x 2
    # a text prompt's sequence is what it always was: keyframe slots, the words, <sep>
    words = "Put the blocks in the bowls with matching colors."
    assert model.plan_prompt(words, []) == [tok.bos_id, *model.slots(1), *tok.encode(words, bos=False, eos=False), tok.sep_id]
    visual = model.visual(vima.images)
    b = evaluate.plan_batch(model, [e, vima.plan[0]], vima.images, visual)
    logits, _, _ = model.forward_tokens(b["ids"], b["mask"], b["visual"])
    assert torch.isfinite(model.plan_loss(b, b["visual"], b["before"], b["after"], b["subs"])["loss"])
    # the picture is read: another picture at the placeholder changes the prediction
    pics = vima.images[e.images[1:]]
    other = model.plan_visual(visual[e.images[0]], visual[[e.images[0]] * len(pics)])
    mine = model.plan_visual(visual[e.images[0]], visual[e.images[1:]])
    row = torch.tensor([ids])
    la = model.forward_tokens(row, torch.ones_like(row), mine)[0]
    lb = model.forward_tokens(row, torch.ones_like(row), other)[0]
    assert not torch.allclose(la[0, -1], lb[0, -1])
    text, img = model.plan(vima.images[e.images[0]], e.prompt, e.previous, assets=pics)
    assert isinstance(text, str) and img is not None
    with pytest.raises(ValueError, match="placeholders"):
        model.plan(vima.images[e.images[0]], e.prompt, e.previous)
    # a history too long for the LM loses its oldest steps first, keeping room for the answer
    head = model.plan_prompt(e.prompt, [])
    steps = [f"put the red block in the bowl number {i}" for i in range(40)]
    ids = model.plan_prompt(e.prompt, steps, room=36)
    last = tok.encode(steps[-1], bos=False, eos=False) + [tok.sep_id]
    assert ids[:len(head)] == head and ids[-len(last):] == last
    assert len(ids) + 36 <= model.lm.cfg.n_positions < len(ids) + 36 + len(last)
    assert model.plan_prompt(e.prompt, steps[:1], room=36) == head + tok.encode(steps[0], bos=False, eos=False) + [tok.sep_id]


def test_agent_reads_the_prompt_pictures(parts, tmp_path):
    from peria_agents.components import corpora, prompt_images
    from peria_agents.peria.agent import PERIAAgent

    tiny(parts).save(tmp_path / "ck")
    ep = corpora.episodes(str(SAMPLE_VIMA), "train")[0]
    prompt = prompt_images.episode_prompt(ep)
    agent = PERIAAgent(checkpoint=str(tmp_path / "ck"))
    obs = {"top_rgb": np.zeros((96, 128, 3), np.uint8), "top_depth": np.zeros((96, 128), np.float32)}
    agent.reset(ep.instruction, obs, {"domain": "vima", "prompt": prompt})
    assert agent._words == prompt.template and agent._pictures.shape == (1, 3, 48, 64)
    plan = agent.propose(agent.planner, obs, {})
    assert isinstance(plan.subinstruction, str) and plan.subgoal_image is not None
    agent.reset("Stack all the blocks.", obs, {"domain": "blocks_bowls"})  # no prompt: the words alone
    assert agent._words == "Stack all the blocks." and agent._pictures.shape[0] == 0


def test_checkpoint_round_trip_and_determinism(parts, sample, tmp_path):
    a, b = tiny(parts, seed=3), tiny(parts, seed=3)
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values()))
    a.save(tmp_path / "ck")
    c = PERIA.load(tmp_path / "ck")
    batch = plan_batch(a, sample)
    draws = a.editor.draws(4, torch.Generator().manual_seed(0))
    la = a.plan_loss(batch, batch["visual"], batch["before"], batch["after"], batch["subs"], draws)["loss"]
    lc = c.plan_loss(batch, batch["visual"], batch["before"], batch["after"], batch["subs"], draws)["loss"]
    assert torch.allclose(la, lc)
    ta, ia = a.plan(sample.images[0], sample.plan[0].prompt, [], seed=1)
    tc, ic = c.plan(sample.images[0], sample.plan[0].prompt, [], seed=1)
    assert ta == tc and np.array_equal(ia, ic)
    cfg = json.loads((tmp_path / "ck" / "config.json").read_text())
    assert cfg["component"] == "peria" and cfg["editor_digest"] and "lm" in cfg
    with pytest.raises(ValueError, match="img_tokens"):
        PERIAConfig(img_tokens=-1)


def test_k8_appends_img_tokens_to_its_own_tokenizer_and_round_trips(parts, sample, tmp_path):
    # the shared tokenizer has [IMG0..3]: K = 8 appends [IMG4..7] to PERIA's copy (GILL's way); the
    # frozen vision encoder and editor still read it, since every other id is unchanged
    model = tiny(parts, k=8)
    shared = model.vision.tokenizer
    assert model.tokenizer.n_img == 8 and len(model.img_ids) == 8 and model.tokenizer.extends(shared)
    assert model.lm.cfg.vocab_size == len(shared) + 4 and shared.n_img == 4
    b = plan_batch(model, sample)
    assert int(sum((b["ids"] == i).sum() for i in model.img_ids)) == 8 * 4  # every row ends in its 8 tokens
    out = model.plan_loss(b, b["visual"], b["before"], b["after"], b["subs"])
    out["loss"].backward()
    wte = model.lm.lm.get_input_embeddings().weight.grad
    assert all(float(wte[i].abs().sum()) > 0 for i in model.img_ids[4:])  # the new rows learn
    model.save(tmp_path / "k8")
    back = PERIA.load(tmp_path / "k8")
    assert back.cfg.img_tokens == 8 and back.tokenizer.fingerprint() == model.tokenizer.fingerprint()
    text, img = back.plan(sample.images[0].permute(1, 2, 0).numpy(), sample.plan[0].prompt, [])
    assert isinstance(text, str) and img.dtype == np.uint8


def run_trainer(parts: dict[str, str], out: Path, *extra: str) -> Path:
    from peria_agents.peria.train import main

    argv = ["--data", str(SAMPLE), "--out", str(out), "--lm", parts["lm"], "--vision", parts["vision"], "--editor",
            parts["editor"], "--perceive-steps", "2", "--steps", "3", "--batch", "2", "--val-limit", "2", "--quiet", *extra]
    assert main(argv) == 0
    return out


def test_trainer_stages_resume_and_determinism(parts, tmp_path):
    a = run_trainer(parts, tmp_path / "a")
    b = run_trainer(parts, tmp_path / "b")
    assert (a / "model.safetensors").read_bytes() == (b / "model.safetensors").read_bytes()
    cfg = json.loads((a / "config.json").read_text())
    assert cfg["extras"]["training"]["steps"] == 3 and cfg["extras"]["perceive"]["steps"] == 2
    assert "vqa_acc" in cfg["extras"]["perceive_val"] and "next_step_exact_match" in cfg["extras"]["plan_val"]
    rows = [json.loads(x) for x in (a / "train_log.jsonl").read_text().splitlines()]
    assert {r["stage"] for r in rows} == {"perceive", "plan"}
    run_trainer(parts, tmp_path / "a")  # resumes: both stages already done, same weights
    assert (a / "model.safetensors").read_bytes() == (b / "model.safetensors").read_bytes()
    with pytest.raises(SystemExit, match="other settings"):
        run_trainer(parts, tmp_path / "a", "--no-consistency")


def test_stage_one_may_precede_the_final_editor(parts, tmp_path):
    """Stage 1 never uses the editor: it may run (--stage perceive) before the editor stage 2 uses exists."""
    run_trainer(parts, tmp_path / "a", "--stage", "perceive")
    assert not (tmp_path / "a" / "stages" / "plan").exists()
    other = dict(parts, editor=parts["editor2"])
    cfg = json.loads((run_trainer(other, tmp_path / "a") / "config.json").read_text())
    assert cfg["editor"] == parts["editor2"] and cfg["editor_digest"]
    assert PERIA.load(tmp_path / "a").editor is not None


def test_trainer_ablations(parts, tmp_path):
    lang = run_trainer(parts, tmp_path / "lang", "--no-vision", "--no-perception")
    cfg = json.loads((lang / "config.json").read_text())
    assert cfg["img_tokens"] == 0 and cfg["editor"] == "" and "perceive" not in cfg["extras"]
    nc = json.loads((run_trainer(parts, tmp_path / "nc", "--no-consistency", "--img-tokens", "2") / "config.json").read_text())
    assert nc["consistency_weight"] == 0.0 and nc["img_tokens"] == 2
    with pytest.raises(SystemExit, match="img-tokens"):  # none is spelled --no-vision
        run_trainer(parts, tmp_path / "k0", "--img-tokens", "0")


class Guard(dict):
    """An info dict that records the keys read."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.read: set[str] = set()

    def __getitem__(self, k):
        self.read.add(k)
        return super().__getitem__(k)

    def get(self, k, default=None):
        self.read.add(k)
        return super().get(k, default)


def test_agent_runs_an_episode_and_reads_no_privileged_key(parts, tmp_path):
    from peria_agents.peria.agent import PERIAAgent
    from peria_bench import harness

    tiny(parts).save(tmp_path / "ck")
    agent = PERIAAgent(checkpoint=str(tmp_path / "ck"))
    assert agent.spec.privileged is False and PERIAAgent.plans_in == "both"
    _, results = harness.evaluate(agent, ["PERIA/PutBlockInMatchingBowl-v0"], 1, [0], progress=False, workers=0,
                                  env_kwargs={"level": "L1"})
    r = results[0]
    assert r.error is None, r.error
    assert r.steps >= 1 and len(r.plan_steps) == r.steps and all("ssim" in s for s in r.plan_steps)
    assert agent.actor.cfg.variant == "both"
    obs = {"top_rgb": np.zeros((96, 128, 3), np.uint8), "top_depth": np.zeros((96, 128), np.float32)}
    info = Guard(domain="blocks_bowls", annotations={"secret": 1}, success=False, progress=0.0)
    agent.reset("Put the blocks in the bowls with matching colors.", obs, info)
    plan = agent.plan(obs, info)
    agent.act(obs, info)
    assert plan.subgoal_image.shape == (96, 128, 3)
    assert info.read <= {"domain", "prompt"}, info.read


def test_language_only_agent_uses_the_language_actor(parts, tmp_path):
    from peria_agents.peria.agent import PERIAAgent

    tiny(parts, k=0).save(tmp_path / "lang")
    agent = PERIAAgent(checkpoint=str(tmp_path / "lang"))
    obs = {"top_rgb": np.zeros((96, 128, 3), np.uint8), "top_depth": np.zeros((96, 128), np.float32)}
    agent.reset("Stack all the blocks.", obs, {"domain": "blocks_bowls"})
    plan = agent.plan(obs, {})
    assert plan.subgoal_image is None and isinstance(plan.subinstruction, str)
    agent.act(obs, {})
    assert agent.actor.cfg.variant == "language"


def test_visual_split_gives_each_patch_its_residual_and_the_scene(parts, sample, tmp_path):
    model = tiny(parts, visual_split=True)
    raw = model.vision.encode_image(sample.images[:2])[0]
    v, d = model.visual(sample.images[:2]), raw.shape[-1]
    assert v.shape == (2, model.n_patches, 2 * d) and model.in_proj[0].in_features == 2 * d
    assert torch.allclose(v[..., d:], v[:, :1, d:].expand_as(v[..., d:]))  # the scene: one vector per image
    resid = raw - raw.mean(1, keepdim=True)
    assert torch.allclose(v[..., :d], torch.nn.functional.layer_norm(resid, (d,)), atol=1e-5)
    b = plan_batch(model, sample)
    loss = model.plan_loss(b, b["visual"], b["before"], b["after"], b["subs"], model.editor.draws(4, torch.Generator().manual_seed(0)))
    model.save(tmp_path / "vs")
    back = PERIA.load(tmp_path / "vs")
    assert back.cfg.visual_split
    bb = plan_batch(back, sample)
    again = back.plan_loss(bb, bb["visual"], bb["before"], bb["after"], bb["subs"], back.editor.draws(4, torch.Generator().manual_seed(0)))
    assert torch.allclose(loss["loss"], again["loss"])


def test_perceive_lm_trains_the_language_model_in_stage_1_only_when_asked(parts, tmp_path):
    from safetensors.torch import load_file

    lm0 = load_file(str(Path(parts["lm"]) / "model.safetensors"))
    stage1 = Path("stages") / "perceive" / "model.safetensors"
    frozen = load_file(str(run_trainer(parts, tmp_path / "f", "--stage", "perceive") / stage1))
    trained = load_file(str(run_trainer(parts, tmp_path / "t", "--stage", "perceive", "--perceive-lm") / stage1))
    key = next(k for k in frozen if k.startswith("lm.") and k.endswith("c_attn.weight"))
    base = next(v for k, v in lm0.items() if k.endswith(key.split("lm.", 2)[-1]))
    assert torch.equal(frozen[key], base) and not torch.equal(trained[key], base)


def test_visual_tokens_script_reports_scale_and_spread(parts, tmp_path, capsys):
    import importlib.util

    spec = importlib.util.spec_from_file_location("pvt", Path(__file__).parent.parent / "scripts" / "peria_visual_tokens.py")
    pvt = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(pvt)
    x = torch.randn(3, 5, 8)
    same = pvt.spread(x[:, :1].expand(3, 5, 8))
    assert same["cos_patches"] == pytest.approx(1.0) and pvt.spread(x)["cos_patches"] < 0.9
    tiny(parts).save(tmp_path / "ck")
    assert pvt.main(["--checkpoint", str(tmp_path / "ck"), "--data", str(SAMPLE), "--split", "train", "--images", "4"]) == 0
    out = capsys.readouterr().out
    assert "raw patch tokens" in out and "after W" in out and "word embeddings" in out
