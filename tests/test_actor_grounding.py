"""Issue 17: the actor on the shared frozen vision encoder and text tower, and SE(2) augmentation.

* rotation augmentation keeps the labels on what the image shows (a marker at the pick pixel is at
  the new pick pixel) and decodes to the turned table action (positions turned about the image
  centre, pick yaw turned by the same angle);
* the shared backbone: frozen parts stay frozen through training and are not copied into the
  actor's checkpoint; the checkpoint round-trips and acts;
* the trainer runs with ``--backbone shared --rotate``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.actor.model import CLIPort
from peria_agents.components.actor.transforms import (
    decode_action,
    rotate_batch,
    table_rotation_sign,
    turn_pixel,
)
from peria_agents.components.text_tokenizer import TextTokenizer
from peria_agents.components.vision import VisionConfig, VisionEncoder
from peria_envs.camera import TopCamera

SAMPLE = Path(__file__).parent / "data" / "sample"
W, H = 64, 48


def _labels(*rows):
    return torch.tensor(rows, dtype=torch.long)


def test_rotation_moves_labels_with_the_image():
    rgb = torch.zeros(1, 3, H, W, dtype=torch.uint8)
    height = torch.zeros(1, 1, H, W)
    labels = _labels([30, 20, 3, 40, 28, 5])
    rgb[0, 0, 20, 30] = 255  # a marker under the pick pixel, another under the place pixel
    rgb[0, 1, 28, 40] = 255
    height[0, 0, 20, 30] = 0.05
    out, h2, _, lab = rotate_batch(rgb, height, rgb.clone(), labels, torch.tensor([2]), 8, -1)
    pu, pv, qu, qv = (int(lab[0, i]) for i in (0, 1, 3, 4))
    assert (pu, pv) != (30, 20)
    near = out[0, 0, max(0, pv - 1):pv + 2, max(0, pu - 1):pu + 2]
    assert int(near.max()) == 255  # the marker moved with its label (up to one pixel of rounding)
    assert float(h2[0, 0, max(0, pv - 1):pv + 2, max(0, pu - 1):pu + 2].max()) == pytest.approx(0.05)
    assert int(out[0, 1, max(0, qv - 1):qv + 2, max(0, qu - 1):qu + 2].max()) == 255
    assert int(lab[0, 2]) == (3 - 2) % 8 and int(lab[0, 5]) == 5  # pick yaw turns, relative place bin does not
    # no turn: unchanged; a turn that would carry a label out of the image is not applied
    same = rotate_batch(rgb, height, rgb, labels, torch.tensor([0]), 8, -1)
    assert torch.equal(same[0], rgb) and torch.equal(same[3], labels)
    edge = _labels([0, 0, 0, 63, 47, 0])
    kept = rotate_batch(rgb, height, rgb, edge, torch.tensor([4]), 8, -1)
    assert torch.equal(kept[3], edge)


def test_rotation_decodes_to_the_turned_table_action():
    cfg = CLIPortConfig(variant="goal")
    cam = TopCamera(*cfg.image_size)
    sign = table_rotation_sign(cam)
    assert sign in (-1, 1)
    pick, place = (30, 20, 3), (40, 28, 5)
    before = decode_action(pick, place, None, cam, cfg)
    k = 2
    phi = k * math.pi / cfg.pick_rotations
    p2, q2 = turn_pixel(*pick[:2], phi, (W / 2, H / 2)), turn_pixel(*place[:2], phi, (W / 2, H / 2))
    after = decode_action((*p2, (pick[2] + sign * k) % 8), (*q2, place[2]), None, cam, cfg)
    cx, cy = cam.pixel_to_table(W / 2, H / 2)
    alpha = sign * phi  # the table turns by this angle
    for (x, y), (x2, y2) in (((before[0], before[1]), (after[0], after[1])), ((before[3], before[4]), (after[3], after[4]))):
        ex = cx + math.cos(alpha) * (x - cx) - math.sin(alpha) * (y - cy)
        ey = cy + math.sin(alpha) * (x - cx) + math.cos(alpha) * (y - cy)
        assert math.hypot(ex - x2, ey - y2) < 0.012  # within ~2 pixels (4.6 mm each)
    dyaw = (after[2] - before[2] - alpha + math.pi / 2) % math.pi - math.pi / 2
    assert abs(dyaw) < 1e-5


@pytest.fixture()
def encoder_dir(tmp_path) -> Path:
    tok = TextTokenizer.train(["put the red block in the blue bowl", "stack the green block on the yellow block"] * 4,
                              vocab_size=300, n_img=4, max_len=48)
    torch.manual_seed(0)
    enc = VisionEncoder(VisionConfig.tiny(len(tok)), tok)
    enc.save(tmp_path / "vision")
    return tmp_path / "vision"


def test_shared_backbone_stays_frozen_and_round_trips(tmp_path, encoder_dir):
    cfg = CLIPortConfig.tiny("language", depth=True, backbone="shared", encoder=str(encoder_dir))
    torch.manual_seed(0)
    model = CLIPort(cfg).train()
    assert not model.net.shared.training  # frozen parts stay in inference mode
    frozen = {k: v.clone() for k, v in model.net.shared.state_dict().items()}
    assert all(not p.requires_grad for p in model.net.shared.parameters())
    w, h = cfg.image_size
    rgb = torch.randint(0, 255, (2, 3, h, w), dtype=torch.uint8)
    height = torch.rand(2, 1, h, w) * 0.1
    labels = _labels([3, 4, 1, 10, 8, 2], [20, 10, 0, 5, 5, 3])
    ids = model.tokenize(["put the red block in the blue bowl", "stack the green block on the yellow block"])
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-2)
    first = None
    for _ in range(4):
        loss = model.losses(rgb, height, ids, None, labels)["loss"]
        first = first if first is not None else float(loss.detach())
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss) < first
    assert all(torch.equal(frozen[k], v) for k, v in model.net.shared.state_dict().items())
    assert not any(k.startswith("net.shared.") for k in model.trainable_state())
    model.save(tmp_path / "actor")
    back = CLIPort.load(tmp_path / "actor")
    a = model.eval().predict(rgb[:1], height[:1], "put the red block in the blue bowl", None)
    b = back.predict(rgb[:1], height[:1], "put the red block in the blue bowl", None)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    with pytest.raises(ValueError, match="needs encoder"):
        CLIPortConfig.tiny("language", backbone="shared")


def test_trainer_with_shared_backbone_and_rotation(tmp_path, encoder_dir):
    from peria_bench import cli

    out = tmp_path / "ck"
    cli.main(["train", "--agent", "cliport", "--variant", "language", "--data", str(SAMPLE), "--out", str(out), "--size",
              "tiny", "--no-depth", "--steps", "3", "--batch", "2", "--backbone", "shared", "--encoder", str(encoder_dir),
              "--rotate", "2", "--quiet", "--val-every", "3", "--save-every", "3"])
    back = CLIPort.load(out)
    assert back.cfg.backbone == "shared" and back.cfg.encoder == str(encoder_dir)
    assert back.cfg.extras["training"]["steps"] == 3
