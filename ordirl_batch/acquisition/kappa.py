"""The kappa of UCB (Eq. 4): fixed (exploit, kappa = 2) or the variable kappa of Eq. (8) (explore).

Eq. (8) in the paper is written for one latent dimension: around ``z`` the interval
``I_lambda(z) = (z - lambda S / 2, z + lambda S / 2)`` (``S`` the span of the search box), the count
expected there under a uniform spread of the ``N_s`` samples, ``E[n] = lambda N_s``, the count
``n`` actually there, and ``kappa = min(2 E[n] / n, 10)``. Near the bounds the interval is
intersected with the box (Sec. III-A, last paragraph), so ``E[n]`` shrinks with it.

In ``q`` dimensions we keep what ``lambda`` means in the paper, the share of the search box
``B`` that the interval covers (so that ``E[n] = lambda N_s`` away from the bounds, whatever
``q``): ``I_lambda(z)`` is the box around ``z`` whose side is ``lambda^(1/q) S_j`` in each
dimension ``j``, intersected with ``B``, and ``E[n] = N_s vol(I_lambda(z) ∩ B) / vol(B)``. In one
dimension this is exactly the paper's interval. (A side of ``lambda S_j`` in every dimension would
cover ``lambda^q`` of the box: with ``lambda = 0.1`` in a 3-D latent space, 0.1% of it, so almost
every interval would be empty and kappa would sit at its cap everywhere.) ``n`` counts the samples
(data and pending points of the batch) strictly inside the interval; ``n = 0`` gives the cap, 10.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ordirl_batch.acquisition.box import SearchBox
from ordirl_batch.constants import EXPLOIT_KAPPA, KAPPA_CAP
from ordirl_batch.errors import InputDataError


class KappaRule(Protocol):
    """What UCB needs from a kappa: values and gradients at query points, and pending points."""

    def value_and_grad(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``kappa (m,)`` and ``d kappa / d z (m, q)`` at ``Z (m, q)``."""
        ...

    def with_pending(self, z: np.ndarray) -> KappaRule:
        """The rule once the points ``z (k, q)`` are counted as samples."""
        ...


def _as_points(Z: np.ndarray, q: int, name: str) -> np.ndarray:
    Z = np.atleast_2d(np.asarray(Z, dtype=np.float64))
    if Z.ndim != 2 or Z.shape[1] != q:
        raise InputDataError(f"{name} must be (m, {q}), got {Z.shape}")
    return Z


