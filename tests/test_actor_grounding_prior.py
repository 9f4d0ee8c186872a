"""The actor's object prior (``CLIPortConfig.object_prior``, ``grounding.py``, issue 17).

* ``named_classes`` finds, per field, the class whose tokens occur last inside the phrase, and
  nothing outside it;
* ``prior_map`` is the heads' log probability of the named class at every pixel, summed over the
  named fields, zero where nothing is named; at an object's centre it equals the heads' own
  classification there;
* the pick prior changes the pick logits, the place prior the place logits; the pick prior follows
  the pick phrase only; the option needs object heads, a text variant and the shared backbone;
* the trainer takes the flag and the checkpoint round-trips and acts.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.actor.grounding import named_classes, pixel_centres, prior_map
from peria_agents.components.actor.model import CLIPort
from peria_agents.components.actor.nets import CLIPortNet
from peria_agents.components.actor.object_heads import ObjectHeads

torch.set_num_threads(1)
SAMPLE = Path(__file__).parent / "data" / "sample"
TEXTS = ["pick up the red block and place it in the blue bowl", "pick up the small green block and place it on the red block",
         "pick up the blue block and place it in the top left area"]
CLASSES = {"color": ["blue", "green", "red"], "size": ["big", "small"]}


@pytest.fixture()
def encoder_dir(tiny_vision_encoder) -> Path:
    return tiny_vision_encoder(TEXTS)


def test_named_classes_take_the_last_match_inside_the_phrase():
    tokens = {"color": [[10], [11]], "letter": [[20, 21], [22]]}
    ids = torch.tensor([[1, 10, 5, 11, 20, 21, 2], [1, 5, 22, 6, 10, 2, 0]])
    hidden = torch.zeros_like(ids, dtype=torch.bool)
    assert named_classes(ids, hidden, tokens).tolist() == [[1, 0], [0, 1]]
    hidden[0, 3:] = True  # the phrase ends before "11 20 21"
    hidden[1, 2:] = True
    assert named_classes(ids, hidden, tokens).tolist() == [[0, -1], [-1, -1]]
    hidden[0, 5] = False  # half of a two-token name is not a match
    assert named_classes(ids, hidden, tokens)[0, 1] == -1


def test_prior_map_is_the_heads_log_probability():
    torch.manual_seed(0)
    heads = ObjectHeads(4, CLASSES)
    fmap = torch.randn(2, 4, 6, 8)
    size = (16, 12)
    named = torch.tensor([[2, 1], [-1, -1]])
    with torch.no_grad():
        prior = prior_map(heads, fmap, named, size)
    assert prior.shape == (2, 1, 12, 16) and bool((prior[0] < 0).all()) and bool((prior[1] == 0).all())
    with torch.no_grad():
        feats = heads.sample(fmap[:1], torch.tensor([[[5.0, 7.0]]]), size)[0, 0]
        want = torch.log_softmax(heads.heads["color"](feats), -1)[2] + torch.log_softmax(heads.heads["size"](feats), -1)[1]
    assert float(prior[0, 0, 7, 5]) == pytest.approx(float(want), abs=1e-5)
    assert pixel_centres(1, (3, 2), torch.device("cpu"))[0, 4].tolist() == [1.0, 1.0]  # row-major (u, v)


def _cfg(encoder_dir: Path, **kw) -> CLIPortConfig:
    base = dict(backbone="shared", encoder=str(encoder_dir), text_fusion="xattn", role_split=("and place",),
                object_fields=("color", "size"), object_classes=CLASSES)
    return CLIPortConfig.tiny("language", **{**base, **kw})


def test_the_priors_enter_the_pick_and_the_place(encoder_dir):
    with pytest.raises(ValueError, match="object_prior"):
        CLIPortConfig.tiny("goal", object_prior=True, object_fields=("color",), object_classes={"color": ["red"]})
    with pytest.raises(ValueError, match="object_prior"):
        _cfg(encoder_dir, object_prior=True, object_fields=(), object_classes={})
    torch.manual_seed(0)
    net = CLIPortNet(_cfg(encoder_dir, object_prior=True)).eval()
    w, h = net.cfg.image_size
    g = torch.Generator().manual_seed(0)
    rgb = torch.randint(0, 255, (1, 3, h, w), dtype=torch.uint8, generator=g)
    height = torch.rand(1, 1, h, w, generator=g) * 0.1
    ids = net.shared.tokenize(TEXTS[:2])
    with torch.no_grad():
        x, enc, cond = net.encode(rgb.expand(2, -1, -1, -1), height.expand(2, -1, -1, -1), ids)
        assert cond.pick_prior.shape == (2, 1, h, w) and cond.place_prior.shape == (2, 1, h, w)
        # row 0 names red (pick) and blue (place); row 1 small green (pick) and red (place)
        assert not torch.allclose(cond.pick_prior[0], cond.place_prior[0])
        assert torch.allclose(cond.pick_prior[0], cond.place_prior[1], atol=1e-6)  # both "red" only
        pick = net.attention_logits(x, enc, cond)
        place = net.transport_logits(x, enc, cond, torch.tensor([[3, 3], [3, 3]]))
        cond.pick_prior = cond.pick_prior + 5.0
        assert not torch.allclose(pick, net.attention_logits(x, enc, cond))
        cond.place_prior = cond.place_prior + 5.0
        assert not torch.allclose(place, net.transport_logits(x, enc, cond, torch.tensor([[3, 3], [3, 3]])))


def test_the_trainer_takes_the_flag_and_the_checkpoint_acts(tmp_path, encoder_dir):
    from baselines.cliport.data import CLIPortSteps
    from peria_bench import cli

    out = tmp_path / "ck"
    cli.main(["train", "--agent", "cliport", "--variant", "language", "--data", str(SAMPLE), "--out", str(out), "--size",
              "tiny", "--no-depth", "--steps", "2", "--batch", "2", "--backbone", "shared", "--encoder", str(encoder_dir),
              "--text-fusion", "xattn", "--role-split", "and place", "--object-fields", "color", "--object-prior",
              "--quiet", "--val-every", "2", "--save-every", "2"])
    back = CLIPort.load(out)
    assert back.cfg.object_prior and back.net.attention.spatial.stem[0].in_channels == 4  # RGB + the prior
    ds = CLIPortSteps(SAMPLE, back.cfg, split="train", limit=1)
    pick, place = back.predict(ds.rgb[:1], None, "pick up the red block and place it in the blue bowl", None)
    assert pick.shape == (3,) and place.shape == (3,)
