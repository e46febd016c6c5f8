"""``ordirl propose``: the next batch of trajectories to run, by UCB in the latent space."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ordirl_batch.cli.common import WAIT_DEFAULT, Wait, handles_errors, out
from ordirl_batch.constants import DEFAULT_EXPLORE, DEFAULT_LAMBDA, EXPLORE_RULES

CampaignDir = Annotated[Path, typer.Option("--campaign", help="Campaign directory.")]
Mode = Annotated[str, typer.Option(
    "--mode", help="top: the --n mixtures of the best episodes most probably top tier, each "
                   "scored where its execution lands, none a repeat; best: the same, for the "
                   "one trajectory the model believes best "
                   "(use with --n 1); exploit: UCB with kappa = 2; explore: UCB with the "
                   "variable kappa of Eq. 8.")]
Kappa = Annotated[float | None, typer.Option("--kappa", help="A fixed kappa (with exploit).")]
MODE_HELP_DEFAULT = "top"  # = propose.config.DEFAULT_MODE (not imported: --help stays torch-free)
Lambda = Annotated[float | None, typer.Option(
    "--lambda", help="Eq. 8 interval width, share of the search box span (explore only; "
                     f"default {DEFAULT_LAMBDA}).")]
ExploreRule = Annotated[str | None, typer.Option(
    "--explore-rule", help="How --mode explore chooses, each candidate scored where its "
                           "execution lands: maximin, the points farthest from every labelled "
                           "one (fills the latent space); bald, the points whose tier label tells "
                           "the reward model most; variance, the most uncertain reward; eq8, the "
                           "paper's UCB with the variable kappa of Eq. 8 "
                           f"(default {DEFAULT_EXPLORE}).")]
N = Annotated[int, typer.Option("--n", help="Proposals in the batch.")]
Seed = Annotated[int, typer.Option("--seed", help="Random seed (same seed, same batch).")]
Urdf = Annotated[Path | None, typer.Option(
    "--urdf", help="URDF with the joint limits (<limit lower upper velocity>).")]
ControllerTopic = Annotated[list[str] | None, typer.Option(
    "--controller-topic", help="JointTrajectory topic (default "
    "/joint_trajectory_controller/joint_trajectory); once per recorded topic on a multi-arm "
    "campaign, in the campaign's topic order.")]
StrictLimits = Annotated[bool, typer.Option(
    "--strict-limits", help="Refuse a proposal that would have to be slowed down or clipped.")]
StopAtRest = Annotated[bool, typer.Option(
    "--stop-at-rest", help="End every proposal at rest: each joint brakes from the path's last "
    "velocity within its acceleration limit (joint_trajectory_controller from Iron on refuses a "
    "trajectory that ends moving). The end pose moves on by v T / 2 per joint (T: the stop's "
    "time); a path ending too close to a position limit is slowed down until its stop fits. "
    "Joint campaigns only.")]
MaxVelocity = Annotated[list[str] | None, typer.Option(
    "--max-velocity", help="Velocity limit, all joints (V) or one (JOINT=V); repeatable; wins "
    "over the URDF.")]
MaxAcceleration = Annotated[list[str] | None, typer.Option(
    "--max-acceleration", help="Acceleration limit, all joints (A) or one (JOINT=A); "
    "repeatable. Default: the demonstrations' peak times --demo-margin.")]
PositionLimit = Annotated[list[str] | None, typer.Option(
    "--position-limit", help="Position limits of one joint, JOINT=LOWER:UPPER; repeatable.")]
DemoMargin = Annotated[float, typer.Option(
    "--demo-margin", help="Factor on the demonstrations' peak velocity / acceleration for a "
    "limit neither the URDF nor an option gives.")]
StartTolerance = Annotated[float, typer.Option(
    "--start-tolerance", help="Warn when a proposal starts farther than this (joint units) "
    "from every demonstration's start.")]
DEMO_MARGIN_HELP_DEFAULT = 1.2  # = propose.limits.DEFAULT_DEMO_MARGIN (--help stays torch-free)
START_TOLERANCE_HELP_DEFAULT = 0.05  # = propose.preflight.DEFAULT_START_TOLERANCE


@handles_errors
def propose_command(campaign: CampaignDir = Path("campaign"), mode: Mode = MODE_HELP_DEFAULT,
                    kappa: Kappa = None, lambda_: Lambda = None,
                    explore_rule: ExploreRule = None, n: N = 5, seed: Seed = 0,
                    urdf: Urdf = None, controller_topic: ControllerTopic = None,
                    strict_limits: StrictLimits = False, stop_at_rest: StopAtRest = False,
                    max_velocity: MaxVelocity = None,
                    max_acceleration: MaxAcceleration = None,
                    position_limit: PositionLimit = None,
                    demo_margin: DemoMargin = DEMO_MARGIN_HELP_DEFAULT,
                    start_tolerance: StartTolerance = START_TOLERANCE_HELP_DEFAULT,
                    wait: Wait = WAIT_DEFAULT) -> None:
    """Choose --n proposals (--mode top by default, or UCB) and write them as MCAP trajectories.

    Each proposal is a JointState bag, a JointTrajectory for joint_trajectory_controller and a
    CSV, slowed down uniformly where a velocity or acceleration limit would be exceeded; its
    pre-flight report is printed and stored in the batch manifest.
    """
    from ordirl_batch.errors import InputDataError
    from ordirl_batch.propose.config import ProposeConfig
    from ordirl_batch.propose.limits import LimitOptions, parse_positions, parse_values
    from ordirl_batch.propose.motion import ExecutionOptions
    from ordirl_batch.propose.stage import propose

    if lambda_ is not None and mode != "explore":
        raise InputDataError(f"--lambda {lambda_} applies to --mode explore only "
                             f"(the variable kappa of Eq. 8), not --mode {mode}")
    if explore_rule is not None and mode != "explore":
        raise InputDataError(f"--explore-rule {explore_rule} applies to --mode explore only, "
                             f"not --mode {mode}")
    rule = DEFAULT_EXPLORE if explore_rule is None else explore_rule
    if rule not in EXPLORE_RULES:
        raise InputDataError(f"--explore-rule must be one of {', '.join(EXPLORE_RULES)}, "
                             f"got {rule!r}")
    if lambda_ is not None and rule != "eq8":
        raise InputDataError(f"--lambda {lambda_} is the interval width of Eq. 8: it goes with "
                             f"--explore-rule eq8, not {rule}")
    limits = LimitOptions(max_velocity=parse_values(max_velocity or [], "--max-velocity"),
                          max_acceleration=parse_values(max_acceleration or [],
                                                        "--max-acceleration"),
                          position=parse_positions(position_limit or []),
                          demo_margin=demo_margin)
    execution = ExecutionOptions(controller_topics=tuple(controller_topic or ()), limits=limits,
                                 strict=strict_limits, start_tolerance=start_tolerance,
                                 stop_at_rest=stop_at_rest)
    config = ProposeConfig(mode=mode, kappa=kappa, explore=rule,
                           lambda_=DEFAULT_LAMBDA if lambda_ is None else lambda_, n=n,
                           seed=seed, urdf=urdf, execution=execution)
    report = propose(campaign, config, wait=wait)
    out.print(f"iteration {report.iteration} ({report.mode}): {len(report.proposals)} proposals "
              f"in {report.directory} ({report.elapsed_s:.1f} s)", soft_wrap=True)
    for p in report.proposals:
        z = ", ".join(f"{v:+.3f}" for v in p.z)
        flag = "  clipped" if p.clipped else ""
        scores = (f"kappa={p.kappa:.2f}  ucb={p.ucb:.3f}  " if report.mode in ("exploit", "explore")
                  else "")
        top = "" if p.p_top is None else f"  p(top tier)={p.p_top:.2f}"
        out.print(f"  {p.episode_id}  z=({z})  mu={p.mu:.3f}  sigma={p.sigma:.3f}  "
                  f"{scores}likely {p.believed_tier}{top}{flag}", soft_wrap=True)
    out.print("pre-flight (peak per joint, share of its limit; ! within 10% of it):",
              soft_wrap=True)
    for p in report.proposals:
        for line in p.preflight.lines() if p.preflight is not None else ():
            out.print(f"  {line}", soft_wrap=True, markup=False)
    out.print(f"joint limits: {report.limits_source}; fill in {report.labels_template} after "
              f"the runs, then `ordirl ingest`", soft_wrap=True)
