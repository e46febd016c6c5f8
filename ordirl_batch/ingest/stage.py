"""``ingest``: MCAP demos + tier labels -> aligned trajectories -> ProMP weights (Eq. 9).

Everything is checked before anything is written: a bad file or label leaves the campaign as it
was. Re-running with the same inputs changes nothing (the files are not even rewritten); new
files are appended; a changed label updates its row; a changed file under a known id is an error.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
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
)
from ordirl_batch.constants import DEFAULT_N_BASIS, LABEL_METADATA, PROPOSAL_METADATA
from ordirl_batch.errors import CampaignError, InputDataError, LabelError, McapInputError
from ordirl_batch.ingest.align import dtw_align
from ordirl_batch.ingest.config import IngestConfig, IngestReport
from ordirl_batch.ingest.episode import (
    EpisodeData,
    EpisodeSpec,
    process_file,
    reorder_channels,
    sha256_file,
)
from ordirl_batch.ingest.pool import map_files
from ordirl_batch.io.labels import (
    Label,
    check_tiers,
    label_from_metadata,
    merge_metadata_label,
    read_labels,
)
from ordirl_batch.promp import DEFAULT_N_PHASE

DEFAULT_N_TIERS = 3


def discover_files(paths: Iterable[str | Path]) -> list[Path]:
    """``.mcap`` files named directly or found in folders (not recursive), unique episode ids."""
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(q for q in p.glob("*.mcap") if q.is_file())
            if not found:
                raise McapInputError("folder holds no .mcap files", p)
            files += found
        elif p.is_file():
            files.append(p)
        else:
            raise McapInputError("no such file or folder", p)
    by_id: dict[str, Path] = {}
    for f in files:
        other = by_id.get(f.stem)
        if other is not None and other.resolve() != f.resolve():
            raise InputDataError(f"two files with the same episode id {f.stem!r}: {other} and {f}")
        by_id[f.stem] = f
    if not by_id:
        raise McapInputError("no MCAP files given")
    return sorted(by_id.values(), key=lambda f: f.stem)


def _same_or_error(name: str, asked: object, stored: object, campaign: Campaign) -> None:
    if asked is not None and asked != stored:
        raise CampaignError(f"campaign has {name} {stored!r}, but {asked!r} was asked for "
                            "(use a new --campaign to change it)", campaign.manifest_path)


def _check_batch(eps: Sequence[EpisodeData], topic: str, schema: str,
                 channels: tuple[str, ...]) -> list[EpisodeData]:
    out = []
    for ep in eps:
        if ep.topic != topic or ep.schema_name != schema:
            raise McapInputError(f"reads {ep.topic} ({ep.schema_name}) but the campaign reads "
                                 f"{topic} ({schema})", ep.source)
        out.append(reorder_channels(ep, channels))
    return out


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
    if value < 0:
        raise McapInputError(f"{PROPOSAL_METADATA} record: field iteration is {value} < 0",
                             ep.source)
    return value


def _new_rows(eps: list[EpisodeData], labels: list[Label | None], manifest: Manifest,
              reference: np.ndarray | None, config: IngestConfig) -> pl.DataFrame:
    """Align (DTW if asked) and fit all new episodes in one solve; one row each."""
    Y = np.stack([ep.aligned for ep in eps])  # (N, n_phase, d)
    if manifest.align == "dtw":
        # The campaign's fixed reference and its own scale: the same file warps the same way
        # whichever batch it arrives in.
        Y = np.stack([dtw_align(y, reference, window=config.dtw_window) for y in Y])
    W = promp.fit_weights(Y, manifest.n_basis, ridge=config.ridge)  # Eq. (9), (N, d * B)
    rmse = promp.reconstruction_rmse(Y, W, manifest.n_basis)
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


def ingest(paths: Sequence[str | Path], labels: str | Path | None, campaign_dir: str | Path,
           config: IngestConfig | None = None) -> IngestReport:
    """Ingest MCAP demonstrations into a campaign (see module docstring).

    Args:
        paths: ``.mcap`` files or folders of them.
        labels: the labels table (``.csv``/``.parquet``) or None.
        campaign_dir: the campaign directory (created if missing).
        config: options.
    """
    config = config or IngestConfig()
    camp = Campaign(campaign_dir)
    files = discover_files(paths)
    table = read_labels(labels) if labels is not None else {}
    manifest = camp.read_manifest() if camp.exists() else None
    old = camp.read_dataset(manifest) if manifest and camp.dataset_path.is_file() else None
    if manifest is not None:
        _same_or_error("tiers", config.requested_tiers(), manifest.tiers, camp)
        for name in ("n_basis", "n_phase", "align", "topic"):
            _same_or_error(name, getattr(config, name), getattr(manifest, name), camp)
        tiers = manifest.tiers
    else:
        tiers = config.requested_tiers() or tuple(str(i) for i in range(DEFAULT_N_TIERS))
    check_tiers(table, tiers)

    # Which files are new, which are known; a known id with other bytes is an error.
    known = {} if old is None else dict(zip(old["episode_id"], old["sha256"], strict=True))
    new_files = []
    for f in files:
        if f.stem in known:
            if sha256_file(f) != known[f.stem]:
                raise CampaignError(f"contents changed under the existing episode id {f.stem!r} "
                                    "(rename the file to add it as a new episode)", f)
        else:
            new_files.append(f)
    there = set(known) | {f.stem for f in files}
    for eid, lb in table.items():
        if eid not in there:
            raise LabelError(f"{lb.origin}: label for episode {eid!r}, which is neither among "
                             "the given files nor in the campaign")

    n_basis = (manifest.n_basis if manifest else config.n_basis) or DEFAULT_N_BASIS
    n_phase = (manifest.n_phase if manifest else config.n_phase) or DEFAULT_N_PHASE
    spec = EpisodeSpec(topic=manifest.topic if manifest else config.topic, n_phase=n_phase,
                       n_basis=n_basis, rel_threshold=config.rel_threshold,
                       min_samples=config.min_samples, max_chunk_bytes=config.max_chunk_bytes)
    eps = map_files(process_file, new_files, spec, workers=config.workers,
                    progress=config.progress, engine=config.engine,
                    ray_address=config.ray_address)
    note = None
    if manifest is None:
        first = eps[0]
        manifest = Manifest(tiers=tiers, channels=first.channels, topic=first.topic,
                            schema_name=first.schema_name, n_basis=n_basis, n_phase=n_phase,
                            align=config.align or "phase",
                            channel_layout=(TopicLayout(first.topic, first.schema_name,
                                                        first.channels, first.channels),))
        note = first.topic_note
    eps = _check_batch(eps, manifest.topic, manifest.schema_name, manifest.channels)
    ep_labels = [_episode_label(ep, table) for ep in eps]
    check_tiers({lb.episode_id: lb for lb in ep_labels if lb is not None}, tiers)

    base = empty_dataset(manifest) if old is None else old
    base, changes = _update_labels(base, table)
    if eps:
        reference = None
        if manifest.align == "dtw":
            if manifest.dtw_reference is None:  # the first DTW ingest fixes the reference
                w0 = (old["weights"][0].to_numpy() if old is not None and old.height else
                      promp.fit_weights(eps[0].aligned[None], n_basis, ridge=config.ridge)[0])
                manifest = manifest.replace(dtw_reference=tuple(w0))
            reference = promp.trajectory(np.asarray(manifest.dtw_reference), n_basis,
                                         manifest.n_dofs, n_steps=n_phase)[0]
        df = pl.concat([base, _new_rows(eps, ep_labels, manifest, reference, config)])
    else:
        df = base
    written = old is None or bool(eps) or not df.equals(old)
    if written:
        camp.write(manifest, df)
    warnings = tuple(f"{ep.source}: truncated MCAP file, recovered {ep.n_samples} messages "
                     "(episode marked partial)" for ep in eps if ep.partial)
    return _report(camp, df, manifest, len(files), len(eps), changes, warnings, note, written)


def _report(camp: Campaign, df: pl.DataFrame, manifest: Manifest, n_files: int, n_new: int,
            changes: list, warnings: tuple[str, ...], note: str | None,
            written: bool) -> IngestReport:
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
        topic_note=note, label_updates=tuple(changes), warnings=warnings, written=written)
