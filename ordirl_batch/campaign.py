"""The campaign directory: its paths, ``manifest.json`` and ``dataset.parquet``.

:class:`Manifest` is a frozen record checked against ``schemas/manifest.schema.json``;
:class:`Campaign` reads and writes the two files atomically (temp file + ``os.replace``), and
checks ``dataset.parquet`` against ``schemas/dataset.schema.json`` (column names and dtypes).
"""

from __future__ import annotations

import contextlib
import dataclasses
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import polars as pl

from ordirl_batch import atomic
from ordirl_batch.constants import (
    DATASET_FILE,
    MANIFEST_FILE,
    MODEL_DIR,
    PROPOSALS_DIR,
    RECORDING_FILE,
)
from ordirl_batch.errors import CampaignError, OrdirlError
from ordirl_batch.schemas import load_schema, read_json, validate

FORMAT_VERSION = 1
_VERSIONED_PACKAGES = ("ordirl-batch", "numpy", "polars", "mcap", "mcap-ros2-support")


def package_versions() -> dict[str, str]:
    """Versions of the packages that shape the campaign's numbers (``manifest.versions``)."""
    out = {}
    for name in _VERSIONED_PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "unknown"
    return out


@dataclass(frozen=True)
class TopicLayout:
    """One topic of the campaign's recordings and its columns (``manifest.channel_layout``).

    Attributes:
        topic: the MCAP topic (one per arm on a bimanual rig).
        schema_name: its schema.
        names: joint names as in the messages' ``name`` field, in column order; ``()`` when the
            recordings had empty name arrays (read positionally).
        channels: the columns of this topic in ``Manifest.channels`` (names prefixed by the topic
            where two topics share a name; ``joint_0``... or ``--joints`` names when unnamed).
    """

    topic: str
    schema_name: str
    names: tuple[str, ...]
    channels: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "channels", tuple(self.channels))
        if self.names and len(self.names) != len(self.channels):
            raise CampaignError(f"channel_layout: topic {self.topic!r} has {len(self.names)} "
                                f"names but {len(self.channels)} channels")

    def to_json(self) -> dict[str, Any]:
        return {"topic": self.topic, "schema_name": self.schema_name, "names": list(self.names),
                "channels": list(self.channels)}


_ITER_RE = re.compile(r"^iter_(\d{3,})$")  # iter_001 ... iter_999, iter_1000 ...


