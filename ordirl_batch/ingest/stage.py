"""``ingest``: MCAP demos + tier labels -> aligned trajectories -> ProMP weights (Eq. 9).

Recordings (loose ``.mcap`` files and rosbag2 folders, ``ingest.discover``) become episodes,
whole or cut by a segments table (``ingest.segments``). Everything is checked before anything is
written: a bad file or label leaves the campaign as it was. Re-running with the same inputs
changes nothing (the files are not even rewritten); new episodes are appended; a changed label
updates its row; a changed recording (or segment) under a known id is an error.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import polars as pl

from ordirl_batch import promp
from ordirl_batch.campaign import (
    Campaign,
    Manifest,
    TopicLayout,
    dataset_dtypes,
    empty_dataset,
    writes_campaign,
)
from ordirl_batch.constants import DEFAULT_N_BASIS, LABEL_METADATA, PROPOSAL_METADATA
from ordirl_batch.errors import CampaignError, InputDataError, LabelError, McapInputError
from ordirl_batch.ingest.align import dtw_align
from ordirl_batch.ingest.checks import fit_warnings, rate_warnings
from ordirl_batch.ingest.config import IngestConfig, IngestReport
from ordirl_batch.ingest.discover import Source, discover_sources
from ordirl_batch.ingest.episode import (
    EpisodeData,
    EpisodeSpec,
    EpisodeTask,
    process_task,
    reorder_channels,
)
from ordirl_batch.ingest.pool import Teardown, map_files
from ordirl_batch.ingest.segments import match_sources, read_segments, segment_labels
from ordirl_batch.io.labels import (
    Label,
    check_tiers,
    label_from_metadata,
    merge_metadata_label,
    read_labels,
)
from ordirl_batch.promp import DEFAULT_N_PHASE

DEFAULT_N_TIERS = 3
MAX_ITERATION = 10**9  # far beyond any campaign; well inside the dataset's Int64 column


def episode_tasks(sources: Sequence[Source], segments: str | Path | None,
                  table: dict[str, Label]) -> tuple[list[EpisodeTask], dict[str, Label]]:
    """One task per recording, or per row of the segments table for the recordings it names;
    the labels table with the segments' tiers merged in."""
    if segments is None:
        return [EpisodeTask(s.episode_id, s) for s in sources], table
    rows = read_segments(segments)
    by_source = match_sources(rows, list(sources), segments)
    tasks: list[EpisodeTask] = []
    for src in sources:
        cut = by_source.get(src.episode_id)
        if cut is None:
            tasks.append(EpisodeTask(src.episode_id, src))
        else:
            tasks += [EpisodeTask(r.episode_id, src, (r.start_s, r.end_s), r.origin)
                      for r in sorted(cut, key=lambda r: r.start_s)]
    ids: dict[str, EpisodeTask] = {}
    for t in tasks:
        if t.episode_id in ids:
            other = ids[t.episode_id]
            raise InputDataError(f"two episodes with the same id {t.episode_id!r}: "
                                 f"{other.origin or other.source.path} and "
                                 f"{t.origin or t.source.path}")
        ids[t.episode_id] = t
    return sorted(tasks, key=lambda t: t.episode_id), segment_labels(rows, table)


def _same_or_error(name: str, asked: object, stored: object, campaign: Campaign) -> None:
    if asked is not None and asked != stored:
        raise CampaignError(f"campaign has {name} {stored!r}, but {asked!r} was asked for "
                            "(use a new --campaign to change it)", campaign.manifest_path)


def _topics_of(layout: Sequence[TopicLayout]) -> str:
    return ", ".join(f"{e.topic} ({e.schema_name})" for e in layout)


def _check_batch(eps: Sequence[EpisodeData], manifest: Manifest) -> list[EpisodeData]:
    want = [(e.topic, e.schema_name) for e in manifest.layout]
    out = []
    for ep in eps:
        if [(e.topic, e.schema_name) for e in ep.layout] != want:
            raise McapInputError(f"reads {_topics_of(ep.layout)} but the campaign reads "
                                 f"{_topics_of(manifest.layout)}", ep.source)
        out.append(reorder_channels(ep, manifest.channels))
    return out


def _unnamed_channels(manifest: Manifest) -> tuple[str, ...] | None:
    """The names the campaign gave to joints of topics with empty name arrays (None: none)."""
    names = tuple(c for e in manifest.layout if not e.names for c in e.channels)
    return names or None


