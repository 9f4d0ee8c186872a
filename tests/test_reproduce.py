"""``peria-bench reproduce``: the stage graph, selection, skip and refusal rules, the ledger, the docs
quoting the pipeline; the slow tier runs ``--quick`` end to end (data -> boards) and a rerun that
skips every stage."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from peria_bench import cli
from peria_bench.reproduce import Options, build, cost, runner
from peria_bench.reproduce.runner import Refused, select
from peria_bench.reproduce.stages import GROUPS, BoardCheck, CollectCheck, RunCheck, Stage, Status, TrainCheck

REPO = Path(__file__).resolve().parents[1]


def _dry_run(capsys, *argv: str) -> list[str]:
    assert cli.main(["reproduce", "--dry-run", *argv]) == 0
    return capsys.readouterr().out.splitlines()


def _stage(stages: list[Stage], short: str) -> Stage:
    return next(s for s in stages if s.short == short)


# ---------------------------------------------------------------------- the stage graph
def test_dry_run_prints_every_stage_in_order_and_runs_nothing(tmp_path, capsys):
    root = (tmp_path / "r").resolve()
    lines = _dry_run(capsys, "--out", str(root))
    stages = build(Options(root=root))
    commands = [line for line in lines if not line.startswith("#")]
    assert commands == [s.command() for s in stages]
    assert [g for g in dict.fromkeys(s.group for s in stages)] == list(GROUPS)  # data -> shared -> methods -> evals -> boards
    names = [s.short for s in stages]
    assert names[:5] == ["data", "tokenizer", "vision", "lm", "editor"] and names[-1] == "board"
    for method in ("cliport-e2e", "cliport-language_shared", "lisa", "par-reporter", "par-planner", "embodiedgpt",
                   "susie", "cotdiffusion", "peria"):
        assert names.index(method) < names.index("eval-cliport-e2e")
    assert not root.exists()  # nothing written, not even the ledger
    data = str(root / "data" / "blocks_bowls")
    assert commands[0] == (f"peria-bench collect --tasks blocks_bowls --episodes 100 --level train --obs-mode rgbd "
                           f"--seed 0 --workers 2 --out {data}")
    vision = _stage(stages, "vision").command()
    assert f"--agent vision-encoder --data {data}" in vision and "--steps 400 --batch 64" in vision
    lisa = _stage(stages, "eval-lisa-L3").command()
    assert lisa.endswith(f"--checkpoint {root}/checkpoints/lisa/blocks_bowls --tasks blocks_bowls --level L3 --episodes 1 "
                         f"--seeds 0,1,2,3,4 --workers 1 --out {root}/runs/blocks_bowls/lisa-L3 --quiet")
    assert f"--agent-arg actor={root}/checkpoints/cliport/both" in _stage(stages, "eval-peria").command()
    for planner in ("par", "embodiedgpt"):  # the language planners act through the actor that reads its own phrase
        assert f"--agent-arg actor={root}/checkpoints/cliport/language_objects" in _stage(stages, f"eval-{planner}").command()
    assert "--role-split 'and place'" in _stage(stages, "cliport-language_roles").command()
    objects = _stage(stages, "cliport-language_objects").command()
    assert "--role-split 'and place'" in objects and "--object-fields color,size" in objects
    for planner in ("susie", "cotdiffusion", "peria"):  # the committed runs' 5 seeds
        assert "--episodes 1 --seeds 0,1,2,3,4 " in _stage(stages, f"eval-{planner}").command()
        for level in ("L2", "L3"):  # and at the held-out levels, as the committed bb_L2_* / bb_L3_* runs
            assert f"--level {level} --episodes 1 --seeds 0,1,2,3,4 " in _stage(stages, f"eval-{planner}-{level}").command()
    board = _stage(stages, "board")
    evals = [s for s in stages if s.group == "eval"]
    assert board.argv[2:-2] == tuple(str(s.out / "results.json") for s in evals) and len(evals) == 28
    every_need = {n for s in stages for n in s.needs}
    assert every_need <= {s.name for s in stages}


def test_quick_and_other_domains_have_the_same_graph_with_small_budgets(tmp_path):
    full = build(Options(root=tmp_path))
    quick = build(Options(root=tmp_path, quick=True))
    assert [s.name for s in quick] == [s.name for s in full]
    assert "--episodes 4" in quick[0].command() and "PutBlockInMatchingBowl,MoveBlockinAreatoArea" in quick[0].command()
    assert "--steps 3" in _stage(quick, "peria").command() and "--size tiny" in _stage(quick, "editor").command()
    assert "--episodes 1 --seeds 0 " in _stage(quick, "eval-cliport-e2e").command()
    three = build(Options(root=tmp_path, domains=("blocks_bowls", "letters", "vima")))
    assert {s.domain for s in three} == {"blocks_bowls", "letters", "vima"}
    assert [s.group for s in three] == sorted((s.group for s in three), key=GROUPS.index)
    assert "--steps 1000" in next(s for s in three if s.name == "letters/cliport-goal").command()
    letters_roles = next(s for s in three if s.name == "letters/cliport-language_roles").command()
    assert "--role-split 'to the'" in letters_roles and "--steps 4000" in letters_roles
    assert f"--agent-arg actor={tmp_path}/checkpoints/cliport/letters/language_roles" in \
        next(s for s in three if s.name == "letters/eval-embodiedgpt").command()
    assert [s.short for s in three if s.domain == "vima" and s.short.startswith("eval-oracle")] == \
        ["eval-oracle-L1", "eval-oracle-L2", "eval-oracle-L3"]
    # every Letters planner is evaluated at L2 and L3 too, one episode per seed
    for method in ("par", "embodiedgpt", "susie", "cotdiffusion", "peria", "lisa"):
        for level in ("L2", "L3"):
            cmd = next(s for s in three if s.name == f"letters/eval-{method}-{level}").command()
            assert f"--level {level} --episodes 1 --seeds 0,1,2,3,4" in cmd


def test_only_and_from_select_stages(tmp_path):
    stages = build(Options(root=tmp_path))
    assert [s.name for s in select(stages, only="lisa")] == ["blocks_bowls/lisa"]
    assert [s.short for s in select(stages, only="eval-lisa-*,board")] == ["eval-lisa-L1", "eval-lisa-L2", "eval-lisa-L3",
                                                                           "board"]
    assert all(s.group == "shared" for s in select(stages, only="shared")) and len(select(stages, only="shared")) == 4
    assert [s.short for s in select(stages, start="eval-oracle")] == ["eval-oracle", "eval-random", "eval-goal-diff", "board"]
    assert select(stages) == stages
    for kwargs in ({"only": "nope"}, {"start": "nope"}, {"only": "lisa", "start": "data"}):
        with pytest.raises(Refused):
            select(stages, **kwargs)


@pytest.mark.parametrize(("argv", "message"), [
    (["--domains", "mars"], "--domains: unknown mars"),
    (["--workers", "0"], "--workers must be >= 1"),
    (["--threads", "0"], "--threads must be >= 1"),
    (["--device", "tpu"], "unknown --device 'tpu'"),
    (["--only", "nope"], "no stage matches 'nope'"),
    (["--only", "lisa", "--from", "data"], "--only and --from exclude each other"),
])
def test_bad_options_exit_with_one_line(tmp_path, argv, message):
    out = tmp_path / "out"
    with pytest.raises(SystemExit, match=re.escape(message)) as exc:
        cli.main(["reproduce", "--out", str(out), *argv])
    text = str(exc.value)
    assert text.startswith("error: ") and "\n" not in text
    assert not out.exists()


def test_bad_option_exits_non_zero_from_the_command_line(tmp_path):
    exe = Path(sys.executable).parent / "peria-bench"
    r = subprocess.run([str(exe), "reproduce", "--domains", "mars", "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode != 0 and r.stderr.strip().count("\n") == 0 and r.stderr.startswith("error: --domains")


# ---------------------------------------------------------------------- done / partial / mismatch
def test_train_check_reads_the_checkpoint_config(tmp_path):
    out = tmp_path / "ck"
    check = TrainCheck({"extras.training.steps": 400, "extras.training.batch": 64, "extras.training.seed": 0},
                       state_expect={"seed": 0, "batch_size": 64})
    assert check.status(out).state == "todo"
    out.mkdir()
    (out / "config.json").write_text(json.dumps({"extras": {"training": {"steps": 200, "batch": 64, "seed": 0}}}))
    assert check.status(out).state == "partial"  # an interrupted run: the trainer resumes it
    (out / "config.json").write_text(json.dumps({"extras": {"training": {"steps": 400, "batch": 64, "seed": 0}}}))
    assert check.status(out) == Status("done", "training 400 steps")
    (out / "config.json").write_text(json.dumps({"extras": {"training": {"steps": 400, "batch": 32, "seed": 0}}}))
    assert check.status(out).state == "mismatch"
    (out / "train_state").mkdir()
    (out / "train_state" / "state.json").write_text(json.dumps({"settings": {"seed": 1, "batch_size": 64}}))
    assert "seed" in check.status(out).why


def test_run_and_board_checks(tmp_path):
    out = tmp_path / "run"
    expect = {"agent": "random", "agent_kwargs": {}, "checkpoint": None, "env_ids": ["PERIA/StackAllBlocks-v0"],
              "episodes": 1, "seeds": [0], "level": "L1", "planner": None}
    check = RunCheck(expect)
    assert check.status(out).state == "todo"
    out.mkdir()
    (out / "run.json").write_text(json.dumps(expect))
    assert check.status(out).state == "partial"  # started, no results.json yet
    (out / "run.json").write_text(json.dumps({**expect, "env_code_sha256": "0" * 64}))
    assert "env code changed" in check.status(out).why  # the harness would refuse to resume it
    (out / "run.json").write_text(json.dumps(expect))
    (out / "results.json").write_text(json.dumps({"config": {**expect, "workers": 1}}))
    assert check.status(out).state == "done"
    (out / "run.json").write_text(json.dumps({**expect, "level": "L2"}))
    assert check.status(out).state == "mismatch"

    board = tmp_path / "board"
    cmd = f"peria-bench leaderboard {out}/results.json --out {board}/"
    bcheck = BoardCheck(cmd, (str(out / "results.json"),))
    assert bcheck.status(board).state == "todo"
    board.mkdir()
    (board / "README.md").write_text(f"# Leaderboards\n\nGenerated by `{cmd}`; do not edit by hand.\n\nx\n")
    assert bcheck.status(board).state == "done"
    os.utime(out / "results.json", (2e9, 2e9))
    assert bcheck.status(board).state == "partial"  # an input is newer: regenerate
    (board / "README.md").write_text("# Leaderboards\n\nGenerated by `peria-bench leaderboard other --out x/`; do not edit by hand.\n")
    assert bcheck.status(board).state == "mismatch"


def test_collect_check_refuses_another_collection_and_sees_missing_shards(tmp_path):
    from peria_data.collect import CollectConfig

    sample = REPO / "tests" / "data" / "sample"
    check = CollectCheck(("PERIA/PutBlockInMatchingBowl-v0",), 3, 3, "train", "rgb")
    assert check.status(sample).state == "mismatch"  # seed, shard size and env kwargs differ
    out = tmp_path / "data"
    assert check.status(out).state == "todo"
    out.mkdir()
    cfg = CollectConfig(out=str(out), env_ids=check.env_ids, episodes=3, seed=3, obs_mode="rgb")
    (out / "collection.json").write_text(json.dumps({"format": "peria-demos", "format_version": 2, **cfg.content_config()}))
    assert check.status(out) == Status("partial", "1 of 1 shards to collect")


def test_a_settings_mismatch_is_refused_and_nothing_is_deleted(tmp_path, monkeypatch):
    root = tmp_path / "r"
    vision = root / "checkpoints" / "components" / "blocks_bowls" / "vision"
    vision.mkdir(parents=True)
    other = json.dumps({"extras": {"training": {"steps": 3, "batch": 99, "seed": 0}}})
    (vision / "config.json").write_text(other)
    (vision / "model.safetensors").write_bytes(b"weights")
    monkeypatch.setattr(runner, "run_one", lambda *a: pytest.fail("a refused pipeline ran a stage"))
    with pytest.raises(SystemExit, match="refused .*blocks_bowls/vision.*extras.training.batch") as exc:
        cli.main(["reproduce", "--quick", "--out", str(root), "--only", "vision,lm"])
    assert "\n" not in str(exc.value)
    assert (vision / "config.json").read_text() == other and (vision / "model.safetensors").read_bytes() == b"weights"
    with pytest.raises(SystemExit, match="blocks_bowls/lm needs blocks_bowls/data, which is not done"):
        cli.main(["reproduce", "--quick", "--out", str(root), "--only", "lm"])


def test_one_spelling_per_output_root(tmp_path, monkeypatch):
    from peria_bench.reproduce import canonical

    monkeypatch.chdir(tmp_path)
    assert canonical(Path("./runs/x/")) == canonical(tmp_path / "runs" / "x") == Path("runs/x")
    assert canonical(Path("/elsewhere/x")) == Path("/elsewhere/x")


def test_a_quick_root_refuses_a_full_run(tmp_path):
    root = tmp_path / "r"
    runner.save_ledger(root, {"schema": runner.SCHEMA, "quick": True, "stages": {}})
    with pytest.raises(SystemExit, match="holds a --quick run"):
        cli.main(["reproduce", "--out", str(root), "--only", "data"])


# ---------------------------------------------------------------------- the runner, on stand-in stages
@dataclass(frozen=True)
class FileCheck:
    """Done when the file exists (what a stage's own settings file says, in miniature)."""

    name: str

    def status(self, out: Path) -> Status:
        return Status("done", "there") if (out / self.name).exists() else Status("todo", "missing")


def _py(code: str, *args: str) -> tuple[str, ...]:
    return ("python", "-c", code, *args)


def test_runner_skips_done_stages_records_cpu_and_stops_at_a_failure(tmp_path, capsys):
    root = tmp_path / "r"
    write = "import pathlib, sys; sum(i * i for i in range(2_000_000)); pathlib.Path(sys.argv[1]).write_text('x')"
    a = Stage("d/a", "data", _py(write, str(root / "a" / "out")), root / "a", FileCheck("out"))
    b = Stage("d/b", "train", _py("raise SystemExit(3)"), root / "b", FileCheck("out"), needs=("d/a",))
    c = Stage("d/c", "eval", _py(write, str(root / "c" / "out")), root / "c", FileCheck("out"), needs=("d/b",))
    (root / "a").mkdir(parents=True)
    opt = Options(root=root, quick=True)
    ledger = runner.load_ledger(root, True)
    assert runner.execute(opt, [a, b, c], [a, b, c], ledger) == 3  # b fails: c is not run
    assert not (root / "c" / "out").exists()
    saved = json.loads((root / runner.LEDGER).read_text())
    run_a = saved["stages"]["d/a"]["runs"][0]
    assert saved["stages"]["d/a"]["done"] and run_a["returncode"] == 0 and run_a["cpu_seconds"] > 0 and run_a["wall_seconds"] > 0
    assert saved["stages"]["d/b"]["runs"][0]["returncode"] == 3 and not saved["stages"]["d/b"]["done"]
    out = capsys.readouterr()
    assert "d/b exited with status 3" in out.err and "CPU-h" in out.out
    # rerun: a is skipped (its output is there), nothing new is recorded for it
    assert runner.execute(opt, [a], [a, b, c], runner.load_ledger(root, True)) == 0
    assert len(json.loads((root / runner.LEDGER).read_text())["stages"]["d/a"]["runs"]) == 1
    assert "d/a: done (there), skipped" in capsys.readouterr().out
    # c needs b, which is not done: refused before anything runs
    with pytest.raises(Refused, match="d/c needs d/b"):
        runner.execute(opt, [c], [a, b, c], runner.load_ledger(root, True))


def test_an_output_made_by_another_command_is_refused(tmp_path):
    root = tmp_path / "r"
    stage = Stage("d/a", "data", ("peria-bench", "collect", "--episodes", "4", "--workers", "2"), root / "a", FileCheck("out"))
    (root / "a").mkdir(parents=True)
    (root / "a" / "out").write_text("x")
    ledger = {"schema": runner.SCHEMA, "quick": True, "stages": {"d/a": {"done": True, "runs": [],
                                                                         "command": "peria-bench collect --episodes 5"}}}
    assert runner.status_of(stage, ledger).state == "mismatch"
    # speed options and option order do not make another output
    ledger["stages"]["d/a"]["command"] = "peria-bench collect --workers 1 --episodes 4"
    assert runner.status_of(stage, ledger).state == "done"


# ---------------------------------------------------------------------- docs and cost
def test_docs_quote_the_pipeline(capsys, monkeypatch):
    """docs/reproduce.md shows the commands the pipeline runs (regenerate with the dry run when they change)."""
    monkeypatch.chdir(REPO)
    doc = (REPO / "docs" / "reproduce.md").read_text()
    commands = [line for line in _dry_run(capsys, "--out", "runs/reproduce") if not line.startswith("#")]
    commands += [line for line in _dry_run(capsys, "--out", "runs/reproduce", "--domains", "letters,vima")
                 if not line.startswith("#")]
    missing = [c for c in commands if c not in doc]
    assert not missing, f"docs/reproduce.md lacks {len(missing)} pipeline command(s), e.g. {missing[0]}"


def test_full_run_cost_is_summed_from_committed_provenance():
    table = cost.rows(("blocks_bowls",))
    assert [r.stage for r in table] == [s.name for s in build(Options(root=cost.ROOT))]
    vision = next(r for r in table if r.stage == "blocks_bowls/vision")
    assert vision.cpu == pytest.approx(1653.6) and not vision.bound
    planner = next(r for r in table if r.stage == "blocks_bowls/par-planner")
    assert planner.cpu == pytest.approx(630.1)  # the committed planner's own record: 600 steps
    s = cost.summary(table)
    assert 5 < s["cpu_h"] < 16 and s["not_recorded"] == 1  # the board only
    doc = (REPO / "docs" / "reproduce.md").read_text()
    stated = f"{s['cpu_h']:.1f} CPU-hours"
    assert stated in doc and stated in (REPO / "README.md").read_text(), \
        f"docs/reproduce.md and README.md should state {stated}: regenerate with python -m peria_bench.reproduce.cost"


# ---------------------------------------------------------------------- the slow tier: the whole --quick pass
@pytest.mark.slow
def test_quick_pass_end_to_end_then_a_rerun_skips_every_stage(tmp_path):
    exe = str(Path(sys.executable).parent / "peria-bench")
    root = tmp_path / "quick"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run([exe, "reproduce", "--quick", "--out", str(root)], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    board = root / "boards" / "blocks_bowls"
    assert (board / "README.md").is_file() and (board / "table1_success.md").is_file()
    stages = build(Options(root=root, quick=True))
    assert all(s.done() for s in stages)
    ledger = json.loads((root / runner.LEDGER).read_text())
    assert set(ledger["stages"]) == {s.name for s in stages}
    assert all(rec["done"] and rec["runs"][-1]["cpu_seconds"] > 0 for rec in ledger["stages"].values())
    again = subprocess.run([exe, "reproduce", "--quick", "--out", str(root)], capture_output=True, text=True, env=env)
    assert again.returncode == 0, again.stderr[-3000:]
    assert again.stdout.count(", skipped") == len(stages)
    assert json.loads((root / runner.LEDGER).read_text()) == ledger
