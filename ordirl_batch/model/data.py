"""Checks of the arrays handed to the reward model: shapes, finiteness, tier range."""

from __future__ import annotations

from typing import Any

import numpy as np

from ordirl_batch.errors import InputDataError


def check_X(X: Any, d: int | None = None, name: str = "predict") -> np.ndarray:
    """``X`` as a finite float64 array of shape ``(n, d)``."""
    try:
        X = np.array(X, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputDataError(f"OrdinalGP.{name}: X is not numeric ({e})") from None
    if X.ndim != 2 or X.shape[0] == 0 or X.shape[1] == 0:
        raise InputDataError(
            f"OrdinalGP.{name}: X must have shape (n, d) with n, d >= 1, got {X.shape}"
        )
    if d is not None and X.shape[1] != d:
        raise InputDataError(f"OrdinalGP.{name}: X has {X.shape[1]} columns, the model has {d}")
    bad = ~np.isfinite(X)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise InputDataError(f"OrdinalGP.{name}: X[{row}, {col}] = {X[row, col]} is not finite")
    return X


def check_xy(
    X: Any, y: Any, n_classes: int, min_classes: int = 2, name: str = "fit"
) -> tuple[np.ndarray, np.ndarray]:
    """``(X (n, d) float64, y (n,) int64)`` with tiers in ``0..C-1`` and at least ``min_classes``
    distinct tiers (an ordinal model of one tier has nothing to learn)."""
    X = check_X(X, None, name)
    y_raw = np.asarray(y)
    if y_raw.ndim != 1 or y_raw.shape[0] != X.shape[0]:
        raise InputDataError(
            f"OrdinalGP.{name}: y must have shape ({X.shape[0]},), got {y_raw.shape}"
        )
    if y_raw.dtype.kind == "f" and (~np.isfinite(y_raw)).any():
        i = int(np.argwhere(~np.isfinite(y_raw))[0, 0])
        raise InputDataError(f"OrdinalGP.{name}: y[{i}] = {y_raw[i]} is not finite")
    if y_raw.dtype.kind not in "iuf" or (
        y_raw.dtype.kind == "f" and np.any(y_raw != np.round(y_raw))
    ):
        raise InputDataError(
            f"OrdinalGP.{name}: y must hold integer tiers, got dtype {y_raw.dtype}"
        )
    y_int = y_raw.astype(np.int64)
    out = (y_int < 0) | (y_int >= n_classes)
    if out.any():
        i = int(np.argwhere(out)[0, 0])
        raise InputDataError(
            f"OrdinalGP.{name}: y[{i}] = {y_int[i]} is outside the tiers 0..{n_classes - 1}"
        )
    present = np.unique(y_int)
    if present.size < min_classes:
        raise InputDataError(
            f"OrdinalGP.{name}: y holds only tier(s) {present.tolist()}; at least "
            f"{min_classes} distinct tiers are needed"
        )
    return X, y_int


def check_hyperparameters(h: dict[str, Any], d: int) -> tuple[np.ndarray, float, float]:
    """``(lengthscale (d,), outputscale, mean)`` from a :attr:`OrdinalGP.hyperparameters` dict."""
    try:
        ls = np.asarray(h["lengthscale"], dtype=np.float64).reshape(-1)
        s = float(h["outputscale"])
        mean = float(h["mean"])
    except (KeyError, TypeError, ValueError) as e:
        raise InputDataError(
            f"OrdinalGP: hyperparameters need lengthscale, outputscale and mean ({e!r})"
        ) from None
    if ls.shape != (d,):
        raise InputDataError(
            f"OrdinalGP: hyperparameters lengthscale has {ls.size} values, X has {d} columns"
        )
    if not (
        np.all(np.isfinite(ls))
        and np.all(ls > 0)
        and np.isfinite(s)
        and s > 0
        and np.isfinite(mean)
    ):
        raise InputDataError(
            f"OrdinalGP: hyperparameters must be finite and positive, got "
            f"lengthscale={ls.tolist()}, outputscale={s}, mean={mean}"
        )
    return ls, s, mean
