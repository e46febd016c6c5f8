"""Joint limits for the proposals: from the data's recorded range, or from a URDF."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from ordirl_batch.errors import InputDataError


@dataclass(frozen=True)
class JointLimits:
    """Per-channel bounds, shape ``(d,)`` each (``-inf``/``inf`` where unbounded).

    ``source`` is ``"data"`` (the recorded range, ``pos_min``/``pos_max``), ``"urdf"`` or
    ``"none"``.
    """

    lower: np.ndarray
    upper: np.ndarray
    source: str

    def clip(self, Y: np.ndarray, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
        """Clip ``Y (N, T, d)``; also return which channels were clipped, ``(N, d)``."""
        out = np.clip(Y, self.lower, self.upper)
        over = np.abs(out - Y) > tol
        return out, np.any(over, axis=1)


def from_dataset(df: pl.DataFrame) -> JointLimits:
    """The recorded range over all episodes: min of ``pos_min`` and max of ``pos_max``."""
    if df.height == 0:
        raise InputDataError("no episodes to take joint limits from")
    lo = np.asarray(df["pos_min"].to_list(), dtype=np.float64).min(axis=0)
    hi = np.asarray(df["pos_max"].to_list(), dtype=np.float64).max(axis=0)
    return JointLimits(lo, hi, "data")


def from_urdf(path: str | Path, channels: Sequence[str]) -> JointLimits:
    """Limits of the named joints in a URDF (``<joint name><limit lower upper>``).

    Continuous joints are unbounded. A channel that is not a movable joint of the URDF, or a
    revolute/prismatic joint without ``lower``/``upper``, is an error naming the file and joint.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise InputDataError(f"URDF is not readable XML ({e})", path) from None
    joints = {j.get("name"): j for j in root.iter("joint")}
    lower, upper = [], []
    for name in channels:
        joint = joints.get(name)
        if joint is None or joint.get("type") in (None, "fixed", "floating", "planar"):
            movable = sorted(n for n, j in joints.items()
                             if j.get("type") in ("revolute", "prismatic", "continuous"))
            raise InputDataError(f"joint {name!r} of the campaign is not a movable joint of the "
                                 f"URDF (movable joints: {movable})", path)
        if joint.get("type") == "continuous":
            lower.append(-np.inf)
            upper.append(np.inf)
            continue
        limit = joint.find("limit")
        try:
            lo, hi = float(limit.get("lower")), float(limit.get("upper"))  # type: ignore[union-attr, arg-type]
        except (AttributeError, TypeError, ValueError):
            raise InputDataError(f"joint {name!r}: <limit> needs numeric lower and upper",
                                 path) from None
        if not lo <= hi:
            raise InputDataError(f"joint {name!r}: limit lower {lo} above upper {hi}", path)
        lower.append(lo)
        upper.append(hi)
    return JointLimits(np.array(lower), np.array(upper), "urdf")
