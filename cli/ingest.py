"""``ordirl ingest``: MCAP demonstrations + tier labels -> campaign dataset (ProMP weights)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cli.common import handles_errors, out, warn
from ordirl_batch.ingest import IngestConfig, IngestReport, ingest
from ordirl_batch.io.mcap_chunks import DEFAULT_MAX_CHUNK_BYTES


@handles_errors
def ingest_command(
    logs: Annotated[list[Path], typer.Argument(help=".mcap files or folders of them.")],
    labels: Annotated[Path | None, typer.Option(
        "--labels", help="labels table (.csv or .parquet): episode_id,tier[,rater,note].")] = None,
    campaign: Annotated[Path, typer.Option(help="campaign directory.")] = Path("campaign"),
    topic: Annotated[str | None, typer.Option(
        help="topic to read (default: found by schema name).")] = None,
    tiers: Annotated[str | None, typer.Option(
        help="tier names, worst to best, comma separated (e.g. bad,medium,good).")] = None,
    n_tiers: Annotated[int | None, typer.Option(
        "--n-tiers", help="integer tiers 0..C-1 (default 3, when --tiers is not given).")] = None,
    n_basis: Annotated[int | None, typer.Option(
        "--n-basis", help="ProMP basis functions per degree of freedom (default 12).")] = None,
    align: Annotated[str | None, typer.Option(
        help="time alignment: phase (linear normalisation) or dtw.")] = None,
    workers: Annotated[int, typer.Option(help="processes reading files.")] = 2,
    progress: Annotated[bool, typer.Option(help="progress bar on stderr.")] = True,
    engine: Annotated[str, typer.Option(
        help="where files are read: local (a process pool of --workers) or ray (Ray tasks; "
             "needs pip install 'ordirl-batch[ray]').")] = "local",
    ray_address: Annotated[str | None, typer.Option(
        "--ray-address", help="an existing Ray cluster (e.g. ray://head:10001 or auto) for "
                              "--engine ray; default: start a local Ray with this machine's "
                              "cores, stopped afterwards.")] = None,
    max_chunk_mb: Annotated[float, typer.Option(
        "--max-chunk-mb", help="largest MCAP chunk accepted, uncompressed, MiB (bounds "
                               "memory).")] = DEFAULT_MAX_CHUNK_BYTES / 2**20,
) -> None:
    """Read demonstrations and their tier labels into the campaign (re-running changes nothing)."""
    config = IngestConfig(
        tiers=None if tiers is None else tuple(tiers.split(",")), n_tiers=n_tiers,
        n_basis=n_basis, align=align, topic=topic, workers=workers, progress=progress,
        engine=engine, ray_address=ray_address, max_chunk_mb=max_chunk_mb)
    report = ingest(logs, labels, campaign, config)
    for w in report.warnings:
        warn(w)
    _print_report(report)


def _print_report(r: IngestReport) -> None:
    def say(text: str) -> None:
        out.print(text, soft_wrap=True, markup=False)  # one item a line, at any width

    if r.topic_note:
        say(f"topic: {r.topic_note}")
    say(f"{r.n_files} file(s): {r.n_new} new, {r.n_unchanged} already in the campaign")
    for eid, old, new in r.label_updates:
        say(f"label updated: {eid}: {old or 'unlabelled'} -> {new}")
    tiers = ", ".join(f"{t}: {n}" for t, n in r.per_tier.items())
    say(f"{r.n_episodes} episode(s) in {r.campaign_dir} ({tiers}; unlabelled: "
        f"{r.n_unlabelled}; partial: {r.n_partial})")
    if r.worst_rmse is not None:
        say(f"worst reconstruction RMSE: {r.worst_rmse[1]:.4g} ({r.worst_rmse[0]})")
    if not r.written:
        say("nothing changed")
