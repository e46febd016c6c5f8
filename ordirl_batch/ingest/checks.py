"""Warnings a user needs after an ingest: fits that miss the motion, sampling rates far apart.

- Reconstruction error: the worst channel's RMSE of the ProMP fit (Eq. 9) relative to the
  motion's range (the largest channel range of the aligned episode). Above ``REL_RMSE_WARN`` the
  warning gives the smallest ``--n-basis`` that brings it under, found by refitting (not guessed),
  or says that none up to ``n_phase // 2`` does (a long session: cut it with ``--episodes``).
- Sampling rate: an episode whose rate is more than ``RATE_FACTOR`` times above or below the
  median of the others' (with at least ``MIN_FOR_RATE`` episodes in the campaign).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ordirl_batch import promp

REL_RMSE_WARN = 0.05  # worst channel's RMSE above 5 % of the motion's range
RATE_FACTOR = 2.0
MIN_FOR_RATE = 3


def motion_span(Y: np.ndarray) -> np.ndarray:
    """The largest channel range of each aligned episode ``Y (N, T, d)``, ``(N,)``."""
    return (Y.max(axis=1) - Y.min(axis=1)).max(axis=1)


def relative_error(Y: np.ndarray, W: np.ndarray, n_basis: int,
                   Y_hat: np.ndarray | None = None,
                   span: np.ndarray | None = None) -> np.ndarray:
    """Worst channel's reconstruction RMSE over the motion's range, per episode, ``(N,)``.

    Args:
        Y: aligned episodes ``(N, T, d)``; W: their weights ``(N, d * n_basis)``.
        Y_hat: ``promp.trajectory`` of ``W`` on ``Y``'s phase grid, when the caller has it.
        span: :func:`motion_span` of ``Y``, when the caller has it.
    """
    Y = np.asarray(Y, dtype=np.float64)
    if Y_hat is None:
        Y_hat = promp.trajectory(W, n_basis, Y.shape[2], phase=promp.phase_grid(Y.shape[1]))
    rmse = np.sqrt(np.mean((Y_hat - Y) ** 2, axis=1))  # (N, d)
    span = motion_span(Y) if span is None else span  # (N,)
    return rmse.max(axis=1) / np.maximum(span, 1e-12)


def basis_needed(y: np.ndarray, n_basis: int, ridge: float,
                 threshold: float = REL_RMSE_WARN) -> int | None:
    """Smallest ``B > n_basis`` (up to ``T // 2``) whose fit of ``y (T, d)`` is under the
    threshold; None when there is none."""
    for B in range(n_basis + 1, y.shape[0] // 2 + 1):
        W = promp.fit_weights(y[None], B, ridge=ridge)
        if relative_error(y[None], W, B)[0] <= threshold:
            return B
    return None


def fit_warnings(ids: Sequence[str], sources: Sequence[str], Y: np.ndarray, W: np.ndarray,
                 n_basis: int, ridge: float, min_span: float = 0.0,
                 Y_hat: np.ndarray | None = None) -> list[str]:
    """One line per episode whose fit misses the motion (see module docstring); episodes whose
    motion spans less than ``min_span`` (still ones, kept on purpose) are not judged.
    ``Y_hat``: the fit's trajectories, when the caller has them (see :func:`relative_error`)."""
    out = []
    span = motion_span(Y)
    rel = relative_error(Y, W, n_basis, Y_hat, span)
    for k in np.flatnonzero((rel > REL_RMSE_WARN) & (span >= min_span)):
        head = (f"{sources[k]}: episode {ids[k]!r}: the ProMP fit with {n_basis} basis "
                f"functions misses the motion (worst channel's RMSE is {rel[k]:.0%} of its "
                f"range, threshold {REL_RMSE_WARN:.0%})")
        B = basis_needed(Y[k], n_basis, ridge)
        if B is not None:
            out.append(f"{head}; --n-basis {B} would bring it under (in a new campaign)")
        else:
            out.append(f"{head}; no --n-basis up to {Y.shape[1] // 2} does: a session holding "
                       "several repetitions is better cut into episodes with --episodes")
    return out


def rate_warnings(ids: Sequence[str], sources: Sequence[str], rates: Sequence[float],
                  other_rates: Sequence[float]) -> list[str]:
    """One line per new episode whose rate is far from the median of all the others'.

    Args:
        rates: the new episodes' rates, Hz; other_rates: those already in the campaign.
    """
    every = np.asarray([*other_rates, *rates], dtype=np.float64)
    if every.shape[0] < MIN_FOR_RATE:
        return []
    positive = np.sort(every[every > 0])  # each episode's "others" are these less its own rate
    out = []
    for k, r in enumerate(rates):
        if r <= 0 or positive.shape[0] < 2:
            continue
        m = _median_without(positive, float(r))
        if max(r / m, m / r) > RATE_FACTOR:
            out.append(f"{sources[k]}: episode {ids[k]!r} is sampled at {r:.4g} Hz, far from the "
                       f"others' median {m:.4g} Hz (x{max(r / m, m / r):.3g}): another recorder "
                       "setting, or a topic that dropped messages?")
    return out


def _median_without(ascending: np.ndarray, value: float) -> float:
    """``np.median`` of the sorted ``ascending`` with one occurrence of ``value`` removed (its
    value, in O(log n) instead of O(n) per episode: the middle of what is left)."""
    skip = int(np.searchsorted(ascending, value))  # the removed one: any of the equal values

    def at(i: int) -> float:  # i-th value of what is left
        return float(ascending[i if i < skip else i + 1])

    n = ascending.shape[0] - 1
    k = n // 2
    return at(k) if n % 2 else (at(k - 1) + at(k)) / 2
