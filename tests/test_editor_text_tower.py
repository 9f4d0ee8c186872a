"""The image editor on a frozen, image-aligned text tower (``EditorConfig.text_tower``): the tower
stays frozen and out of the editor's checkpoint, the editor refuses a changed tower or a foreign
tokenizer, and a round trip gives the same edits."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file

from peria_agents.components.image_editor import EditorConfig, ImageEditor
from peria_agents.components.text_tokenizer import TextTokenizer
from peria_agents.components.vision import VisionConfig, VisionEncoder

torch.set_num_threads(1)
TEXTS = ["pick up the red block and place it in the blue bowl", "pick up the small green block and place it in the top left area",
         "Stack all the blocks."]


def _tok(extra: str = "") -> TextTokenizer:
    return TextTokenizer.train((TEXTS + [extra]) * 4, vocab_size=400, max_len=48)


@pytest.fixture()
def parts(tmp_path) -> tuple[TextTokenizer, Path]:
    tok = _tok()
    torch.manual_seed(0)
    return tok, VisionEncoder(VisionConfig.tiny(len(tok)), tok).save(tmp_path / "vision")


def _editor(tok, vision: Path) -> ImageEditor:
    torch.manual_seed(1)
    cfg = EditorConfig.tiny(len(tok))
    cfg.text_tower = str(vision)
    return ImageEditor(cfg, tok)


def test_the_tower_is_frozen_and_not_saved(parts, tmp_path):
    tok, vision = parts
    ed = _editor(tok, vision)
    assert len(ed.cfg.text_tower_sha) == 16
    tower = ed._tower[0]
    assert not any(p is q for p in ed.parameters() for q in tower.parameters())
    before = {k: v.clone() for k, v in tower.state_dict().items()}
    opt = torch.optim.SGD(ed.parameters(), lr=1.0)
    x = torch.randint(0, 255, (2, 3, 12, 16), dtype=torch.uint8)
    out = ed.loss(x, TEXTS[:2], x, torch.Generator().manual_seed(0))
    out["loss"].backward()
    assert ed.text.weight.grad is not None and all(p.grad is None for p in tower.parameters())
    opt.step()
    assert all(torch.equal(before[k], v) for k, v in tower.state_dict().items())
    folder = ed.save(tmp_path / "editor")
    assert not any("tower" in k for k in load_file(folder / "model.safetensors"))
    again = ImageEditor.load(folder)
    assert torch.equal(again.text_states(TEXTS), ed.text_states(TEXTS))
    assert torch.equal(again.edit(x, TEXTS[:2], steps=2, seed=3), ed.edit(x, TEXTS[:2], steps=2, seed=3))
    # a different sentence gives a different condition: the tower reads the words
    assert not torch.equal(ed.text_states(TEXTS[:1]), ed.text_states(TEXTS[1:2]))


def test_a_changed_tower_or_a_foreign_tokenizer_is_refused(parts, tmp_path):
    tok, vision = parts
    folder = _editor(tok, vision).save(tmp_path / "editor")
    weights = load_file(vision / "model.safetensors")
    weights = {k: v + 1 if k.startswith("text_tower") else v for k, v in weights.items()}
    save_file(weights, str(vision / "model.safetensors"))
    with pytest.raises(ValueError, match="not the ones this model was trained on"):
        ImageEditor.load(folder)
    other = _tok("a sentence the vision encoder's tokenizer never saw: zebra quartz")
    torch.manual_seed(0)
    vision2 = VisionEncoder(VisionConfig.tiny(len(other)), other).save(tmp_path / "vision2")
    with pytest.raises(ValueError, match="is not the editor's"):
        _editor(tok, vision2)


def test_a_scaled_residual_round_trips_and_bounds_the_sampler():
    tok = _tok()
    torch.manual_seed(0)
    cfg = EditorConfig.tiny(len(tok))
    cfg.residual_scale = 8.0
    ed = ImageEditor(cfg, tok)
    before, after = torch.rand(2, 3, 12, 16) * 2 - 1, torch.rand(2, 3, 12, 16) * 2 - 1
    x = ed.to_target(after, before)
    assert torch.allclose(x, (after - before) * 4) and torch.allclose(ed.from_target(x, before), after, atol=1e-6)
    assert ed.bound == 8.0 and ed.scheduler.config.clip_sample_range == 8.0
    img = ed.edit(torch.randint(0, 255, (2, 3, 12, 16), dtype=torch.uint8), TEXTS[:2], steps=2)
    assert img.shape == (2, 3, 12, 16) and 0 <= img.min() and img.max() <= 1
    with pytest.raises(ValueError, match="residual_scale must be positive"):
        EditorConfig(vocab_size=10, residual_scale=0)