@dataclass(frozen=True)
class Manifest:
    """``manifest.json``: what every stage needs to interpret ``dataset.parquet``.

    Attributes:
        tiers: tier names, worst to best (``C >= 2``).
        channels: joint names or pose channels, in weight order (``d``).
        topic: the MCAP topic read.
        schema_name: its schema (``sensor_msgs/msg/JointState``, ``foxglove.JointStates`` or
            ``foxglove.PoseInFrame``).
        n_basis: basis functions per channel ``B``; weights have ``d * B`` entries.
        n_phase: phase grid points used for the fit.
        align: ``"phase"`` or ``"dtw"``.
        iteration: number of the last proposal batch written (0 before any).
        versions: package name -> version.
        dtw_reference: ProMP weights ``(d * B,)`` of the trajectory every demo is warped onto
            (``--align dtw``), fixed at the first ingest so that later ingests align the same
            way; ``None`` for phase alignment.
        channel_layout: the topics read, in column order (several on a bimanual rig); their
            ``channels`` concatenated are ``channels``. ``topic``/``schema_name`` are the first
            entry's. Absent in older manifests: see :attr:`layout`.
    """

    tiers: tuple[str, ...]
    channels: tuple[str, ...]
    topic: str
    schema_name: str
    n_basis: int
    n_phase: int
    align: str = "phase"
    iteration: int = 0
    versions: Mapping[str, str] = field(default_factory=package_versions)
    format_version: int = FORMAT_VERSION
    dtw_reference: tuple[float, ...] | None = None
    channel_layout: tuple[TopicLayout, ...] | None = None

    def __post_init__(self) -> None:
        if self.channel_layout is not None:
            layout = tuple(e if isinstance(e, TopicLayout) else TopicLayout(**e)
                           for e in self.channel_layout)
            object.__setattr__(self, "channel_layout", layout)
        if self.dtw_reference is not None:
            object.__setattr__(self, "dtw_reference", tuple(float(v) for v in self.dtw_reference))
        object.__setattr__(self, "tiers", tuple(self.tiers))
        object.__setattr__(self, "channels", tuple(self.channels))
        object.__setattr__(self, "versions", dict(self.versions))
        validate(self.to_json(), "manifest")
        if self.channel_layout is not None:
            joined = tuple(c for e in self.channel_layout for c in e.channels)
            first = self.channel_layout[0]
            if joined != self.channels or (first.topic, first.schema_name) != (
                    self.topic, self.schema_name):
                raise CampaignError("channel_layout: its topics' channels must be `channels` in "
                                    "order, and its first topic `topic`/`schema_name`")

    @property
    def layout(self) -> tuple[TopicLayout, ...]:
        """The topics and their columns (one entry, all channels, for a manifest without it)."""
        if self.channel_layout is not None:
            return self.channel_layout
        return (TopicLayout(self.topic, self.schema_name, self.channels, self.channels),)

    def columns(self, entry: TopicLayout) -> slice:
        """The columns of ``entry`` in ``channels`` (and in a ``(T, d)`` trajectory)."""
        start = 0
        for e in self.layout:
            if e == entry:
                return slice(start, start + len(e.channels))
            start += len(e.channels)
        raise KeyError(entry.topic)

    @property
    def n_dofs(self) -> int:
        return len(self.channels)

    @property
    def n_weights(self) -> int:
        return len(self.channels) * self.n_basis

    def replace(self, **changes: Any) -> Manifest:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        return {
            "format_version": self.format_version,
            "tiers": list(self.tiers),
            "channels": list(self.channels),
            "topic": self.topic,
            "schema_name": self.schema_name,
            "n_basis": self.n_basis,
            "n_phase": self.n_phase,
            "align": self.align,
            "iteration": self.iteration,
            "versions": dict(self.versions),
            **({} if self.dtw_reference is None else {"dtw_reference": list(self.dtw_reference)}),
            **({} if self.channel_layout is None else
               {"channel_layout": [e.to_json() for e in self.channel_layout]}),
        }

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], source: str | Path | None = None) -> Manifest:
        try:
            validate(obj, "manifest", source)
        except OrdirlError as e:
            raise CampaignError(str(e)) from None
        return cls(**{f.name: obj[f.name] for f in dataclasses.fields(cls) if f.name in obj})


def dataset_columns() -> tuple[str, ...]:
    """Column names of ``dataset.parquet``, in order (from ``schemas/dataset.schema.json``)."""
    return tuple(load_schema("dataset")["required"])


def dataset_dtypes(manifest: Manifest) -> dict[str, pl.DataType]:
    """The polars dtype of every ``dataset.parquet`` column for this manifest."""
    d, D = manifest.n_dofs, manifest.n_weights
    return {
        "episode_id": pl.String(), "source": pl.String(), "sha256": pl.String(),
        "tier": pl.Enum(list(manifest.tiers)), "rater": pl.String(), "note": pl.String(),
        "iteration": pl.Int64(), "duration_s": pl.Float64(), "n_samples": pl.Int64(),
        "rate_hz": pl.Float64(),
        "weights": pl.Array(pl.Float64, D), "recon_rmse": pl.Float64(),
        "partial": pl.Boolean(), "pos_min": pl.Array(pl.Float64, d),
        "pos_max": pl.Array(pl.Float64, d),
    }


def empty_dataset(manifest: Manifest) -> pl.DataFrame:
    """A ``dataset.parquet`` frame with no rows and the right columns and dtypes."""
    return pl.DataFrame(schema=dataset_dtypes(manifest))


def check_dataset(df: pl.DataFrame, manifest: Manifest, source: str | Path | None = None) -> None:
    """Raise :class:`CampaignError` unless ``df`` has exactly the documented columns and dtypes."""
    want = dataset_dtypes(manifest)
    if tuple(df.columns) != dataset_columns():
        missing = sorted(set(want) - set(df.columns))
        extra = sorted(set(df.columns) - set(want))
        raise CampaignError(f"dataset columns differ from schemas/dataset.schema.json "
                            f"(missing {missing}, extra {extra}, or out of order)", source)
    for name, dtype in want.items():
        if df.schema[name] != dtype:
            raise CampaignError(f"dataset column {name!r} has dtype {df.schema[name]}, "
                                f"expected {dtype}", source)
    ids = df["episode_id"]
    if ids.null_count() or ids.n_unique() != df.height:
        raise CampaignError("dataset column 'episode_id' must be unique and non-null", source)


