"""Reward-learning baselines for the paper's comparison (Sec. IV-D): T-REX on a GP (Eq. 11) and
BoTorch's ``PairwiseGP`` as a maintained preference-learning peer. Both learn from the pairs of
samples with different tiers (equal-tier pairs are left out, as in the paper)."""

from __future__ import annotations

import numpy as np

from ordirl_batch.errors import InputDataError


def check_xy(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate training data: ``X`` of shape ``(n, d)`` finite floats, ``y`` of shape ``(n,)``
    non-negative integer tiers with at least two distinct values. Returns float64/int64 copies."""
    X = np.array(X, dtype=np.float64)
    y = np.array(y)
    if X.ndim != 2 or X.shape[0] == 0:
        raise InputDataError(f"X: expected shape (n, d), got {X.shape}")
    if y.shape != (X.shape[0],):
        raise InputDataError(f"y: expected shape ({X.shape[0]},), got {y.shape}")
    if not np.all(np.isfinite(X)):
        raise InputDataError("X: contains NaN or infinite values")
    if not np.issubdtype(y.dtype, np.integer) and not np.all(np.mod(y, 1) == 0):
        raise InputDataError(f"y: tiers must be integers, got dtype {y.dtype}")
    y = y.astype(np.int64)
    if y.min() < 0:
        raise InputDataError(f"y: tiers must be >= 0, got {int(y.min())}")
    if np.unique(y).size < 2:
        raise InputDataError(
            f"y: need at least two distinct tiers to form pairs, got {np.unique(y)}")
    return X, y


def preference_pairs(y: np.ndarray) -> np.ndarray:
    """All index pairs ``(i, j)`` with ``y[i] < y[j]`` (j preferred), shape ``(m, 2)``, in
    lexicographic order; pairs of equal tiers are left out (Sec. IV-D)."""
    y = np.asarray(y)
    i, j = np.nonzero(y[:, None] < y[None, :])
    return np.stack([i, j], axis=1).astype(np.int64)