def _episode_label(ep: EpisodeData, table: dict[str, Label]) -> Label | None:
    record = ep.metadata.get(LABEL_METADATA)
    meta = None if record is None else label_from_metadata(ep.episode_id, record, ep.source)
    return merge_metadata_label(table.get(ep.episode_id), meta)


def _iteration(ep: EpisodeData) -> int:
    record = ep.metadata.get(PROPOSAL_METADATA)
    if record is None or "iteration" not in record:
        return 0
    try:
        value = int(str(record["iteration"]))
    except ValueError:
        raise McapInputError(f"{PROPOSAL_METADATA} record: field iteration is "
                             f"{record['iteration']!r}, not an integer", ep.source) from None
    if not 0 <= value <= MAX_ITERATION:
        raise McapInputError(f"{PROPOSAL_METADATA} record: field iteration is {value}, outside "
                             f"0..{MAX_ITERATION}", ep.source)
    return value


def _new_rows(eps: list[EpisodeData], labels: list[Label | None], manifest: Manifest,
              reference: np.ndarray | None, config: IngestConfig,
              warnings: list[str]) -> pl.DataFrame:
    """Align (DTW if asked) and fit all new episodes in one solve; one row each. Fits that miss
    the motion add a line to ``warnings``."""
    Y = np.stack([ep.aligned for ep in eps])  # (N, n_phase, d)
    if manifest.align == "dtw":
        # The campaign's fixed reference and its own scale: the same file warps the same way
        # whichever batch it arrives in.
        Y = np.stack([dtw_align(y, reference, window=config.dtw_window) for y in Y])
    W = promp.fit_weights(Y, manifest.n_basis, ridge=config.ridge)  # Eq. (9), (N, d * B)
    Y_hat = promp.trajectory(W, manifest.n_basis, Y.shape[2], n_steps=Y.shape[1])
    rmse = np.sqrt(np.mean((Y_hat - Y) ** 2, axis=(1, 2)))  # promp.reconstruction_rmse
    warnings += fit_warnings([ep.episode_id for ep in eps], [ep.source for ep in eps], Y, W,
                             manifest.n_basis, config.ridge, min_span=config.still_range,
                             Y_hat=Y_hat)
    return pl.DataFrame({
        "episode_id": [ep.episode_id for ep in eps],
        "source": [ep.source for ep in eps],
        "sha256": [ep.sha256 for ep in eps],
        "tier": [None if lb is None else lb.tier for lb in labels],
        "rater": [None if lb is None else lb.rater for lb in labels],
        "note": [None if lb is None else lb.note for lb in labels],
        "iteration": [_iteration(ep) for ep in eps],
        "duration_s": [ep.duration_s for ep in eps],
        "n_samples": [ep.n_samples for ep in eps],
        "rate_hz": [ep.rate_hz for ep in eps],
        "weights": W,
        "recon_rmse": rmse,
        "partial": [ep.partial for ep in eps],
        "pos_min": np.stack([ep.pos_min for ep in eps]),
        "pos_max": np.stack([ep.pos_max for ep in eps]),
    }, schema=dataset_dtypes(manifest))


def _update_labels(old: pl.DataFrame, table: dict[str, Label]) -> tuple[pl.DataFrame, list]:
    """Apply the table's labels to existing rows; returns the frame and the tier changes."""
    tiers, raters, notes, changes = [], [], [], []
    for eid, tier, rater, note in old.select("episode_id", "tier", "rater", "note").iter_rows():
        lb = table.get(eid)
        if lb is not None and lb.tier is not None:
            if lb.tier != tier:
                changes.append((eid, tier, lb.tier))
            tier, rater, note = lb.tier, lb.rater, lb.note
        tiers.append(tier)
        raters.append(rater)
        notes.append(note)
    dtype = old.schema["tier"]
    out = old.with_columns(pl.Series("tier", tiers, dtype=dtype),
                           pl.Series("rater", raters, dtype=pl.String),
                           pl.Series("note", notes, dtype=pl.String))
    return out, changes


def _grouped(eps: Sequence[EpisodeData], lines_of) -> tuple[str, ...]:
    """Per-episode lines, one line per distinct text (``source: text``, or the text and the
    episodes it applies to)."""
    by_text: dict[str, list[EpisodeData]] = {}
    for ep in eps:
        for text in lines_of(ep):
            by_text.setdefault(text, []).append(ep)
    out = []
    for text, group in by_text.items():
        if len(group) == 1:
            out.append(f"{group[0].source}: {text}")
        else:
            ids = ", ".join(ep.episode_id for ep in group[:5]) + (", ..." if len(group) > 5
                                                                 else "")
            out.append(f"{text} ({len(group)} episodes: {ids})")
    return tuple(out)


