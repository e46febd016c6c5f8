"""Map the pure per-file work over files: a process pool, results in input order, a progress bar.

The first error raised by any file (an OrdirlError, which pickles as its message) stops the map.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import TypeVar

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

S = TypeVar("S")
R = TypeVar("R")

MIN_FILES_PER_WORKER = 4  # below this a pool costs more than it saves


def _results(fn: Callable[[Path, S], R], files: Sequence[Path], spec: S,
             workers: int) -> Iterator[R]:
    workers = min(workers, os.cpu_count() or 1, max(1, len(files) // MIN_FILES_PER_WORKER))
    if workers <= 1:
        for f in files:
            yield fn(f, spec)
        return
    chunk = max(1, len(files) // (workers * 8))
    pool = ProcessPoolExecutor(max_workers=workers)
    try:
        yield from pool.map(fn, files, [spec] * len(files), chunksize=chunk)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def map_files(fn: Callable[[Path, S], R], files: Sequence[Path], spec: S, *, workers: int = 2,
              progress: bool = True, description: str = "reading MCAP") -> list[R]:
    """``[fn(f, spec) for f in files]``, on up to ``workers`` processes, with a bar on stderr."""
    files = list(files)
    if not progress or not files:
        return list(_results(fn, files, spec, workers))
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TimeRemainingColumn())
    out: list[R] = []
    with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(description, total=len(files))
        for r in _results(fn, files, spec, workers):
            out.append(r)
            bar.advance(task)
    return out
