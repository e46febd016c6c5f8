"""The linear trajectory model of Eq. (9): ``y_t = Psi_t^T omega + eps``, as in a ProMP.

Normalised Gaussian basis functions equally spaced in phase ``s in [0, 1]``; weights by ridge
least squares, all demonstrations and all channels in one solve; the inverse (weights ->
trajectory at any number of steps) in the same module, with its analytic phase derivatives
(:func:`basis_derivatives`, :func:`trajectory_derivatives`) for velocities and accelerations.

Weight layout is **dof-major**: ``W[n, j * n_basis + b]`` is basis ``b`` of channel ``j``.
No function here mutates its inputs (movement_primitives normalises the caller's time array in
place; we copy).
"""

from __future__ import annotations

import functools

import numpy as np

from ordirl_batch.errors import InputDataError

DEFAULT_N_PHASE = 100  # phase grid points used for the fit when the caller does not say
DEFAULT_RIDGE = 1e-6  # Tikhonov term added to Psi^T Psi (whose diagonal is ~ T / n_basis)


def phase_grid(n_steps: int) -> np.ndarray:
    """``n_steps`` equally spaced phases from 0 to 1 inclusive, shape ``(n_steps,)`` (a new
    array; ``np.linspace``'s values)."""
    if int(n_steps) < 2:
        raise InputDataError(f"n_steps must be >= 2, got {n_steps}")
    return _grid(int(n_steps)).copy()


@functools.lru_cache(maxsize=16)
def _grid(n: int) -> np.ndarray:
    """``np.linspace(0, 1, n)``, made once per ``n`` (ingest asks for it once per episode, and
    linspace costs more than the copy)."""
    return np.linspace(0.0, 1.0, n)


def basis(phase: np.ndarray, n_basis: int) -> np.ndarray:
    """Normalised Gaussian RBFs equally spaced in phase.

    Centres ``c_b = b / (n_basis - 1)`` over ``[0, 1]``, width ``h`` equal to the spacing, each
    row divided by its sum so that the basis is a partition of unity.

    Args:
        phase: phases, shape ``(T,)``, nominally in ``[0, 1]`` (values outside extrapolate).
        n_basis: number of basis functions ``B >= 1``.

    Returns:
        ``Psi``, shape ``(T, B)``, rows summing to 1.
    """
    s = np.array(phase, dtype=np.float64, copy=True).reshape(-1)
    if not np.all(np.isfinite(s)):
        raise InputDataError("phase holds NaN or infinite values")
    B = int(n_basis)
    if B < 1:
        raise InputDataError(f"n_basis must be >= 1, got {n_basis}")
    if B == 1:
        return np.ones((s.shape[0], 1))
    centres = np.linspace(0.0, 1.0, B)
    h = 1.0 / (B - 1)
    # Log-space normalisation: exp(a - max a) keeps far-out phases from underflowing to 0 / 0.
    a = -0.5 * ((s[:, None] - centres[None, :]) / h) ** 2
    a -= a.max(axis=1, keepdims=True)
    phi = np.exp(a)
    return phi / phi.sum(axis=1, keepdims=True)


def basis_derivatives(phase: np.ndarray, n_basis: int) -> tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray]:
    """The basis of :func:`basis` and its first and second derivatives in phase, in closed form.

    With ``a_b(s) = -(s - c_b)^2 / (2 h^2)`` and ``psi_b = exp(a_b) / sum_k exp(a_k)``:
    ``psi_b' = psi_b (a_b' - m)`` where ``m = sum_k psi_k a_k'`` and
    ``psi_b'' = psi_b ((a_b' - m)^2 - v)`` where ``v = sum_k psi_k (a_k' - m)^2`` (the
    ``a_b'' = -1/h^2`` terms cancel because the basis sums to 1).

    Args:
        phase: phases, shape ``(T,)``.
        n_basis: ``B >= 1``.

    Returns:
        ``(Psi, dPsi/ds, d2Psi/ds2)``, each shape ``(T, B)``; the derivative rows sum to 0.
    """
    Psi = basis(phase, n_basis)
    B = Psi.shape[1]
    if B == 1:
        zeros = np.zeros_like(Psi)
        return Psi, zeros, zeros.copy()
    s = np.asarray(phase, dtype=np.float64).reshape(-1)
    centres = np.linspace(0.0, 1.0, B)
    h = 1.0 / (B - 1)
    da = -(s[:, None] - centres[None, :]) / h**2  # a_b'(s), (T, B)
    centred = da - np.sum(Psi * da, axis=1, keepdims=True)  # a_b' - m
    var = np.sum(Psi * centred**2, axis=1, keepdims=True)  # v
    return Psi, Psi * centred, Psi * (centred**2 - var)


