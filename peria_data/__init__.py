"""PERIA demonstration datasets: oracle collection, HDF5 format, derived captions/VQA, PyTorch datasets.

* :mod:`peria_data.collect` - ``peria-bench collect``: deterministic, resumable, parallel oracle runs;
* :mod:`peria_data.format` - the HDF5 + JSON sidecar format (ManiSkill3 trajectory conventions), and its reader;
* :mod:`peria_data.writing` - writing a shard (HDF5, sidecar, atomic commit); :mod:`peria_data.card` - digest and dataset card;
* :mod:`peria_data.derived` - scene / action / demonstration captions and Table 6 VQA from stored annotations;
* :mod:`peria_data.torch_datasets` - ``torch.utils.data.Dataset`` views of a dataset folder;
* :mod:`peria_data.ray_backend` - the same collection on a Ray cluster.

Specification and dataset card: ``docs/datasets.md``.  Submodules are imported lazily so that
reading a dataset needs neither torch nor the simulator.
"""

from __future__ import annotations

from typing import Any

__all__ = ["DatasetError", "dataset_card", "split_of"]


def __getattr__(name: str) -> Any:
    # lazy, so that ``python -m peria_data.format`` does not import the module twice
    if name in __all__:
        from peria_data import card, format

        return getattr(card if name == "dataset_card" else format, name)
    raise AttributeError(f"module 'peria_data' has no attribute {name!r}")
