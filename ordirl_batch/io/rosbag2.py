"""What ``ros2 bag record`` leaves: one folder per recording, ``metadata.yaml`` + split files.

A rosbag2 folder holds ``metadata.yaml`` and ``<name>_0.mcap`` (``_1``, ``_2`` ... when the bag
is split by size or duration). ``metadata.yaml`` gives the files in recording order, the topics
with their types and message counts. A recorder that was killed leaves no ``metadata.yaml``:
a folder whose ``.mcap`` files are all ``<folder name>_<k>.mcap`` is read as a bag too, its files
in the order of ``k``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import yaml

from ordirl_batch.errors import McapInputError
from ordirl_batch.io.topics import TopicInfo

METADATA_FILE = "metadata.yaml"
MCAP_STORAGE = "mcap"


@dataclass(frozen=True)
class BagInfo:
    """One rosbag2 folder.

    Attributes:
        folder: the bag folder; its name is the episode id.
        files: the ``.mcap`` files in recording order (read as one recording).
        topics: topics with types and message counts from ``metadata.yaml`` (None without it).
        note: what was assumed (None when ``metadata.yaml`` was read).
        start_ns: ``starting_time`` of ``metadata.yaml``: the first message on any topic, ns.
    """

    folder: Path
    files: tuple[Path, ...]
    topics: tuple[TopicInfo, ...] | None = None
    note: str | None = None
    start_ns: int | None = None


def _split_index(folder: Path, f: Path) -> int | None:
    m = re.fullmatch(re.escape(folder.name) + r"_(\d+)\.mcap", f.name)
    return None if m is None else int(m.group(1))


def is_bag_folder(folder: Path) -> bool:
    """A folder with ``metadata.yaml``, or whose ``.mcap`` files are all ``<name>_<k>.mcap``."""
    if (folder / METADATA_FILE).is_file():
        return True
    found = False  # a file is stat-ed only when its name does not already decide
    for f in folder.glob("*.mcap"):
        if _split_index(folder, f) is None:
            if f.is_file():
                return False
        elif not found and f.is_file():
            found = True
    return found


def read_bag_info(folder: str | Path) -> BagInfo:
    """The files (in order) and topics of one bag folder; errors name ``metadata.yaml``."""
    folder = Path(folder)
    meta = folder / METADATA_FILE
    if not meta.is_file():
        files = sorted((f for f in folder.glob("*.mcap") if _split_index(folder, f) is not None),
                       key=lambda f: _split_index(folder, f))
        if not files:
            raise McapInputError("bag folder holds no metadata.yaml and no .mcap files", folder)
        return BagInfo(folder, tuple(files), None,
                       f"no {METADATA_FILE} (recording not closed?): {len(files)} split file(s) "
                       "read in the order of their index")
    info = _bag_section(meta)
    storage = info.get("storage_identifier", MCAP_STORAGE)
    if storage != MCAP_STORAGE:
        raise McapInputError(f"rosbag2 storage {storage!r} is not read, only {MCAP_STORAGE!r} "
                             "(record with `ros2 bag record -s mcap`, or `ros2 bag convert`)",
                             meta)
    if str(info.get("compression_mode") or "").lower() == "file":
        raise McapInputError(f"files compressed whole ({info.get('compression_format')!r}, "
                             "compression_mode file) are not read; decompress them first (or "
                             "record with --compression-mode message)", meta)
    names = info.get("relative_file_paths")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise McapInputError("field relative_file_paths: expected a non-empty list of file names",
                             meta)
    files = tuple(folder / n for n in names)
    missing = [str(f.name) for f in files if not f.is_file()]
    if missing:
        raise McapInputError(f"lists {', '.join(missing)}, not in the folder", meta)
    try:
        start = int(info["starting_time"]["nanoseconds_since_epoch"])
    except (KeyError, TypeError, ValueError):
        start = None
    return BagInfo(folder, files, _topics(info, meta), start_ns=start)


def _bag_section(meta: Path) -> dict:
    try:
        obj = yaml.safe_load(meta.read_text(encoding="utf-8"))
    except OSError as e:
        raise McapInputError(f"cannot read file ({e.strerror})", meta) from None
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise McapInputError(f"not valid YAML ({first})", meta) from None
    info = obj.get("rosbag2_bagfile_information") if isinstance(obj, dict) else None
    if not isinstance(info, dict):
        raise McapInputError("no rosbag2_bagfile_information section", meta)
    return info


def _topics(info: dict, meta: Path) -> tuple[TopicInfo, ...]:
    out = []
    for k, entry in enumerate(info.get("topics_with_message_count") or []):
        try:
            tm = entry["topic_metadata"]
            count = entry.get("message_count")
            out.append(TopicInfo(str(tm["name"]), str(tm.get("type", "")),
                                 str(tm.get("serialization_format", "")),
                                 None if count is None else int(count)))
        except (KeyError, TypeError, ValueError) as e:
            raise McapInputError(f"topics_with_message_count[{k}] is malformed ({e!r})",
                                 meta) from None
    return tuple(sorted(out, key=lambda t: t.topic))
