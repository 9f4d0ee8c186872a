"""The import graph points down (``../shared/design/agent-zoo.md`` §1), read from the source with ``ast``.

    peria_envs   <- imports no other project package
    peria_data   -> peria_envs
    peria_agents -> peria_data, and of peria_envs only the pure helpers (camera, workspace)
    baselines    -> peria_agents, peria_data, peria_envs' pure helpers; never another baseline
    peria_bench  -> everything (the one join of agents and envs)

and no module imports a private name (``_x``) of another top-level package.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("peria_envs", "peria_data", "peria_agents", "baselines", "peria_bench")
PURE_ENV_HELPERS = {"peria_envs.camera", "peria_envs.workspace"}
#: importer package -> the project packages it may import (besides itself)
ALLOWED = {
    "peria_envs": set(),
    "peria_data": {"peria_envs"},
    "peria_agents": {"peria_data", "peria_envs"},
    "baselines": {"peria_agents", "peria_data", "peria_envs"},
    "peria_bench": {"peria_envs", "peria_data", "peria_agents", "baselines"},
}


def module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports(path: Path) -> list[tuple[int, str, list[str]]]:
    """(line, imported module, imported names) of every import in a file, function-level ones included."""
    tree = ast.parse(path.read_text(), filename=str(path))
    here = module_name(path).split(".")
    is_pkg = path.name == "__init__.py"
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend((node.lineno, a.name, []) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:  # relative: resolve against this module's package
                base = here if is_pkg else here[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([mod] if mod else []))
            out.append((node.lineno, mod, [a.name for a in node.names]))
    return out


def project_files() -> list[Path]:
    return sorted(f for pkg in PACKAGES for f in (REPO / pkg).rglob("*.py") if "__pycache__" not in f.parts)


def violations(files: list[Path]) -> list[str]:
    bad = []
    for f in files:
        me = module_name(f)
        top = me.split(".")[0]
        for line, mod, names in imports(f):
            target = mod.split(".")[0]
            where = f"{f.relative_to(REPO)}:{line} imports {mod}"
            if target not in PACKAGES or target == top:
                if top == "baselines" and target == "baselines" and mod.count(".") >= 1 and me.count(".") >= 1:
                    if mod.split(".")[1] != me.split(".")[1]:
                        bad.append(f"{where}: a baseline imports another baseline")
                continue
            if target not in ALLOWED[top]:
                bad.append(f"{where}: {top} may not import {target} (it points up)")
                continue
            if target == "peria_envs" and top in ("peria_agents", "baselines"):
                full = {mod} | {f"{mod}.{n}" for n in names}
                if not full & PURE_ENV_HELPERS:
                    bad.append(f"{where}: agents may use only peria_envs' pure helpers {sorted(PURE_ENV_HELPERS)}")
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            if private:
                bad.append(f"{where}: private names {private} of another package")
    return bad


def test_the_import_graph_points_down():
    files = project_files()
    assert len(files) > 50  # the walk found the packages
    assert violations(files) == []


@pytest.mark.parametrize(
    ("importer", "source", "problem"),
    [
        ("peria_envs/x.py", "from peria_bench import harness\n", "points up"),
        ("peria_data/x.py", "def f():\n    import baselines.cliport.agent\n", "points up"),
        ("peria_agents/x.py", "from baselines.cliport import train\n", "points up"),
        ("peria_agents/x.py", "from peria_envs.base_env import PeriaTabletopEnv\n", "pure helpers"),
        ("baselines/lisa/x.py", "from baselines.cliport.agent import CLIPortAgent\n", "another baseline"),
        ("peria_data/x.py", "from peria_envs.registration import _private\n", "private names"),
    ],
)
def test_the_checker_catches_upward_arrows(tmp_path, monkeypatch, importer, source, problem):
    fake = tmp_path / importer
    fake.parent.mkdir(parents=True)
    fake.write_text(source)
    monkeypatch.setattr(sys.modules[__name__], "REPO", tmp_path)
    found = violations([fake])
    assert len(found) == 1 and problem in found[0], found


def test_allowed_imports_pass(tmp_path, monkeypatch):
    ok = {
        "peria_agents/x.py": "from peria_envs.camera import TopCamera\nfrom peria_envs import workspace\n",
        "baselines/cliport/x.py": "from baselines.cliport.data import CLIPortSteps\nfrom peria_agents.components import actor\n",
        "peria_bench/x.py": "from baselines.cliport import train\nfrom peria_envs.base_env import PeriaTabletopEnv\n",
    }
    files = []
    for name, src in ok.items():
        f = tmp_path / name
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(src)
        files.append(f)
    monkeypatch.setattr(sys.modules[__name__], "REPO", tmp_path)
    assert violations(files) == []


def test_oracles_import_no_task_module():
    """``peria_envs/oracles/`` reads the env it is given: a task names its oracle, never the reverse."""
    files = sorted((REPO / "peria_envs" / "oracles").glob("*.py"))
    assert len(files) >= 8
    bad = [f"{f.relative_to(REPO)}:{line} imports {mod}" for f in files for line, mod, names in imports(f)
           if mod.startswith("peria_envs.tasks") or (mod == "peria_envs" and "tasks" in names)]
    assert bad == []
