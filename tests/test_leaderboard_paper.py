"""The paper's numbers beside ours: which runs stand for which paper row, and the quoted values."""

from __future__ import annotations

from pathlib import Path

import pytest

from peria_bench.leaderboard import paper


def _res(agent, planner=None, level="L1", checkpoint=None):
    return {"config": {"agent": agent, "planner": planner, "level": level, "checkpoint": checkpoint}}


@pytest.mark.parametrize("res, name", [
    (_res("cliport", checkpoint="checkpoints/cliport/e2e"), "cliport"),
    (_res("cliport"), "cliport"),  # the default checkpoint is the e2e one
    (_res("cliport", "oracle-language", checkpoint="checkpoints/cliport/language"), None),  # an actor's ceiling, not a row
    (_res("susie", "oracle-language"), "susie"),  # SuSIE as the paper grants it
    (_res("susie"), None),
    (_res("peria", checkpoint="checkpoints/peria/blocks_bowls_no-consistency"), "peria w/o alignment"),
    (_res("peria", level="L2"), None),
    (_res("oracle"), None),
])
def test_runs_map_to_paper_rows(res, name):
    assert paper.paper_name(res) == name


def test_quoted_values_are_the_papers():
    assert paper.TABLE1["peria"]["vima"][2] == (89.3, 4.9)
    assert paper.TABLE1["cliport"]["blocks_bowls"][0] == (18.4, 3.2)
    assert paper.TABLE2["embodiedgpt"] == (65.9, 0.68)
    assert paper.TABLE3["peria w/o alignment"] == (12.3, 14.2, 15.9)
    m, _ = paper._domain_mean("peria", "blocks_bowls")
    assert m == pytest.approx((63.9 + 65.0 + 72.3) / 3)


def test_mcnemar_and_paired_bootstrap_known_answers():
    from peria_bench.leaderboard import paired

    assert paired.mcnemar_exact(0, 0) == 1.0
    assert paired.mcnemar_exact(10, 0) == pytest.approx(2 / 2 ** 10)
    assert paired.mcnemar_exact(5, 5) == 1.0
    s = paired.compare([True] * 10 + [False] * 10, [False] * 10 + [False] * 10)
    assert s["diff"] == pytest.approx(0.5) and s["wins"] == 10 and s["losses"] == 0 and s["lo"] <= 0.5 <= s["hi"]
    same = paired.compare([True, False] * 10, [True, False] * 10)
    assert same["diff"] == 0 and same["p"] == 1.0
    assert "is not distinguishable from" in paired.sentence("peria", "x", "Blocks&Bowls", same)
    assert "beats" in paired.sentence("peria", "x", "Blocks&Bowls", s)


def test_figures_are_written_and_reproducible(tmp_path):
    from pathlib import Path

    from peria_bench import leaderboard

    repo = Path(__file__).resolve().parents[1]
    runs = [str(repo / f"leaderboards/cliport/runs/{v}/results.json") for v in ("e2e", "goal")]
    first = leaderboard.write(runs, tmp_path / "a")
    second = leaderboard.write(runs, tmp_path / "b")
    pngs = [p for p in first if p.suffix == ".png" and p.parent == tmp_path / "a"]  # site/ holds copies
    assert sorted(p.name for p in pngs) == sorted(leaderboard.figures.FILES)
    for p in pngs:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000
        assert data == (tmp_path / "b" / p.name).read_bytes()
    assert {p.name for p in second} == {p.name for p in first}


def test_pairs_never_cross_levels(tmp_path):
    import json

    from peria_bench.leaderboard import paired

    for name, level in (("a", "L1"), ("b", "L2")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "episodes.jsonl").write_text(json.dumps(
            {"env_id": "PERIA/X-v0", "run_seed": 0, "index": 0, "level": level, "domain": "blocks_bowls", "success": True}) + "\n")
    a, b = paired.episodes_of(str(tmp_path / "a" / "results.json")), paired.episodes_of(str(tmp_path / "b" / "results.json"))
    assert a and b and not set(a) & set(b)  # the same seed and index at another level is another layout