def _check_options(config: IngestConfig, manifest: Manifest, camp: Campaign) -> None:
    _same_or_error("tiers", config.requested_tiers(), manifest.tiers, camp)
    for name in ("n_basis", "n_phase", "align"):
        _same_or_error(name, getattr(config, name), getattr(manifest, name), camp)
    topics = tuple(e.topic for e in manifest.layout)
    if config.topics is not None and tuple(config.topics) != topics:
        raise CampaignError(f"campaign reads topic(s) {', '.join(topics)}, but "
                            f"{', '.join(config.topics)} was asked for (use a new --campaign to "
                            "change it)", camp.manifest_path)
    joints = _unnamed_channels(manifest)
    if config.joints is not None and tuple(config.joints) != joints:
        raise CampaignError(f"campaign names its unnamed joints {list(joints or ())}, but "
                            f"--joints {','.join(config.joints)} was asked for",
                            camp.manifest_path)


@writes_campaign("ingest", create=True)
def ingest(paths: Sequence[str | Path], labels: str | Path | None, campaign_dir: str | Path,
           config: IngestConfig | None = None, segments: str | Path | None = None
           ) -> IngestReport:
    """Ingest MCAP demonstrations into a campaign (see module docstring); holds the campaign
    lock throughout (keyword ``wait``: seconds to wait for another writer).

    Args:
        paths: ``.mcap`` files, rosbag2 folders, or folders holding them (searched recursively).
        labels: the labels table (``.csv``/``.parquet``) or None.
        campaign_dir: the campaign directory (created if missing).
        config: options.
        segments: the segments table (``--episodes``): episodes cut out of long recordings.
    """
    config = config or IngestConfig()
    camp = Campaign(campaign_dir)
    sources = discover_sources(paths)
    table = read_labels(labels) if labels is not None else {}
    tasks, table = episode_tasks(sources, segments, table)
    manifest = camp.read_manifest() if camp.exists() else None
    old = camp.read_dataset(manifest) if manifest and camp.dataset_path.is_file() else None
    if manifest is not None:
        _check_options(config, manifest, camp)
        tiers = manifest.tiers
    else:
        tiers = config.requested_tiers() or tuple(str(i) for i in range(DEFAULT_N_TIERS))
    check_tiers(table, tiers)

    # Which episodes are new, which are known; a known id with other bytes is an error.
    known = {} if old is None else dict(zip(old["episode_id"], old["sha256"], strict=True))
    new_tasks = []
    for t in tasks:
        if t.episode_id in known:
            if t.sha256() != known[t.episode_id]:
                what = "recording or segment" if t.window else "contents"
                raise CampaignError(f"{what} changed under the existing episode id "
                                    f"{t.episode_id!r} (rename it to add it as a new episode)",
                                    t.origin or t.source.path)
        else:
            new_tasks.append(t)
    there = set(known) | {t.episode_id for t in tasks}
    for eid, lb in table.items():
        if eid not in there:
            raise LabelError(f"{lb.origin}: label for episode {eid!r}, which is neither among "
                             "the given files nor in the campaign")

    n_basis = (manifest.n_basis if manifest else config.n_basis) or DEFAULT_N_BASIS
    n_phase = (manifest.n_phase if manifest else config.n_phase) or DEFAULT_N_PHASE
    spec = EpisodeSpec(
        topics=tuple(e.topic for e in manifest.layout) if manifest else config.topics,
        joints=_unnamed_channels(manifest) if manifest else config.joints,
        n_phase=n_phase, n_basis=n_basis, rel_threshold=config.rel_threshold,
        min_samples=config.min_samples, still_range=config.still_range,
        allow_still=config.allow_still, max_chunk_bytes=config.max_chunk_bytes)
    stats: dict = {}
    teardown = Teardown()  # the engine's stop runs beside the fit and the write below
    try:
        eps = map_files(process_task, new_tasks, spec, workers=config.workers,
                        progress=config.progress, engine=config.engine,
                        ray_address=config.ray_address, stats=stats, teardown=teardown)
        note = None
        if manifest is None:
            first = eps[0]
            manifest = Manifest(tiers=tiers, channels=first.channels, topic=first.topic,
                                schema_name=first.schema_name, n_basis=n_basis, n_phase=n_phase,
                                align=config.align or "phase", channel_layout=first.layout)
            note = first.topic_note
        eps = _check_batch(eps, manifest)
        ep_labels = [_episode_label(ep, table) for ep in eps]
        check_tiers({lb.episode_id: lb for lb in ep_labels if lb is not None}, tiers)

        base = empty_dataset(manifest) if old is None else old
        base, changes = _update_labels(base, table)
        fit_lines: list[str] = []
        if eps:
            reference = None
            if manifest.align == "dtw":
                if manifest.dtw_reference is None:  # the first DTW ingest fixes the reference
                    w0 = (old["weights"][0].to_numpy() if old is not None and old.height else
                          promp.fit_weights(eps[0].aligned[None], n_basis, ridge=config.ridge)[0])
                    manifest = manifest.replace(dtw_reference=tuple(w0))
                reference = promp.trajectory(np.asarray(manifest.dtw_reference), n_basis,
                                             manifest.n_dofs, n_steps=n_phase)[0]
            df = pl.concat([base, _new_rows(eps, ep_labels, manifest, reference, config,
                                            fit_lines)])
        else:
            df = base
        written = old is None or bool(eps) or not df.equals(old)
        if written:
            camp.write(manifest, df)
        warnings = (
            *(f"{ep.source}: truncated MCAP file, recovered {ep.n_samples} messages "
              "(episode marked partial)" for ep in eps if ep.partial),
            *_grouped(eps, lambda ep: ep.warnings),
            *fit_lines,
            *rate_warnings([ep.episode_id for ep in eps], [ep.source for ep in eps],
                           [ep.rate_hz for ep in eps],
                           [] if old is None else old["rate_hz"].to_list()),
        )
        report = _report(camp, df, manifest, len(tasks), len(eps), changes, warnings, note,
                         written, _grouped(eps, lambda ep: ep.clock_notes), len(sources))
    except BaseException:
        teardown.join(stats, quiet=True)  # the error in flight is the one to report
        raise
    teardown.join(stats)
    return dataclasses.replace(report, engine_note=_engine_note(stats))


