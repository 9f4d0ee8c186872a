"""Plan metrics that discriminate (issue 21 item 3): slot accuracy and the floors of Table 2."""

from __future__ import annotations

import pytest

from peria_bench import metrics
from peria_bench.leaderboard import table2
from peria_bench.leaderboard.common import Board

RED = "pick up the red block and place it in the blue bowl"
BLUE = "pick up the blue block and place it in the blue bowl"


def test_slots_cover_every_domains_deciding_words():
    assert metrics.slots("pick up the small yellow block and place it in the top right corner") == [
        "small", "yellow", "block", "top right corner"]
    assert metrics.slots("move the cyan letter e to the bottom left area") == ["cyan", "letter e", "bottom left area"]
    assert metrics.slots("move the cyan letter E to the bottom left area")[1] == "letter E"  # case is a slot
    assert metrics.slots("put the red and yellow stripe triangle to a free spot in the top left area") == [
        "red and yellow stripe", "triangle", "top left area"]
    assert metrics.slots("put the orange block in the pink bowl")[::2] == ["orange", "pink"]  # L2 colours too


def test_slot_accuracy_scores_the_words_that_decide_the_action():
    assert metrics.slot_accuracy(RED, RED) == 1.0
    assert metrics.slot_accuracy(BLUE, RED) == pytest.approx(0.75)  # one of red/block/blue/bowl wrong
    assert metrics.slot_accuracy("pick up the blue block and place it in the red bowl", RED) == pytest.approx(0.5)
    assert metrics.slot_accuracy("", RED) == 0.0
    assert metrics.slot_accuracy(RED, "done") is None
    # token accuracy barely tells the swapped colours apart; slot accuracy does
    assert metrics.token_accuracy("pick up the blue block and place it in the red bowl", RED) > 0.8


def test_floors_are_the_best_constant_plan_and_the_echo():
    episodes = [("put blocks in bowls", [RED, BLUE]), ("put blocks in bowls", [RED])]
    f = metrics.plan_floors(episodes)
    assert f["constant"]["plan"] == RED  # the text that maximises the mean token accuracy
    assert f["constant"]["token_accuracy"] == pytest.approx((1 + metrics.token_accuracy(RED, BLUE) + 1) / 3)
    pairs = [("put blocks in bowls", RED), (RED, BLUE), ("put blocks in bowls", RED)]
    assert f["echo"]["token_accuracy"] == pytest.approx(sum(metrics.token_accuracy(p, g) for p, g in pairs) / 3)
    assert f["echo"]["slot_accuracy"] == pytest.approx((0 + 0.75 + 0) / 3)
    assert metrics.plan_floors([]) == {}


def _results(token: float, slot: float) -> dict:
    plans = {"steps": 3, "token_accuracy": token, "semantic_similarity": 0.5, "slot_accuracy": slot,
             "floors": metrics.plan_floors([("put blocks in bowls", [RED, BLUE, RED])])}
    env = {"success_rate": 0.0, "episodes": 1, "per_seed": {"0": {"success_rate": 0.0}}, "plans": plans,
           "domain": "blocks_bowls", "family": "matching"}
    return {"PERIA/PutBlockInMatchingBowl-v0": env, "config": {"agent": "par", "level": "L1"}}


def test_table2_shows_slots_and_floor_rows(monkeypatch):
    b = Board.__new__(Board)
    monkeypatch.setattr(table2, "plan_groups", lambda _b: [("par (L1) · Blocks&Bowls", [_results(0.8, 0.4)["PERIA/PutBlockInMatchingBowl-v0"]["plans"]], False)])
    rows = table2.rows(b)
    assert rows[0][0][1:3] == ["80.0", "40.0"]
    floors = table2.floor_rows(b)
    assert [r[0].split(" · ")[0] for r in floors] == ["floor: the best constant plan", "floor: echo the previous step"]
    assert floors[0][1] == f"{100 * metrics.plan_floors([('put blocks in bowls', [RED, BLUE, RED])])['constant']['token_accuracy']:.1f}"