def test_labels_name_extra_agent_arguments():
    from peria_bench.leaderboard.common import label

    plain = {"config": {"agent": "par", "level": "L1", "agent_kwargs": {}}}
    other = {"config": {"agent": "par", "level": "L1", "agent_kwargs": {"actor": "cliport/language_xattn"}}}
    assert label(plain) == "par (L1)"
    assert label(other) == "par [actor=cliport/language_xattn] (L1)"


def test_labels_name_the_ablation_a_checkpoint_declares():
    from peria_bench.leaderboard.common import ablation, label

    run = {"config": {"agent": "peria", "level": "L1", "checkpoint": "checkpoints/peria/blocks_bowls_no_vision"},
           "provenance": {"checkpoint_sha256": "abcdef0123"}}
    assert ablation(run) == "w/o vision planning" and label(run) == "peria w/o vision planning @abcdef01 (L1)"
    full = {"config": {"agent": "peria", "level": "L1", "checkpoint": "checkpoints/no_vision_runs/peria"}}
    assert ablation(full) is None and label(full) == "peria (L1)"  # only the checkpoint folder's own name counts
    fewer = {"config": {"agent": "peria", "level": "L1", "checkpoint": "checkpoints/peria/blocks_bowls_k2"}}
    assert ablation(fewer) == "K = 2 [IMG]"


def test_runs_that_share_a_label_are_told_apart_by_their_commit():
    from peria_bench.leaderboard.common import disambiguate

    runs = [{"provenance": {"git_revision": "1a2b3c4d5e"}}, {"provenance": {"git_revision": "9f8e7d6c5b"}}, {}]
    assert disambiguate(["susie (L1)", "susie (L1)", "par (L1)"], runs) == [
        "susie (L1) [git 1a2b3c4]", "susie (L1) [git 9f8e7d6]", "par (L1)"]
    same = [{"provenance": {"git_revision": "1a2b3c4"}}] * 2  # one commit: only the position tells them apart
    assert disambiguate(["x (L1)", "x (L1)"], same) == ["x (L1) [1]", "x (L1) [2]"]


def test_two_committed_runs_pair_up_episode_by_episode(tmp_path):
    """scripts/paired_runs.py's statistics on two committed SuSIE runs (the figures docs/susie.md quotes),
    and a clear refusal for runs that share no episode."""
    from peria_bench.leaderboard.paired import pair

    root = Path(__file__).resolve().parents[1] / "leaderboards" / "susie" / "runs"
    s = pair(str(root / "bb_L1_cw" / "results.json"), str(root / "bb_L1_editor_cw" / "results.json"))
    assert (s["n"], s["successes_a"], s["successes_b"], s["wins"], s["losses"]) == (60, 14, 10, 8, 4)
    assert s["p"] == pytest.approx(0.388, abs=1e-3)
    (tmp_path / "episodes.jsonl").write_text('{"env_id": "X", "index": 0, "success": true}\n')
    with pytest.raises(ValueError, match="share no episode"):
        pair(str(tmp_path / "results.json"), str(root / "bb_L1_cw" / "results.json"))


def test_paired_picks_the_first_peria_run_of_each_domain(tmp_path):
    import json
    from types import SimpleNamespace

    from peria_bench.leaderboard import paired

    runs = {"ab": ("peria", "letters"), "bb": ("peria", "blocks_bowls"), "le": ("peria", "letters"),
            "le2": ("peria", "letters"), "x": ("susie", "letters")}
    for name, (_, domain) in runs.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "episodes.jsonl").write_text(json.dumps(
            {"env_id": "PERIA/X-v0", "run_seed": 0, "index": 0, "level": "L1", "domain": domain, "success": True}) + "\n")
    checkpoints = {"ab": "checkpoints/peria/letters_no_consistency"}  # an ablation is never the reference
    board = SimpleNamespace(results=[{"config": {"agent": a, "checkpoint": checkpoints.get(n)}} for n, (a, _) in runs.items()],
                            paths=[str(tmp_path / n / "results.json") for n in runs], apart=lambda i: False)
    picks = paired._peria_runs(board)
    assert {d: i for d, (i, _) in picks.items()} == {"blocks_bowls": 1, "letters": 2}  # not ab or le2, never susie


