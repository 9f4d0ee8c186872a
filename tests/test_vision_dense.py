"""The vision encoder's dense head: privileged patch labels (``corpora.patch_labels``), its loss, and
the trainer's ``--dense-weight`` (tiny models on tests/data/sample)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from peria_agents.components import corpora
from peria_agents.components.text_tokenizer import TextTokenizer
from peria_agents.components.vision import VisionConfig, VisionEncoder

SAMPLE = Path(__file__).parent / "data" / "sample"
TOKENIZER = Path(__file__).parent.parent / "checkpoints" / "components" / "blocks_bowls" / "tokenizer"


@pytest.fixture(scope="module")
def kf() -> corpora.Keyframes:
    return corpora.keyframes(str(SAMPLE), "train", (32, 24))


def test_every_block_labels_the_patch_under_its_centre(kf):
    labels, classes = corpora.patch_labels(kf, (4, 3))
    assert classes[0] == "table" and labels.shape == (kf.images.shape[0], 12) and kf.frame_size == (128, 96)
    pw, ph = kf.frame_size[0] / 4, kf.frame_size[1] / 3
    row, checked = 0, 0
    for ep in kf.eps:
        for a in ep.annotations:
            for o in a["objects"]:
                if o["kind"] != "block":
                    continue
                u0, v0, u1, v1 = o["pixel_box"]
                k = int((v0 + v1) / 2 // ph) * 4 + int((u0 + u1) / 2 // pw)
                assert classes[labels[row, k]].endswith("block")  # a block (this one or a neighbour) covers it
                checked += 1
            row += 1
    assert checked > 10 and (labels > 0).any(1).all()
    again, _ = corpora.patch_labels(kf, (4, 3), classes[:1])  # classes it was not given are ignored
    assert set(again.unique().tolist()) <= {0, -100} and (again == -100).any()


def test_dense_head_overfits_and_round_trips(kf, tmp_path):
    tok = TextTokenizer.load(TOKENIZER)
    labels, classes = corpora.patch_labels(kf, (4, 3))
    torch.manual_seed(0)
    model = VisionEncoder(VisionConfig(**{**VisionConfig.tiny(len(tok)).__dict__, "dense_classes": classes}), tok)
    images, target = kf.images[:4], labels[:4]
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    first = float(model.dense_loss(images, target)["dense"])
    for _ in range(150):
        out = model.dense_loss(images, target)
        opt.zero_grad()
        out["dense"].backward()
        opt.step()
    assert float(out["dense"].detach()) < 0.2 * first and float(out["dense_object_acc"]) >= 0.75
    model.save(tmp_path / "v")
    back = VisionEncoder.load(tmp_path / "v")
    assert back.cfg.dense_classes == classes
    assert torch.allclose(back.dense_loss(images, target)["dense"], model.dense_loss(images, target)["dense"], atol=1e-6)
    plain = VisionEncoder(VisionConfig.tiny(len(tok)), tok)
    assert not hasattr(plain, "dense_head")
    with pytest.raises(ValueError, match="no dense head"):
        plain.dense_loss(images, target)


def test_trainer_adds_the_dense_loss(tmp_path):
    import argparse

    from peria_agents.components.trainers import VISION_ENCODER

    argv = ["--data", str(SAMPLE), "--out", str(tmp_path / "v"), "--tokenizer", str(TOKENIZER), "--size", "tiny",
            "--steps", "4", "--batch", "4", "--log-every", "2", "--save-every", "2", "--val-every", "4", "--quiet",
            "--dense-weight", "1.0"]
    out = VISION_ENCODER.train(VISION_ENCODER.add_arguments(argparse.ArgumentParser()).parse_args(argv))
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["dense_classes"][0] == "table" and len(cfg["dense_classes"]) > 1
    rows = [json.loads(x) for x in (out / "train_log.jsonl").read_text().splitlines()]
    train = [r for r in rows if r["kind"] == "train"]
    assert all({"dense", "infonce", "loss"} <= set(r) for r in train)
    assert all(abs(r["loss"] - r["infonce"] - r["dense"]) < 1e-4 for r in train)


def test_a_label_is_made_of_the_fields_asked_for():
    letter = {"kind": "letter", "color": "red", "letter": "e", "case": "lower"}
    block = {"kind": "block", "color": "blue", "size": "small"}
    assert corpora.patch_label(letter) == "red e letter" and corpora.patch_label(block) == "small blue block"
    assert corpora.patch_label(letter, ("letter",)) == "e" and corpora.patch_label(block, ("letter",)) == "block"

