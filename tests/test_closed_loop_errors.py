"""peria_bench.closed_loop_errors: the step kinds from annotations, and a real replay."""

from __future__ import annotations

import json

import pytest

from peria_bench.closed_loop_errors import KINDS, classify, main, summarise


def _ann(positions: dict[str, tuple[float, float]], next_text: str, pick=(0.0, 0.0)) -> dict:
    colours = {"red_T": "red", "red_U": "red", "blue_A": "blue"}
    return {"objects": [{"id": k, "color": colours[k], "position": [x, y, 0.0]} for k, (x, y) in positions.items()],
            "next_subinstruction": next_text, "next_action": [pick[0], pick[1], 0.0, 0.1, 0.1, 0.0]}


START = {"red_T": (0.0, 0.0), "red_U": (0.2, 0.0), "blue_A": (-0.2, 0.0)}


@pytest.mark.parametrize("moved, next_text, kind", [
    ({"red_T": (0.1, 0.1)}, "move the blue letter A to the top", "named, placed"),
    ({"red_T": (0.05, 0.0)}, "move the red letter T to the top", "named, misplaced"),
    ({"red_U": (0.1, 0.1)}, "move the red letter T to the top", "wrong, same colour"),
    ({"blue_A": (0.1, 0.1)}, "move the red letter T to the top", "wrong, other colour"),
    ({"red_T": (0.005, 0.0)}, "move the red letter T to the top", "nothing"),
])
def test_classify_names_what_moved(moved, next_text, kind):
    before = _ann(START, "move the red letter T to the top")
    after = _ann({**START, **moved}, next_text)
    got = classify(before, after)
    assert got["kind"] == kind and got["named"] == "red_T"
    assert got["moved"] == (None if kind == "nothing" else next(iter(moved)))


def test_a_step_that_ends_a_lost_episode_is_not_done():
    before = _ann(START, "move the red letter T to the top")
    after = _ann({**START, "red_T": (0.1, 0.1)}, None)
    assert classify(before, after)["kind"] == "named, placed"
    assert classify(before, after, failed_end=True)["kind"] == "named, misplaced"


def test_summarise_counts_kinds_and_stuck_episodes():
    step = {"subinstruction": "move the red letter T to the top"}
    eps = [{"success": False, "steps": [{**step, "kind": "wrong, same colour"}] * 3},
           {"success": True, "steps": [{**step, "kind": "named, placed"}]}]
    s = summarise(eps)
    assert s["episodes"] == 2 and s["success"] == 1 and s["stuck"] == 1
    assert s["steps"] == {**{k: 0 for k in KINDS}, "wrong, same colour": 3, "named, placed": 1}
    assert s["steps_in_failed"]["named, placed"] == 0


def test_replay_of_a_committed_run_reproduces_its_episode(tmp_path):
    """One logged episode of the committed Letters language actor, replayed through the harness: the
    same outcome, and one classified step per primitive."""
    run = "leaderboards/cliport/letters/runs/language_roles"
    rows = [json.loads(x) for x in open(f"{run}/episodes.jsonl")]
    first = next(e for e in rows if e["steps"] <= 3)
    small = tmp_path / "run"
    small.mkdir()
    (small / "results.json").write_text(open(f"{run}/results.json").read())
    (small / "episodes.jsonl").write_text(json.dumps(first) + "\n")
    out = tmp_path / "errors.json"
    assert main(["cliport/letters/language_roles", "--run", str(small), "--episodes", "1", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    ep = data["episodes"][0]
    assert ep["success"] == first["success"]
    assert len(ep["steps"]) == first["steps"]
    assert [s["subinstruction"] for s in ep["steps"]] == first["subinstructions"]
    assert data["summary"]["replay_agrees_with_run"] == "1 of 1"
