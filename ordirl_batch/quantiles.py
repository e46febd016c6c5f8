"""Order statistics of small arrays from one sort or partition, equal to numpy's, value for value.

``np.percentile`` and ``np.median`` spend some 20 to 100 us per call in Python around one
``partition``; ingest calls them a few times per recording, which for a 5 s bag costs as much as
decompressing it. Here the same statistics are read off one ``np.sort`` (columns) or one
``np.partition`` (median):

- :func:`column_stats` gives, per column, the minimum, the maximum and the 1st and 99th
  percentiles ("linear", Hyndman & Fan's type 7, numpy's default) from one sort of the
  transposed columns;
- :func:`median` is ``np.median`` of a 1-D array without NaN.

Both follow numpy's arithmetic step by step (virtual index ``(n - 1) q``, its floor, the weight
``gamma``, and numpy's two-sided ``_lerp``; the mean of the two middle values for an even count),
so they return the same floats, bit for bit; tests compare them with numpy's on random arrays.
The one exception: where a column holds both 0.0 and -0.0 at the position asked for, the sign of
that zero may differ (numpy's ``min`` picks by its reduction order, a sort by its own).
"""

from __future__ import annotations

import math

import numpy as np


def _lerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``a + (b - a) t``, and ``b - (b - a)(1 - t)`` where ``t >= 0.5`` (numpy's ``_lerp``)."""
    diff = b - a
    out = np.add(a, diff * t)
    np.subtract(b, diff * (1 - t), out=out, where=t >= 0.5)
    return out


def column_stats(Y: np.ndarray, q: tuple[float, float] = (1.0, 99.0)
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per column of ``Y (T, d)``, ``T >= 2``, float64 without NaN: ``(min, max, P)``.

    ``P`` is ``np.percentile(Y, q, axis=0)``, shape ``(len(q), d)``; ``min``/``max`` are
    ``Y.min(axis=0)``/``Y.max(axis=0)``, shapes ``(d,)``.
    """
    Y = np.asarray(Y, dtype=np.float64)
    T = Y.shape[0]
    if T < 2:
        raise ValueError(f"need at least 2 rows, got {T}")
    # numpy's steps in float64 scalars: virtual index (n - 1) q, its floor, the weight gamma
    prev_i, next_i, gamma = [], [], []
    for p in q:
        virtual = (T - 1) * (float(p) / 100)
        prev = math.floor(virtual)
        above = virtual >= T - 1
        prev_i.append(T - 1 if above else prev)
        next_i.append(T - 1 if above else prev + 1)
        gamma.append(virtual - prev)
    part = np.sort(Y.T, axis=1)  # (d, T): every order statistic (as cheap as a 4-way partition)
    t = np.array(gamma)[:, None]
    P = _lerp(part[:, prev_i].T, part[:, next_i].T, t)  # (len(q), d)
    return part[:, 0].copy(), part[:, T - 1].copy(), P


def median(a: np.ndarray) -> float:
    """``float(np.median(a))`` of a non-empty 1-D array without NaN (ints: the mean of the two
    middle values in float64, as numpy)."""
    a = np.asarray(a).reshape(-1)
    n = a.shape[0]
    if n == 0:
        raise ValueError("median of an empty array")
    k = n // 2
    if n % 2:
        return float(np.partition(a, k)[k])
    part = np.partition(a, (k - 1, k))
    return (float(part[k - 1]) + float(part[k])) / 2
