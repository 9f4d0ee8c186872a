"""Which domain a collection holds: read from its task folders against the env registry.

Agents may not import the envs (``tests/test_layering.py``); what a dataset holds is a dataset
fact, so the lookup lives here.
"""

from __future__ import annotations

from pathlib import Path


def collection_domains(data: str) -> set[str]:
    """The domains (``blocks_bowls``, ``letters``, ``vima``) of the task folders in ``data``
    (comma-separated ``peria-bench collect`` folders); folders that are not PERIA tasks are ignored."""
    from peria_data.format import shard_paths
    from peria_envs.registration import CATALOG

    by_folder = {shard_paths("", e.env_id, 0)[0].parent.name: e.domain for e in CATALOG}  # the collection's folder rule
    return {by_folder[p.name] for root in str(data).split(",") if root and Path(root).is_dir()
            for p in Path(root).iterdir() if p.is_dir() and p.name in by_folder}
