"""The ingest stage: MCAP demonstrations + tier labels -> ProMP dataset (``dataset.parquet``).

``align`` (trim, phase resampling, DTW), ``episode`` (the pure per-file work), ``pool`` (process
pool over files), ``config`` (``IngestConfig``, ``IngestReport``), ``stage`` (``ingest``).
"""

from ordirl_batch.ingest.config import IngestConfig, IngestReport
from ordirl_batch.ingest.stage import ingest

__all__ = ["IngestConfig", "IngestReport", "ingest"]
