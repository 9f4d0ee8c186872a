"""Data parallelism of the component trainers: N ranks on one global batch give the 1-process loss curve."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from peria_agents.components import trainers
from peria_agents.components.text_tokenizer import TextTokenizer

torch.set_num_threads(1)
SAMPLE = Path(__file__).parent / "data" / "sample"


def _args(name: str, out: Path, tok: Path, *extra: str) -> argparse.Namespace:
    t = {"language-model": trainers.LANGUAGE_MODEL, "image-editor": trainers.IMAGE_EDITOR}[name]
    return t.add_arguments(argparse.ArgumentParser()).parse_args(
        ["--data", str(SAMPLE), "--out", str(out), "--tokenizer", str(tok), "--size", "tiny", "--steps", "3", "--batch", "4",
         "--log-every", "1", "--val-every", "100", "--quiet", *extra])


@pytest.fixture(scope="module")
def tok(tmp_path_factory) -> Path:
    from peria_agents.components import corpora

    out = tmp_path_factory.mktemp("tok")
    TextTokenizer.train([t for i, s in corpora.plans(SAMPLE, "train") for t in (i, *s)], vocab_size=300).save(out)
    (out / "config.json").write_text(json.dumps({"component": "tokenizer"}))
    return out


@pytest.mark.parametrize("name", ["language-model", "image-editor"])
def test_rank_shares_average_to_the_global_batch(name, tok, tmp_path):
    make = {"language-model": trainers._lm_task, "image-editor": trainers._editor_task}[name]
    task = make(_args(name, tmp_path / "x", tok), None, "cpu")
    grads = []
    for shares in ([(0, 1)], [(0, 2), (1, 2)]):
        task.model.zero_grad()
        total = sum(task.losses(5, r, w)["loss"] for r, w in shares) / len(shares)
        total.backward()
        grads.append((float(total.detach()), [p.grad.clone() for p in task.model.parameters() if p.grad is not None]))
    (l1, g1), (l2, g2) = grads
    assert abs(l1 - l2) < 1e-5 * max(1.0, abs(l1))
    assert all(torch.allclose(a, b, atol=1e-6, rtol=1e-4) for a, b in zip(g1, g2))


@pytest.mark.slow  # ~40 s: two fresh processes import torch, transformers and the data stack
def test_torchrun_two_gloo_processes_match_one(tok, tmp_path):
    exe = Path(sys.executable).parent / "peria-bench"
    one = trainers.LANGUAGE_MODEL.train(_args("language-model", tmp_path / "one", tok))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2", "--no-python", str(exe),
           "train", "--agent", "language-model", "--data", str(SAMPLE), "--out", str(tmp_path / "two"), "--tokenizer", str(tok),
           "--size", "tiny", "--steps", "3", "--batch", "4", "--log-every", "1", "--val-every", "100", "--quiet"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    curve = lambda d: [r["loss"] for r in map(json.loads, (d / "train_log.jsonl").read_text().splitlines()) if r["kind"] == "train"]  # noqa: E731
    assert len(curve(one)) == 3 and all(abs(a - b) < 1e-5 for a, b in zip(curve(one), curve(tmp_path / "two")))
    wa, wb = load_file(str(one / "model.safetensors")), load_file(str(tmp_path / "two" / "model.safetensors"))
    assert all(torch.allclose(wa[k], wb[k], atol=1e-5) for k in wa)
