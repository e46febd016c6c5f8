"""Time alignment of demonstrations: trim the still ends, resample onto a phase grid, DTW.

Linear time normalisation (as ProMP libraries do) maps the moving part of each demo onto the
phase grid ``s in [0, 1]``; ``dtw_align`` then warps a phase-resampled demo onto a reference
(dtaidistance, C implementation) for demos whose speed varies within the motion.
All functions return new arrays; inputs are never changed.
"""

from __future__ import annotations

import numpy as np

from ordirl_batch.errors import InputDataError
from ordirl_batch.promp import phase_grid

DEFAULT_REL_THRESHOLD = 0.05  # still = speed below 5 % of the demo's peak speed
DEFAULT_SMOOTHING = 5  # moving-average window (samples) of the speed before thresholding


def speed(t: np.ndarray, Y: np.ndarray, smoothing: int = DEFAULT_SMOOTHING) -> np.ndarray:
    """Euclidean speed across channels between consecutive samples, shape ``(T - 1,)``.

    Args:
        t: times in seconds, shape ``(T,)``, strictly increasing.
        Y: positions, shape ``(T, d)``.
        smoothing: moving-average window over the speed (1 = none).
    """
    dY = np.diff(Y, axis=0)
    v = np.sqrt(np.add.reduce(dY * dY, axis=1)) / np.diff(t)  # np.linalg.norm's own steps
    k = max(1, min(int(smoothing), v.shape[0]))
    if k > 1:
        v = np.convolve(v, np.ones(k) / k, mode="same")
    return v


def moving_span(
    t: np.ndarray,
    Y: np.ndarray,
    rel_threshold: float = DEFAULT_REL_THRESHOLD,
    abs_threshold: float = 0.0,
    smoothing: int = DEFAULT_SMOOTHING,
) -> tuple[int, int] | None:
    """Indices ``(i0, i1)`` such that ``Y[i0:i1]`` is the demo without its still start and end.

    Still means a speed below ``max(abs_threshold, rel_threshold * peak speed)``. Returns None
    when nothing moves (peak speed 0 or below ``abs_threshold``).

    Raises:
        InputDataError: the speed is not finite (positions so large that their differences
            overflow float64, e.g. near 1e300, or not finite at all).
    """
    t = np.asarray(t, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    if t.shape[0] < 2:
        return None
    with np.errstate(over="ignore", invalid="ignore"):
        v = speed(t, Y, smoothing)
    if not np.all(np.isfinite(v)):
        big = float(np.nanmax(np.abs(Y))) if np.isfinite(Y).any() else float("nan")
        raise InputDataError(f"positions out of range: their speed overflows float64 (largest "
                             f"|position| {big:.3g}); not a recording of a motion")
    peak = float(v.max())
    threshold = max(abs_threshold, rel_threshold * peak)
    if peak <= 0.0 or peak <= abs_threshold:
        return None
    moving = np.flatnonzero(v > threshold)
    # speed k lies between samples k and k + 1: keep both ends of the first and last moving step
    return int(moving[0]), int(moving[-1]) + 2


def resample_phase(t: np.ndarray, Y: np.ndarray, n_phase: int) -> np.ndarray:
    """Linear time normalisation: ``Y`` sampled at ``t`` -> ``(n_phase, d)`` on ``phase_grid``.

    Args:
        t: times, shape ``(T,)``, strictly increasing, ``T >= 2``.
        Y: positions, shape ``(T, d)``.
        n_phase: points of the phase grid.
    """
    t = np.asarray(t, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    if t.ndim != 1 or t.shape[0] < 2 or Y.shape[0] != t.shape[0]:
        raise InputDataError(f"need T >= 2 samples with t (T,) and Y (T, d); got {t.shape}, "
                             f"{Y.shape}")
    if np.any(np.diff(t) <= 0):
        raise InputDataError("times must be strictly increasing")
    s = (t - t[0]) / (t[-1] - t[0])
    grid = phase_grid(n_phase)
    out = np.empty((Y.shape[1], grid.shape[0]))
    for j, y in enumerate(np.ascontiguousarray(Y.T)):  # each channel contiguous for interp
        out[j] = np.interp(grid, s, y)
    return np.ascontiguousarray(out.T)


def dtw_align(Y: np.ndarray, reference: np.ndarray, window: float = 0.1,
              scale: np.ndarray | None = None) -> np.ndarray:
    """Warp ``Y`` onto the time axis of ``reference`` by dynamic time warping.

    Both are on the same phase grid, shape ``(n, d)``. The warping path (Sakoe-Chiba band of
    ``window * n`` steps, channels divided by ``scale`` so that no unit dominates) pairs reference
    steps with demo steps; each reference step takes the mean of the demo steps paired with it.

    Returns:
        The warped demo, shape ``(n, d)``.
    """
    from dtaidistance import dtw_ndim  # here: the per-file work (trim, resample) needs no DTW

    Y = np.asarray(Y, dtype=np.float64)
    R = np.asarray(reference, dtype=np.float64)
    if Y.shape != R.shape or Y.ndim != 2:
        raise InputDataError(f"demo {Y.shape} and reference {R.shape} must both be (n, d)")
    n = Y.shape[0]
    if scale is None:
        scale = R.std(axis=0)
    scale = np.where(np.asarray(scale) > 1e-12, scale, 1.0)
    band = max(2, int(round(window * n)))
    path = dtw_ndim.warping_path(np.ascontiguousarray(R / scale), np.ascontiguousarray(Y / scale),
                                 window=band, use_c=True)
    ref_idx, demo_idx = np.asarray(path, dtype=np.int64).T
    sums = np.zeros_like(Y)
    np.add.at(sums, ref_idx, Y[demo_idx])
    counts = np.bincount(ref_idx, minlength=n)[:, None]
    return sums / counts
