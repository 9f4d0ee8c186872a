"""The actor's phrase roles (``CLIPortConfig.role_split``, issue 17): the pick head reads the words
of the pick phrase, the place head the words of the place phrase.

* ``role_pads`` cuts at the first boundary and keeps rows without one whole;
* with the cut, the pick logits do not move when only the place phrase changes, and the transport
  key does not move when only the pick phrase changes (the text tower's context aside: the tokens
  are the tower's, so this is tested on the attention blocks' inputs, the token states fixed);
* the option needs xattn and the shared backbone, and the trainer takes the flag.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.actor.nets import CLIPortNet
from peria_agents.components.actor.streams import PixelTextAttention, role_pads

torch.set_num_threads(1)
SAMPLE = Path(__file__).parent / "data" / "sample"
TEXTS = ["pick up the red block and place it in the blue bowl", "pick up the green block and place it on the yellow block",
         "stack the blocks"]


def test_role_pads_cut_at_the_first_boundary():
    ids = torch.tensor([[1, 5, 6, 7, 8, 9, 7, 8, 2, 0], [1, 5, 6, 2, 0, 0, 0, 0, 0, 0]])
    pad = ids == 0
    pick, place = role_pads(ids, pad, [[7, 8]])
    assert pick[0].tolist() == [False, False, False, True, True, True, True, True, True, True]
    assert place[0].tolist() == [False, True, True, False, False, False, False, False, False, True]
    assert torch.equal(pick[1], pad[1]) and torch.equal(place[1], pad[1])  # no boundary: every word
    assert not pick.all(1).any() and not place.all(1).any()  # <bos> keeps every row readable


@pytest.fixture()
def encoder_dir(tiny_vision_encoder) -> Path:
    return tiny_vision_encoder(TEXTS)


def _net(encoder_dir: Path, split: tuple[str, ...]) -> CLIPortNet:
    torch.manual_seed(0)
    net = CLIPortNet(CLIPortConfig.tiny("language", backbone="shared", encoder=str(encoder_dir), text_fusion="xattn",
                                        role_split=split)).eval()
    for m in net.modules():
        if isinstance(m, PixelTextAttention):
            torch.nn.init.normal_(m.out.weight)  # away from the zero start, so the words matter
    return net


def test_each_head_reads_only_its_phrase(encoder_dir):
    net = _net(encoder_dir, ("and place",))
    w, h = net.cfg.image_size
    g = torch.Generator().manual_seed(0)
    rgb = torch.randint(0, 255, (1, 3, h, w), dtype=torch.uint8, generator=g)
    height = torch.rand(1, 1, h, w, generator=g) * 0.1
    ids = net.shared.tokenize(TEXTS[:1])
    x, enc, cond = net.encode(rgb, height, ids)
    cut = int((~cond.pick_pad[0]).sum())  # <bos> + the pick phrase's words
    pick_part = torch.arange(ids.shape[1]) < cut
    noise = torch.randn_like(cond.tokens)
    pick_words = (pick_part & (torch.arange(ids.shape[1]) > 0))[None, :, None]  # the pick phrase without <bos>
    other_place = replace(cond, tokens=torch.where(pick_part[None, :, None], cond.tokens, noise))  # new place words
    other_pick = replace(cond, tokens=torch.where(pick_words, noise, cond.tokens))  # new pick words
    att = net.attention_logits(x, enc, cond)
    assert torch.allclose(att, net.attention_logits(x, enc, other_place), atol=1e-6)  # place words: no effect on the pick
    assert (att - net.attention_logits(x, enc, other_pick)).abs().max() > 1e-5
    key = net.key(x, enc, cond.role("place"))
    assert torch.allclose(key, net.key(x, enc, other_pick.role("place")), atol=1e-6)  # pick words: none on the key
    assert (key - net.key(x, enc, other_place.role("place"))).abs().max() > 1e-5


def test_without_the_split_every_head_reads_every_word(encoder_dir):
    net = _net(encoder_dir, ())
    w, h = net.cfg.image_size
    rgb = torch.zeros(1, 3, h, w, dtype=torch.uint8)
    x, enc, cond = net.encode(rgb, torch.zeros(1, 1, h, w), net.shared.tokenize(TEXTS[:1]))
    assert cond.pick_pad is None and cond.role("pick") is cond


def test_the_option_is_checked_and_the_trainer_takes_it(tmp_path, encoder_dir):
    with pytest.raises(ValueError, match="xattn"):
        CLIPortConfig.tiny("language", backbone="shared", encoder=str(encoder_dir), role_split=("and place",))
    with pytest.raises(ValueError, match="shared"):
        CLIPortConfig.tiny("language", vocab_size=20, text_fusion="xattn", role_split=("and place",))
    from baselines.cliport import train

    out = tmp_path / "ck"
    train.main(["--variant", "language", "--data", str(SAMPLE), "--out", str(out), "--size", "tiny", "--steps", "2",
                "--batch", "2", "--backbone", "shared", "--encoder", str(encoder_dir), "--text-fusion", "xattn",
                "--role-split", "and place", "--no-depth", "--val-every", "2", "--save-every", "2", "--quiet"])
    assert json.loads((out / "config.json").read_text())["role_split"] == ["and place"]


def test_the_committed_language_actors_load_by_name_and_act():
    """The planners' Blocks&Bowls language actor (``DEFAULT_ACTORS``: the roles recipe with object
    heads, whose heads are not used to act) and the roles actor it replaced both load and act."""
    import numpy as np

    from peria_agents import checkpoints
    from peria_agents.components.actor.model import CLIPort
    from peria_agents.planner import actor_checkpoint

    default = CLIPort.load(checkpoints.resolve(actor_checkpoint("blocks_bowls", "language"))).eval()
    assert default.cfg.role_split == ("and place",) and default.cfg.object_fields == ("color", "size")
    w, h = default.cfg.image_size
    rgb = torch.randint(0, 255, (1, 3, h, w), dtype=torch.uint8, generator=torch.Generator().manual_seed(1))
    height = torch.zeros(1, 1, h, w)
    first = default.predict(rgb, height, "pick up the red block and place it in the blue bowl", None)
    again = default.predict(rgb, height, "pick up the red block and place it in the blue bowl", None)
    assert all(np.array_equal(x, y) for x, y in zip(first, again))

    model = CLIPort.load(checkpoints.resolve("cliport/language_roles")).eval()
    assert model.cfg.role_split == ("and place",) and model.cfg.text_fusion == "xattn"
    w, h = model.cfg.image_size
    g = torch.Generator().manual_seed(0)
    rgb = torch.randint(0, 255, (1, 3, h, w), dtype=torch.uint8, generator=g)
    height = torch.rand(1, 1, h, w, generator=g) * 0.05
    text = "pick up the red block and place it in the blue bowl"
    a = model.predict(rgb, height, text, None)
    b = model.predict(rgb, height, text, None)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))  # deterministic
    other = model.predict(rgb, height, "pick up the red block and place it in the top left corner", None)
    # the pick head attends only to the pick phrase (the sentence vector still carries both): here its decision
    # does not move when only the place phrase changes
    assert np.array_equal(a[0], other[0])
