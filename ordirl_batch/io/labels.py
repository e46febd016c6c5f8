"""The labels table (``labels.csv`` or ``.parquet``) and the ``ordirl.label`` metadata record.

Columns ``episode_id,tier`` and optional ``rater,note``; the episode id is the MCAP file's stem.
An empty tier means "not labelled yet" (a filled-in ``labels_template.csv`` may leave some out).
The table is the source of truth; a metadata record that disagrees with it is an error.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import polars as pl

from ordirl_batch.errors import LabelError, OrdirlError
from ordirl_batch.schemas import validate

REQUIRED_COLUMNS = ("episode_id", "tier")
OPTIONAL_COLUMNS = ("rater", "note")


@dataclass(frozen=True)
class Label:
    """One episode's label. ``tier`` is None when the row leaves it empty; ``origin`` says where
    it came from (``"<table path>:<line>"`` or ``"<mcap path> (ordirl.label)"``)."""

    episode_id: str
    tier: str | None
    rater: str | None = None
    note: str | None = None
    origin: str = ""


def _clean(value: object) -> str | None:
    if value is None:
        return None
    text = str(value).strip()
    return text or None


def read_labels(path: str | Path) -> dict[str, Label]:
    """Read a labels table into ``episode_id -> Label`` (in table order).

    Rows with every cell empty (blank lines, a spreadsheet's trailing ``,,,``) are skipped.
    Raises :class:`LabelError` for an unreadable file, missing columns, empty or repeated ids.
    Tier names are checked later, against the campaign's tiers (:func:`check_tiers`).
    """
    path = Path(path)
    if not path.is_file():
        raise LabelError("labels file not found", path)
    try:
        if path.suffix.lower() == ".parquet":
            df = pl.read_parquet(path)
            df = df.select(pl.all().cast(pl.String))
        elif path.suffix.lower() in (".csv", ".txt"):
            df = pl.read_csv(path, infer_schema=False)
        else:
            raise LabelError(f"labels must be .csv or .parquet, got {path.suffix!r}", path)
    except OrdirlError:
        raise
    except Exception as e:  # noqa: BLE001 - polars raises several types for a bad file
        raise LabelError(f"cannot read labels table ({type(e).__name__}: {e})".splitlines()[0],
                         path) from None
    df = df.rename({c: c.strip().lstrip("\ufeff") for c in df.columns})  # Excel BOM
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise LabelError(f"labels table lacks column(s) {missing}; has {df.columns}", path)
    out: dict[str, Label] = {}
    for i, row in enumerate(df.iter_rows(named=True)):
        line = i + 2 if path.suffix.lower() != ".parquet" else i  # csv: header is line 1
        where = f"line {line}" if path.suffix.lower() != ".parquet" else f"row {i}"
        if all(_clean(v) is None for v in row.values()):
            continue  # a blank line, or an all-empty row such as a spreadsheet's trailing ",,,"
        eid = _clean(row["episode_id"])
        if eid is None:
            raise LabelError(f"{where}: empty episode_id", path)
        if eid in out:
            raise LabelError(f"{where}: episode_id {eid!r} appears twice "
                             f"(first at {out[eid].origin.rsplit(':', 1)[-1]})", path)
        out[eid] = Label(eid, _clean(row["tier"]),
                         *(_clean(row.get(c)) for c in OPTIONAL_COLUMNS),
                         origin=f"{path}:{where}")
    return out


def label_from_metadata(episode_id: str, record: Mapping[str, str], mcap_path: str | Path) -> Label:
    """The ``ordirl.label`` metadata record of one MCAP file, checked against its schema."""
    try:
        validate(dict(record), "label", mcap_path)
    except OrdirlError as e:
        raise LabelError(str(e)) from None
    return Label(episode_id, _clean(record["tier"]), _clean(record.get("rater")),
                 _clean(record.get("note")), origin=f"{mcap_path} (ordirl.label)")


def check_tiers(labels: Mapping[str, Label], tiers: Sequence[str]) -> None:
    """Raise :class:`LabelError` for the first label whose tier is not one of ``tiers``."""
    allowed = set(tiers)
    for label in labels.values():
        if label.tier is not None and label.tier not in allowed:
            raise LabelError(f"{label.origin}: episode {label.episode_id!r} has unknown tier "
                             f"{label.tier!r} (tiers: {', '.join(tiers)})")


def merge_metadata_label(table: Label | None, meta: Label | None) -> Label | None:
    """The table wins, but a disagreeing tier is an error, not a silent choice."""
    if meta is None or meta.tier is None:
        return table
    if table is None or table.tier is None:
        return meta if table is None else Label(table.episode_id, meta.tier,
                                                table.rater or meta.rater,
                                                table.note or meta.note, meta.origin)
    if table.tier != meta.tier:
        raise LabelError(f"episode {table.episode_id!r}: tier {table.tier!r} in "
                         f"{table.origin} but {meta.tier!r} in {meta.origin}")
    return table
