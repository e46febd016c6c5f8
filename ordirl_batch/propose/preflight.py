"""The pre-flight report of one proposal: what a robot team checks before pressing play.

Computed from what the proposal file holds (times, positions, velocities, accelerations, as the
controller receives them) and the limits it was planned against, so that ``ordirl propose`` and
``ordirl check FILE.mcap`` print the same report:

- duration, and the uniform time scaling applied (1: not slowed);
- peak |velocity| and |acceleration| per joint as a share of its limit;
- the distance to the nearest demonstration in ProMP-weight space (root-mean-square weight
  difference, in the joints' units), beside the demonstrations' spread (the median distance from
  a demonstration to its nearest other one); the weights are refitted from the positions;
- warnings: a start more than ``start_tolerance`` from every demonstration's start (the robot must
  get there first), a proposal far outside the demonstrations, clipped joints, and a last point
  that still moves (``joint_trajectory_controller`` from Iron on refuses that unless
  ``allow_nonzero_velocity_at_trajectory_end`` is true; ros2_controllers PR #834).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np
import polars as pl

from ordirl_batch import promp
from ordirl_batch.errors import InputDataError
from ordirl_batch.propose.limits import JointLimits

DEFAULT_START_TOLERANCE = 0.05  # joint units (rad or m): ~3 degrees
FAR_FACTOR = 2.0  # warn beyond this many times the demonstrations' spread
END_VELOCITY_TOL = 1e-2  # joint units / s at the last point
REFIT_RIDGE = 1e-12
NEAR_LIMIT = 0.9  # a share of a limit at or above this is "within 10% of the limit"


@dataclass(frozen=True)
class DemoSet:
    """The episodes a proposal is compared with: ids, weights ``(N, d * B)``, start positions
    ``(N, d)``, and the spread (median nearest-neighbour RMS weight distance; 0 for one demo)."""

    episode_ids: tuple[str, ...]
    W: np.ndarray
    starts: np.ndarray
    spread: float
    n_basis: int

    @classmethod
    def from_dataset(cls, df: pl.DataFrame, n_basis: int, n_dofs: int) -> DemoSet:
        if df.height == 0:
            raise InputDataError("no episodes to compare the proposals with")
        W = np.asarray(df["weights"].to_list(), dtype=np.float64)
        starts = promp.trajectory(W, n_basis, n_dofs, phase=np.zeros(1))[:, 0, :]
        spread = 0.0
        if W.shape[0] > 1:
            dist = _rms_distance(W[:, None, :], W[None, :, :])
            np.fill_diagonal(dist, np.inf)
            spread = float(np.median(dist.min(axis=1)))
        return cls(tuple(df["episode_id"].to_list()), W, starts, spread, int(n_basis))


def _rms_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean((a - b) ** 2, axis=-1))


@dataclass(frozen=True)
class JointReport:
    """One joint: peak magnitudes and limits (``None`` where unbounded) and their shares."""

    name: str
    peak_velocity: float
    velocity_limit: float | None
    peak_acceleration: float
    acceleration_limit: float | None

    @property
    def velocity_share(self) -> float | None:
        return None if self.velocity_limit is None else self.peak_velocity / self.velocity_limit

    @property
    def acceleration_share(self) -> float | None:
        return (None if self.acceleration_limit is None
                else self.peak_acceleration / self.acceleration_limit)


@dataclass(frozen=True)
class Preflight:
    """The report of one proposal (see the module docstring); ``to_json`` goes in the batch
    manifest, ``lines`` is what the commands print."""

    episode_id: str
    duration_s: float
    time_scale: float
    joints: tuple[JointReport, ...]
    clipped: tuple[str, ...]
    nearest_demo: str | None
    demo_distance: float | None
    demo_spread: float | None
    start_offset: float | None
    start_tolerance: float
    end_velocity: float
    warnings: tuple[str, ...]

    def to_json(self) -> dict:
        out = asdict(self)
        out["joints"] = [asdict(j) | {"velocity_share": j.velocity_share,
                                      "acceleration_share": j.acceleration_share}
                         for j in self.joints]
        out["clipped"], out["warnings"] = list(self.clipped), list(self.warnings)
        return out

    def lines(self) -> list[str]:
        """The printed report: a summary line, one line per joint, one per warning."""
        scaled = (f"slowed down {self.time_scale:.3f}x" if self.time_scale > 1
                  else "not time-scaled")
        head = f"{self.episode_id}: {self.duration_s:.2f} s, {scaled}"
        if self.demo_distance is not None:
            head += (f"; nearest demo {self.nearest_demo} at {self.demo_distance:.4g} "
                     f"(demos' spread {self.demo_spread:.4g})")
        if self.start_offset is not None:
            head += f"; start {self.start_offset:.3g} from the nearest demo start"
        out = [head]
        for j in self.joints:
            out.append(f"    {j.name:<24} velocity {_share(j.peak_velocity, j.velocity_share)}"
                       f"   acceleration {_share(j.peak_acceleration, j.acceleration_share)}")
        out += [f"    warning: {w}" for w in self.warnings]
        return out


def _share(peak: float, share: float | None) -> str:
    if share is None:
        return f"{peak:8.3g} (no limit)"
    mark = " !" if share >= NEAR_LIMIT else "  "
    return f"{peak:8.3g} {100 * share:5.1f}%{mark}"


def report(episode_id: str, channels: Sequence[str], t_s: np.ndarray, positions: np.ndarray,
           velocities: np.ndarray, accelerations: np.ndarray, limits: JointLimits,
           time_scale: float, demos: DemoSet | None, clipped: Sequence[str] = (),
           start_tolerance: float = DEFAULT_START_TOLERANCE,
           controller: bool = True, stop_steps: int = 0) -> Preflight:
    """The pre-flight report of one proposal's motion.

    Args:
        t_s: ``(T,)`` seconds from the start; positions, velocities, accelerations ``(T, d)``.
        limits: the limits the proposal was planned against.
        time_scale: the factor it was slowed down by.
        demos: the demonstrations to compare with (``None``: no comparison).
        clipped: names of the joints clipped to their position limits.
        controller: the motion goes to a joint_trajectory_controller (a joint campaign; a pose
            campaign's channels are an end-effector path).
        stop_steps: the last samples that are the stop bringing the path to rest
            (``motion.stop``): left out of the refit, which compares the proposal's path.
    """
    Y, V, A = (np.asarray(a, dtype=np.float64) for a in (positions, velocities, accelerations))
    pv, pa = np.abs(V).max(axis=0), np.abs(A).max(axis=0)

    def lim(x: float) -> float | None:
        return float(x) if np.isfinite(x) else None

    joints = tuple(JointReport(str(n), float(pv[j]), lim(limits.velocity[j]), float(pa[j]),
                               lim(limits.acceleration[j])) for j, n in enumerate(channels))
    warnings = []
    nearest = dist = spread = offset = None
    if demos is not None:
        # The executed path's weights, Eq. (9); a near-zero ridge (the samples far outnumber the
        # basis) so that a path in the basis span gets its own weights back, not shrunk ones.
        path = Y[:Y.shape[0] - stop_steps] if 0 < stop_steps < Y.shape[0] - 1 else Y
        w = promp.fit_weights(path, demos.n_basis, ridge=REFIT_RIDGE)[0]
        d_all = _rms_distance(demos.W, w[None])
        i = int(np.argmin(d_all))
        nearest, dist, spread = demos.episode_ids[i], float(d_all[i]), demos.spread
        if spread > 0 and dist > FAR_FACTOR * spread:
            warnings.append(f"{dist / spread:.1f}x the demos' spread from the nearest "
                            f"demonstration: the model is least sure here")
        offs = np.abs(demos.starts - Y[0][None]).max(axis=1)
        k = int(np.argmin(offs))
        offset = float(offs[k])
        if offset > start_tolerance:
            j = int(np.argmax(np.abs(demos.starts[k] - Y[0])))
            warnings.append(f"starts {offset:.3g} from the nearest demonstration start "
                            f"({demos.episode_ids[k]}, {channels[j]!r}; tolerance "
                            f"{start_tolerance:g}): move the robot to the first point first")
    if clipped:
        warnings.append(f"clipped to the position limits ({limits.source}): "
                        f"{', '.join(clipped)}")
    end_v = float(np.abs(V[-1]).max())
    if end_v > END_VELOCITY_TOL:
        warnings.append(f"still moving at the last point ({end_v:.3g}/s)" + (
            ": joint_trajectory_controller (Iron and later) refuses that unless "
            "allow_nonzero_velocity_at_trajectory_end is true (or propose with --stop-at-rest)"
            if controller else ""))
    over = [(f"{j.name} {kind} {100 * share:.0f}%", share if kind == "velocity" else share**0.5)
            for j in joints for kind, share in (("velocity", j.velocity_share),
                                                ("acceleration", j.acceleration_share))
            if share is not None and share > 1 + 1e-9]
    if over:
        need = max(k for _, k in over)
        warnings.append(f"over its limits ({'; '.join(o for o, _ in over)} of the limit): "
                        f"it must run at least {need:.3f}x slower")
    return Preflight(episode_id, float(t_s[-1] - t_s[0]), float(time_scale), joints,
                     tuple(clipped), nearest, dist, spread, offset, float(start_tolerance),
                     end_v, tuple(warnings))


def near_limit(positions: np.ndarray, velocities: np.ndarray, accelerations: np.ndarray,
               limits: JointLimits, share: float = NEAR_LIMIT) -> np.ndarray:
    """Where each joint is within ``1 - share`` (10%) of a limit, ``(T, d)`` bool: a position
    within 10% of the joint's range from a bound, or ``|velocity|`` / ``|acceleration|`` at 90% of
    its limit or more (unbounded limits never count)."""
    Y, V, A = (np.asarray(a, dtype=np.float64) for a in (positions, velocities, accelerations))
    lo, hi = np.asarray(limits.lower), np.asarray(limits.upper)
    margin = (1 - share) * (hi - lo)  # inf - inf = nan for unbounded: compares False
    with np.errstate(invalid="ignore"):
        near = (Y - lo <= margin) | (hi - Y <= margin)
    near &= np.isfinite(lo) & np.isfinite(hi)
    near |= np.abs(V) >= share * limits.velocity
    near |= np.abs(A) >= share * limits.acceleration
    return near


def from_json(d: Mapping) -> Preflight:
    """The inverse of :meth:`Preflight.to_json` (for the view and the status)."""
    keys = ("name", "peak_velocity", "velocity_limit", "peak_acceleration", "acceleration_limit")
    joints = tuple(JointReport(**{k: j[k] for k in keys}) for j in d["joints"])
    fields = {k: v for k, v in d.items() if k != "joints"}
    fields["clipped"], fields["warnings"] = tuple(d["clipped"]), tuple(d["warnings"])
    return Preflight(joints=joints, **fields)
