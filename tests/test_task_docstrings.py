"""Every registered task class documents itself as ManiSkill3's task classes do.

Read from the source with ``ast`` (no simulator): a one-line summary, then the sections
**Task Description:**, **Randomizations:** and **Success Conditions:**, in that order.
"""

from __future__ import annotations

import ast
from pathlib import Path

from peria_envs import registration

REPO = Path(__file__).resolve().parents[1]
SECTIONS = ("**Task Description:**", "**Randomizations:**", "**Success Conditions:**")


def _task_docstrings() -> dict[str, str | None]:
    out = {}
    for module in dict.fromkeys(e.module for e in registration.CATALOG):
        tree = ast.parse((REPO / (module.replace(".", "/") + ".py")).read_text())
        for node in tree.body:
            if isinstance(node, ast.ClassDef) and any(
                isinstance(d, ast.Call) and getattr(d.func, "id", None) == "peria_env" for d in node.decorator_list
            ):
                out[node.name] = ast.get_docstring(node)
    return out


def test_every_task_class_has_a_maniskill_style_docstring():
    docs = _task_docstrings()
    assert sorted(docs) == sorted(e.name for e in registration.CATALOG)
    for name, doc in docs.items():
        assert doc, f"{name} has no docstring"
        summary, _, rest = doc.partition("\n\n")
        assert summary and "\n" not in summary and summary.endswith("."), (name, summary)
        at = [rest.find(s) for s in SECTIONS]
        assert -1 not in at and at == sorted(at), (name, dict(zip(SECTIONS, at)))
        for s, nxt in zip(SECTIONS, (*SECTIONS[1:], None)):
            body = rest[rest.find(s) + len(s): rest.find(nxt) if nxt else None].strip()
            assert body, f"{name}: {s} is empty"
