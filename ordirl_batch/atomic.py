"""Atomic file writes: a temp file in the same folder, then ``os.replace``.

A crash or a bad input never leaves a half-written file behind under the final name. Whole
campaign states (several files at once) are committed by :meth:`Campaign.commit`, on top of these.

Bytes we produce ourselves go through :func:`write_fd` (one ``os.write`` loop, then ``fsync``), so a
full disk is the same ``OSError(ENOSPC)`` whether it is real or simulated by patching ``os.write``;
any ``OSError`` of a write becomes one :class:`OutputError` line naming the file.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from ordirl_batch.errors import OrdirlError, OutputError

TMP_SUFFIX = ".tmp"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def fsync_dir(path: str | Path) -> None:
    """Make a rename inside ``path`` durable (a no-op where folders cannot be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_fd(fd: int, data: bytes) -> None:
    """Write all of ``data`` to ``fd`` and ``fsync`` it."""
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]
    os.fsync(fd)


def write_new(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path``, which must not exist yet (a new generation file)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666)
    try:
        write_fd(fd, data)
    finally:
        os.close(fd)


@contextlib.contextmanager
def writing(path: str | Path) -> Iterator[None]:
    """Turn an ``OSError`` of a write (full disk, no permission, a file where a folder should
    be) into one :class:`OutputError` naming ``path``."""
    try:
        yield
    except OrdirlError:
        raise
    except OSError as e:
        raise OutputError(f"cannot write ({e.strerror or e})", path) from None


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temp path beside ``path``; on success move it over ``path``, else delete it."""
    path = Path(path)
    with writing(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.",
                                   suffix=suffix or path.suffix + TMP_SUFFIX, dir=path.parent)
        os.close(fd)
    tmp_path = Path(tmp)
    try:
        with writing(path):
            yield tmp_path
            # mkstemp creates 0600; give the file the permissions an ordinary open() would.
            os.chmod(tmp_path, 0o666 & ~_umask())
            os.replace(tmp_path, path)
            fsync_dir(path.parent)
    finally:
        with contextlib.suppress(OSError):
            tmp_path.unlink()


def write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_TRUNC | os.O_CLOEXEC)
        try:
            write_fd(fd, data)
        finally:
            os.close(fd)


def write_text(path: str | Path, text: str) -> None:
    write_bytes(path, text.encode("utf-8"))


def json_text(obj: Any) -> str:
    """How every JSON record of a campaign is laid out (indented, keys in insertion order)."""
    return json.dumps(obj, indent=2, sort_keys=False) + "\n"


def write_json(path: str | Path, obj: Any) -> None:
    write_text(path, json_text(obj))


def write_with(path: str | Path, writer: Callable[[Path], None]) -> None:
    """Call ``writer(tmp_path)`` and move the result over ``path`` atomically."""
    with atomic_path(path) as tmp:
        writer(tmp)


@contextlib.contextmanager
def atomic_dir(path: str | Path, replace: bool = False) -> Iterator[Path]:
    """Yield a temp folder beside ``path``; on success rename it to ``path``.

    Used for whole new outputs such as ``proposals/iter_XXX/``: readers see no folder or the
    complete one. An existing ``path`` is never replaced: :class:`FileExistsError` if it exists
    when the folder is complete (the rename itself fails on a non-empty folder that appears in
    between). A folder that is *replaced* (the model) is a new generation named by the campaign
    manifest instead (:meth:`Campaign.commit`): no rename can swap two folders atomically.
    """
    if replace:
        raise ValueError("atomic_dir never replaces a folder; commit a new generation instead")
    path = Path(path)
    with writing(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=TMP_SUFFIX, dir=path.parent))
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp creates 0700
        if path.exists():
            raise FileExistsError(f"{path} exists; not replaced")
        os.rename(tmp, path)  # ENOTEMPTY if a folder with content appeared meanwhile
        fsync_dir(path.parent)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
