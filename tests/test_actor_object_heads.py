"""Issue 17: the actor's auxiliary object heads (``object_heads.py``, ``--object-fields``).

* label maps paint each object's pixel box with its class + 1 per field, blocks over bowls, 0 elsewhere;
* the shift and rotation augmentations carry the label maps with the image (a labelled marker stays
  labelled), and the rgb / labels they return are the ones they return without maps;
* the heads' loss trains the image encoder (a tiny set's object accuracy rises), is part of ``loss``,
  and is refused without label maps;
* the trainer builds the classes from the training split, writes them into the checkpoint's config,
  and the checkpoint round-trips (heads included) and acts.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.actor.model import CLIPort
from peria_agents.components.actor.object_heads import ObjectHeads, object_classes, object_label_map
from peria_agents.components.actor.transforms import rotate_batch, shift_batch

SAMPLE = Path(__file__).parent / "data" / "sample"
W, H = 64, 48


def _ann():
    return {"objects": [
        {"kind": "bowl", "color": "blue", "pixel_box": [20, 20, 60, 60]},
        {"kind": "block", "color": "red", "size": "small", "pixel_box": [30, 30, 40, 40]},
        {"kind": "block", "color": "gold", "size": "big", "pixel_box": [100, 10, 110, 20]},
    ]}


def test_classes_and_label_map():
    classes = object_classes([_ann()], ("color", "size"))
    assert classes == {"color": ["blue", "gold", "red"], "size": ["big", "small"]}
    m = object_label_map(_ann(), classes, (W, H), (128, 96))  # boxes at 128x96, map at 64x48
    assert m.shape == (2, H, W) and m.dtype == torch.int16
    assert int(m[0, 17, 17]) == 3 and int(m[1, 17, 17]) == 2  # the red small block, over the bowl
    assert int(m[0, 12, 12]) == 1 and int(m[1, 12, 12]) == 0  # the bowl: blue, no size
    assert int(m[0, 7, 52]) == 2 and int(m[1, 7, 52]) == 1  # the gold big block
    assert int(m[0, 40, 5]) == 0 and int(m[:, 40, 5].abs().sum()) == 0  # the table: no label
    unknown = object_label_map(_ann(), {"color": ["red"], "size": ["big", "small"]}, (W, H), (128, 96))
    assert int(unknown[0, 12, 12]) == 0  # a colour outside the training classes is not a label


@pytest.mark.parametrize("how", ["shift", "rotate"])
def test_augmentations_carry_the_label_maps(how):
    rgb = torch.zeros(1, 3, H, W, dtype=torch.uint8)
    maps = torch.zeros(1, 2, H, W, dtype=torch.int16)
    rgb[0, :, 18:21, 28:31] = 255
    maps[0, :, 18:21, 28:31] = 5
    labels = torch.tensor([[29, 19, 0, 40, 30, 0]])
    height = torch.zeros(1, 1, H, W)
    if how == "shift":
        with_maps = shift_batch(rgb, height, rgb.clone(), labels, torch.tensor([[3, -2]]), [maps])
        plain = shift_batch(rgb, height, rgb.clone(), labels, torch.tensor([[3, -2]]))
    else:
        with_maps = rotate_batch(rgb, height, rgb.clone(), labels, torch.tensor([2]), 8, -1, [maps])
        plain = rotate_batch(rgb, height, rgb.clone(), labels, torch.tensor([2]), 8, -1)
    assert len(with_maps) == 5 and len(plain) == 4
    for a, b in zip(with_maps[:4], plain):
        assert torch.equal(a, b)
    out_rgb, out_maps = with_maps[0], with_maps[4]
    assert torch.equal(out_rgb[0, 0] == 255, out_maps[0, 0] == 5) and torch.equal(out_maps[0, 0], out_maps[0, 1])
    assert int((out_maps == 5).sum()) > 0 and set(out_maps.unique().tolist()) <= {0, 5}


def test_heads_loss_trains_the_encoder():
    torch.manual_seed(0)
    classes = {"color": ["blue", "red"], "letter": ["a", "b", "c"]}
    cfg = CLIPortConfig.tiny("goal", object_fields=("color", "letter"), object_classes=classes, image_size=(32, 24),
                             obs_size=(64, 48), depth=False)
    model = CLIPort(cfg)
    assert isinstance(model.net.object_heads, ObjectHeads)
    rgb = torch.zeros(4, 3, 24, 32, dtype=torch.uint8)
    objects = torch.zeros(4, 2, 24, 32, dtype=torch.int16)
    for i in range(4):  # object i's colour is its red channel, its letter its green
        c, g = i % 2, i % 3
        rgb[i, 0, 4:12, 4:12], rgb[i, 1, 4:12, 4:12] = 60 + 150 * c, 40 + 90 * g
        objects[i, 0, 4:12, 4:12], objects[i, 1, 4:12, 4:12] = c + 1, g + 1
    labels = torch.tensor([[8, 8, 0, 20, 16, 0]] * 4)
    with pytest.raises(ValueError, match="object label maps"):
        model.losses(rgb, None, None, rgb, labels)
    opt = torch.optim.Adam(model.parameters(), 3e-3)
    first = {k: v.detach() for k, v in model.losses(rgb, None, None, rgb, labels, objects).items()}
    assert float(first["loss"]) == pytest.approx(float(first["attention"] + first["transport"] + first["obj_color"]
                                                        + first["obj_letter"]), rel=1e-5)
    for _ in range(60):
        out = model.losses(rgb, None, None, rgb, labels, objects)
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
    assert float(out["obj_letter"]) < 0.5 * float(first["obj_letter"])
    assert float(out["obj_letter_acc"]) == 1.0 and float(out["obj_color_acc"]) == 1.0


def test_trainer_writes_classes_and_round_trips(tmp_path):
    from peria_bench import cli

    out = tmp_path / "ck"
    cli.main(["train", "--agent", "cliport", "--variant", "language", "--data", str(SAMPLE), "--out", str(out), "--size",
              "tiny", "--no-depth", "--steps", "3", "--batch", "2", "--object-fields", "size,color", "--quiet",
              "--val-every", "3", "--save-every", "3"])
    back = CLIPort.load(out)
    assert back.cfg.object_fields == ("size", "color") and list(back.cfg.object_classes) == ["size", "color"]
    assert back.cfg.object_classes["color"] and back.cfg.object_classes["size"]
    assert back.net.object_heads is not None
    rows = [r for r in (out / "train_log.jsonl").read_text().splitlines() if '"val"' in r]
    assert rows and "obj_color_acc" in rows[-1]
    from baselines.cliport.data import CLIPortSteps

    ds = CLIPortSteps(SAMPLE, back.cfg, split="train", limit=2)
    pick, place = back.predict(ds.rgb[:1], None, "pick up the red block", None)
    assert pick.shape == (3,) and place.shape == (3,)
