"""The actor's pixel-to-word cross-attention (``CLIPortConfig.text_fusion = "xattn"``, issue 17).

* it starts as CLIPort (the attention's output map is zero at initialisation) and receives gradient;
* once trained away from zero, a pixel's logit depends on the words and on where the pixel is;
* configs saved before the option existed load as CLIPort's ``mult``; the trainer takes the flag;
* ``text_attn_stages`` sets how many decoder stages attend (a third one at stride 2), within the decoder.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.actor.model import CLIPort
from peria_agents.components.actor.nets import CLIPortNet
from peria_agents.components.actor.streams import PixelTextAttention, position_features

torch.set_num_threads(1)
SAMPLE = Path(__file__).parent / "data" / "sample"


def _inputs(seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    rgb = torch.randint(0, 255, (2, 3, 24, 32), dtype=torch.uint8, generator=g)
    return rgb, torch.rand(2, 1, 24, 32, generator=g) * 0.1, torch.randint(1, 20, (2, 24), generator=g)


def test_it_starts_as_cliport_and_learns():
    torch.manual_seed(0)
    net = CLIPortNet(CLIPortConfig.tiny("language", vocab_size=20, text_fusion="xattn"))
    blocks = [m for m in net.modules() if isinstance(m, PixelTextAttention)]
    assert len(blocks) == 3 * 2  # attention, key and query nets; two stages each
    rgb, height, ids = _inputs()
    x, enc, cond = net.encode(rgb, height, ids)
    assert cond.tokens is not None and cond.pad is not None
    before = net.attention_logits(x, enc, cond)
    cond.tokens = torch.randn_like(cond.tokens)  # other words: no effect while the output map is zero
    assert torch.allclose(before, net.attention_logits(x, enc, cond))
    att, trans = net(rgb, height, ids)
    (att.logsumexp((1, 2, 3)).sum() + trans.logsumexp((1, 2, 3)).sum()).backward()
    assert all(b.out.weight.grad is not None and b.out.weight.grad.abs().sum() > 0 for b in blocks)


def test_a_pixel_reads_the_words_and_its_position():
    torch.manual_seed(0)
    block = PixelTextAttention(8, 16, 16, 2)
    torch.nn.init.normal_(block.out.weight)
    x = torch.ones(1, 8, 6, 8)  # every pixel shows the same thing
    words = torch.randn(1, 5, 16)
    y = block(x, words, None)
    assert not torch.allclose(y[..., 0, 0], y[..., 5, 7])  # ... but they differ by where they are
    other = block(x, torch.randn(1, 5, 16), None)
    assert not torch.allclose(y, other)  # and by the words
    padded = block(x, torch.cat([words, torch.randn(1, 3, 16)], 1), torch.tensor([[False] * 5 + [True] * 3]))
    assert torch.allclose(y, padded, atol=1e-6)  # padding is not read
    pos = position_features(6, 8, torch.device("cpu"))
    assert pos.shape == (48, 12) and len({tuple(r.tolist()) for r in pos}) == 48


def test_old_configs_load_as_mult_and_bad_names_are_refused():
    d = CLIPortConfig.tiny("language", vocab_size=20).to_dict()
    del d["text_fusion"], d["text_attn_stages"]
    assert CLIPortConfig.from_dict(d).text_fusion == "mult"
    with pytest.raises(ValueError, match="text_fusion"):
        CLIPortConfig(variant="language", text_fusion="concat")


def test_the_trainer_takes_the_flag_and_the_checkpoint_round_trips(tmp_path):
    from baselines.cliport import train

    out = tmp_path / "ck"
    train.main(["--variant", "language", "--data", str(SAMPLE), "--out", str(out), "--size", "tiny", "--steps", "3",
                "--batch", "2", "--no-depth", "--text-fusion", "xattn", "--val-every", "3", "--save-every", "3", "--quiet"])
    assert json.loads((out / "config.json").read_text())["text_fusion"] == "xattn"
    model = CLIPort.load(out)
    assert any(isinstance(m, PixelTextAttention) for m in model.modules())


def test_text_attn_stages_sets_the_attending_stages(tmp_path):
    from baselines.cliport import train

    with pytest.raises(ValueError, match="text_attn_stages 5"):
        CLIPortConfig.tiny("language", vocab_size=20, text_fusion="xattn", text_attn_stages=5)
    net = CLIPortNet(CLIPortConfig.tiny("language", vocab_size=20, text_fusion="xattn", text_attn_stages=3))
    sizes = [b.norm.num_channels for b in net.attention.semantic.text_attn]
    assert sizes == list(net.cfg.decoder_channels[:3])
    rgb, height, ids = _inputs()
    att, trans = net(rgb, height, ids)
    assert att.shape[-2:] == (24, 32) and torch.isfinite(trans).all()
    out = tmp_path / "ck"
    train.main(["--variant", "language", "--data", str(SAMPLE), "--out", str(out), "--size", "tiny", "--steps", "2",
                "--batch", "2", "--no-depth", "--text-fusion", "xattn", "--text-attn-stages", "3", "--val-every", "2",
                "--save-every", "2", "--quiet"])
    model = CLIPort.load(out)
    assert model.cfg.text_attn_stages == 3 and len(model.net.attention.semantic.text_attn) == 3
