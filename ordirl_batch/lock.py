"""The campaign lock: one writer at a time for a command's whole read-modify-write.

A POSIX record lock (``fcntl.lockf``) on ``CAMPAIGN/.lock``. Not ``flock`` (nor ``filelock``,
which uses it): an ``flock`` is inherited by forked pool workers and outlives a killed parent as
long as they live, whereas a record lock belongs to the process that took it and the kernel
drops it when that process dies, however it dies. So a lock left by a kill -9 is free again at
once; ``.lock.json`` (pid, command, start time of the holder) then names the dead holder and the
next writer says that it took the lock over.

Record locks are per process: taking the same campaign's lock again inside a process that holds
it only counts up (re-entrant), and closing the file would drop it, so the file stays open until
the outermost release.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from ordirl_batch.errors import CampaignError

LOCK_FILE = ".lock"
HOLDER_FILE = ".lock.json"
DEFAULT_WAIT_S = 10.0  # a second writer waits this long for the first before giving up
POLL_S = 0.05


@dataclass(frozen=True)
class Holder:
    """Who holds (or last held) a campaign lock."""

    pid: int
    command: str
    started_utc: str

    def describe(self) -> str:
        return f"pid {self.pid} ({self.command}, since {self.started_utc})"


def _command_line() -> str:
    argv = [Path(sys.argv[0]).name, *sys.argv[1:]] if sys.argv and sys.argv[0] else ["python"]
    return " ".join(argv)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def read_holder(root: Path) -> Holder | None:
    """The holder recorded in ``.lock.json``, or None (no file, or not ours to parse)."""
    try:
        obj = json.loads((Path(root) / HOLDER_FILE).read_text())
        return Holder(int(obj["pid"]), str(obj["command"]), str(obj["started_utc"]))
    except (OSError, ValueError, KeyError, TypeError):
        return None


# Locks this process holds: resolved root -> [fd, depth].
_held: dict[Path, list[int]] = {}


def _try_lock(fd: int) -> bool:
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as e:
        if e.errno in (errno.EACCES, errno.EAGAIN):
            return False
        raise
    return True


@contextlib.contextmanager
def campaign_lock(root: str | Path, stage: str, wait: float = DEFAULT_WAIT_S,
                  notify: Callable[[str], None] | None = None) -> Iterator[Holder | None]:
    """Hold the campaign's write lock for the block.

    Args:
        root: the campaign directory (must exist).
        stage: the writing stage, for the holder record (``ingest``, ``fit``, ``propose`` ...).
        wait: seconds to wait for another writer; ``0`` fails at once.
        notify: where the one-line "waiting" and "took over" notes go (default: stderr).

    Yields the dead holder whose lock was taken over, or None.

    Raises:
        CampaignError: the lock is still held after ``wait`` seconds (names the holder).
    """
    root = Path(root)
    key = root.resolve()
    if key in _held:  # re-entrant within one process
        _held[key][1] += 1
        try:
            yield None
        finally:
            _held[key][1] -= 1
        return
    say = notify or (lambda line: sys.stderr.write(line + "\n"))
    try:
        fd = os.open(root / LOCK_FILE, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
    except OSError as e:
        raise CampaignError(f"cannot create the campaign lock ({e.strerror or e})",
                            root / LOCK_FILE) from None
    try:
        if not _try_lock(fd):
            holder = read_holder(root)
            who = holder.describe() if holder else "another process"
            deadline = time.monotonic() + max(0.0, wait)
            if wait > 0:
                say(f"waiting: campaign {root} is locked by {who}; waiting up to {wait:g} s")
            while True:
                if _try_lock(fd):
                    break
                if time.monotonic() >= deadline:
                    holder = read_holder(root) or holder
                    who = holder.describe() if holder else "another process"
                    raise CampaignError(f"campaign is locked by {who}; run again when it "
                                        "has finished", root)
                time.sleep(POLL_S)
        previous = read_holder(root)
        stale = previous if previous is not None and previous.pid != os.getpid() else None
        if stale is not None and not _alive(stale.pid):
            say(f"note: took over the campaign lock left by {stale.describe()}, which is no "
                "longer running")
        elif stale is not None:  # a live pid that does not hold the lock: a reused pid
            stale = None
        me = Holder(os.getpid(), f"{_command_line()} [{stage}]",
                    datetime.now(UTC).isoformat(timespec="seconds"))
        _write_holder(root, me)
        _held[key] = [fd, 1]
        try:
            yield stale
        finally:
            del _held[key]
            with contextlib.suppress(OSError):
                (root / HOLDER_FILE).unlink()
    finally:
        os.close(fd)  # drops the record lock


def _write_holder(root: Path, holder: Holder) -> None:
    tmp = root / f".{HOLDER_FILE}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps({"pid": holder.pid, "command": holder.command,
                               "started_utc": holder.started_utc}) + "\n")
    os.replace(tmp, root / HOLDER_FILE)


def holds(root: str | Path) -> bool:
    """True if this process holds the lock of ``root``."""
    return Path(root).resolve() in _held
