"""DiffEdit's automatic mask and the background-preserving sampler of the image editor."""

from __future__ import annotations

import argparse

import pytest
import torch

from peria_agents.components.image_editor import EditorConfig, ImageEditor
from peria_agents.components.text_tokenizer import TextTokenizer

torch.set_num_threads(1)
TEXTS = ["pick up the red block and place it in the blue bowl", "Stack all the blocks."]


@pytest.fixture(scope="module")
def editor() -> ImageEditor:
    tok = TextTokenizer.train(TEXTS * 4, vocab_size=300, max_len=32)
    torch.manual_seed(0)
    return ImageEditor(EditorConfig.tiny(len(tok)), tok).eval()


@pytest.mark.parametrize("target", ["residual", "image"])
def test_outside_the_mask_the_edit_is_the_keyframe(editor: ImageEditor, target: str, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(editor.cfg, "target", target)
    before = torch.rand(2, 3, 12, 16)
    mask = torch.zeros(2, 1, 12, 16)
    mask[:, :, 3:8, 4:10] = 1.0
    out = editor.edit(before, TEXTS, steps=4, mask=mask)
    kept = (editor.images(before).cpu() + 1) / 2
    outside = mask.expand_as(out) == 0
    assert torch.allclose(out[outside], kept[outside], atol=1e-5)
    # inside, the random editor does not copy
    assert float((out - kept)[~outside].abs().mean()) > 0.05
    # an all-ones mask changes nothing: the plain sampler
    full = editor.edit(before, TEXTS, steps=4, mask=torch.ones(2, 1, 12, 16))
    assert torch.allclose(full, editor.edit(before, TEXTS, steps=4), atol=1e-6)


def test_the_mask_is_binary_per_image_and_follows_the_predicted_change(editor: ImageEditor):
    before = torch.rand(2, 3, 12, 16)
    mask = editor.edit_mask(before, TEXTS, samples=2, seed=1)
    assert mask.shape == (2, 1, 12, 16)
    assert set(mask.unique().tolist()) <= {0.0, 1.0}
    assert bool((mask.flatten(1).sum(1) >= 1).all())  # the peak pixel is always in it
    assert torch.equal(mask, editor.edit_mask(before, TEXTS, samples=2, seed=1))  # deterministic for a seed
    # a stricter threshold keeps a subset
    strict = editor.edit_mask(before, TEXTS, samples=2, seed=1, threshold=0.9)
    assert bool((strict <= mask).all()) and strict.sum() < mask.sum()


def test_a_known_change_is_found(editor: ImageEditor, monkeypatch: pytest.MonkeyPatch):
    """With a UNet whose clean estimate is a change in one corner, the "unchanged" mask is that corner."""
    region = torch.zeros(1, 3, 12, 16)
    region[..., :4, :5] = 0.5
    monkeypatch.setattr(editor, "_guided", lambda x, t, *a: x * 0 + region)
    monkeypatch.setattr(editor, "x0_estimate", lambda pred, xt, t: pred)
    mask = editor.edit_mask(torch.rand(1, 3, 12, 16), TEXTS[:1])  # the default contrast
    assert torch.equal(mask[0, 0], (region[0, 0] > 0).float())


def test_the_text_contrast_marks_where_the_words_change_the_prediction(editor: ImageEditor):
    """DiffEdit's own contrast: e(I, T) - e(I, 0). A UNet whose text branch differs from its
    image-only branch in one block (and whose three branches all differ elsewhere) gives that block."""
    region = torch.zeros(1, 3, 12, 16)
    region[..., 6:10, 8:14] = 1.0

    class Branches(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.w = torch.nn.Parameter(torch.zeros(1))  # a device to be on

        def forward(self, x, t, encoder_hidden_states):
            full, img, none = torch.ones(1, 3, 12, 16), torch.ones(1, 3, 12, 16) - region, -5 * torch.ones(1, 3, 12, 16)
            return argparse.Namespace(sample=torch.cat([full, img, none]))

    mocked = ImageEditor(editor.cfg, editor.tokenizer)
    mocked.unet = Branches()
    mask = mocked.edit_mask(torch.rand(1, 3, 12, 16), TEXTS[:1], samples=1, reference="text")
    assert torch.equal(mask[0, 0], region[0, 0])


def test_bad_mask_arguments_are_refused(editor: ImageEditor):
    before = torch.rand(1, 3, 12, 16)
    with pytest.raises(ValueError, match="mask must be"):
        editor.edit(before, TEXTS[:1], steps=2, mask=torch.ones(1, 1, 6, 8))
    with pytest.raises(ValueError, match="threshold"):
        editor.edit_mask(before, TEXTS[:1], threshold=1.5)
    with pytest.raises(ValueError, match="reference"):
        editor.edit_mask(before, TEXTS[:1], reference="query")


def test_ensemble_is_the_mean_of_its_draws(editor: ImageEditor):
    """``ensemble=N``: the mean of the draws of seeds ``seed .. seed + N - 1`` (Marigold's test-time
    ensemble); N = 1 is the plain one draw; the mask keeps the keyframe outside it for every N."""
    before = torch.rand(2, 3, 12, 16)
    one = editor.edit(before, TEXTS, steps=4, seed=3)
    assert torch.equal(editor.edit(before, TEXTS, steps=4, seed=3, ensemble=1), one)
    other = editor.edit(before, TEXTS, steps=4, seed=4)
    both = editor.edit(before, TEXTS, steps=4, seed=3, ensemble=2)
    inside = (one > 0) & (one < 1) & (other > 0) & (other < 1)  # where neither draw was clipped
    assert int(inside.sum()) > 50  # (a random editor clips most pixels)
    assert torch.allclose(both[inside], ((one + other) / 2)[inside], atol=1e-5)
    assert not torch.allclose(both, one)
    mask = torch.zeros(2, 1, 12, 16)
    mask[:, :, 2:6, 3:9] = 1.0
    kept = (editor.images(before).cpu() + 1) / 2
    out = editor.edit(before, TEXTS, steps=4, mask=mask, ensemble=3)
    outside = mask.expand_as(out) == 0
    assert torch.allclose(out[outside], kept[outside], atol=1e-5)
    with pytest.raises(ValueError, match="ensemble"):
        editor.edit(before, TEXTS, steps=4, ensemble=0)