class Campaign:
    """A campaign directory and the paths inside it.

    ``Campaign(root)`` does not touch the disk; :meth:`exists` says whether a manifest is there.
    """

    def __init__(self, root: str | Path):
        self.root = Path(root)

    def __repr__(self) -> str:
        return f"Campaign({str(self.root)!r})"

    @property
    def manifest_path(self) -> Path:
        return self.root / MANIFEST_FILE

    @property
    def dataset_path(self) -> Path:
        return self.root / DATASET_FILE

    @property
    def model_dir(self) -> Path:
        return self.root / MODEL_DIR

    @property
    def proposals_dir(self) -> Path:
        return self.root / PROPOSALS_DIR

    @property
    def recording_path(self) -> Path:
        return self.root / RECORDING_FILE

    def iteration_dir(self, iteration: int) -> Path:
        """``proposals/iter_XXX`` for a proposal batch."""
        return self.proposals_dir / f"iter_{int(iteration):03d}"

    def iteration_dirs(self) -> list[tuple[int, Path]]:
        """``(k, proposals/iter_XXX)`` for every proposal batch folder present, by ``k``."""
        if not self.proposals_dir.is_dir():
            return []
        found = [(int(m.group(1)), p) for p in self.proposals_dir.iterdir()
                 if p.is_dir() and (m := _ITER_RE.match(p.name))]
        return sorted(found)

    def exists(self) -> bool:
        return self.manifest_path.is_file()

    # --- manifest -------------------------------------------------------------------------------
    def read_manifest(self) -> Manifest:
        path = self.manifest_path
        if not path.is_file():
            raise CampaignError("no campaign manifest here (run `ordirl ingest` first)", path)
        return Manifest.from_json(read_json(path, "manifest", error=CampaignError), path)

    def write_manifest(self, manifest: Manifest) -> None:
        with _writing(self.manifest_path):
            atomic.write_json(self.manifest_path, manifest.to_json())

    # --- dataset --------------------------------------------------------------------------------
    def read_dataset(self, manifest: Manifest | None = None) -> pl.DataFrame:
        """``dataset.parquet`` as a polars frame (``tier`` an Enum of the manifest's tiers)."""
        manifest = manifest or self.read_manifest()
        path = self.dataset_path
        if not path.is_file():
            raise CampaignError("no dataset in this campaign (run `ordirl ingest` first)", path)
        try:
            df = pl.read_parquet(path)
        except Exception as e:  # polars raises several unrelated types for a bad file
            raise CampaignError(f"dataset is not readable parquet ({type(e).__name__})",
                                path) from None
        check_dataset(df, manifest, path)
        return df

    def write_dataset(self, df: pl.DataFrame, manifest: Manifest | None = None) -> None:
        manifest = manifest or self.read_manifest()
        check_dataset(df, manifest, self.dataset_path)
        with _writing(self.dataset_path):
            atomic.write_with(self.dataset_path, lambda tmp: df.write_parquet(tmp))

    def write(self, manifest: Manifest, df: pl.DataFrame) -> None:
        """Write manifest and dataset together: both temp files are made before either replace."""
        check_dataset(df, manifest, self.dataset_path)
        with _writing(self.root):
            self.root.mkdir(parents=True, exist_ok=True)
            with atomic.atomic_path(self.dataset_path) as tmp_ds, \
                    atomic.atomic_path(self.manifest_path) as tmp_man:
                df.write_parquet(tmp_ds)
                tmp_man.write_text(atomic.json_text(manifest.to_json()))
        # atomic_path replaced the manifest first, then the dataset (exit order of the contexts).


@contextlib.contextmanager
def _writing(path: Path) -> Iterator[None]:
    """Turn a failed write (a file where the folder should be, no permission) into one line."""
    try:
        yield
    except OSError as e:
        raise CampaignError(f"cannot write the campaign ({e.strerror or e})", path) from None


def tier_index(df: pl.DataFrame) -> list[int]:
    """Tier index per row (``tier.to_physical()``), -1 for unlabelled rows."""
    return df["tier"].to_physical().fill_null(-1).cast(pl.Int64).to_list()


__all__: Sequence[str] = ("Campaign", "Manifest", "TopicLayout", "check_dataset", "dataset_columns",
                          "dataset_dtypes", "empty_dataset", "package_versions", "tier_index")
