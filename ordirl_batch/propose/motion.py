"""From ProMP weights to an executable motion: positions, velocities and accelerations at the
message times, slowed uniformly when a velocity or acceleration limit would be exceeded.

The path is the ProMP curve of Eq. (9) in phase, ``y(s)``, ``s in [0, 1]``. Run over a duration
``D`` its velocity is ``y'(s) / D`` and its acceleration ``y''(s) / D^2`` (analytic, from
``promp.trajectory_derivatives``). Uniform time scaling stretches ``D`` by ``k >= 1``:

    k = max(1, max_j peak|y'_j| / (D v_j), sqrt(max_j peak|y''_j| / (D^2 a_j)))

then rounds the duration up to a whole sample at the demos' rate, so the path is unchanged and
every peak is at most its limit. Positions beyond the position limits are clipped (and flagged);
where a joint is clipped its velocity and acceleration are 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ordirl_batch import promp
from ordirl_batch.errors import InputDataError, LimitError
from ordirl_batch.propose.decode import Timing
from ordirl_batch.propose.limits import PEAK_GRID, JointLimits, LimitOptions
from ordirl_batch.propose.preflight import DEFAULT_START_TOLERANCE

# Slower than this is almost surely a limit in the wrong units (deg/s for rad/s), and would make a
# file of millions of points: refused with a message instead.
MAX_TIME_SCALE = 100.0


@dataclass(frozen=True)
class ExecutionOptions:
    """How proposals are made executable (``ordirl propose`` options).

    Attributes:
        controller_topics: the JointTrajectory topic of each recorded topic's controller, in
            the campaign's layout order (``--controller-topic``, once per arm); empty: the
            default (``export.controller_layout``).
        limits: velocity / acceleration / position limits given as options.
        strict: refuse a proposal that would be slowed down or clipped (``--strict-limits``).
        start_tolerance: pre-flight warning when a proposal starts farther than this from every
            demonstration's start (joint units).
    """

    controller_topics: tuple[str, ...] = ()
    limits: LimitOptions = field(default_factory=LimitOptions)
    strict: bool = False
    start_tolerance: float = DEFAULT_START_TOLERANCE

    def __post_init__(self) -> None:
        object.__setattr__(self, "controller_topics", tuple(self.controller_topics))
        for topic in self.controller_topics:
            if not topic.startswith("/") or any(c.isspace() for c in topic):
                raise InputDataError(f"--controller-topic must be an absolute ROS topic name, "
                                     f"got {topic!r}")
        if not (np.isfinite(self.start_tolerance) and self.start_tolerance >= 0):
            raise InputDataError(f"--start-tolerance must be >= 0, got {self.start_tolerance}")


@dataclass(frozen=True)
class Motion:
    """One proposal's motion at its message times.

    Attributes:
        t_ns: ``(T,)`` int64 nanoseconds from 0.
        positions, velocities, accelerations: ``(T, d)``.
        time_scale: ``k >= 1``, the duration over the unscaled one (1: not slowed).
        clipped: ``(d,)`` which joints were clipped to their position limits.
        peak_velocity, peak_acceleration: ``(d,)`` magnitudes of the path as run (before
            clipping), on a fine phase grid.
    """

    t_ns: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    time_scale: float
    clipped: np.ndarray
    peak_velocity: np.ndarray
    peak_acceleration: np.ndarray

    @property
    def duration_s(self) -> float:
        return float(self.t_ns[-1]) * 1e-9


def required_scale(w: np.ndarray, n_basis: int, n_dofs: int, duration_s: float,
                   limits: JointLimits) -> tuple[float, np.ndarray, np.ndarray]:
    """``(k, share_v (d,), share_a (d,))``: the slowest-down factor the limits need and each
    joint's peak as a share of its limit at ``duration_s`` (before scaling)."""
    _, V, A = promp.trajectory_derivatives(w, n_basis, n_dofs, promp.phase_grid(PEAK_GRID),
                                           duration_s=duration_s)
    share_v = np.abs(V[0]).max(axis=0) / limits.velocity
    share_a = np.abs(A[0]).max(axis=0) / limits.acceleration
    k = max(1.0, float(share_v.max()), math.sqrt(float(share_a.max())))
    return k, share_v, share_a


