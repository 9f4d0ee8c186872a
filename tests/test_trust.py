"""Results people can trust (issue 15): runs that saw ground truth are marked and ranked apart on every
table, every row names its level, malformed results files fail fast, and a results folder whose
settings cannot be established is refused instead of emptied."""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import pytest

from peria_bench import cli, leaderboard
from peria_bench.harness.results_log import open_folder

REPO = Path(__file__).resolve().parent.parent
RANDOM = REPO / "results/leaderboard/random_blocks_bowls_L1/results.json"
ORACLE = REPO / "results/leaderboard/oracle_blocks_bowls_L1/results.json"
TABLES = ("table1_success.md", "tasks.md", "horizon.md")


def _write(path: Path, res) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res))
    return path


def _variant(tmp_path: Path, name: str, agent: str, **spec) -> Path:
    res = copy.deepcopy(json.loads(RANDOM.read_text()))
    res["config"]["agent"] = agent
    res["provenance"]["agent_spec"].update(spec)
    return _write(tmp_path / name / "results.json", res)


# ----------------------------------------------------------------------------- privilege is visible
def test_runs_that_saw_ground_truth_are_marked_and_ranked_apart_on_every_table(tmp_path):
    cheat = _variant(tmp_path, "cheat", "annotation-replayer", privileged=True)
    masks = _variant(tmp_path, "masks", "mask-user", segmentation=True)
    files = leaderboard.render([cheat, masks, RANDOM], "board/")
    for name in TABLES:
        text = files[name]
        assert "annotation-replayer (L1) ‡privileged" in text and "mask-user (L1) ‡segmentation" in text, name
        assert "random (L1)" in text and "random (L1) ‡" not in text, name
        # the honest run comes first, whatever order the files were given in
        assert text.index("random (L1)") < text.index("annotation-replayer (L1)") < text.index("mask-user (L1)"), name
        assert "‡privileged: the agent declared `AgentSpec(privileged=True)`" in text, name
        assert "‡segmentation: the agent's observations included the simulator's ground-truth segmentation" in text
    assert files["table1_success.md"].count("*ranked apart: saw ground truth (‡)*") == 2  # success table and runs
    # the command keeps the order it was given in
    assert f"leaderboard {cheat.as_posix()} {masks.as_posix()} {RANDOM.as_posix()}" in files["table1_success.md"]
    clean = leaderboard.render([RANDOM], "board/")["table1_success.md"]
    assert "‡" not in clean and "ranked apart" not in clean


def test_the_oracle_scoring_its_own_plans_is_a_reference_not_a_result():
    text = leaderboard.render([ORACLE, RANDOM], "board/")["table2_language.md"]
    results, _, reference = text.partition("## Self-scored (reference): not results")
    assert "No results with language plans." in results and "| oracle" not in results
    # its own plan is the ground truth: every score is perfect, which is why the row is not a result
    assert "| oracle (L1) ‡privileged · Blocks&Bowls · self-scored (reference) | 100.0 | 100.0 | 1.000 | 1.000 |" in reference


def test_every_row_names_its_level(tmp_path):
    l2 = copy.deepcopy(json.loads(RANDOM.read_text()))
    l2["config"]["level"] = "L2"
    files = leaderboard.render([RANDOM, _write(tmp_path / "l2.json", l2)], "board/")
    for name in TABLES:
        assert "random (L1)" in files[name] and "random (L2)" in files[name], name
    rows = [line for line in files["table1_success.md"].splitlines() if line.startswith("| random")]
    assert rows and all(re.match(r"\| random \((L1|L2)\) \|", r) for r in rows)


