"""``ordirl propose``: the next batch of trajectories to run, by UCB in the latent space."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cli.common import handles_errors, out

CampaignDir = Annotated[Path, typer.Option("--campaign", help="Campaign directory.")]
Mode = Annotated[str, typer.Option("--mode", help="exploit (kappa = 2) or explore (Eq. 8).")]
Kappa = Annotated[float | None, typer.Option("--kappa", help="A fixed kappa (with exploit).")]
LAMBDA_HELP_DEFAULT = 0.1  # = propose.config.DEFAULT_LAMBDA (not imported: --help stays torch-free)
Lambda = Annotated[float | None, typer.Option(
    "--lambda", help="Eq. 8 interval width, share of the search box span (explore only; "
                     f"default {LAMBDA_HELP_DEFAULT}).")]
N = Annotated[int, typer.Option("--n", help="Proposals in the batch.")]
Seed = Annotated[int, typer.Option("--seed", help="Random seed (same seed, same batch).")]
Urdf = Annotated[Path | None, typer.Option("--urdf", help="URDF with the joint limits.")]


@handles_errors
def propose_command(campaign: CampaignDir = Path("campaign"), mode: Mode = "exploit",
                    kappa: Kappa = None, lambda_: Lambda = None, n: N = 5, seed: Seed = 0,
                    urdf: Urdf = None) -> None:
    """Choose --n latent points by UCB, decode them to trajectories and write them as MCAP."""
    import torch

    from ordirl_batch.errors import InputDataError
    from ordirl_batch.propose.config import DEFAULT_LAMBDA, ProposeConfig
    from ordirl_batch.propose.stage import propose

    torch.set_num_threads(1)  # small matrices: threads only add overhead
    if lambda_ is not None and mode != "explore":
        raise InputDataError(f"--lambda {lambda_} applies to --mode explore only "
                             f"(the variable kappa of Eq. 8), not --mode {mode}")
    config = ProposeConfig(mode=mode, kappa=kappa,
                           lambda_=DEFAULT_LAMBDA if lambda_ is None else lambda_, n=n,
                           seed=seed, urdf=urdf)
    report = propose(campaign, config)
    out.print(f"iteration {report.iteration} ({report.mode}): {len(report.proposals)} proposals "
              f"in {report.directory} ({report.elapsed_s:.1f} s)", soft_wrap=True)
    for p in report.proposals:
        z = ", ".join(f"{v:+.3f}" for v in p.z)
        flag = "  clipped" if p.clipped else ""
        out.print(f"  {p.episode_id}  z=({z})  mu={p.mu:.3f}  sigma={p.sigma:.3f}  "
                  f"kappa={p.kappa:.2f}  ucb={p.ucb:.3f}  likely {p.believed_tier}{flag}",
                  soft_wrap=True)
    out.print(f"joint limits: {report.limits_source}; fill in {report.labels_template} after "
              f"the runs, then `ordirl ingest`", soft_wrap=True)
