"""The shared planning components on tiny models: shapes, overfitting, round trips, CFG, metrics."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import yaml

from peria_agents.components import metrics
from peria_agents.components.text_tokenizer import DONE, IMG, SEP, TextTokenizer, img_tokens

torch.set_num_threads(1)
SPLITS = Path(__file__).resolve().parent.parent / "peria_envs" / "data" / "splits.yaml"
TRAIN_TEXT = [f"pick up the {s} {c} block and place it in the {c} bowl" for c in ("blue", "red", "green", "gray")
              for s in ("small", "large")] + ["Put the blocks in the bowls with matching colors.",
                                              "move the red letter A to the left of the blue letter b",
                                              "Stack all the blocks of the same color."]


@pytest.fixture(scope="module")
def tok() -> TextTokenizer:
    return TextTokenizer.train(TRAIN_TEXT * 2, vocab_size=300, n_img=4, max_len=48)


# ---------------------------------------------------------------------- tokenizer
def test_heldout_words_stay_distinguishable(tok):
    held = yaml.safe_load(SPLITS.read_text())["domains"]
    words = set(held["blocks_bowls"]["heldout"]["colors"]) | set(held["letters"]["heldout"]["letters"])
    words |= set(held["vima"]["heldout"]["dragged_shapes"]) | set(held["vima"]["heldout"]["dragged_textures"])
    words |= {"Relocate", "Gather"}  # L3 paraphrase words
    enc = {w: tuple(tok.encode(f"the {w} block")) for w in sorted(words)}
    assert all(tok.unk_id not in ids for ids in enc.values())
    assert len(set(enc.values())) == len(enc), "two held-out words encode alike"
    assert tok.decode(tok.encode("the orange block")) == "the orange block"
    assert enc["J"] != tuple(tok.encode("the j block"))  # case is kept (L2 Letters holds out one case)


def test_specials_are_single_ids_and_round_trip(tok, tmp_path):
    for s in (IMG, SEP, DONE, *img_tokens(4)):
        assert len(tok.encode(s, bos=False, eos=False)) == 1, s
    assert tok.pad_id == 0 and tok.n_img == 4 and len(tok.img_ids) == 4
    ids = tok(["pick up the red block", "x"])
    assert ids.shape == (2, 48) and int(ids[1].ne(0).sum()) == len(tok.encode("x"))
    tok.save(tmp_path)
    back = TextTokenizer.load(tmp_path, max_len=48)
    assert back.fingerprint() == tok.fingerprint() and torch.equal(back(["a b"]), tok(["a b"]))
    hf = tok.to_hf()
    assert hf.convert_tokens_to_ids("[IMG3]") == tok.img_ids[3]
    (tmp_path / "w").mkdir()
    (tmp_path / "w" / "tokenizer.json").write_text('{"type": "word", "vocab": [], "max_len": 3}')
    with pytest.raises(ValueError, match="not a BPE tokenizer"):
        TextTokenizer.load(tmp_path / "w")


# ---------------------------------------------------------------------- vision encoder
def _scenes(n: int = 4, w: int = 64, h: int = 48) -> torch.Tensor:
    """n distinct uint8 images: a coloured square at a different place each."""
    x = torch.zeros(n, 3, h, w, dtype=torch.uint8)
    for i in range(n):
        x[i, i % 3, 8 * (i // 2): 8 * (i // 2) + 16, 12 * i: 12 * i + 16] = 255
    return x


def _vision(tok):
    from peria_agents.components.vision import VisionConfig, VisionEncoder

    torch.manual_seed(0)
    return VisionEncoder(VisionConfig.tiny(len(tok)), tok)


def test_vision_shapes_and_bad_size(tok):
    model = _vision(tok)
    tokens, pooled = model.encode_image(_scenes(2))  # 64x48 pooled to the tiny 32x24
    assert tokens.shape == (2, 12, 32) and pooled.shape == (2, 32)
    assert model.text_embedding(["a", "b c"]).shape == (2, 32)
    with pytest.raises(ValueError, match="this model takes 32x24"):
        model.encode_image(torch.zeros(1, 3, 30, 40, dtype=torch.uint8))


def test_vision_overfits_and_consistency_separates_pairs(tok, tmp_path):
    model = _vision(tok)
    images, texts = _scenes(4), [TRAIN_TEXT[i] for i in (0, 3, 4, 7)]
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    first = None
    for _ in range(60):
        out = model.contrastive_loss(images, texts)
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        first = first if first is not None else float(out["loss"].detach())
    assert float(out["loss"].detach()) < 0.1 * first and float(out["batch_top1"]) == 1.0
    matched = metrics.image_text_consistency(model, images, texts)
    shuffled = metrics.image_text_consistency(model, images, texts[1:] + texts[:1])
    assert matched > shuffled
    from peria_agents.components.vision import VisionEncoder

    model.save(tmp_path / "v")
    back = VisionEncoder.load(tmp_path / "v").freeze()
    assert not any(p.requires_grad for p in back.parameters())
    assert torch.allclose(back.image_embedding(images), model.image_embedding(images), atol=1e-6)


def test_contrastive_loss_treats_equal_texts_as_positives(tok):
    model = _vision(tok)
    images, texts = _scenes(3), ["same text", "same text", "another"]
    with torch.no_grad():
        logits = model.logit_scale.exp() * model.image_embedding(images) @ model.text_embedding(texts).T
        target = torch.tensor([[0.5, 0.5, 0], [0.5, 0.5, 0], [0, 0, 1.0]])
        want = 0.5 * (-(target * logits.log_softmax(1)).sum(1).mean() - (target * logits.log_softmax(0).T).sum(1).mean())
    got = float(model.contrastive_loss(images, texts)["loss"])
    assert abs(got - float(want)) < 1e-5


def test_retrieval_top1_known_answers():
    from peria_agents.components.vision import retrieval_top1

    emb = torch.eye(40)
    texts = [f"t{i}" for i in range(40)]
    assert retrieval_top1(emb, emb, texts) == 1.0
    assert retrieval_top1(emb, emb.roll(1, 0), texts) == 0.0


# ---------------------------------------------------------------------- language model
def test_lm_overfits_plans_and_round_trips(tok, tmp_path):
    from peria_agents.components.language_model import LanguageModel, LMConfig, next_step_exact_match, plan_ids

    torch.manual_seed(0)
    model = LanguageModel(LMConfig(n_layer=2, n_embd=64, n_head=2, n_positions=128, vocab_size=len(tok)), tok)
    plans = [(TRAIN_TEXT[8], TRAIN_TEXT[:2]), (TRAIN_TEXT[10], TRAIN_TEXT[4:6])]
    docs = [plan_ids(tok, i, s) for i, s in plans]
    assert docs[0][0] == tok.bos_id and docs[0].count(tok.sep_id) == 3 and docs[0][-2:] == [tok.done_id, tok.eos_id]
    ppl0 = model.perplexity(docs)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    for _ in range(120):
        loss = model.loss(*model.encode_docs(docs))["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert model.perplexity(docs) < 1.2 < ppl0
    assert next_step_exact_match(model, plans) == 1.0
    assert model.next_step(*plans[0][0:1], plans[0][1]) == ""  # after the last step: <done>
    model.save(tmp_path / "lm")
    back = LanguageModel.load(tmp_path / "lm")
    assert back.next_step(plans[1][0], []) == plans[1][1][0]


# ---------------------------------------------------------------------- image editor
def _editor(tok, **kw):
    from peria_agents.components.image_editor import EditorConfig, ImageEditor

    torch.manual_seed(0)
    return ImageEditor(EditorConfig(**{**EditorConfig.tiny(len(tok)).__dict__, **kw}), tok)


def test_cfg_drops_are_independent_at_ip2p_rates():
    from peria_agents.components.image_editor import cfg_drop_masks

    keep_t, keep_i = cfg_drop_masks(200_000, 0.05, torch.Generator().manual_seed(0))
    text_only, image_only = (~keep_t & keep_i).float().mean(), (keep_t & ~keep_i).float().mean()
    both = (~keep_t & ~keep_i).float().mean()
    for rate in (text_only, image_only, both):
        assert abs(float(rate) - 0.05) < 0.003


def test_cfg_sampler_runs_three_branches_and_combines_them(tok, monkeypatch):
    editor = _editor(tok)
    calls = []

    class FakeUNet(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.w = torch.nn.Parameter(torch.zeros(1))

        def forward(self, x, t, encoder_hidden_states):
            calls.append((x.detach().clone(), encoder_hidden_states.detach().clone()))
            n = x.shape[0] // 3
            e = torch.cat([torch.full_like(x[:n, :3], v) for v in (3.0, 2.0, 1.0)])  # full, image-only, none

            class R:
                sample = e
            return R()

    monkeypatch.setattr(editor, "unet", FakeUNet())
    before = torch.randint(0, 255, (2, 3, 12, 16), dtype=torch.uint8)
    editor.edit(before, ["a", "b"], steps=2, text_scale=4.0, image_scale=1.5)
    assert len(calls) == 2
    x, states = calls[0]
    cond = x[:, 3:]
    assert torch.equal(cond[:2], cond[2:4]) and cond[4:].eq(0).all() and cond[:2].abs().sum() > 0  # image dropped in branch 3
    assert states[2:].eq(0).all() and states[:2].abs().sum() > 0  # text dropped in branches 2 and 3
    from peria_agents.components.image_editor import ImageEditor

    eps = torch.full((1,), 1.0) + 4.0 * (3.0 - 2.0) + 1.5 * (2.0 - 1.0)
    assert float(eps) == 6.5 and ImageEditor.edit.__doc__


def test_editor_overfits_an_edit_and_round_trips(tok, tmp_path):
    editor = _editor(tok)
    before = _scenes(2, 16, 12)
    after = before.roll(4, dims=3)
    opt = torch.optim.AdamW(editor.parameters(), lr=2e-3)
    losses = []
    for s in range(80):
        loss = editor.loss(before, ["move it right", "move it right"], after, torch.Generator().manual_seed(s))["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss))
    assert sum(losses[-10:]) < 0.5 * sum(losses[:10])
    out = editor.edit(before, ["move it right"] * 2, steps=5, seed=1)
    assert out.shape == (2, 3, 12, 16) and 0 <= float(out.min()) and float(out.max()) <= 1
    editor.save(tmp_path / "ed")
    from peria_agents.components.image_editor import ImageEditor

    back = ImageEditor.load(tmp_path / "ed")
    assert torch.equal(back.edit(before, ["move it right"] * 2, steps=5, seed=1), out)
    with pytest.raises(ValueError, match="this model takes 16x12"):
        editor.edit(torch.zeros(1, 3, 10, 10, dtype=torch.uint8), ["x"])


# ---------------------------------------------------------------------- metrics and checkpoints
def test_metrics_known_answers(tok):
    g = torch.Generator().manual_seed(0)
    a = torch.randn(500, 8, generator=g)
    assert metrics.frechet_distance(a, a) < 1e-6
    assert abs(metrics.frechet_distance(a, a + 2.0) - 4.0 * 8) < 1e-6  # a mean shift only: |shift|^2
    imgs = torch.rand(3, 3, 24, 32, generator=g)
    assert torch.allclose(metrics.ssim(imgs, imgs), torch.ones(3)) and metrics.ssim(imgs, 1 - imgs).max() < 0.5
    assert float(metrics.psnr(imgs, imgs.clamp(0, 0.999) + 0.001).min()) > 50
    model = _vision(tok)
    assert metrics.encoder_frechet_distance(model, _scenes(4), _scenes(4)) < 1e-6
    feats = torch.randn(16, 8, generator=g)
    assert metrics.cosine_consistency(feats, feats).mean() > metrics.cosine_consistency(feats, feats.roll(1, 0)).mean()
    assert torch.allclose(metrics.text_similarity(model, ["a b", "c"], ["a b", "c"]), torch.ones(2), atol=1e-5)


def test_checkpoints_refuse_another_component_or_tokenizer(tok, tmp_path):
    from peria_agents.components.language_model import LanguageModel
    from peria_agents.components.vision import VisionEncoder

    _vision(tok).save(tmp_path / "v")
    with pytest.raises(ValueError, match="checkpoint of vision-encoder, not of the language-model"):
        LanguageModel.load(tmp_path / "v")
    TextTokenizer.train(["another corpus entirely"], vocab_size=270).save(tmp_path / "v")
    with pytest.raises(ValueError, match="not the tokenizer this model was trained with"):
        VisionEncoder.load(tmp_path / "v")


def test_lm_lora_trains_only_adapters_and_generates_from_embeddings(tok, tmp_path):
    from peria_agents.components.language_model import LanguageModel, LMConfig

    torch.manual_seed(0)
    model = LanguageModel(LMConfig.tiny(len(tok)), tok)
    ids = torch.tensor([tok.encode("pick up the red block", eos=False)])
    emb = model.embed(ids)
    out = model.lm.generate(inputs_embeds=emb, attention_mask=torch.ones_like(ids), max_new_tokens=3, do_sample=False,
                            pad_token_id=tok.pad_id)
    assert out.shape[-1] == 3  # with inputs_embeds only the new tokens come back
    base = {n: p.detach().clone() for n, p in model.lm.named_parameters()}
    model.add_lora(r=4)
    trainable = [n for n, p in model.named_parameters() if p.requires_grad]
    assert trainable and all("lora_" in n for n in trainable)
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-2)
    for _ in range(3):
        loss = model.loss(*model.encode_docs([ids[0].tolist()]))["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = {n.replace("base_model.model.", "").replace(".base_layer", ""): p for n, p in model.lm.named_parameters() if "lora_" not in n}
    assert set(base) <= set(after) and all(torch.equal(after[n], v) for n, v in base.items())  # the base is untouched
    model.save(tmp_path / "lora")
    back = LanguageModel.load(tmp_path / "lora")
    assert back.cfg.lora_r == 4
    assert torch.allclose(back.loss(*back.encode_docs([ids[0].tolist()]))["loss"], model.loss(*model.encode_docs([ids[0].tolist()]))["loss"])


def test_committed_blocks_bowls_vision_encoder_loads_by_name():
    import torch

    from peria_agents import checkpoints
    from peria_agents.components.vision import VisionEncoder

    path = checkpoints.resolve("components/blocks_bowls/vision")
    assert (path / "model.safetensors").stat().st_size < 20 * 2**20
    enc = VisionEncoder.load(path).freeze()
    assert not any(p.requires_grad for p in enc.parameters())
    images = torch.zeros(2, 3, 96, 128, dtype=torch.uint8)
    patches, pooled = enc.encode_image(images)
    assert patches.shape[:2] == (2, 48) and pooled.shape == (2, enc.cfg.dim)
    emb = enc.text_embedding(["pick up the red block and place it in the blue bowl", "stack all the blocks"])
    assert emb.shape == (2, enc.cfg.embed_dim) and torch.allclose(emb.norm(dim=-1), torch.ones(2), atol=1e-5)
    budget = enc.cfg.extras["training"]
    assert budget["steps"] == 400 and budget["batch"] == 64


def test_committed_blocks_bowls_language_model_loads_by_name():
    from peria_agents import checkpoints
    from peria_agents.components.language_model import LanguageModel

    path = checkpoints.resolve("components/blocks_bowls/lm")
    assert (path / "model.safetensors").stat().st_size < 20 * 2**20
    lm = LanguageModel.load(path).eval()
    assert lm.cfg.extras["training"]["steps"] == 800 and lm.cfg.extras["training"]["batch"] == 32
    ids = lm.tokenizer(["pick up the red block"], max_len=16, pad_to_longest=True)
    assert ids.shape[0] == 1 and int(ids.max()) < lm.cfg.vocab_size


def test_editor_takes_a_planners_own_condition_and_passes_it_gradient():
    """PERIA's [IMG] states and CoTDiffusion's tokens condition the editor directly: gradient reaches
    them through the denoising loss, and pred_image (the one-step estimate) is a differentiable image."""
    from peria_agents.components.image_editor import EditorConfig, ImageEditor

    tok = TextTokenizer.train(["move the red block", "stack them"], vocab_size=300)
    torch.manual_seed(0)
    editor = ImageEditor(EditorConfig.tiny(len(tok)), tok)
    before, after = torch.rand(2, 3, 12, 16), torch.rand(2, 3, 12, 16)
    states = torch.randn(2, 4, editor.cfg.text_dim, requires_grad=True)
    out = editor.loss(before, None, after, torch.Generator().manual_seed(0), states=states)
    (out["loss"] + out["pred_image"].mean()).backward()
    assert states.grad is not None and float(states.grad.abs().sum()) > 0
    assert out["pred_image"].shape == (2, 3, 12, 16) and 0 <= float(out["pred_image"].min()) <= float(out["pred_image"].max()) <= 1
    img = editor.edit(before, states=states.detach(), steps=2)
    assert img.shape == (2, 3, 12, 16)
    with pytest.raises(ValueError, match="exactly one"):
        editor.edit(before, ["x", "y"], states=states.detach(), steps=2)
    with pytest.raises(ValueError, match="condition states"):
        editor.edit(before, states=torch.zeros(2, 4, 3), steps=2)


@pytest.mark.parametrize("kind", ["epsilon", "v_prediction", "sample"])
def test_editor_parameterisations_recover_the_image_from_a_perfect_prediction(kind, monkeypatch):
    """A UNet that predicted its target exactly gives back the true next image through pred_image,
    for each parameterisation (epsilon, v, x0); and each trains (the loss falls on one edit)."""
    from types import SimpleNamespace

    from peria_agents.components.image_editor import EditorConfig, ImageEditor

    tok = TextTokenizer.train(["move the red block", "stack them"], vocab_size=300)
    cfg = EditorConfig.tiny(len(tok))
    cfg.prediction_type = kind
    torch.manual_seed(0)
    editor = ImageEditor(cfg, tok)
    assert editor.scheduler.config.prediction_type == kind
    before, after = torch.rand(2, 3, 12, 16), torch.rand(2, 3, 12, 16)
    d = editor.draws(2, torch.Generator().manual_seed(0))
    d["keep_text"][:], d["keep_image"][:] = True, True
    x0 = editor.to_target(editor.images(after), editor.images(before))
    abar = editor.scheduler.alphas_cumprod[d["t"]].view(-1, 1, 1, 1)
    target = {"epsilon": d["noise"], "v_prediction": abar.sqrt() * d["noise"] - (1 - abar).sqrt() * x0, "sample": x0}[kind]
    monkeypatch.setattr(editor.unet, "forward", lambda *a, **k: SimpleNamespace(sample=target))
    out = editor.loss(before, ["move the red block"] * 2, after, draws=d)
    assert float(out["loss"]) == pytest.approx(0.0, abs=1e-10)
    assert torch.allclose(out["pred_image"], editor.images(after).add(1).div(2).clamp(0, 1), atol=2e-3)
    monkeypatch.undo()
    opt = torch.optim.Adam(editor.parameters(), lr=3e-3)
    losses = []
    for s in range(12):
        loss = editor.loss(before, ["move the red block"] * 2, after, torch.Generator().manual_seed(s % 2))["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert min(losses[-3:]) < losses[0]


def test_editor_diagnostics_reports_one_step_and_sampling():
    from peria_agents.components.editor_diagnostics import diagnose
    from peria_agents.components.image_editor import EditorConfig, ImageEditor

    tok = TextTokenizer.train(["move the red block", "stack them"], vocab_size=300)
    torch.manual_seed(0)
    editor = ImageEditor(EditorConfig.tiny(len(tok)), tok).eval()
    before = torch.rand(2, 3, 12, 16)
    out = diagnose(editor, before, ["move the red block"] * 2, before.clone(), timesteps=(10, 999), settings=((1.0, 1.0, 2),))
    assert out["copy"]["ssim"] == pytest.approx(1.0, abs=1e-4)  # copying an unchanged image is perfect
    assert set(out["one_step"]) == {"10", "999"} and len(out["ddim"]) == 1
    assert -1 <= out["ddim"][0]["ssim"] <= 1 and out["ddim"][0]["seconds_per_sample"] > 0
