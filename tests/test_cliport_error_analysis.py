"""baselines.cliport.error_analysis: the wording groups, and per-group accuracy that adds up to the
offline evaluation's, for several actors scored on the same steps."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from baselines.cliport import error_analysis as ea
from baselines.cliport.data import CLIPortSteps
from baselines.cliport.offline_eval import evaluate
from peria_agents.components.actor.config import CLIPortConfig
from peria_agents.components.actor.model import CLIPort
from peria_agents.components.tokenizer import WordTokenizer

torch.set_num_threads(1)
SAMPLE = Path(__file__).parent / "data" / "sample"


@pytest.mark.parametrize(("text", "pick", "place"), [
    ("pick up the red block and place it in the red bowl", "colour", "a bowl"),
    ("pick up the big red block and place it on the blue block", "colour + size", "on a block"),
    ("pick up the small cyan block in the bottom right area and place it in the bottom left area",
     "colour + size + position", "an area"),
    ("pick up the gray block and place it in the green zone", "colour", "a zone"),
    ("Stack all the blocks.", "other wording", "other wording"),
    ("move the cyan letter e to the right of the red letter b", "colour + letter", "beside a letter"),
    ("move the pink letter A to the bottom side", "colour + letter", "a side"),
    ("move the blue letter k to the top left corner", "colour + letter", "a corner"),
    ("move the blue letter k to the bottom left area", "colour + letter", "an area"),
])
def test_wording_groups(text, pick, place):
    assert (ea.pick_kind(text), ea.place_kind(text)) == (pick, place)


def test_pick_colour_asks_whether_the_colour_alone_names_the_object():
    red = {"id": "r", "kind": "letter", "color": "red", "position": [0.0, 0.0, 0.0]}
    red2 = {**red, "id": "r2", "position": [0.2, 0.0, 0.0]}
    red_bowl = {**red, "id": "rb", "kind": "bowl", "position": [-0.2, 0.0, 0.0]}
    blue = {**red, "id": "b", "color": "blue", "position": [0.0, 0.2, 0.0]}
    at_red = np.array([0.01, 0.0, 0.0, 0.1, 0.1, 0.0])
    assert ea.pick_colour({"objects": [red, blue, red_bowl]}, at_red) == "colour names it"  # a bowl is another kind
    assert ea.pick_colour({"objects": [red, blue, red2]}, at_red) == "colour shared"
    assert ea.pick_colour({"objects": [red, blue, red2]}, np.array([0.0, 0.19, 0.0, 0, 0, 0])) == "colour names it"
    assert ea.pick_colour({}, at_red) == "no objects"


def test_groups_partition_the_steps_and_match_the_offline_evaluation(tmp_path):
    torch.manual_seed(0)
    tok = WordTokenizer.build(["pick up the red block and place it in the blue bowl", "Stack all the blocks."], max_len=24)
    models = {"language": CLIPort(CLIPortConfig.tiny("language", depth=False), tok),
              "goal": CLIPort(CLIPortConfig.tiny("goal", depth=False))}
    ds = CLIPortSteps(SAMPLE, models["language"].cfg, split=None)
    res = ea.analyse(models, ds)
    assert ds.cfg is models["language"].cfg  # restored
    for name, model in models.items():
        ds.cfg = model.cfg
        want = evaluate(model, ds)["all"]
        for field in ("pick_kind", "place_kind", "pick_colour"):
            groups = {g: r for g, r in res[name][field].items() if g != "all"}
            assert sum(r["steps"] for r in groups.values()) == want["steps"] == len(ds)
            got = res[name][field]["all"]
            assert {k: got[k] for k in want} == pytest.approx(want)
            assert got["pick_object"] >= got["pick"] - 1e-9  # the object score accepts every pixel-exact pick
            mean = sum(r["pick"] * r["steps"] for r in groups.values()) / want["steps"]
            assert mean == pytest.approx(want["pick"])
    text = ea.table(res, "pick_kind")
    assert text.splitlines()[0] == "| pick kind | steps | language pick | goal pick |"


def test_command_line_refuses_actors_of_different_inputs(tmp_path, capsys):
    a = CLIPort(CLIPortConfig.tiny("goal", depth=False)).save(tmp_path / "a")
    b = CLIPort(CLIPortConfig.tiny("goal", depth=True)).save(tmp_path / "b")
    with pytest.raises(SystemExit):
        ea.main([str(a), str(b), "--data", str(SAMPLE)])
    assert "different inputs" in capsys.readouterr().err
    out = tmp_path / "r.json"
    assert ea.main([str(a), "--data", str(SAMPLE), "--split", "train", "--out", str(out)]) == 0
    assert set(json.loads(out.read_text())["results"][str(a)]) == {"pick_kind", "place_kind", "pick_colour"}