@dataclass(frozen=True)
class FixedKappa:
    """A constant kappa (``--mode exploit``: 2, Sec. III-A; or ``--kappa K``)."""

    kappa: float = EXPLOIT_KAPPA

    def __post_init__(self) -> None:
        if not (np.isfinite(self.kappa) and self.kappa >= 0):
            raise InputDataError(f"kappa must be a finite number >= 0, got {self.kappa}")

    def value_and_grad(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Z = np.atleast_2d(np.asarray(Z, dtype=np.float64))
        return np.full(Z.shape[0], float(self.kappa)), np.zeros_like(Z)

    def with_pending(self, z: np.ndarray) -> FixedKappa:
        return self


def half_widths(box: SearchBox, lambda_: float) -> np.ndarray:
    """Half the side of ``I_lambda(z)`` per dimension, ``lambda^(1/q) S / 2``, shape ``(q,)``."""
    return lambda_ ** (1.0 / box.dim) * box.span / 2


def intersected_lengths(Z: np.ndarray, box: SearchBox, lambda_: float) -> np.ndarray:
    """Side lengths of ``I_lambda(z) ∩ B`` per dimension, shape ``(m, q)`` (0 outside ``B``)."""
    h = half_widths(box, lambda_)
    lo = np.maximum(Z - h, box.lower)
    hi = np.minimum(Z + h, box.upper)
    return np.clip(hi - lo, 0.0, None)


def _expected_from_lengths(L: np.ndarray, box: SearchBox, n_samples: int) -> np.ndarray:
    """``N_s vol(I ∩ B) / vol(B)`` from the side lengths ``L (m, q)`` of ``I ∩ B``."""
    return n_samples * np.prod(L / box.span, axis=1)  # Eq. (8), 1-D: lambda * N_s


def expected_count(Z: np.ndarray, box: SearchBox, lambda_: float, n_samples: int) -> np.ndarray:
    """``E[n]`` of Eq. (8): ``N_s vol(I_lambda(z) ∩ B) / vol(B)``, shape ``(m,)``."""
    return _expected_from_lengths(intersected_lengths(Z, box, lambda_), box, n_samples)


def interval_count(Z: np.ndarray, samples: np.ndarray, box: SearchBox,
                   lambda_: float) -> np.ndarray:
    """``n(I_lambda(z))``: samples strictly inside the interval (and in ``B``), shape ``(m,)``."""
    h = half_widths(box, lambda_)
    if samples.shape[0] == 0:
        return np.zeros(Z.shape[0], dtype=np.int64)
    inside = np.abs(Z[:, None, :] - samples[None, :, :]) < h  # (m, N, q)
    in_box = box.contains(samples)
    return np.sum(np.all(inside, axis=2) & in_box[None, :], axis=1)


@dataclass(frozen=True)
class VariableKappa:
    """Eq. (8): ``kappa(z) = min(2 E[n] / n, cap)``, ``cap`` also when ``n = 0``.

    Attributes:
        samples: the samples counted in the density (data and pending points), shape ``(N_s, q)``.
        box: the search box ``B`` (its span is ``S``).
        lambda_: the share of the box the interval covers (its width as a share of ``S`` in
            1-D), in ``(0, 0.5)`` as the paper says (we accept ``(0, 1]``).
        cap: the cap of Eq. (8), 10.
    """

    samples: np.ndarray
    box: SearchBox
    lambda_: float
    cap: float = KAPPA_CAP
    _q: int = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.lambda_) and 0.0 < self.lambda_ <= 1.0):
            raise InputDataError(f"lambda must be in (0, 1], got {self.lambda_}")
        if not (np.isfinite(self.cap) and self.cap > 0):
            raise InputDataError(f"kappa cap must be > 0, got {self.cap}")
        samples = np.asarray(self.samples, dtype=np.float64).reshape(-1, self.box.dim)
        object.__setattr__(self, "samples", samples)
        object.__setattr__(self, "_q", self.box.dim)

    def expected(self, Z: np.ndarray) -> np.ndarray:
        """``E[n]`` at ``Z (m, q)``, shape ``(m,)``."""
        Z = _as_points(Z, self._q, "query points")
        return expected_count(Z, self.box, self.lambda_, self.samples.shape[0])

    def count(self, Z: np.ndarray) -> np.ndarray:
        """``n(I_lambda(z))`` at ``Z (m, q)``, shape ``(m,)``."""
        Z = _as_points(Z, self._q, "query points")
        return interval_count(Z, self.samples, self.box, self.lambda_)

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        return self.value_and_grad(Z)[0]

    def value_and_grad(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``kappa (m,)`` and its gradient ``(m, q)`` (piecewise: the count is locally constant,
        ``E[n]`` varies only where the interval meets the bounds)."""
        Z = _as_points(Z, self._q, "query points")
        n = interval_count(Z, self.samples, self.box, self.lambda_)
        L = intersected_lengths(Z, self.box, self.lambda_)
        N_s = self.samples.shape[0]
        E = _expected_from_lengths(L, self.box, N_s)
        safe_n = np.maximum(n, 1)
        raw = 2.0 * E / safe_n  # Eq. (8)
        kappa = np.where((n == 0) | (raw >= self.cap), self.cap, raw)
        # d E / d z_j = N_s / vol(B) * prod_{k != j} L_k * d L_j / d z_j.
        h = half_widths(self.box, self.lambda_)
        dL = ((Z + h < self.box.upper).astype(np.float64)
              - (Z - h > self.box.lower).astype(np.float64))
        dL = np.where(L > 0, dL, 0.0)
        others = np.empty_like(L)
        for j in range(self._q):
            others[:, j] = np.prod(np.delete(L, j, axis=1), axis=1)
        dE = N_s / self.box.volume * others * dL
        active = (n > 0) & (raw < self.cap)
        grad = np.where(active[:, None], 2.0 * dE / safe_n[:, None], 0.0)
        return kappa, grad

    def with_pending(self, z: np.ndarray) -> VariableKappa:
        z = _as_points(z, self._q, "pending points")
        return VariableKappa(np.vstack([self.samples, z]), self.box, self.lambda_, self.cap)
