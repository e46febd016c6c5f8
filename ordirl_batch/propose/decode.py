"""From latent points to executable trajectories: ``z -> weights`` (the GPLVM decoder, the
posterior mean) ``-> trajectory`` (ProMP, Eq. 9) at the demonstrations' rate and median duration,
clipped to the joint limits."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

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


def timing_from_dataset(df: pl.DataFrame) -> Timing:
    """The demos' median message rate (``rate_hz``) and the median duration of their moving part
    (``duration_s``), over the complete (not partial) episodes when there are any."""
    complete = df.filter(~pl.col("partial"))
    rows = complete if complete.height else df
    rows = rows.filter((pl.col("duration_s") > 0) & (pl.col("rate_hz") > 0))
    if rows.height == 0:
        raise CampaignError("no episode with a positive duration and rate to take the proposals' "
                            "timing from")
    return Timing(rate_hz=float(rows["rate_hz"].median()),
                  duration_s=float(rows["duration_s"].median()))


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
    return decode_weights(W, n_basis, n_dofs, timing, limits)


def decode_weights(W: np.ndarray, n_basis: int, n_dofs: int, timing: Timing,
                   limits: JointLimits | None) -> Decoded:
    """ProMP weights ``W (n, D)`` -> trajectories ``(n, T, d)`` -> clipped."""
    W = np.asarray(W, dtype=np.float64)
    Y = promp.trajectory(W, n_basis, n_dofs, n_steps=timing.n_steps)  # Eq. (9)
    if limits is None:
        return Decoded(W, Y, np.zeros((Y.shape[0], n_dofs), dtype=bool))
    Y, clipped = limits.clip(Y)
    return Decoded(W, Y, clipped)


def executed_weights(W: np.ndarray, n_basis: int, n_dofs: int, timing: Timing,
                     limits: JointLimits | None, ridge: float = promp.DEFAULT_RIDGE,
                     chunk: int = 512) -> np.ndarray:
    """The weights ``(n, D)`` that ``ingest`` would give an exactly tracked execution of the
    plans ``W (n, D)``: each trajectory at the proposals' timing, clipped to the limits, fitted
    again (Eq. 9). A plan that stays inside the limits comes back as itself (up to the ridge);
    one that is clipped comes back as the motion the robot really makes, which two plans
    clipped against the same limit share. ``chunk`` rows at a time (memory)."""
    W = np.asarray(W, dtype=np.float64)
    out = np.empty_like(W)
    for a in range(0, W.shape[0], chunk):
        Y = decode_weights(W[a:a + chunk], n_basis, n_dofs, timing, limits).Y
        out[a:a + chunk] = promp.fit_weights(Y, n_basis, ridge=ridge)
    return out
