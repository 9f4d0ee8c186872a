"""The image editor's loss weighted toward the pixels that change (``EditorConfig.change_weight``)."""

from __future__ import annotations

import pytest
import torch

from peria_agents.components.image_editor import EditorConfig, ImageEditor, change_mask
from peria_agents.components.text_tokenizer import TextTokenizer

torch.set_num_threads(1)
TEXTS = ["pick up the red block and place it in the blue bowl", "Stack all the blocks."]


def test_the_mask_marks_changed_pixels_and_their_neighbours():
    before = torch.zeros(1, 3, 6, 8)
    after = before.clone()
    after[0, 2, 2, 3] = 0.5  # one channel of one pixel changes
    after[0, 0, 5, 7] = 0.05  # below the threshold: not a change
    mask = change_mask(before, after)
    assert mask.shape == (1, 1, 6, 8)
    assert mask.sum() == 9 and bool((mask[0, 0, 1:4, 2:5] == 1).all())
    assert float(mask[0, 0, 5, 7]) == 0.0


def _editor(weight: float, tok: TextTokenizer) -> ImageEditor:
    torch.manual_seed(0)
    cfg = EditorConfig.tiny(len(tok))
    cfg.change_weight = weight
    return ImageEditor(cfg, tok)


def test_the_weight_scales_only_the_changed_pixels():
    tok = TextTokenizer.train(TEXTS * 4, vocab_size=300, max_len=32)
    plain, weighted = _editor(0.0, tok), _editor(20.0, tok)
    weighted.load_state_dict(plain.state_dict())
    g = torch.Generator().manual_seed(3)
    before = torch.rand(2, 3, 12, 16)
    draws = plain.draws(2, g)
    # nothing changes: the weight has nothing to act on
    same = [m.loss(before, TEXTS, before, draws=draws)["loss"] for m in (plain, weighted)]
    assert torch.allclose(same[0], same[1])
    after = before.clone()
    after[:, :, 4:7, 5:9] = 1.0  # a block appears
    lp, lw = (m.loss(before, TEXTS, after, draws=draws)["loss"] for m in (plain, weighted))
    assert float(lw) > float(lp) * 1.5
    lw.backward()  # and it trains
    assert any(p.grad is not None and bool(p.grad.abs().sum() > 0) for p in weighted.unet.parameters())


def test_a_negative_weight_is_refused():
    with pytest.raises(ValueError, match="change_weight"):
        EditorConfig(vocab_size=10, change_weight=-1.0)
