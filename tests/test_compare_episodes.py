"""scripts/compare_episodes.py: the tool that shows a refactor leaves episodes unchanged."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "compare_episodes.py"
spec = importlib.util.spec_from_file_location("compare_episodes", SCRIPT)
compare = importlib.util.module_from_spec(spec)
spec.loader.exec_module(compare)


def _log(path: Path, rows: list[dict]) -> Path:
    path.mkdir(parents=True)
    (path / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows) + '{"cut short')
    return path


def _ep(index: int, steps: int, success: bool = True) -> dict:
    return {"env_id": "PERIA/StackAllBlocks-v0", "run_seed": 0, "index": index, "success": success, "steps": steps,
            "horizon": 3, "progress": 1.0, "subinstructions": ["a", "b"], "error": None}


def test_identical_differing_and_disjoint_runs(tmp_path, capsys):
    a = _log(tmp_path / "a", [_ep(0, 3), _ep(1, 4)])
    assert compare.main([str(a), str(_log(tmp_path / "b", [_ep(1, 4), _ep(0, 3), _ep(2, 5)]))]) == 0
    assert "2/2 shared episodes identical" in capsys.readouterr().out
    assert compare.main([str(a), str(_log(tmp_path / "c", [_ep(0, 3), _ep(1, 5, success=False)]))]) == 1
    out = capsys.readouterr().out
    assert "#1: success True vs False; steps 4 vs 5" in out and "1/2 shared" in out
    assert compare.main([str(a / "episodes.jsonl"), str(_log(tmp_path / "d", [_ep(7, 3)]))]) == 2
