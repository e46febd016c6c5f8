"""Joint limits for the proposals: position, velocity and acceleration, per joint.

Positions come from a URDF (``<limit lower upper>``) or the data's recorded range; velocities from
the URDF (``<limit velocity>``); either may be set per joint or for all joints by an option
(:class:`LimitOptions`, ``--max-velocity``, ``--max-acceleration``, ``--position-limit``). A
velocity or acceleration that neither gives is the demonstrations' observed peak times a margin
(:func:`demo_peaks`). Options win over the URDF, the URDF over the demonstrations.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl

from ordirl_batch import promp
from ordirl_batch.errors import InputDataError

# A velocity or acceleration limit not given is the fastest demonstration's peak times this:
# proposals may be up to 20% faster than anything demonstrated before they are slowed down. A
# safety choice made before any benchmark ran (not tuned on the share of slowed proposals).
DEFAULT_DEMO_MARGIN = 1.2
# Phase points on which peaks are taken (the analytic derivative is evaluated, not differenced).
PEAK_GRID = 1001
SOURCES = ("urdf", "option", "demos", "data", "none")


@dataclass(frozen=True)
class JointLimits:
    """Per-channel bounds, shape ``(d,)`` each (``-inf``/``inf`` where unbounded).

    ``source`` says where the position bounds came from: ``"data"`` (the recorded range,
    ``pos_min``/``pos_max``), ``"urdf"`` or ``"none"``. ``velocity`` and ``acceleration`` are
    magnitudes (``inf`` where unbounded); ``velocity_from`` / ``acceleration_from`` name each
    joint's source (one of ``SOURCES``).
    """

    lower: np.ndarray
    upper: np.ndarray
    source: str
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None
    velocity_from: tuple[str, ...] = ()
    acceleration_from: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        d = np.asarray(self.lower).shape[0]
        for name in ("velocity", "acceleration"):
            v = getattr(self, name)
            v = np.full(d, np.inf) if v is None else np.asarray(v, dtype=np.float64)
            if v.shape != (d,) or np.any(~(v > 0)):
                raise InputDataError(f"{name} limits must be {d} numbers > 0, got {v}")
            object.__setattr__(self, name, v)
            src = getattr(self, f"{name}_from") or tuple(
                "none" if np.isinf(x) else "option" for x in v)
            object.__setattr__(self, f"{name}_from", tuple(src))

    @property
    def n_dofs(self) -> int:
        return int(np.asarray(self.lower).shape[0])

    def clip(self, Y: np.ndarray, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
        """Clip ``Y (N, T, d)``; also return which channels were clipped, ``(N, d)``."""
        out = np.clip(Y, self.lower, self.upper)
        over = np.abs(out - Y) > tol
        return out, np.any(over, axis=1)

    def to_json(self, channels: Sequence[str]) -> dict:
        """Per-joint table for manifests and records (``null`` for unbounded)."""
        def num(v: np.ndarray) -> list[float | None]:
            return [float(x) if np.isfinite(x) else None for x in v]

        return {"source": self.source, "channels": list(channels), "lower": num(self.lower),
                "upper": num(self.upper), "velocity": num(self.velocity),
                "acceleration": num(self.acceleration),
                "velocity_from": list(self.velocity_from),
                "acceleration_from": list(self.acceleration_from)}

    @classmethod
    def from_json(cls, d: Mapping) -> JointLimits:
        def arr(v: Sequence, fill: float) -> np.ndarray:
            return np.array([fill if x is None else float(x) for x in v], dtype=np.float64)

        return cls(arr(d["lower"], -np.inf), arr(d["upper"], np.inf), d["source"],
                   arr(d["velocity"], np.inf), arr(d["acceleration"], np.inf),
                   tuple(d["velocity_from"]), tuple(d["acceleration_from"]))


@dataclass(frozen=True)
class LimitOptions:
    """Limits given on the command line.

    Attributes:
        max_velocity, max_acceleration: joint name -> magnitude; the key ``"*"`` is every joint
            not named.
        position: joint name -> ``(lower, upper)``.
        demo_margin: factor on the demonstrations' peak for a limit not given (``>= 1``).
    """

    max_velocity: Mapping[str, float] = field(default_factory=dict)
    max_acceleration: Mapping[str, float] = field(default_factory=dict)
    position: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    demo_margin: float = DEFAULT_DEMO_MARGIN

    def __post_init__(self) -> None:
        for name in ("max_velocity", "max_acceleration"):
            for joint, v in getattr(self, name).items():
                if not (np.isfinite(v) and v > 0):
                    raise InputDataError(f"--{name.replace('_', '-')} {joint}: must be a finite "
                                         f"number > 0, got {v}")
        for joint, (lo, hi) in self.position.items():
            if not lo < hi:
                raise InputDataError(f"--position-limit {joint}: lower {lo} must be below "
                                     f"upper {hi}")
        if not (np.isfinite(self.demo_margin) and self.demo_margin >= 1):
            raise InputDataError(f"--demo-margin must be >= 1, got {self.demo_margin}")

    def check_joints(self, channels: Sequence[str]) -> None:
        """Every joint an option names must be a channel of the campaign."""
        for name, table in (("max-velocity", self.max_velocity),
                            ("max-acceleration", self.max_acceleration),
                            ("position-limit", self.position)):
            for joint in table:
                if joint != "*" and joint not in channels:
                    raise InputDataError(f"--{name} names joint {joint!r}, not one of the "
                                         f"campaign's joints {list(channels)}")


def parse_values(values: Sequence[str], option: str) -> dict[str, float]:
    """``["2.0", "j1=1.5"]`` -> ``{"*": 2.0, "j1": 1.5}`` (a bare number is every joint)."""
    out: dict[str, float] = {}
    for text in values:
        joint, _, value = text.rpartition("=")
        try:
            out[joint or "*"] = float(value)
        except ValueError:
            raise InputDataError(f"{option} {text!r}: expected NUMBER or JOINT=NUMBER") from None
    return out


def parse_positions(values: Sequence[str]) -> dict[str, tuple[float, float]]:
    """``["j1=-1.5:1.5"]`` -> ``{"j1": (-1.5, 1.5)}``."""
    out: dict[str, tuple[float, float]] = {}
    for text in values:
        joint, _, rng = text.partition("=")
        try:
            lo, hi = (float(v) for v in rng.split(":"))
        except ValueError:
            raise InputDataError(f"--position-limit {text!r}: expected JOINT=LOWER:UPPER") from None
        out[joint] = (lo, hi)
    return out


def from_dataset(df: pl.DataFrame) -> JointLimits:
    """The recorded range over all episodes: min of ``pos_min`` and max of ``pos_max``."""
    if df.height == 0:
        raise InputDataError("no episodes to take joint limits from")
    lo = np.asarray(df["pos_min"].to_list(), dtype=np.float64).min(axis=0)
    hi = np.asarray(df["pos_max"].to_list(), dtype=np.float64).max(axis=0)
    return JointLimits(lo, hi, "data")


def _urdf_joints(path: Path) -> dict[str, ET.Element]:
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise InputDataError(f"URDF is not readable XML ({e})", path) from None
    return {j.get("name"): j for j in root.iter("joint")}  # type: ignore[misc]


def from_urdf(path: str | Path, channels: Sequence[str]) -> JointLimits:
    """Limits of the named joints in a URDF (``<joint name><limit lower upper velocity>``).

    Continuous joints have no position bounds. A channel that is not a movable joint of the
    URDF, a revolute/prismatic joint without ``lower``/``upper``, or a ``velocity`` that is not a
    number > 0 is an error naming the file and joint. A missing ``velocity`` is unbounded here
    (the demonstrations' peak fills it in :func:`resolve`).
    """
    path = Path(path)
    joints = _urdf_joints(path)
    lower, upper, velocity = [], [], []
    for name in channels:
        joint = joints.get(name)
        if joint is None or joint.get("type") in (None, "fixed", "floating", "planar"):
            movable = sorted(n for n, j in joints.items()
                             if j.get("type") in ("revolute", "prismatic", "continuous"))
            raise InputDataError(f"joint {name!r} of the campaign is not a movable joint of the "
                                 f"URDF (movable joints: {movable})", path)
        limit = joint.find("limit")
        vel = None if limit is None else limit.get("velocity")
        try:
            v = np.inf if vel is None else float(vel)
        except ValueError:
            v = np.nan
        if not v > 0:
            raise InputDataError(f"joint {name!r}: <limit velocity> must be a number > 0, got "
                                 f"{vel!r}", path)
        velocity.append(v)
        if joint.get("type") == "continuous":
            lower.append(-np.inf)
            upper.append(np.inf)
            continue
        try:
            lo, hi = float(limit.get("lower")), float(limit.get("upper"))  # type: ignore[union-attr, arg-type]
        except (AttributeError, TypeError, ValueError):
            raise InputDataError(f"joint {name!r}: <limit> needs numeric lower and upper",
                                 path) from None
        if not lo <= hi:
            raise InputDataError(f"joint {name!r}: limit lower {lo} above upper {hi}", path)
        lower.append(lo)
        upper.append(hi)
    v = np.array(velocity)
    return JointLimits(np.array(lower), np.array(upper), "urdf", velocity=v,
                       velocity_from=tuple("none" if np.isinf(x) else "urdf" for x in v))


def demo_peaks(df: pl.DataFrame, n_basis: int, n_dofs: int) -> tuple[np.ndarray, np.ndarray]:
    """Peak ``|velocity|`` and ``|acceleration|`` per joint, ``(d,)`` each, over the
    demonstrations (iteration 0, or every episode if none is), each at its own duration.

    Taken from the analytic derivative of each episode's ProMP fit (the recorded samples, once
    differenced, would add sensor noise to the peak, twice differenced, far more).
    """
    rows = df.filter(pl.col("iteration") == 0) if "iteration" in df.columns else df
    rows = rows if rows.height else df
    rows = rows.filter(pl.col("duration_s") > 0)
    if rows.height == 0:
        raise InputDataError("no episode with a positive duration to take velocity limits from")
    W = np.asarray(rows["weights"].to_list(), dtype=np.float64)
    s = promp.phase_grid(PEAK_GRID)
    v_peak, a_peak = np.zeros(n_dofs), np.zeros(n_dofs)
    for w, dur in zip(W, rows["duration_s"].to_list(), strict=True):
        _, V, A = promp.trajectory_derivatives(w, n_basis, n_dofs, s, duration_s=float(dur))
        v_peak = np.maximum(v_peak, np.abs(V[0]).max(axis=0))
        a_peak = np.maximum(a_peak, np.abs(A[0]).max(axis=0))
    return v_peak, a_peak


def resolve(channels: Sequence[str], df: pl.DataFrame, n_basis: int,
            urdf: str | Path | None = None, options: LimitOptions | None = None) -> JointLimits:
    """The limits a campaign's proposals obey: see the module docstring for the precedence."""
    options = options or LimitOptions()
    options.check_joints(channels)
    base = from_urdf(urdf, channels) if urdf is not None else from_dataset(df)
    lower, upper = base.lower.copy(), base.upper.copy()
    for j, name in enumerate(channels):
        if name in options.position:
            lower[j], upper[j] = options.position[name]
    d = len(channels)
    v_peak, a_peak = demo_peaks(df, n_basis, d)
    out: dict[str, tuple[np.ndarray, list[str]]] = {}
    for kind, given, base_v, base_from, peak in (
            ("velocity", options.max_velocity, base.velocity, base.velocity_from, v_peak),
            ("acceleration", options.max_acceleration, None, None, a_peak)):
        vals, srcs = np.empty(d), []
        for j, name in enumerate(channels):
            if name in given or "*" in given:
                vals[j], src = given.get(name, given.get("*")), "option"
            elif base_v is not None and np.isfinite(base_v[j]):
                vals[j], src = base_v[j], base_from[j]  # type: ignore[index]
            elif peak[j] > 0:
                vals[j], src = options.demo_margin * peak[j], "demos"
            else:  # the joint never moved in any demonstration: nothing to scale against
                vals[j], src = np.inf, "none"
            srcs.append(src)
        out[kind] = (vals, srcs)
    source = base.source if not options.position else f"{base.source}+option"
    return JointLimits(lower, upper, source, velocity=out["velocity"][0],
                       acceleration=out["acceleration"][0],
                       velocity_from=tuple(out["velocity"][1]),
                       acceleration_from=tuple(out["acceleration"][1]))
