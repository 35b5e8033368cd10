"""Throughput of the G-code parser on the real slicer samples in shared/gcode.

    python benchmarks/bench_gcode.py                # every sample, best of 7 warm runs
    python benchmarks/bench_gcode.py --repeat 20 --no-cold FILE ...

First run: two fresh processes time ``import`` plus one ``parse_gcode_file`` of the
largest file: one with an empty numba cache (NUMBA_CACHE_DIR set to a temporary
directory, so everything is JIT-compiled, as on a clean checkout) and one with the normal
cache (what every later run pays). The repository's own cache is not touched.

Warm: for each file, lines, records, the time of the first call in this (already warmed
up) process, and lines/s = lines / best of ``--repeat`` calls of ``parse_gcode`` on
bytes already in memory (file reading excluded). Target: >= 1,000,000 lines/s.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET = 1_000_000

_FIRST_RUN = """
import sys, time
t0 = time.perf_counter()
from cdpr_slice2traj.frontend.gcode import parse_gcode_file
t1 = time.perf_counter()
m = parse_gcode_file(sys.argv[1])
t2 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f} {m.n_lines}")
"""


def sample_dir() -> Path:
    repo = Path(__file__).resolve().parents[1]
    for d in (repo.parent / "shared" / "gcode", Path("/work/shared/gcode")):
        if d.is_dir():
            return d
    sys.exit("no shared/gcode directory beside the repository or at /work/shared/gcode")


def first_run(path: Path, cache_dir: str | None) -> str:
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run([sys.executable, "-c", _FIRST_RUN, str(path)], env=env,
                         capture_output=True, text=True, check=True).stdout.split()
    t_imp, t_parse, n = float(out[0]), float(out[1]), int(out[2])
    return (f"import {t_imp:.2f} s + first parse {t_parse:.2f} s = {t_imp + t_parse:.2f} s "
            f"({n} lines)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", type=Path)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--no-cold", action="store_true", help="skip the fresh-process first runs")
    args = ap.parse_args(argv)
    files = args.files or sorted(p for p in sample_dir().iterdir()
                                 if p.suffix in (".gcode", ".g"))
    print(f"cpus {os.cpu_count()}, python {sys.version.split()[0]}, repeat {args.repeat}")
    if not args.no_cold:
        big = max(files, key=lambda p: p.stat().st_size)
        with tempfile.TemporaryDirectory(prefix="bench_gcode_numba_") as tmp:
            print(f"first run, empty JIT cache (compiles): {first_run(big, tmp)}")
        print(f"first run, JIT cache present:          {first_run(big, None)}")

    from cdpr_slice2traj.frontend.gcode import parse_gcode
    parse_gcode(b"G28\nG1 X1\nG2 X2 I0.5\n")           # compile / load the kernels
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
