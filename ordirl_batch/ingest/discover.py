"""Which recordings were given: loose ``.mcap`` files and rosbag2 folders, found recursively.

A rosbag2 folder (``metadata.yaml``, or only ``<folder>_<k>.mcap`` files: ``io.rosbag2``) is one
recording whose id is the folder's name; its split files are read in order as one. A loose
``.mcap`` file is one recording whose id is its stem. Folders are searched recursively; not
searched inside: hidden folders, bag folders (their files are the bag's), and folders of ours
holding a ``manifest.json`` (a campaign, a proposal batch: planned trajectories are not
recordings; name such a folder directly to read it). Two recordings with one id are an error
naming both.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from ordirl_batch.constants import MANIFEST_FILE
from ordirl_batch.errors import InputDataError, McapInputError
from ordirl_batch.io.rosbag2 import METADATA_FILE, BagInfo, is_bag_folder, read_bag_info


@dataclass(frozen=True)
class Source:
    """One recording on disk.

    Attributes:
        episode_id: the folder's name (bag) or the file's stem (loose file).
        path: the bag folder or the ``.mcap`` file.
        bag: the files to read in order (one for a loose file) and ``metadata.yaml``'s topics.
        resolved: ``path.resolve()``, when discovery knew it cheaply (a folder's files: the
            folder resolved once); see :meth:`real_path`.
    """

    episode_id: str
    path: Path
    bag: BagInfo
    resolved: Path | None = None

    def real_path(self) -> Path:
        """The absolute path with symbolic links resolved (``path.resolve()``)."""
        return self.resolved if self.resolved is not None else self.path.resolve()

    @property
    def is_bag(self) -> bool:
        return self.path.is_dir()


def _bag(folder: Path) -> Source:
    return Source(folder.name, folder, read_bag_info(folder))


def _loose(f: Path, resolved: Path | None = None) -> Source:
    return Source(f.stem, f, BagInfo(f, (f,)), resolved)


def _search(root: Path) -> list[Source]:
    """Recordings under ``root``, top down, folders in name order (as ``os.walk``, symbolic
    links to folders not followed); a folder's entries come from one ``os.scandir``, whose
    file types need no ``stat`` per file."""
    found: list[Source] = []
    folders = [root]
    while folders:
        folder = folders.pop()
        if folder != root and is_bag_folder(folder):
            found.append(_bag(folder))
            continue  # its files are the bag's
        if folder != root and (folder / MANIFEST_FILE).is_file():
            continue  # a campaign or a proposal batch, not recordings
        try:
            with os.scandir(folder) as it:
                entries = sorted(it, key=lambda e: e.name)
        except OSError:  # unreadable: skipped, as os.walk does
            continue
        real = None  # the folder resolved once, not each file
        subfolders = []
        for e in entries:
            if e.is_dir():
                if not e.name.startswith(".") and not e.is_symlink():
                    subfolders.append(folder / e.name)
                continue
            path = folder / e.name
            if path.suffix.lower() != ".mcap":  # .mcap, .MCAP, .Mcap ...
                continue
            if e.is_symlink():
                if not path.exists():
                    raise McapInputError(f"broken symbolic link (to {os.readlink(path)})", path)
                if path.is_file():
                    found.append(_loose(path))
            elif e.is_file():
                real = folder.resolve() if real is None else real
                found.append(_loose(path, real / e.name))
        folders += reversed(subfolders)  # the first one next: depth first, in name order
    return found


def discover_sources(paths: Iterable[str | Path]) -> list[Source]:
    """The recordings named by ``paths`` (files, bag folders, folders searched recursively),
    sorted by id; raises for a path that does not exist, a folder with no recording in it, and
    two recordings with one id."""
    found: list[Source] = []
    for p in map(Path, paths):
        if p.is_dir():
            if is_bag_folder(p):
                found.append(_bag(p))
                continue
            inside = _search(p)
            if not inside:
                raise McapInputError("folder holds no .mcap files and no rosbag2 folders "
                                     "(searched recursively)", p)
            found += inside
        elif p.is_file():
            found.append(_bag(p.parent) if p.name == METADATA_FILE else _loose(p))
        elif p.is_symlink():
            raise McapInputError(f"broken symbolic link (to {os.readlink(p)})", p)
        else:
            raise McapInputError("no such file or folder", p)
    by_id: dict[str, Source] = {}
    for s in found:
        other = by_id.get(s.episode_id)
        if other is not None and other.path.resolve() != s.path.resolve():
            raise InputDataError(f"two recordings with the same episode id {s.episode_id!r}: "
                                 f"{other.path} and {s.path}")
        by_id[s.episode_id] = s
    if not by_id:
        raise McapInputError("no MCAP files given")
    return sorted(by_id.values(), key=lambda s: s.episode_id)
