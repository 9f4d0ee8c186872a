"""scripts/subgoal_usefulness.py: the three goals it scores, wired as the pipeline feeds them."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import torch

from baselines.cliport.data import CLIPortSteps
from baselines.cliport.offline_eval import evaluate
from peria_agents.components import corpora
from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.actor.model import CLIPort
from peria_agents.components.image_editor import EditorConfig, ImageEditor
from peria_agents.components.text_tokenizer import TextTokenizer

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "tests" / "data" / "sample"
spec = importlib.util.spec_from_file_location("subgoal_usefulness", REPO / "scripts" / "subgoal_usefulness.py")
su = importlib.util.module_from_spec(spec)
spec.loader.exec_module(su)


def _parts(tmp_path: Path) -> tuple[Path, Path]:
    texts = [t for ins, subs in corpora.plans(SAMPLE, None) for t in (ins, *subs)]
    tok = TextTokenizer.train(texts * 2, vocab_size=300, max_len=48)
    torch.manual_seed(0)
    editor = ImageEditor(EditorConfig.tiny(len(tok)), tok).save(tmp_path / "editor")
    actor = CLIPort(CLIPortConfig.tiny("goal", depth=False)).save(tmp_path / "actor")
    return editor, actor


def test_rows_are_the_true_goal_a_copy_and_the_edit(tmp_path, monkeypatch):
    editor_ck, actor_ck = _parts(tmp_path)
    actor, editor = CLIPort.load(actor_ck), ImageEditor.load(editor_ck)
    ds = CLIPortSteps(SAMPLE, actor.cfg, split=None)
    texts = su.select(ds, 6)
    assert len(texts) == len(ds.env_ids) == ds.goal.shape[0] == 6
    true = ds.goal.clone()
    # an editor that returns the true next keyframe scores exactly what that keyframe scores through to_actor
    monkeypatch.setattr(editor, "edit", lambda before, t, **kw: true.float().div(255))  # one batch of all 6
    res = su.usefulness(editor, actor, ds, texts, steps=1, batch=len(texts))
    assert torch.equal(ds.goal, true)  # restored
    ds.goal = su.to_actor(true.float() / 255, tuple(true.shape[-2:]))
    assert res["editor"] == evaluate(actor, ds)["all"]
    ds.goal = ds.rgb.clone()
    assert res["copy"] == evaluate(actor, ds)["all"]
    assert set(res) == {"true_at_editor_size", "copy", "editor"}
    assert all(0 <= r["pick"] <= 1 and r["steps"] == 6 for r in res.values())


def test_command_line(tmp_path, capsys):
    editor_ck, actor_ck = _parts(tmp_path)
    out = tmp_path / "u.json"
    assert su.main([str(editor_ck), "--actor", str(actor_ck), "--data", str(SAMPLE), "--split", "train", "--n", "3",
                    "--steps", "1", "--out", str(out)]) == 0
    got = json.loads(out.read_text())
    assert got["settings"]["n"] == 3 and got["results"]["editor"]["steps"] == 3
    assert "copy" in capsys.readouterr().out
