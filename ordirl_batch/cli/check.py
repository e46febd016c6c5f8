"""``ordirl check FILE.mcap``: the pre-flight report of a proposal, before a robot runs it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ordirl_batch.cli.common import handles_errors, out
from ordirl_batch.cli.propose import (
    DemoMargin,
    MaxAcceleration,
    MaxVelocity,
    PositionLimit,
    StartTolerance,
)

File = Annotated[Path, typer.Argument(help="A proposal MCAP file.")]
Campaign = Annotated[Path | None, typer.Option(
    "--campaign", help="Campaign with the demonstrations (default: the one the file is in).")]
Urdf = Annotated[Path | None, typer.Option(
    "--urdf", help="Check against this URDF's limits instead of the recorded ones.")]


@handles_errors
def check_command(file: File, campaign: Campaign = None, urdf: Urdf = None,
                  max_velocity: MaxVelocity = None, max_acceleration: MaxAcceleration = None,
                  position_limit: PositionLimit = None, demo_margin: DemoMargin = 1.2,
                  start_tolerance: StartTolerance = 0.05) -> None:
    """Print the pre-flight report of FILE: duration, time scaling, peak velocity and
    acceleration per joint as a share of its limit, distance to the nearest demonstration,
    start offset, warnings. Limits are those the proposal was planned against unless given."""
    from ordirl_batch.errors import InputDataError
    from ordirl_batch.propose.check import check_file
    from ordirl_batch.propose.limits import LimitOptions, parse_positions, parse_values

    if not file.is_file():
        raise InputDataError("file not found", file)
    given = urdf is not None or max_velocity or max_acceleration or position_limit
    options = LimitOptions(
        max_velocity=parse_values(max_velocity or [], "--max-velocity"),
        max_acceleration=parse_values(max_acceleration or [], "--max-acceleration"),
        position=parse_positions(position_limit or []), demo_margin=demo_margin) if given else None
    report = check_file(file, campaign, urdf, options, start_tolerance)
    for line in report.lines():
        out.print(line, soft_wrap=True, markup=False)
