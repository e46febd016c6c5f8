"""The ingest stage: MCAP demonstrations + tier labels -> ProMP dataset (``dataset.parquet``).

``align`` (trim, phase resampling, DTW), ``episode`` (the pure per-file work), ``pool`` (process
pool over files), ``config`` (``IngestConfig``, ``IngestReport``), ``stage`` (``ingest``).

The public names are imported on first use: a Ray worker that unpickles the per-file work
imports ``ingest.episode`` and ``ingest.pool`` only, not the stage (polars, jsonschema).
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_LAZY = {
    "IngestConfig": "ordirl_batch.ingest.config",
    "IngestReport": "ordirl_batch.ingest.config",
    "ingest": "ordirl_batch.ingest.stage",
}

__all__ = ["IngestConfig", "IngestReport", "ingest"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'ordirl_batch.ingest' has no attribute {name!r}")
