"""Ingest throughput against raw MCAP read-and-decode, and the ProMP fit of 1,000 demos.

    python benchmarks/ingest.py [--n-demos 200] [--workers 2]

Generates demos (7 joints, 5 s at 250 Hz, ROS 2 JointState CDR via ``write_episode``) in a temp
folder, then times, in this process:
  raw   - reading and decoding every message of every file with the mcap reader
          (``make_reader(..., decoder_factories=[mcap_ros2 DecoderFactory])``), one process;
  ingest - the whole ``ordirl ingest LOGS --labels ... --campaign ...`` command (typer app),
          with ``--workers N`` and with ``--workers 1``;
and prints messages/s and demos/s of both and their ratio (target >= 0.5), plus the ProMP fit of
1,000 aligned demos (target < 1 s).
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from cli.main import app  # noqa: E402
from ordirl_batch import promp  # noqa: E402
from ordirl_batch.io.mcap_writer import write_episode  # noqa: E402

JOINTS = tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))
RATE, DURATION = 250.0, 5.0


def _write_demo(args: tuple[Path, int]) -> None:
    path, seed = args
    rng = np.random.default_rng(seed)
    n = int(RATE * DURATION) + 1
    t = np.arange(n) / RATE
    u = np.clip((t - 0.3) / (DURATION - 0.6), 0.0, 1.0)
    profile = 10 * u**3 - 15 * u**4 + 6 * u**5
    q = (rng.normal(0, 0.5, 7) + np.outer(profile, rng.normal(0, 0.8, 7))
         + np.outer(np.sin(np.pi * u), rng.normal(0, 0.2, 7)))
    write_episode(path, (t * 1e9).astype(np.int64), q, JOINTS)


def generate(folder: Path, n: int, workers: int) -> Path:
    with ProcessPoolExecutor(workers) as pool:
        list(pool.map(_write_demo, [(folder / f"bench_{i:04d}.mcap", i) for i in range(n)],
                      chunksize=8))
    labels = folder / "labels.csv"
    with open(labels, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["episode_id", "tier"])
        for i in range(n):
            w.writerow([f"bench_{i:04d}", i % 3])
    return labels


def raw_read(files: list[Path]) -> int:
    """Read and decode every message with the mcap reader; returns the message count."""
    n = 0
    factory = DecoderFactory()
    for f in files:
        with open(f, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[factory])
            for _, _, _, msg in reader.iter_decoded_messages():
                n += len(msg.position) > 0
    return n


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-demos", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        logs = Path(tmp) / "logs"
        logs.mkdir()
        t0 = time.perf_counter()
        labels = generate(logs, args.n_demos, args.workers)
        files = sorted(logs.glob("*.mcap"))
        size = sum(f.stat().st_size for f in files)
        print(f"generated {len(files)} demos (7 joints, {DURATION:g} s at {RATE:g} Hz), "
              f"{size / 1e6:.1f} MB, in {time.perf_counter() - t0:.1f} s; cpus: {os.cpu_count()}")

        raw_read(files[:5])  # warm the page cache and the imports
        t0 = time.perf_counter()
        n_msgs = raw_read(files)
        t_raw = time.perf_counter() - t0

        t_ingest = {}
        for workers in sorted({1, args.workers}, reverse=True):
            t0 = time.perf_counter()
            result = CliRunner().invoke(app, [
                "ingest", str(logs), "--labels", str(labels), "--campaign",
                str(Path(tmp) / f"campaign_{workers}"), "--workers", str(workers),
                "--no-progress"])
            t_ingest[workers] = time.perf_counter() - t0
            if result.exit_code != 0:
                sys.exit(f"ingest failed: {result.output}")

    n = len(files)
    print(f"raw read+decode (mcap reader, 1 process): {n_msgs / t_raw:10.0f} msgs/s "
          f"{n / t_raw:7.1f} demos/s  ({t_raw:.2f} s)")
    for workers, t in t_ingest.items():
        print(f"ordirl ingest (whole command, {workers} worker(s)): {n_msgs / t:10.0f} msgs/s "
              f"{n / t:7.1f} demos/s  ({t:.2f} s)  ratio ingest / raw: {t_raw / t:.2f}"
              f"  (target >= 0.5)")

    rng = np.random.default_rng(0)
    Y = rng.normal(size=(1000, 100, 7))
    promp.fit_weights(Y, 12)
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        promp.fit_weights(Y, 12)
        times.append(time.perf_counter() - t0)
    print(f"ProMP fit of 1,000 aligned demos (100 phases, 7 dofs, 12 basis): "
          f"{statistics.median(times) * 1e3:.1f} ms median of 7  (target < 1 s)")


if __name__ == "__main__":
    main()
