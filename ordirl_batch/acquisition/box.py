"""The search box of the acquisition: the latent bounding box of the data plus a small margin."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ordirl_batch.errors import InputDataError

DEFAULT_MARGIN = 0.05  # share of each dimension's data span added on both sides


@dataclass(frozen=True)
class SearchBox:
    """An axis-aligned box ``prod_j [lower_j, upper_j]`` in the latent space.

    Attributes:
        lower: lower bounds, shape ``(q,)``.
        upper: upper bounds, shape ``(q,)``, strictly above ``lower``.
    """

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        lower = np.asarray(self.lower, dtype=np.float64).reshape(-1)
        upper = np.asarray(self.upper, dtype=np.float64).reshape(-1)
        if lower.shape != upper.shape or lower.size == 0:
            raise InputDataError(f"search box bounds must be two (q,) arrays, got {lower.shape} "
                                 f"and {upper.shape}")
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise InputDataError(f"search box bounds must be finite, got {lower} .. {upper}")
        if np.any(upper <= lower):
            raise InputDataError(f"search box upper bounds must exceed lower ones, got "
                                 f"{lower} .. {upper}")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    @classmethod
    def from_points(cls, Z: np.ndarray, margin: float = DEFAULT_MARGIN) -> SearchBox:
        """The bounding box of ``Z`` (shape ``(N, q)``) widened by ``margin * span`` each side.

        A dimension where all points coincide gets a span of 1 (so the box keeps a volume).
        """
        Z = np.asarray(Z, dtype=np.float64)
        if Z.ndim != 2 or Z.shape[0] == 0 or Z.shape[1] == 0:
            raise InputDataError(f"latent points must be (N, q) with N, q >= 1, got {Z.shape}")
        if not np.all(np.isfinite(Z)):
            raise InputDataError("latent points hold NaN or infinite values")
        if not 0.0 <= margin < 1.0:
            raise InputDataError(f"search box margin must be in [0, 1), got {margin}")
        lo, hi = Z.min(axis=0), Z.max(axis=0)
        span = np.where(hi - lo > 1e-12, hi - lo, 1.0)
        mid = (lo + hi) / 2
        lo = np.where(hi - lo > 1e-12, lo, mid - 0.5)
        hi = lo + span
        return cls(lo - margin * span, hi + margin * span)

    @property
    def dim(self) -> int:
        return int(self.lower.size)

    @property
    def span(self) -> np.ndarray:
        """``S`` of Eq. (8): upper minus lower bound per dimension, shape ``(q,)``."""
        return self.upper - self.lower

    @property
    def volume(self) -> float:
        return float(np.prod(self.span))

    def contains(self, Z: np.ndarray, tol: float = 1e-12) -> np.ndarray:
        """Whether each row of ``Z`` (shape ``(m, q)``) lies in the box, shape ``(m,)``."""
        Z = np.atleast_2d(np.asarray(Z, dtype=np.float64))
        return np.all((Z >= self.lower - tol) & (Z <= self.upper + tol), axis=1)

    def to_unit(self, Z: np.ndarray) -> np.ndarray:
        """Map ``(m, q)`` latent points to the unit cube of the box."""
        return (np.asarray(Z, dtype=np.float64) - self.lower) / self.span

    def from_unit(self, U: np.ndarray) -> np.ndarray:
        """Map ``(m, q)`` unit-cube points back to the latent space."""
        return self.lower + np.asarray(U, dtype=np.float64) * self.span

    def to_dict(self) -> dict[str, list[float]]:
        return {"lower": self.lower.tolist(), "upper": self.upper.tolist()}
