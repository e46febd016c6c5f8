"""The ``ordirl.proposal`` MCAP metadata record (``schemas/proposal_record.schema.json``).

MCAP metadata maps strings to strings, so numbers are written as ``repr`` of floats, ``z`` as a
JSON list, ``clipped`` as ``"true"``/``"false"`` and ``joint_limits`` (the position, velocity
and acceleration limits the motion was planned against, ``JointLimits.to_json``) as a JSON
object. :func:`parse_proposal_record` is the reader's side (``ordirl ingest`` needs only
``iteration``; ``ordirl check`` the time scaling and the limits).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ordirl_batch.errors import McapInputError, OrdirlError
from ordirl_batch.schemas import validate

RECORD_FORMAT = "1"


def episode_id(iteration: int, index: int) -> str:
    """Campaign-unique id of a proposal (the MCAP stem): ``it001_p00``."""
    return f"it{int(iteration):03d}_p{int(index):02d}"


@dataclass(frozen=True)
class ProposalRecord:
    """The parsed record of one proposal file."""

    episode_id: str
    iteration: int
    index: int
    z: tuple[float, ...]
    mu: float
    sigma: float
    kappa: float
    ucb: float
    model_hash: str
    mode: str
    clipped: bool
    believed_tier: int | None = None
    lambda_: float | None = None
    seed: int | None = None
    clipped_channels: tuple[str, ...] = ()
    limits: str | None = None
    time_scale: float | None = None  # the uniform slow-down applied (1: none)
    joint_limits: Mapping[str, Any] | None = None
    p_top: float | None = None  # probability of the top tier under the fitted model

    def to_metadata(self) -> dict[str, str]:
        """The string map written into the MCAP (validated against the schema)."""
        out = {
            "format_version": RECORD_FORMAT,
            "episode_id": self.episode_id,
            "iteration": str(self.iteration),
            "index": str(self.index),
            "z": json.dumps([float(v) for v in self.z]),
            "mu": repr(float(self.mu)),
            "sigma": repr(float(self.sigma)),
            "kappa": repr(float(self.kappa)),
            "ucb": repr(float(self.ucb)),
            "model_hash": self.model_hash,
            "mode": self.mode,
            "clipped": "true" if self.clipped else "false",
            "clipped_channels": json.dumps(list(self.clipped_channels)),
            "lambda": "" if self.lambda_ is None else repr(float(self.lambda_)),
        }
        if self.believed_tier is not None:
            out["believed_tier"] = str(self.believed_tier)
        if self.seed is not None:
            out["seed"] = str(self.seed)
        if self.limits is not None:
            out["limits"] = self.limits
        if self.time_scale is not None:
            out["time_scale"] = repr(float(self.time_scale))
        if self.joint_limits is not None:
            out["joint_limits"] = json.dumps(self.joint_limits)
        if self.p_top is not None:
            out["p_top"] = repr(float(self.p_top))
        validate(out, "proposal_record")
        return out


def parse_proposal_record(record: Mapping[str, str],
                          source: str | Path | None = None) -> ProposalRecord:
    """Check and parse an ``ordirl.proposal`` string map; a bad record is a
    :class:`McapInputError` naming the file and field."""
    record = dict(record)
    try:
        validate(record, "proposal_record", source)
    except OrdirlError as e:
        raise McapInputError(str(e)) from None
    field = "z"
    try:
        z = tuple(float(v) for v in json.loads(record["z"]))
        values = {}
        for field in ("mu", "sigma", "kappa", "ucb"):
            values[field] = float(record[field])
        field = "p_top"
        ptop = float(record["p_top"]) if record.get("p_top") else None
        field = "clipped_channels"
        channels: Sequence[str] = json.loads(record.get("clipped_channels", "[]"))
        field = "lambda"
        lam = float(record["lambda"]) if record.get("lambda") else None
        field = "time_scale"
        scale = float(record["time_scale"]) if "time_scale" in record else None
        field = "joint_limits"
        table = json.loads(record["joint_limits"]) if "joint_limits" in record else None
        if table is not None and not isinstance(table, dict):
            raise ValueError("not a JSON object")
    except (TypeError, ValueError) as e:
        raise McapInputError(f"ordirl.proposal record, field {field}: {e}", source) from None
    return ProposalRecord(
        episode_id=record["episode_id"], iteration=int(record["iteration"]),
        index=int(record["index"]), z=z, model_hash=record["model_hash"], mode=record["mode"],
        clipped=record["clipped"] == "true",
        believed_tier=int(record["believed_tier"]) if "believed_tier" in record else None,
        lambda_=lam, seed=int(record["seed"]) if "seed" in record else None,
        clipped_channels=tuple(str(c) for c in channels), limits=record.get("limits"),
        time_scale=scale, joint_limits=table, p_top=ptop, **values)