# ----------------------------------------------------------------------------- malformed results fail fast
@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("[1, 2]", "the top level is a JSON list, expected an object"),
        ("{}", "schema is None, expected 'peria-bench-results/1'"),
        ('{"schema": "peria-bench-results/1"}', "missing key(s) config, provenance, aggregate"),
        ("not json", "not JSON"),
        (None, "lacks success_ci95"),  # a per-task entry with a key missing
        ("", "not JSON"),
    ],
)
def test_a_malformed_results_file_is_one_line_error_and_nothing_written(tmp_path, content, message):
    bad = tmp_path / "bad.json"
    if content is None:
        res = json.loads(RANDOM.read_text())
        del res["PERIA/StackAllBlocks-v0"]["success_ci95"]
        content = json.dumps(res)
    bad.write_text(content)
    out = tmp_path / "board"
    with pytest.raises(SystemExit) as exc:
        cli.main(["leaderboard", str(RANDOM), str(bad), "--out", str(out)])
    text = str(exc.value)
    assert text.startswith(f"error: {bad.as_posix()}: ") and message in text and "\n" not in text, text
    assert not out.exists()


def test_a_missing_results_file_is_one_line_error(tmp_path):
    with pytest.raises(SystemExit, match="error: .*nope.json: cannot read it") as exc:
        cli.main(["leaderboard", str(tmp_path / "nope.json"), "--out", str(tmp_path / "board")])
    assert "\n" not in str(exc.value) and not (tmp_path / "board").exists()


# ----------------------------------------------------------------------------- nothing lost
LOGGED = {"agent_target": "a:B", "agent_kwargs": {}, "checkpoint_sha256": None, "level": "L1", "planner": None,
          "env_kwargs": {"level": "L1"}, "env_code_sha256": "e" * 64}
LINE = json.dumps({"env_id": "PERIA/X-v0", "index": 0, "seed": 1, "success": True, "progress": 1.0, "steps": 2,
                   "horizon": 2, "instruction": "x", "run_seed": 0}) + "\n"


def _folder(tmp_path: Path, run_json: str | None) -> Path:
    out = tmp_path / "run"
    out.mkdir()
    (out / "episodes.jsonl").write_text(LINE)
    if run_json is not None:
        (out / "run.json").write_text(run_json)
    return out


@pytest.mark.parametrize(("run_json", "message"), [
    (None, "holds 1 logged episode\\(s\\) in episodes.jsonl but no run.json"),
    ("{not json", "run.json cannot be read \\(JSONDecodeError\\)"),
    (json.dumps({**LOGGED, "level": "L2"}), "holds episodes of a different run \\(differs in level"),
])
def test_a_folder_whose_settings_cannot_be_established_is_refused_never_emptied(tmp_path, run_json, message):
    out = _folder(tmp_path, run_json)
    with pytest.raises(ValueError, match=message) as exc:
        open_folder(out, LOGGED, {("PERIA/X-v0", 0, 0)}, resume=True, retry_errors=False)
    assert "--out" in str(exc.value) and "--fresh" in str(exc.value)
    assert (out / "episodes.jsonl").read_text() == LINE  # untouched
    assert ((out / "run.json").read_text() if run_json is not None else None) == run_json


def test_fresh_moves_the_old_log_aside(tmp_path):
    out = _folder(tmp_path, None)
    done = open_folder(out, LOGGED, {("PERIA/X-v0", 0, 0)}, resume=False, retry_errors=False)
    assert done == {} and not (out / "episodes.jsonl").exists()
    backups = sorted(out.glob("episodes.jsonl.bak-*"))
    assert len(backups) == 1 and backups[0].read_text() == LINE
    assert json.loads((out / "run.json").read_text()) == LOGGED
    (out / "episodes.jsonl").write_text(LINE)  # a second --fresh keeps both old logs
    open_folder(out, LOGGED, set(), resume=False, retry_errors=False)
    assert len(list(out.glob("episodes.jsonl.bak-*"))) == 2


def test_run_refuses_a_log_without_run_json_with_a_one_line_message(tmp_path):
    out = _folder(tmp_path, None)
    with pytest.raises(SystemExit) as exc:
        cli.main(["run", "--agent", "random", "--tasks", "PutBlockInMatchingBowl", "--episodes", "1", "--workers", "0",
                  "--quiet", "--out", str(out)])
    text = str(exc.value)
    assert text.startswith("error: ") and "restore run.json to resume" in text and "\n" not in text
    assert (out / "episodes.jsonl").read_text() == LINE and not (out / "run.json").exists()