def _engine_note(stats: dict) -> str | None:
    """One line on what the Ray engine cost besides the work (None for the local engine)."""
    if "ray_cpus" not in stats:
        return None
    tasks = f"{stats['tasks']} task(s) on {stats['ray_cpus']} CPU(s)"
    waited = (f" (waited for {stats['teardown_wait_s']:.2f} s of it, the rest beside the fit "
              "and the write)" if "teardown_wait_s" in stats else "")
    first = (f"; first results {stats['first_result_s']:.2f} s after the tasks were submitted"
             if "first_result_s" in stats else "")
    if "ray_start_s" in stats:
        return (f"ray, {tasks}; a local Ray started in {stats['ray_start_s']:.2f} s and stopped "
                f"in {stats.get('ray_stop_s', float('nan')):.2f} s{waited}{first}")
    if "ray_connect_s" in stats:
        return (f"ray, {tasks}; connected in {stats['ray_connect_s']:.2f} s, disconnected in "
                f"{stats.get('ray_disconnect_s', float('nan')):.2f} s{waited}{first}")
    return f"ray, {tasks}; the Ray already running in this process"


def _report(camp: Campaign, df: pl.DataFrame, manifest: Manifest, n_files: int, n_new: int,
            changes: list, warnings: tuple[str, ...], note: str | None,
            written: bool, clock_notes: tuple[str, ...] = (),
            n_recordings: int = 0) -> IngestReport:
    counts = df["tier"].value_counts()
    per_tier = {t: 0 for t in manifest.tiers}
    for tier, n in counts.iter_rows():
        if tier is not None:
            per_tier[tier] = int(n)
    worst = None
    if df.height:
        i = int(df["recon_rmse"].arg_max())
        worst = (df["episode_id"][i], float(df["recon_rmse"][i]))
    return IngestReport(
        campaign_dir=camp.root, n_files=n_files, n_new=n_new, n_unchanged=n_files - n_new,
        n_episodes=df.height, per_tier=per_tier, n_unlabelled=int(df["tier"].null_count()),
        n_partial=int(df["partial"].sum()), worst_rmse=worst, topic=manifest.topic,
        topic_note=note, label_updates=tuple(changes), warnings=warnings, written=written,
        topics=tuple(e.topic for e in manifest.layout), clock_notes=clock_notes,
        n_recordings=n_recordings or n_files)
