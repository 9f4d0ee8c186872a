"""Committed results match the code: a fixed sample of committed episodes is re-run and compared.

For each sample (one task per domain for the oracle, one task for a learned CLIPort actor), the
first two episodes of the committed run's configuration (agent, checkpoint, level, planner, run
seed) are run again in this process and compared with ``episodes.jsonl`` on success, steps,
horizon and sub-instructions. PhysX CPU results differ between processor models (measured), so
where this machine's processor is not the one recorded in the run's provenance a mismatch is
reported (the test is skipped with the differences) instead of failing. Slow tier: run it with
``bash scripts/test.sh --slow`` before committing results.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from peria_bench import harness, provenance
from peria_bench.agents import AgentRef

REPO = Path(__file__).resolve().parents[1]
FIELDS = ("success", "steps", "horizon", "subinstructions")
SAMPLES = [
    ("results/oracle_blocks_bowls_L1", "PERIA/PutBlockInMatchingBowl-v0"),
    ("results/oracle_letters_L2", "PERIA/SpellTransName-v0"),
    ("results/oracle_vima_L1", "PERIA/RearrangeObjtoGoal-v0"),
    ("results/oracle_vima_L1", "PERIA/SweepNoTouchCons-v0"),
    ("leaderboards/cliport/runs/goal", "PERIA/PutBlockInMatchingBowl-v0"),
]


def committed(run: str, env_id: str, seed: int) -> list[dict]:
    rows = [json.loads(line) for line in (REPO / run / "episodes.jsonl").read_text().splitlines() if line.strip()]
    rows = [r for r in rows if r["env_id"] == env_id and r["run_seed"] == seed and r["index"] < 2]
    return sorted(rows, key=lambda r: r["index"])


@pytest.mark.slow
@pytest.mark.parametrize(("run", "env_id"), SAMPLES, ids=[f"{r.split('/')[-1]}:{e.split('/')[1]}" for r, e in SAMPLES])
def test_committed_episodes_replay(run, env_id):
    res = json.loads((REPO / run / "results.json").read_text())
    cfg, prov = res["config"], res["provenance"]
    seed = cfg["seeds"][0]
    expected = committed(run, env_id, seed)
    assert len(expected) == 2, f"{run} has no episodes 0 and 1 of {env_id} under seed {seed}"
    checkpoint = cfg.get("checkpoint")
    agent = AgentRef(cfg["agent"], str(REPO / checkpoint) if checkpoint else None, dict(cfg.get("agent_kwargs") or {}))
    _, got = harness.evaluate(agent, [env_id], 2, [seed], env_kwargs={"level": cfg["level"]}, planner=cfg["planner"],
                              progress=False, workers=0)
    diffs = [f"episode {e['index']}: {f} {e[f]!r} committed vs {g.__dict__[f]!r} now"
             for e, g in zip(expected, got) for f in FIELDS if e[f] != getattr(g, f)]
    recorded, here = (prov.get("machine") or {}).get("cpu"), provenance.machine()["cpu"]
    if diffs and recorded != here:
        pytest.skip(f"{run} was made on {recorded!r}, this is {here!r} (PhysX CPU results differ between processors): "
                    + "; ".join(diffs))
    assert not diffs, diffs
