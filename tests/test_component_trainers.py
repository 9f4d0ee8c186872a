"""The shared components' trainers on the tiny sample dataset: reports, determinism, resume, bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import pytest
import torch
from safetensors.torch import load_file

from peria_agents.components import train_loop
from peria_agents.components.trainers import IMAGE_EDITOR, LANGUAGE_MODEL, TOKENIZER, VISION_ENCODER

torch.set_num_threads(1)
SAMPLE = Path(__file__).parent / "data" / "sample"
TRAINERS = {"vision-encoder": VISION_ENCODER, "language-model": LANGUAGE_MODEL, "image-editor": IMAGE_EDITOR}
EXTRA = {"vision-encoder": [], "language-model": ["--val-limit", "4"], "image-editor": ["--val-limit", "2", "--sample-steps", "2"]}


@pytest.fixture(scope="module")
def tokenizer(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tok") / "tokenizer"
    TOKENIZER.train(TOKENIZER.add_arguments(_parser()).parse_args(
        ["--data", str(SAMPLE), "--out", str(out), "--vocab-size", "400", "--quiet"]))
    return out


def _parser():
    import argparse

    return argparse.ArgumentParser()


def _train(name: str, out: Path, tokenizer: Path, *extra: str) -> Path:
    trainer = TRAINERS[name]
    argv = ["--data", str(SAMPLE), "--out", str(out), "--tokenizer", str(tokenizer), "--size", "tiny", "--steps", "4",
            "--batch", "4", "--log-every", "2", "--save-every", "2", "--val-every", "4", "--quiet", *EXTRA[name], *extra]
    return trainer.train(trainer.add_arguments(_parser()).parse_args(argv))


def test_tokenizer_checkpoint(tokenizer):
    cfg = json.loads((tokenizer / "config.json").read_text())
    assert cfg["component"] == "tokenizer" and cfg["vocab_size"] == 400 and cfg["extras"]["training"]["seed"] == 0
    from peria_agents.components.text_tokenizer import TextTokenizer

    tok = TextTokenizer.load(tokenizer)
    assert tok.fingerprint() == cfg["fingerprint"] and tok.unk_id not in tok.encode("the purple block")


@pytest.mark.parametrize("name", sorted(TRAINERS))
def test_trainer_reports_is_deterministic_and_resumes(name, tokenizer, tmp_path, monkeypatch):
    a = _train(name, tmp_path / "a", tokenizer)
    rows = [json.loads(line) for line in (a / "train_log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if r["kind"] == "train"] == [2, 4] and any(r["kind"] == "val" for r in rows)
    assert (a / "loss_curves.png").stat().st_size > 1000
    cfg = json.loads((a / "config.json").read_text())
    assert cfg["component"] == name and cfg["extras"]["training"]["examples"] == 16
    real, calls = train_loop._save, []

    def crash_in_second_save(*args, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        real(*args, **kw)

    monkeypatch.setattr(train_loop, "_save", crash_in_second_save)
    with pytest.raises(KeyboardInterrupt):
        _train(name, tmp_path / "b", tokenizer)
    monkeypatch.setattr(train_loop, "_save", real)
    _train(name, tmp_path / "b", tokenizer)  # resumed at step 2
    wa, wb = load_file(str(a / "model.safetensors")), load_file(str(tmp_path / "b" / "model.safetensors"))
    assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)
    with pytest.raises(ValueError, match="other settings"):
        _train(name, tmp_path / "b", tokenizer, "--lr", "0.5")


def _no_top_view(tmp_path: Path) -> Path:
    data = tmp_path / "front_only"
    shutil.copytree(SAMPLE, data)
    for h5 in data.rglob("*.h5"):
        with h5py.File(h5, "a") as f:
            for traj in [k for k in f if k.startswith("traj_")]:
                del f[traj]["obs"]["top_rgb"]
    return data


@pytest.mark.parametrize(("name", "change", "message"), [
    ("vision-encoder", {"--data": "EMPTY"}, "no dataset shards"),
    ("image-editor", {"--data": "FRONT"}, "no 'top_rgb' frames stored"),
    ("language-model", {"--tokenizer": "VISION"}, "checkpoint of vision-encoder, not of the tokenizer"),
    ("language-model", {"--tokenizer": "no/such/tokenizer"}, "unknown checkpoint"),
    ("image-editor", {"--image-size": "31,24"}, "must be a multiple of 2"),
    ("image-editor", {"--image-size": "48,32"}, "dataset keyframes are 128x96; the model takes 48x32"),
])
def test_bad_input_is_one_line_and_writes_nothing(name, change, message, tokenizer, tmp_path, capsys):
    from peria_bench import cli

    (tmp_path / "EMPTY").mkdir()
    fake_vision = tmp_path / "VISION"
    fake_vision.mkdir()
    (fake_vision / "config.json").write_text(json.dumps({"component": "vision-encoder"}))
    opts = {"--data": str(SAMPLE), "--out": str(tmp_path / "ck"), "--tokenizer": str(tokenizer), "--steps": "2"}
    for k, v in change.items():
        opts[k] = {"EMPTY": str(tmp_path / "EMPTY"), "FRONT": None, "VISION": str(fake_vision)}.get(v, v)
        if v == "FRONT":
            opts[k] = str(_no_top_view(tmp_path))
    argv = ["train", "--agent", name, *[x for kv in opts.items() for x in kv], "--size", "tiny", "--quiet"]
    with pytest.raises(SystemExit, match=message) as exc:
        cli.main(argv)
    assert str(exc.value).startswith("error: ") and "\n" not in str(exc.value)
    assert not (tmp_path / "ck").exists()


@pytest.mark.parametrize(("name", "keys"), [
    ("vision-encoder", {"caption_top1_of32", "subinstruction_top1_of32", "consistency_matched"}),
    ("language-model", {"perplexity_plans", "next_step_exact_match", "seconds_per_next_step"}),
    ("image-editor", {"editor_ssim", "copy_psnr", "editor_frechet", "copy_frechet", "seconds_per_sample"}),
])
def test_evaluate_prints_the_held_out_figures(name, keys, tokenizer, tmp_path, capsys):
    from peria_agents.components import evaluate

    ck = _train(name, tmp_path / "ck", tokenizer, "--steps", "1")
    extra = []
    if name == "image-editor":
        extra = ["--encoder", str(_train("vision-encoder", tmp_path / "enc", tokenizer, "--steps", "1")), "--sample-steps", "2"]
    capsys.readouterr()
    assert evaluate.main([name, str(ck), "--data", str(SAMPLE), "--limit", "4", "--out", str(tmp_path / "r.json"), *extra]) == 0
    res = json.loads((tmp_path / "r.json").read_text())
    assert keys <= set(res) and res["component"] == name
    with pytest.raises(SystemExit, match="not of the"):
        evaluate.main(["language-model" if name != "language-model" else "image-editor", str(ck), "--data", str(SAMPLE)])


def test_vision_validation_batch_is_a_random_draw():
    from peria_agents.components.trainers import val_batch

    b = val_batch(2000, 64, 0)
    assert len(set(b)) == 64 and b == val_batch(2000, 64, 0) and b != list(range(64))
    assert max(b) - min(b) > 1000  # spread over the split, not one episode's consecutive pairs
