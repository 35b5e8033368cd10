"""Throughput of the G-code parser on the real slicer samples in shared/gcode.

    python benchmarks/bench_gcode.py               # every sample file, best of 7 warm runs
    python benchmarks/bench_gcode.py --repeat 20 FILE ...

For each file: lines, records, the first-run time (in a fresh process that includes
loading the JIT cache, or compiling it if there is none) and the warm lines/s, which is
the number of lines over the best of ``--repeat`` calls of ``parse_gcode`` on bytes
already in memory (file reading is excluded). The target is >= 1,000,000 lines/s.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

TARGET = 1_000_000


def sample_dir() -> Path:
    repo = Path(__file__).resolve().parents[1]
    for d in (repo.parent / "shared" / "gcode", Path("/work/shared/gcode")):
        if d.is_dir():
            return d
    sys.exit("no shared/gcode directory beside the repository or at /work/shared/gcode")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", type=Path)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args(argv)
    files = args.files or sorted(p for p in sample_dir().iterdir()
                                 if p.suffix in (".gcode", ".g"))

    t0 = time.perf_counter()
    from cdpr_slice2traj.gcode import parse_gcode
    t_import = time.perf_counter() - t0
    t0 = time.perf_counter()
    parse_gcode(b"G1 X1\n")
    t_first = time.perf_counter() - t0
    print(f"import {t_import:.2f} s (includes eager helper JIT/cache load), "
          f"first call {t_first:.2f} s (main kernel JIT or cache load); "
          f"cpus {os.cpu_count()}, repeat {args.repeat}")
    print(f"{'file':<32}{'bytes':>10}{'lines':>8}{'records':>9}{'first ms':>10}"
          f"{'best ms':>9}{'lines/s':>13}")
    worst = float("inf")
    tot_lines = tot_time = 0.0
    for f in files:
        data = f.read_bytes()
        t0 = time.perf_counter()
        mv = parse_gcode(data, str(f))
        first = time.perf_counter() - t0
        best = float("inf")
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            parse_gcode(data, str(f))
            best = min(best, time.perf_counter() - t0)
        rate = mv.n_lines / best
        if mv.n_lines > 1000:
            worst = min(worst, rate)
            tot_lines += mv.n_lines
            tot_time += best
        print(f"{f.name:<32}{len(data):>10}{mv.n_lines:>8}{len(mv):>9}{first * 1e3:>10.1f}"
              f"{best * 1e3:>9.2f}{rate:>13,.0f}")
    if tot_time:
        print(f"slicer files (> 1000 lines): {tot_lines / tot_time:,.0f} lines/s overall, "
              f"slowest {worst:,.0f} lines/s; target {TARGET:,} -> "
              f"{'PASS' if worst >= TARGET else 'FAIL'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
