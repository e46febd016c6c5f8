"""From latent points to executable trajectories: ``z -> weights`` (the GPLVM decoder, the
posterior mean) ``-> trajectory`` (ProMP, Eq. 9) at the demonstrations' rate and median duration,
clipped to the joint limits."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from ordirl_batch import promp
from ordirl_batch.errors import CampaignError
from ordirl_batch.propose.limits import JointLimits


@dataclass(frozen=True)
class Timing:
    """Sample rate (Hz) and duration (s) of the proposals; ``n_steps = round(D R) + 1``."""

    rate_hz: float
    duration_s: float

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s * self.rate_hz)) + 1

    def t_ns(self) -> np.ndarray:
        """Message times, ``(n_steps,)`` int64 nanoseconds from 0."""
        return np.round(np.arange(self.n_steps) * (1e9 / self.rate_hz)).astype(np.int64)


def _summary_rate(path: str | Path, topic: str) -> float | None:
    """``(count - 1) / (end - start)`` of ``topic`` from the MCAP summary (no message is read)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        return None
    stats = summary.statistics
    ids = [cid for cid, ch in summary.channels.items() if ch.topic == topic]
    count = sum(stats.channel_message_counts.get(cid, 0) for cid in ids)
    span = (stats.message_end_time - stats.message_start_time) / 1e9
    return (count - 1) / span if count > 1 and span > 0 else None


def recorded_rate(paths: Sequence[str | Path], topic: str) -> float | None:
    """Median message rate (Hz) on ``topic`` of the first readable files among ``paths`` (up
    to 3), from their MCAP summaries (or their timestamps); None when none can be read."""
    from ordirl_batch.io.mcap_reader import read_episode

    rates = []
    for path in paths:
        if len(rates) == 3:
            break
        try:
            rate = _summary_rate(path, topic)
            if rate is None:
                t = read_episode(path, topic).t
                dt = float(np.median(np.diff(t))) if t.shape[0] > 1 else 0.0
                rate = 1.0 / dt if dt > 0 else None
        except Exception:  # noqa: BLE001 - a moved or damaged source only loses this estimate
            continue
        if rate is not None:
            rates.append(rate)
    return float(np.median(rates)) if rates else None


def timing_from_dataset(df: pl.DataFrame, topic: str) -> Timing:
    """The demos' rate and the median duration of their moving part (``duration_s``).

    The rate is read from the demonstrations' source files (iteration 0 first) when they are
    still there; otherwise it is estimated as ``(n_samples - 1) / duration_s`` (an upper bound:
    ``n_samples`` counts the still ends that ``duration_s`` leaves out).
    """
    rows = df.filter(~pl.col("partial")) if df.filter(~pl.col("partial")).height else df
    rows = rows.filter((pl.col("duration_s") > 0) & (pl.col("n_samples") > 1))
    if rows.height == 0:
        raise CampaignError("no episode with a positive duration to take the proposals' rate from")
    dur = rows["duration_s"].to_numpy().astype(np.float64)
    rate = recorded_rate(rows.sort("iteration")["source"].to_list(), topic)
    if rate is None:
        rate = float(np.median((rows["n_samples"].to_numpy().astype(np.float64) - 1.0) / dur))
    return Timing(rate_hz=rate, duration_s=float(np.median(dur)))


@dataclass(frozen=True)
class Decoded:
    """Decoded proposals: ``W (n, D)`` weights, ``Y (n, T, d)`` clipped trajectories,
    ``clipped (n, d)`` which channels were clipped."""

    W: np.ndarray
    Y: np.ndarray
    clipped: np.ndarray


def decode_latent(Z: np.ndarray, decode: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                  n_basis: int, n_dofs: int, timing: Timing,
                  limits: JointLimits | None) -> Decoded:
    """``Z (n, q)`` -> weights (decoder mean) -> trajectories ``(n, T, d)`` -> clipped."""
    W, _ = decode(np.asarray(Z, dtype=np.float64))
    W = np.asarray(W, dtype=np.float64)
    Y = promp.trajectory(W, n_basis, n_dofs, n_steps=timing.n_steps)  # Eq. (9)
    if limits is None:
        return Decoded(W, Y, np.zeros((Y.shape[0], n_dofs), dtype=bool))
    Y, clipped = limits.clip(Y)
    return Decoded(W, Y, clipped)