def fit_weights(
    Y: np.ndarray,
    n_basis: int,
    ridge: float = DEFAULT_RIDGE,
    phase: np.ndarray | None = None,
) -> np.ndarray:
    """Ridge least-squares weights of Eq. (9) for ``N`` aligned demonstrations, in one solve.

    ``omega = (Psi^T Psi + ridge I)^{-1} Psi^T y`` for every demo and channel at once: the
    demonstrations share the phase grid, so one ``(B, B)`` system with ``N * d`` right-hand sides.

    Args:
        Y: aligned trajectories, shape ``(N, T, d)`` (a ``(T, d)`` array is one demo).
        n_basis: basis functions per channel ``B``.
        ridge: Tikhonov term ``>= 0``.
        phase: phase of each of the ``T`` steps, shape ``(T,)``; default ``phase_grid(T)``.

    Returns:
        ``W``, shape ``(N, d * B)``, dof-major.
    """
    Y = np.asarray(Y, dtype=np.float64)
    if Y.ndim == 2:
        Y = Y[None]
    if Y.ndim != 3:
        raise InputDataError(f"Y must be (N, T, d), got shape {Y.shape}")
    N, T, d = Y.shape
    if not np.all(np.isfinite(Y)):
        raise InputDataError("Y holds NaN or infinite values")
    if ridge < 0 or not np.isfinite(ridge):
        raise InputDataError(f"ridge must be finite and >= 0, got {ridge}")
    s = phase_grid(T) if phase is None else np.asarray(phase, dtype=np.float64)
    if s.shape != (T,):
        raise InputDataError(f"phase must have shape ({T},), got {s.shape}")
    Psi = basis(s, n_basis)  # (T, B)
    B = Psi.shape[1]
    A = Psi.T @ Psi + ridge * np.eye(B)  # (B, B)
    rhs = Psi.T @ Y.transpose(1, 0, 2).reshape(T, N * d)  # (B, N * d)
    omega = np.linalg.solve(A, rhs)  # Eq. (9), (B, N * d)
    # (B, N, d) -> (N, d, B) -> (N, d * B): dof-major.
    return np.ascontiguousarray(omega.reshape(B, N, d).transpose(1, 2, 0).reshape(N, d * B))


def trajectory(
    W: np.ndarray,
    n_basis: int,
    n_dofs: int,
    n_steps: int | None = None,
    phase: np.ndarray | None = None,
) -> np.ndarray:
    """The inverse of :func:`fit_weights`: ``y_t = Psi_t^T omega`` (Eq. 9) at any phases.

    Args:
        W: weights, shape ``(N, d * B)`` or ``(d * B,)`` (treated as ``N = 1``), dof-major.
        n_basis: ``B``.
        n_dofs: ``d``.
        n_steps: number of equally spaced phases from 0 to 1 (default ``DEFAULT_N_PHASE``);
            ignored when ``phase`` is given. A duration and rate map to
            ``n_steps = round(duration * rate) + 1``.
        phase: explicit phases, shape ``(T,)``.

    Returns:
        Trajectories, shape ``(N, T, d)`` (always three axes, also for a 1-D ``W``).
    """
    W, B, d = _weights(W, n_basis, n_dofs)
    if phase is None:
        s = phase_grid(DEFAULT_N_PHASE if n_steps is None else n_steps)
    else:
        s = np.asarray(phase, dtype=np.float64).reshape(-1)
    Psi = basis(s, B)  # (T, B)
    omega = W.reshape(W.shape[0], d, B)  # (N, d, B)
    return np.einsum("tb,ndb->ntd", Psi, omega)


def trajectory_derivatives(
    W: np.ndarray,
    n_basis: int,
    n_dofs: int,
    phase: np.ndarray,
    duration_s: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities and accelerations of Eq. (9) at ``phase``, analytic, in time.

    The phase runs uniformly over the duration, ``s = t / D``, so ``dy/dt = Psi'(s)^T omega / D``
    and ``d2y/dt2 = Psi''(s)^T omega / D^2``.

    Args:
        W: weights, shape ``(N, d * B)`` or ``(d * B,)``, dof-major.
        n_basis: ``B``.
        n_dofs: ``d``.
        phase: phases, shape ``(T,)``.
        duration_s: ``D > 0``, the time the phase takes from 0 to 1.

    Returns:
        ``(Y, dY/dt, d2Y/dt2)``, each shape ``(N, T, d)``.
    """
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise InputDataError(f"duration must be finite and > 0, got {duration_s}")
    W, B, d = _weights(W, n_basis, n_dofs)
    Psi, dPsi, d2Psi = basis_derivatives(np.asarray(phase, dtype=np.float64).reshape(-1), B)
    omega = W.reshape(W.shape[0], d, B)  # (N, d, B)
    Y = np.einsum("tb,ndb->ntd", Psi, omega)  # Eq. (9)
    dY = np.einsum("tb,ndb->ntd", dPsi, omega) / duration_s
    d2Y = np.einsum("tb,ndb->ntd", d2Psi, omega) / duration_s**2
    return Y, dY, d2Y


def reconstruction_rmse(
    Y: np.ndarray, W: np.ndarray, n_basis: int, phase: np.ndarray | None = None
) -> np.ndarray:
    """Root-mean-square error of the fit per demonstration, over steps and channels, ``(N,)``."""
    Y = np.asarray(Y, dtype=np.float64)
    if Y.ndim == 2:
        Y = Y[None]
    N, T, d = Y.shape
    W = np.atleast_2d(np.asarray(W, dtype=np.float64))
    if W.shape[0] != N:
        raise InputDataError(f"weights for {W.shape[0]} demos, trajectories for {N}")
    s = phase_grid(T) if phase is None else phase
    Y_hat = trajectory(W, n_basis, d, phase=s)
    return np.sqrt(np.mean((Y_hat - Y) ** 2, axis=(1, 2)))


def _weights(W: np.ndarray, n_basis: int, n_dofs: int) -> tuple[np.ndarray, int, int]:
    """``W`` as float64 ``(N, d * B)`` (a 1-D ``W`` is one row), with ``B`` and ``d``; checked."""
    W = np.asarray(W, dtype=np.float64)
    if W.ndim == 1:
        W = W[None]
    B, d = int(n_basis), int(n_dofs)
    if W.ndim != 2 or W.shape[1] != d * B:
        raise InputDataError(f"W must be (N, {d * B}) for {d} dofs x {B} basis, got {W.shape}")
    return W, B, d
