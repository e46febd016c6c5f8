"""The partial towel fold of Sec. IV-C (Fig. 5), as a kinematic model of the grasped edge's path.

A towel of length ``L`` lies flat on the table in front of the arm, its long axis along world y
(at ``x = towel_x``, where the arm reaches it comfortably without changing its elbow posture),
from ``towel_near`` to ``towel_far`` (``u`` below is the coordinate along the towel, world y;
``v = x - towel_x`` the one across it). The gripper holds the middle of the far edge and carries
it across the towel; where the edge is laid down decides where the fold lands. Length is
conserved: with the near edge at ``u_n`` and the laid edge at ``u_l``, the fold line is at

    u_f = (L + u_n + u_l) / 2.

The whole path matters, not only its end point:

* **drag**: while the edge moves low (below ``lift_required`` above the table) it drags the
  lower layer along; the towel slides in the direction of the fold by
  ``slip = drag_gain * sum_t (1 - min(h_t / lift_required, 1))^2 |du_t|``, so ``u_n`` becomes
  ``towel_near - slip``;
* **overreach**: an edge laid beyond the near edge pulls the whole towel along, ``u_n = u_l``;
* **release height**: an edge let go above the table drops and its hanging part lies down
  beyond the gripper, ``u_l = u_T - (z_T - table)``;
* **skew**: a shift of the laid edge across the towel twists the fold; it counts half in the
  landing error;
* **grasp**: the gripper holds the edge before the recorded motion starts (as in Fig. 5), lifted
  to the path's first pose whatever its height; a path that starts more than ``grasp_tolerance``
  away from the edge's middle in the table plane holds some other part of the towel and folds
  nothing.

A dragged towel also wrinkles: the slip counts once more in the landing error,
``e = hypot(u_f - band_centre, 0.5 * (v_l - v_g)) + wrinkle_gain * slip``, and the hidden
continuous true reward, in tier units, is ``r = (C - 0.5) - e / (2 * band_half_width)``: the fold
inside the marked band (``e < w``) gives ``r > C - 1``, each band further out one tier less;
``r`` is floored at ``-0.5`` (a fold that far out is as bad as any worse one).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ordirl_batch.errors import InputDataError
from ordirl_batch.sim.arm import TABLE_TOP_Z


@dataclass(frozen=True)
class FoldTask:
    """Geometry of the towel, the marked bands and the drag model (metres, world frame)."""

    towel_x: float = 0.60  # the towel's centre line (world x)
    towel_near: float = -0.20  # world y of the edge that stays
    towel_far: float = 0.20  # world y of the grasped edge
    band_centre: float = 0.05
    band_half_width: float = 0.025  # w: the top band is [c - w, c + w]
    lift_required: float = 0.10  # height above the table at which the edge no longer drags
    drag_gain: float = 0.5
    wrinkle_gain: float = 1.0
    grasp_tolerance: float = 0.06
    n_tiers: int = 3

    def __post_init__(self) -> None:
        if not self.towel_near < self.band_centre < self.towel_far:
            raise InputDataError(f"band_centre {self.band_centre} must lie on the towel "
                                 f"({self.towel_near}, {self.towel_far})")
        for name in ("band_half_width", "lift_required", "grasp_tolerance"):
            if not getattr(self, name) > 0:
                raise InputDataError(f"FoldTask.{name} must be positive, got {getattr(self, name)}")
        if self.drag_gain < 0 or self.wrinkle_gain < 0 or self.n_tiers < 2:
            raise InputDataError(f"FoldTask needs drag_gain, wrinkle_gain >= 0 and n_tiers >= 2, "
                                 f"got {self.drag_gain}, {self.wrinkle_gain}, {self.n_tiers}")

    @property
    def length(self) -> float:
        return self.towel_far - self.towel_near

    @property
    def r_min(self) -> float:
        """The floor of the reward: a fold this far out is as bad as any worse one."""
        return -0.5

    @property
    def r_max(self) -> float:
        """The reward of a fold on the band's centre line."""
        return self.n_tiers - 0.5

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    def outcome(self, ee_path: np.ndarray) -> FoldOutcome:
        """The fold produced by an end-effector path ``(T, 3+)`` (world x, y, z first)."""
        e = np.asarray(ee_path, dtype=np.float64)
        if e.ndim != 2 or e.shape[1] < 3 or e.shape[0] < 2 or not np.all(np.isfinite(e[:, :3])):
            raise InputDataError(f"end-effector path must be finite (T, >=3), got {e.shape}")
        u, v = e[:, 1], e[:, 0] - self.towel_x  # along and across the towel
        h = np.maximum(e[:, 2] - TABLE_TOP_Z, 0.0)  # the towel stops the edge at the table
        grasp_miss = float(np.hypot(u[0] - self.towel_far, v[0]))
        peak = float(h.max())
        if grasp_miss > self.grasp_tolerance:
            fold_at, laid_at, slip = self.towel_far, self.towel_far, 0.0
            skew = 0.0
        else:
            lowness = (1.0 - np.minimum(h[1:] / self.lift_required, 1.0)) ** 2
            slip = float(self.drag_gain * np.sum(lowness * np.abs(np.diff(u))))
            laid_at = float(u[-1] - h[-1])
            # Laid beyond the near edge, the edge pulls the whole towel along: a half fold.
            near = min(self.towel_near - slip, laid_at)
            fold_at = 0.5 * (self.length + near + laid_at)
            skew = float(v[-1] - v[0])
        err = float(np.hypot(fold_at - self.band_centre, 0.5 * skew) + self.wrinkle_gain * slip)
        reward = max(self.r_max - err / (2 * self.band_half_width), self.r_min)
        return FoldOutcome(fold_at=float(fold_at), laid_at=float(laid_at),
                           laid_across=float(v[-1]),
                           slip=slip, peak_lift=peak,
                           grasped=bool(grasp_miss <= self.grasp_tolerance),
                           landing_error=err, true_reward=float(reward))


@dataclass(frozen=True)
class FoldOutcome:
    """Where the fold landed and the hidden true reward (tier units, ``r_max = C - 0.5``)."""

    fold_at: float  # the fold line, along the towel (world y)
    laid_at: float  # where the edge was laid, along the towel
    laid_across: float  # and across it (world x - towel_x)
    slip: float
    peak_lift: float
    grasped: bool
    landing_error: float
    true_reward: float

    def as_dict(self) -> dict[str, float | bool]:
        return asdict(self)