def test_fig5c_groups_a_methods_levels_together():
    """A method's L1 and L2 / L3 runs (rows the board tells apart by commit) share one bar group;
    two runs of the same identity at one level keep separate groups."""
    from peria_bench.leaderboard import figures
    from peria_bench.leaderboard.common import Board

    runs = Path(__file__).resolve().parents[1] / "leaderboards" / "lisa" / "runs"
    b = Board([runs / r / "results.json" for r in ("bb_L1_s5e2", "bb_L1_s5e1", "vima_L1", "vima_L2", "vima_L3")])
    groups = figures.level_groups(b)
    vima = {k: {lv for d, lv in v if d == "vima"} for k, v in groups.items() if any(d == "vima" for d, _ in v)}
    assert list(vima.values()) == [{"L1", "L2", "L3"}]
    bb = [k for k, v in groups.items() if ("blocks_bowls", "L1") in v]
    assert len(bb) == 2 and len(set(bb)) == 2
    # the figure shows only groups with a held-out level in that domain
    assert figures.held_out_groups(groups, "vima") == list(vima) and figures.held_out_groups(groups, "blocks_bowls") == []


def test_fig5b_draws_perias_plans_through_each_actor():
    """Fig. 5b's lines are PERIA's own L1 plans through the language / goal / both actors (no ablation,
    no other level); a board without PERIA draws its L1 runs."""
    from peria_bench.leaderboard import figures
    from peria_bench.leaderboard.common import Board

    root = Path(__file__).resolve().parents[1] / "leaderboards"
    names = ("peria/runs/bb_L1_cw", "peria/runs/bb_L1_cw_goal_actor", "peria/runs/bb_L1_cw_language_actor",
             "peria/runs/bb_L1_no_consistency", "peria/runs/bb_L2_cw", "par/runs/bb_L1_roles")
    b = Board([root / n / "results.json" for n in names])
    assert [b.given_paths.index(b.paths[i]) for i in figures.horizon_runs(b)] == [0, 1, 2]
    other = Board([root / n / "results.json" for n in ("par/runs/bb_L1_roles", "par/runs/bb_L2_roles")])
    assert figures.horizon_runs(other) == [0]


def test_fig5c_joins_the_newest_l1_run_to_a_methods_levels():
    """Of two SuSIE L1 runs (an early 12-episode one and the committed 60-episode one), the larger joins
    the L2 / L3 runs' group, in either order; the other stands apart."""
    from peria_bench.leaderboard import figures
    from peria_bench.leaderboard.common import Board

    runs = Path(__file__).resolve().parents[1] / "leaderboards" / "susie" / "runs"
    for order in (("bb_L1", "bb_L1_cw"), ("bb_L1_cw", "bb_L1")):
        b = Board([runs / r / "results.json" for r in (*order, "bb_L2_cw", "bb_L3_cw")])
        groups = figures.level_groups(b)
        committed = b.results[b.paths.index(str(runs / "bb_L1_cw" / "results.json"))]
        joined = figures.held_out_groups(groups, "blocks_bowls")
        assert len(joined) == 1 and len(groups) == 2
        assert groups[joined[0]][("blocks_bowls", "L1")] == pytest.approx(100 * b.group_success(committed, b.tasks_of("blocks_bowls"))[0])
        assert set(groups[joined[0]]) == {("blocks_bowls", lv) for lv in ("L1", "L2", "L3")}
