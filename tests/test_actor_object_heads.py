"""Issue 17: the actor's auxiliary object heads (``object_heads.py``, ``--object-fields``).

* the targets: an instance map painting each object's pixel box with its index + 1, blocks over
  bowls, 0 elsewhere, and a table of each object's class + 1 per field; centroids of the map;
* the shift and rotation augmentations carry the instance map with the image (a labelled marker
  stays labelled), and the rgb / labels they return are the ones they return without maps;
* the heads sample the feature map around each centre; their loss trains the image encoder (a tiny
  set's object accuracy rises), is part of ``loss``, and is refused without targets;
* the trainer builds the classes from the training split, writes them into the checkpoint's config,
  and the checkpoint round-trips (heads included) and acts.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.actor.model import CLIPort
from peria_agents.components.actor.object_heads import (
    MAX_OBJECTS,
    ObjectHeads,
    centroids,
    object_classes,
    object_targets,
)
from peria_agents.components.actor.transforms import rotate_batch, shift_batch

SAMPLE = Path(__file__).parent / "data" / "sample"
W, H = 64, 48


def _ann():
    return {"objects": [
        {"kind": "bowl", "color": "blue", "pixel_box": [20, 20, 60, 60]},
        {"kind": "block", "color": "red", "size": "small", "pixel_box": [30, 30, 40, 40]},
        {"kind": "block", "color": "gold", "size": "big", "pixel_box": [100, 10, 110, 20]},
    ]}


def test_classes_targets_and_centroids():
    classes = object_classes([_ann()], ("color", "size"))
    assert classes == {"color": ["blue", "gold", "red"], "size": ["big", "small"]}
    inst, table = object_targets(_ann(), classes, (W, H), (128, 96))  # boxes at 128x96, maps at 64x48
    assert inst.shape == (1, H, W) and inst.dtype == torch.int16 and table.shape == (MAX_OBJECTS, 2)
    assert int(inst[0, 17, 17]) == 2 and int(inst[0, 12, 12]) == 1 and int(inst[0, 7, 52]) == 3  # block over bowl
    assert int(inst[0, 40, 5]) == 0  # the table
    assert table[:3].tolist() == [[1, 0], [3, 2], [2, 1]] and int(table[3:].abs().sum()) == 0  # the bowl has no size
    unknown = object_targets(_ann(), {"color": ["red"], "size": ["big", "small"]}, (W, H), (128, 96))[1]
    assert int(unknown[0, 0]) == 0 and int(unknown[1, 0]) == 1  # a colour outside the training classes is no label
    centre, present = centroids(inst[None])
    assert present[0, :3].all() and not present[0, 3:].any()
    assert centre[0, 2].tolist() == pytest.approx([52.5, 7.5])  # the gold block: columns 50-55, rows 5-10
    assert centre[0, 1].tolist() == pytest.approx([17.5, 17.5])
    with pytest.raises(ValueError, match="at most"):
        object_targets({"objects": [_ann()["objects"][1]] * (MAX_OBJECTS + 1)}, classes, (W, H), (128, 96))


def test_heads_sample_around_the_centre():
    heads = ObjectHeads(1, {"color": ["a", "b"]}, grid=3, spacing=2.0)
    fmap = torch.zeros(1, 1, 24, 32)
    fmap[0, 0, 10, 20] = 1.0  # stride 2: network pixel (41, 21) is the centre of this cell
    feats = heads.sample(fmap, torch.tensor([[[40.5, 20.5]]]), (W, H))
    assert feats.shape == (1, 1, 9) and int(feats[0, 0].argmax()) == 4  # the middle sample of the grid


@pytest.mark.parametrize("how", ["shift", "rotate"])
def test_augmentations_carry_the_label_maps(how):
    rgb = torch.zeros(1, 3, H, W, dtype=torch.uint8)
    maps = torch.zeros(1, 1, H, W, dtype=torch.int16)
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
    assert torch.equal(out_rgb[0, 0] == 255, out_maps[0, 0] == 5)
    assert int((out_maps == 5).sum()) > 0 and set(out_maps.unique().tolist()) <= {0, 5}


def test_heads_loss_trains_the_encoder():
    torch.manual_seed(0)
    classes = {"color": ["blue", "red"], "letter": ["a", "b", "c"]}
    cfg = CLIPortConfig.tiny("goal", object_fields=("color", "letter"), object_classes=classes, image_size=(32, 24),
                             obs_size=(64, 48), depth=False)
    model = CLIPort(cfg)
    assert isinstance(model.net.object_heads, ObjectHeads)
    with pytest.raises(ValueError, match="object_classes"):
        CLIPort(CLIPortConfig.tiny("goal", object_fields=("color",), image_size=(32, 24), obs_size=(64, 48), depth=False))
    rgb = torch.zeros(4, 3, 24, 32, dtype=torch.uint8)
    inst = torch.zeros(4, 1, 24, 32, dtype=torch.int16)
    table = torch.zeros(4, MAX_OBJECTS, 2, dtype=torch.int16)
    for i in range(4):  # object i's colour is its red channel, its letter its green
        c, g = i % 2, i % 3
        rgb[i, 0, 4:12, 4:12], rgb[i, 1, 4:12, 4:12] = 60 + 150 * c, 40 + 90 * g
        inst[i, 0, 4:12, 4:12] = 1
        table[i, 0] = torch.tensor([c + 1, g + 1])
    objects = (inst, table)
    labels = torch.tensor([[8, 8, 0, 20, 16, 0]] * 4)
    with pytest.raises(ValueError, match="object targets"):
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


def test_object_level_picks_the_encoder_map(monkeypatch):
    """``object_level`` sizes the heads for that map and feeds them that map; a level the encoder
    lacks is refused."""
    classes = {"color": ["blue", "red"]}
    kw = dict(object_fields=("color",), object_classes=classes, image_size=(32, 24), obs_size=(64, 48), depth=False)
    with pytest.raises(ValueError, match="object_level 3"):
        CLIPortConfig.tiny("goal", object_level=3, **kw)
    seen = []
    for level in (0, 1, 2):
        model = CLIPort(CLIPortConfig.tiny("goal", object_level=level, **kw))
        channels = model.net.enc_channels[level]
        assert model.net.object_heads.heads["color"].in_features == channels * 9
        real = model.net.object_heads.losses
        monkeypatch.setattr(model.net.object_heads, "losses", lambda fmap, *a, real=real: seen.append(fmap.shape) or real(fmap, *a))
        rgb = torch.zeros(2, 3, 24, 32, dtype=torch.uint8)
        inst = torch.zeros(2, 1, 24, 32, dtype=torch.int16)
        inst[:, 0, 4:12, 4:12] = 1
        table = torch.zeros(2, MAX_OBJECTS, 1, dtype=torch.int16)
        table[:, 0, 0] = 1
        out = model.losses(rgb, None, None, rgb, torch.tensor([[8, 8, 0, 20, 16, 0]] * 2), (inst, table))
        assert torch.isfinite(out["obj_color"])
        assert seen[-1][1] == channels and seen[-1][-1] == 32 // 2 ** (level + 1)


def test_trainer_writes_classes_and_round_trips(tmp_path):
    from peria_bench import cli

    out = tmp_path / "ck"
    cli.main(["train", "--agent", "cliport", "--variant", "language", "--data", str(SAMPLE), "--out", str(out), "--size",
              "tiny", "--no-depth", "--steps", "3", "--batch", "2", "--object-fields", "size,color", "--quiet",
              "--val-every", "3", "--save-every", "3", "--object-level", "1"])
    back = CLIPort.load(out)
    assert back.cfg.object_fields == ("size", "color") and list(back.cfg.object_classes) == ["size", "color"]
    assert back.cfg.object_classes["color"] and back.cfg.object_classes["size"]
    assert back.net.object_heads is not None and back.cfg.object_level == 1
    assert back.cfg.extras["training"]["augmentation"] == {"shift": 4, "rotate": 0}
    rows = [r for r in (out / "train_log.jsonl").read_text().splitlines() if '"val"' in r]
    assert rows and "obj_color_acc" in rows[-1]
    from baselines.cliport.data import CLIPortSteps

    ds = CLIPortSteps(SAMPLE, back.cfg, split="train", limit=2)
    pick, place = back.predict(ds.rgb[:1], None, "pick up the red block", None)
    assert pick.shape == (3,) and place.shape == (3,)
