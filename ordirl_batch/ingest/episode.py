"""The per-file work of ingest, a pure function of the file (so a process pool can map it).

read (``io.mcap_reader``) -> check -> trim still ends -> resample onto the phase grid.
The ProMP fit is not done here: all episodes are fitted together in one batched solve.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ordirl_batch.errors import InputDataError, McapInputError
from ordirl_batch.ingest.align import DEFAULT_REL_THRESHOLD, moving_span, resample_phase
from ordirl_batch.io.mcap_chunks import DEFAULT_MAX_CHUNK_BYTES
from ordirl_batch.io.mcap_reader import read_episode

DEFAULT_MIN_SAMPLES = 20  # fewest samples of motion we fit (and fewest a truncated file must keep)


@dataclass(frozen=True)
class EpisodeSpec:
    """What the per-file work needs to know (picklable, shared by all files).

    Attributes:
        topic: topic to read, or None to discover it by schema name.
        n_phase: points of the phase grid.
        n_basis: basis functions per channel (a demo needs at least this many samples of motion).
        rel_threshold: still = speed below this fraction of the peak speed.
        min_samples: fewest samples of motion, and fewest messages a truncated file must keep.
        max_chunk_bytes: largest MCAP chunk accepted, uncompressed (``io.mcap_chunks``).
    """

    topic: str | None = None
    n_phase: int = 100
    n_basis: int = 12
    rel_threshold: float = DEFAULT_REL_THRESHOLD
    min_samples: int = DEFAULT_MIN_SAMPLES
    max_chunk_bytes: int = DEFAULT_MAX_CHUNK_BYTES

    def __post_init__(self) -> None:
        if self.n_phase < 2:
            raise InputDataError(f"n_phase must be >= 2, got {self.n_phase}")
        if self.n_basis < 1:
            raise InputDataError(f"n_basis must be >= 1, got {self.n_basis}")
        if not 0.0 <= self.rel_threshold < 1.0:
            raise InputDataError(f"rel_threshold must be in [0, 1), got {self.rel_threshold}")


@dataclass(frozen=True)
class EpisodeData:
    """One file, read and aligned in time (columns in the file's channel order).

    Attributes:
        aligned: the moving part on the phase grid, shape ``(n_phase, d)``.
        duration_s: duration of the moving part, seconds.
        n_samples: messages read (before trimming).
        rate_hz: median message rate of the topic, Hz (``1 / median(dt)``).
        pos_min, pos_max: per-channel range of the recorded positions, shape ``(d,)``.
    """

    episode_id: str
    source: str
    sha256: str
    topic: str
    schema_name: str
    channels: tuple[str, ...]
    aligned: np.ndarray
    duration_s: float
    n_samples: int
    rate_hz: float
    partial: bool
    pos_min: np.ndarray
    pos_max: np.ndarray
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    topic_note: str | None = None


def sha256_file(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _rate_hz(t: np.ndarray) -> float:
    """Median message rate of times ``t (n,)`` in seconds; 0 when it cannot be told."""
    dt = np.diff(t)
    dt = dt[dt > 0]
    return float(1.0 / np.median(dt)) if dt.size else 0.0


def process_file(path: str | Path, spec: EpisodeSpec) -> EpisodeData:
    """Read, check, trim and phase-resample one MCAP file. Raises an OrdirlError naming the file."""
    path = Path(path)
    raw = read_episode(path, spec.topic, max_chunk_bytes=spec.max_chunk_bytes)
    if raw.partial and raw.n_samples < spec.min_samples:
        raise McapInputError(f"truncated MCAP file: too little survives ({raw.n_samples} "
                             f"messages recovered, need >= {spec.min_samples})", path)
    need = max(spec.min_samples, spec.n_basis)
    if raw.n_samples < need:
        raise InputDataError(f"demo too short to fit: {raw.n_samples} samples on {raw.topic!r} "
                             f"(need >= {need})", path)
    span = moving_span(raw.t, raw.positions, rel_threshold=spec.rel_threshold)
    if span is None:
        raise InputDataError(f"demo too short to fit: no motion on {raw.topic!r} "
                             f"({raw.n_samples} samples, all still)", path)
    i0, i1 = span
    if i1 - i0 < need:
        raise InputDataError(f"demo too short to fit: {i1 - i0} samples of motion after trimming "
                             f"the still ends (need >= {need})", path)
    t, Y = raw.t[i0:i1], raw.positions[i0:i1]
    return EpisodeData(
        episode_id=path.stem,
        source=str(path.resolve()),
        sha256=sha256_file(path),
        topic=raw.topic,
        schema_name=raw.schema_name,
        channels=raw.channels,
        aligned=resample_phase(t, Y, spec.n_phase),
        duration_s=float(t[-1] - t[0]),
        n_samples=raw.n_samples,
        rate_hz=_rate_hz(raw.t),
        partial=raw.partial,
        pos_min=raw.positions.min(axis=0),
        pos_max=raw.positions.max(axis=0),
        metadata=raw.metadata,
        topic_note=raw.topic_note,
    )


def reorder_channels(ep: EpisodeData, channels: tuple[str, ...]) -> EpisodeData:
    """``ep`` with its columns in ``channels`` order; McapInputError naming missing/extra joints."""
    if ep.channels == channels:
        return ep
    missing = [c for c in channels if c not in ep.channels]
    extra = [c for c in ep.channels if c not in channels]
    if missing or extra:
        raise McapInputError(f"joint set differs from the campaign's: missing {missing}, "
                             f"extra {extra}", ep.source)
    idx = [ep.channels.index(c) for c in channels]
    return EpisodeData(**{**ep.__dict__, "channels": channels, "aligned": ep.aligned[:, idx],
                          "pos_min": ep.pos_min[idx], "pos_max": ep.pos_max[idx]})
