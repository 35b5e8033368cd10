"""Throughput and memory of the CSV and MCAP writers on synthetic 1 kHz prints.

    python benchmarks/bench_writers.py            # 1 M samples: CSV (default / all columns), MCAP
    python benchmarks/bench_writers.py --long     # also 1 h and 4 h MCAP and CSV streams, each
                                                  # in a fresh process, with peak RSS

Data: a smooth print-like trajectory for the paper's 3-cable robot (circular boundary with
a ripple, layers 0.2 mm apart, feature changing every few seconds), cable lengths by
inverse kinematics, static tensions for 1 kg, speed from the analytic derivative, E from
the arc length, integer motor counts. Everything is full-precision float64. Blocks of
65,536 samples, as the pipeline feeds them. Output goes to /tmp and is deleted.
Times are the best of ``--repeat`` runs and exclude data generation (blocks are made
beforehand), except in the long runs, which generate each block on the fly (the
generation time is measured separately and reported).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

from cdpr_slice2traj.mtts.kinematics import cable_lengths, tensions_npkg
from cdpr_slice2traj.output.csvfile import write_csv
from cdpr_slice2traj.output.mcap import write_mcap
from cdpr_slice2traj.types import EventMarker, PathMarker
from cdpr_slice2traj.types import SampleBlock

ANCHORS = np.array([[5.0655, -1.9978, -0.0652], [-5.1958, -2.3085, -0.0096],
                    [0.1302, 4.3064, 0.0747]])
RATE = 1000
BLOCK = 65_536
ALL_EXTRA = ("speed", "tension", "feature", "gcode_line", "motor")
LAYER_S = 60.0               # one layer per minute
COUNTS_PER_M = 2048 / (2 * np.pi * 0.02)


def synthetic_blocks(n: int, block: int = BLOCK):
    """Yield SampleBlocks of a smooth synthetic print, ``n`` samples in all."""
    w = 2 * np.pi / 20.0                      # one lap of the boundary every 20 s
    for s in range(0, n, block):
        idx = np.arange(s, min(n, s + block), dtype=np.int64)
        t = idx / RATE
        r = 0.3 + 0.02 * np.sin(9 * w * t)
        dr = 0.02 * 9 * w * np.cos(9 * w * t)
        layer = np.floor(t / LAYER_S)
        p = np.column_stack([r * np.cos(w * t), r * np.sin(w * t), 5.3 - 0.0002 * layer])
        v = np.column_stack([dr * np.cos(w * t) - r * w * np.sin(w * t),
                             dr * np.sin(w * t) + r * w * np.cos(w * t), np.zeros_like(t)])
        a = np.column_stack([-r * w * w * np.cos(w * t), -r * w * w * np.sin(w * t),
                             np.zeros_like(t)])
        speed = np.linalg.norm(v, axis=1)
        lengths = cable_lengths(p, ANCHORS)
        feature = (idx // 3700 % 3).astype(np.int8)
        paths = tuple(PathMarker(int(i // 3700), int(i), int(i // 3700 % 3),
                                 p[i - s:i - s + 3700:50]) for i in idx[idx % 3700 == 0])
        events = tuple(EventMarker(int(i), int(i // 100), "M106 S255")
                       for i in idx[idx % 60_000 == 0])
        yield SampleBlock(
            index=idx, t_s=t, position_m=p, length_m=lengths,
            e_mm=np.cumsum(speed) * 0.033, feature=feature, gcode_line=idx // 100 + 1,
            speed_mps=speed, tension_n=tensions_npkg(p, a, ANCHORS) * 1.0,
            motor_counts=np.rint(lengths * COUNTS_PER_M).astype(np.int64),
            events=events, paths=paths)


def _mcap(path, blocks):
    with open(path, "wb") as f:
        return write_mcap(f, blocks, n_cables=3, anchors_m=ANCHORS, rate_hz=RATE,
                          metadata={"bench": "synthetic"}, start_time_ns=1_700_000_000 * 10**9)


def _csv(path, blocks, columns=()):
    with open(path, "wb") as f:
        return write_csv(f, blocks, n_cables=3, columns=columns)


def _timed(fn, path, blocks, repeat):
    """Best wall time and best CPU time (all threads) of ``repeat`` runs, and the size."""
    best = cpu = float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn(path, blocks)
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
        size = os.path.getsize(path)
        os.unlink(path)
    return best, cpu, size


def short(n: int, repeat: int) -> None:
    blocks = list(synthetic_blocks(n))
    _csv(os.devnull, blocks[:1])              # numba compile / cache load, not timed
    path = os.path.join(tempfile.gettempdir(), "bench_writers.out")
    for label, fn in (("CSV default columns", _csv),
                      ("CSV all columns", lambda p, b: _csv(p, b, ALL_EXTRA)),
                      ("MCAP", _mcap)):
        secs, cpu, size = _timed(fn, path, blocks, repeat)
        print(f"{label:20s} {n / secs:12,.0f} samples/s  {secs:6.2f} s wall  {cpu:6.2f} s CPU  "
              f"{size / n:6.1f} B/sample  ({size / 1e6:.1f} MB)")


def _peak_rss_mib() -> tuple[float, float | None]:
    """Peak RSS in MiB: getrusage's ru_maxrss, and /proc's VmHWM (None if unavailable).
    ru_maxrss survives exec, so it can include the parent's RSS at fork time; VmHWM
    belongs to this process image alone."""
    maxrss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    try:
        with open("/proc/self/status") as f:
            hwm = next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
        return maxrss, hwm / 1024
    except (OSError, StopIteration):
        return maxrss, None


def child(kind: str, n: int) -> None:
    """One long stream in this (fresh) process; prints a JSON line."""
    rss0 = _peak_rss_mib()
    t0 = time.perf_counter()
    if kind == "gen":
        for _ in synthetic_blocks(n):
            pass
        size = 0
    else:
        path = os.path.join(tempfile.gettempdir(), f"bench_writers_{kind}_{n}.out")
        try:
            (_mcap if kind == "mcap" else _csv)(path, synthetic_blocks(n))
            size = os.path.getsize(path)
        finally:
            if os.path.exists(path):
                os.unlink(path)
    secs = time.perf_counter() - t0
    print(json.dumps({"kind": kind, "n": n, "s": secs, "cpu_s": time.process_time(),
                      "bytes": size, "rss0_mib": rss0, "peak_rss_mib": _peak_rss_mib()}))


def long(kinds=("mcap", "csv")) -> None:
    print("long streams, each in a fresh process (generation included; 'gen' = generation only):")
    for n, label in ((3_600_000, "1 h"), (14_400_000, "4 h")):
        for kind in ("gen",) + tuple(kinds):
            out = subprocess.run([sys.executable, __file__, "--child", kind, str(n)],
                                 check=True, capture_output=True, text=True).stdout
            r = json.loads(out.strip().splitlines()[-1])
            (max0, hwm0), (max1, hwm1) = r["rss0_mib"], r["peak_rss_mib"]
            print(f"{label} {kind:4s} {n:>11,} samples  {r['s']:6.1f} s wall {r['cpu_s']:6.1f} s "
                  f"CPU  {n / r['s']:10,.0f} samples/s  {r['bytes'] / n:6.1f} B/sample  "
                  f"peak RSS: getrusage {max1:4.0f} MiB, VmHWM {hwm1 or 0:4.0f} MiB "
                  f"(at start {max0:.0f} / {hwm0 or 0:.0f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=1_000_000, help="samples in the short runs")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--long", action="store_true", help="also the 1 h and 4 h streams")
    ap.add_argument("--child", nargs=2, metavar=("KIND", "N"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child[0], int(args.child[1]))
        return
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, {os.cpu_count()} CPUs")
    if args.long:                 # first, while this process is small (ru_maxrss survives exec)
        long()
    short(args.n, args.repeat)


if __name__ == "__main__":
    main()
