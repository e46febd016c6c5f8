"""Grids over the latent space on which the reward and the acquisition are drawn.

For a 2-D latent space the grid covers the whole (padded) box of the latent points. For ``q >= 3``
it is a set of 2-D slices through one point (the best episode), one per pair of the (at most three)
most relevant dimensions: those with the shortest ARD lengthscales. A 1-D space gets one row.

Image convention: ``image[r, c]`` is the value at ``x = axis_i[c]`` and ``y = axis_j[G - 1 - r]``
(row 0 at the top is the largest ``y``), so a point ``z`` sits at pixel
``((z_i - lo_i) / step_i + 0.5, (hi_j - z_j) / step_j + 0.5)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from ordirl_batch.acquisition.box import SearchBox
from ordirl_batch.errors import InputDataError

DEFAULT_GRID_SIZE = 48
DEFAULT_PAD = 0.1  # share of the data span added on each side of the box
MAX_SLICE_DIMS = 3


def latent_box(Z: np.ndarray, pad: float = DEFAULT_PAD) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box of ``Z (N, q)`` widened by ``pad * span`` per side; ``(lo (q,), hi (q,))``.

    A dimension where all points coincide gets a span of 1 (the acquisition's search box, with
    the view's wider padding).
    """
    box = SearchBox.from_points(Z, pad)
    return box.lower, box.upper


def slice_dims(q: int, lengthscales: np.ndarray | None = None) -> tuple[int, ...]:
    """The dimensions drawn: all for ``q <= 3``, else the three with the shortest lengthscales."""
    if q <= MAX_SLICE_DIMS:
        return tuple(range(q))
    if lengthscales is None or np.asarray(lengthscales).size != q:
        return tuple(range(MAX_SLICE_DIMS))
    order = np.argsort(np.asarray(lengthscales, dtype=np.float64).reshape(-1), kind="stable")
    return tuple(sorted(int(i) for i in order[:MAX_SLICE_DIMS]))


@dataclass(frozen=True)
class Slice:
    """One 2-D grid through ``anchor`` over dimensions ``(i, j)`` (``j = -1`` for ``q = 1``).

    Attributes:
        name: entity name, e.g. ``z0_z1`` (``z0`` in 1-D).
        i, j: the dimensions along columns (x) and rows (y).
        axis_x: ``(W,)`` values of dimension ``i``; axis_y: ``(H,)`` of ``j`` (``H = 1`` in 1-D).
        points: query points, shape ``(H * W, q)``, row-major in image order.
        anchor: the point the slice passes through, ``(q,)``.
    """

    name: str
    i: int
    j: int
    axis_x: np.ndarray
    axis_y: np.ndarray
    points: np.ndarray
    anchor: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(H, W)``."""
        return (self.axis_y.size, self.axis_x.size)

    def to_image(self, values: np.ndarray) -> np.ndarray:
        """Values at :attr:`points`, ``(H * W,)`` -> image ``(H, W)``."""
        return np.asarray(values, dtype=np.float64).reshape(self.shape)

    def to_pixels(self, Z: np.ndarray) -> np.ndarray:
        """Latent points ``(m, q)`` -> pixel coordinates ``(m, 2)`` in the slice's image."""
        Z = np.atleast_2d(np.asarray(Z, dtype=np.float64))
        x0, dx = self.axis_x[0], self.axis_x[1] - self.axis_x[0]
        px = (Z[:, self.i] - x0) / dx + 0.5
        if self.j < 0:
            return np.column_stack([px, np.full(Z.shape[0], 0.5)])
        y1, dy = self.axis_y[-1], self.axis_y[1] - self.axis_y[0]
        return np.column_stack([px, (y1 - Z[:, self.j]) / dy + 0.5])


def make_slices(lo: np.ndarray, hi: np.ndarray, anchor: np.ndarray, dims: tuple[int, ...],
                grid_size: int = DEFAULT_GRID_SIZE) -> list[Slice]:
    """The slices through ``anchor (q,)`` over each pair of ``dims`` (one row for a single dim)."""
    G = int(grid_size)
    if G < 2:
        raise InputDataError(f"grid size must be >= 2, got {grid_size}")
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    anchor = np.asarray(anchor, dtype=np.float64).reshape(-1)
    if len(dims) == 1:
        (i,) = dims
        ax = np.linspace(lo[i], hi[i], G)
        P = np.tile(anchor, (G, 1))
        P[:, i] = ax
        return [Slice(f"z{i}", i, -1, ax, np.array([anchor[i]]), P, anchor)]
    out = []
    for i, j in combinations(dims, 2):
        ax, ay = np.linspace(lo[i], hi[i], G), np.linspace(lo[j], hi[j], G)
        X, Y = np.meshgrid(ax, ay[::-1])  # row 0 = largest y
        P = np.tile(anchor, (G * G, 1))
        P[:, i], P[:, j] = X.reshape(-1), Y.reshape(-1)
        out.append(Slice(f"z{i}_z{j}", i, j, ax, ay, P, anchor))
    return out