def plan(w: np.ndarray, n_basis: int, n_dofs: int, timing: Timing,
         limits: JointLimits, channels: tuple[str, ...] | None = None) -> Motion:
    """The motion of weights ``w (d * B,)`` at ``timing``'s rate, slowed to the limits
    (``channels`` name the joints in an error)."""
    rate = timing.rate_hz
    D0 = (timing.n_steps - 1) / rate  # the duration the samples span
    k, share_v, share_a = required_scale(w, n_basis, n_dofs, D0, limits)
    if k > MAX_TIME_SCALE:
        j = int(np.argmax(np.maximum(share_v, np.sqrt(share_a))))
        raise LimitError(f"a proposal would have to run {k:.0f}x slower than the demonstrations "
                         f"to respect the limits (joint "
                         f"{channels[j] if channels else j!r}: velocity {share_v[j]:.3g}x, "
                         f"acceleration {share_a[j]:.3g}x its limit); check the limits and their "
                         f"units (rad/s, rad/s^2)")
    n_steps = timing.n_steps
    if k > 1.0:
        n_steps = math.ceil(k * D0 * rate - 1e-9) + 1  # round up: never faster than needed
    D = (n_steps - 1) / rate
    t_ns = np.round(np.arange(n_steps) * (1e9 / rate)).astype(np.int64)
    Y, V, A = (a[0] for a in promp.trajectory_derivatives(w, n_basis, n_dofs,
                                                           promp.phase_grid(n_steps), D))
    _, Vf, Af = promp.trajectory_derivatives(w, n_basis, n_dofs, promp.phase_grid(PEAK_GRID), D)
    clipped_Y, clipped = limits.clip(Y[None])
    at_limit = np.abs(clipped_Y[0] - Y) > 1e-9  # (T, d)
    V, A = np.where(at_limit, 0.0, V), np.where(at_limit, 0.0, A)
    return Motion(t_ns, clipped_Y[0], V, A, D / D0, clipped[0], np.abs(Vf[0]).max(axis=0),
                  np.abs(Af[0]).max(axis=0))


def check_strict(episode_id: str, w: np.ndarray, n_basis: int, channels: tuple[str, ...],
                 timing: Timing, limits: JointLimits) -> None:
    """Under ``--strict-limits``: a :class:`LimitError` (one line naming the proposal and the
    joint) when the proposal would be slowed down or clipped."""
    d = len(channels)
    D0 = (timing.n_steps - 1) / timing.rate_hz
    k, share_v, share_a = required_scale(w, n_basis, d, D0, limits)
    if k > 1.0:
        use_v = share_v.max() >= math.sqrt(share_a.max())
        j = int(np.argmax(share_v if use_v else share_a))
        kind, share, lim = (("velocity", share_v[j], limits.velocity[j]) if use_v
                            else ("acceleration", share_a[j], limits.acceleration[j]))
        raise LimitError(f"--strict-limits: proposal {episode_id}, joint {channels[j]!r}: peak "
                         f"{kind} {share * lim:.4g} exceeds its limit {lim:.4g} "
                         f"({getattr(limits, kind + '_from')[j]}); it would be slowed "
                         f"down by {k:.3f}x")
    Y = promp.trajectory(w, n_basis, d, n_steps=timing.n_steps)[0]
    below, above = Y < limits.lower - 1e-9, Y > limits.upper + 1e-9
    if below.any() or above.any():
        j = int(np.argmax((below | above).any(axis=0)))
        if below[:, j].any():
            side, bound, worst = "below its lower", limits.lower[j], Y[:, j].min()
        else:
            side, bound, worst = "above its upper", limits.upper[j], Y[:, j].max()
        raise LimitError(f"--strict-limits: proposal {episode_id}, joint {channels[j]!r}: "
                         f"position {worst:.4g} {side} limit {bound:.4g} ({limits.source}); it "
                         f"would be clipped")
