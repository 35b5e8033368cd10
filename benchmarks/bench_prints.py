"""Every shared print through the CLI: the figures of issue 14's table.

    python benchmarks/bench_prints.py                              # every file of shared/gcode
    python benchmarks/bench_prints.py --files move.gcode screw.gcode
    python benchmarks/bench_prints.py --jobs 1 --timeout 300

For each file of shared/gcode (``<repo>/../shared/gcode``, or /work/shared/gcode; SOURCES.md
is not G-code), placed on the paper's robot (configs/laval-3dof.yaml) the way the e2e test
places it (``tests/test_e2e_shared_gcode.py::placed_config``: the printed extent's middle at
the middle of the workspace section at the bed's height, or the smallest translation that
fits), the whole file is run as a user runs it::

    cdpr-plan FILE -c placed.yaml -o TMP/out.csv --rate 1000 -j N --report TMP/run.json -q

in a fresh process for each N of ``--jobs`` (default 1 and 2). Files without motion (a
firmware macro, a firmware config) are skipped with a note.

Columns: G-code lines; print time (the report's ``duration_s``); subpaths; planning CPU
(``plan_cpu_s`` of the -j 1 run: the CPU time of PATHSPLIT + MTTS over every chunk,
front end and writing excluded); ms of that CPU per second of print; wall time of the
whole CLI process (interpreter start, imports, cache loads, front end, planning, sampling
and writing the 1 kHz CSV) at each -j; peak RSS of each run (``ru_maxrss`` from
``os.wait4`` on the CLI process: the largest of the process and its pool workers; this
parent imports no numpy so the figure is the CLI's own); the samples left above the jerk
limit, and the JCON windows left where the samples read within it. Below the table: the median of ms per print second over the prints
and the worst print's ratio to it (goal: median <= 0.5 ms, no print above 2x the median);
prints shorter than ``--min-print-s`` (move.gcode) are left out of those two.

Before the table the first ``--warmup-lines`` lines of each file are planned once
(unreported), so every numba kernel the prints need is compiled and cached and the
figures are warm. Outputs, reports and configs live in one temporary directory that is
deleted at the end. The machine may be shared: figures from one run compare with each
other; between runs, only when the load (printed above and below the table) was alike.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from shared_prints import gcode_dir

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "configs" / "laval-3dof.yaml"

# placement in a helper process (numpy, the parser): this parent stays small, so the
# ru_maxrss of the CLI processes it starts is theirs alone
_PLACE = r"""
import json, sys
from pathlib import Path
sys.path.insert(0, sys.argv[1])
import numpy as np
from test_e2e_shared_gcode import placed_config
from cdpr_slice2traj.frontend.gcode import MOTION
out = {}
for src, work in zip(sys.argv[2::2], sys.argv[3::2]):
    Path(work).mkdir(parents=True, exist_ok=True)
    cfg_path, cfg, moves = placed_config(Path(src).read_bytes(), Path(src).name, Path(work))
    out[src] = {"config": str(cfg_path), "motion": bool(np.any(moves.kind == MOTION)),
                "origin_m": [round(float(v), 4) for v in cfg.gcode.bed.origin_m]}
print(json.dumps(out))
"""




def child_env() -> dict:
    """This checkout's sources first (the venv may hold an editable install of another)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO / "src"), env.get("PYTHONPATH")) if p)
    return env


def run_measured(argv, *, env=None, cwd=None, timeout=None) -> dict:
    """Run argv in a fresh process: exit code, wall s, CPU s and peak RSS (MiB) of the
    process and the children it waited for (``os.wait4``), stderr's text."""
    with tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err, env=env, cwd=cwd)
        deadline = None if timeout is None else t0 + timeout
        while True:
            pid, status, ru = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if deadline is not None and time.perf_counter() > deadline:
                proc.kill()
                pid, status, ru = os.wait4(proc.pid, 0)
                status = None
                break
            time.sleep(0.02)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status) if status is not None else -9
        err.seek(0)
        text = err.read().decode(errors="replace")
    return {"code": proc.returncode, "timeout": status is None, "wall_s": wall,
            "cpu_s": ru.ru_utime + ru.ru_stime, "maxrss_mib": ru.ru_maxrss / 1024, "stderr": text}


def cli_argv(gcode: Path, cfg: str, out: Path, report: Path, jobs: int, rate: float) -> list:
    return [sys.executable, "-m", "cdpr_slice2traj.cli", str(gcode), "-c", cfg, "-o", str(out),
            "--rate", repr(rate), "-j", str(jobs), "--report", str(report), "--overwrite", "-q"]


def plan_once(gcode, cfg, jobs, rate, work, timeout) -> dict:
    out, report = work / "out.csv", work / "run.json"
    r = run_measured(cli_argv(gcode, cfg, out, report, jobs, rate), env=child_env(), cwd=REPO,
                     timeout=timeout)
    if r["code"] == 0:
        r["report"] = json.loads(report.read_text())
    for p in (out, report):
        p.unlink(missing_ok=True)
    return r


def prefix_file(src: Path, n_lines: int, dst: Path) -> Path:
    with open(src, "rb") as fh, open(dst, "wb") as out:
        for _, line in zip(range(n_lines), fh):
            out.write(line)
    return dst


def count_lines(path: Path) -> int:
    data = path.read_bytes()
    return data.count(b"\n") + (0 if data.endswith(b"\n") or not data else 1)


def load_average() -> str:
    try:
        return " ".join(f"{v:.1f}" for v in os.getloadavg())
    except OSError:
        return "?"


def _cell(r, fmt) -> str:
    if r is None:
        return "-"
    if r["timeout"]:
        return "timeout"
    if r["code"]:
        return f"exit {r['code']}"
    return fmt(r)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", nargs="+", default=None,
                    help="file names in shared/gcode (or paths); default every file")
    ap.add_argument("--jobs", type=int, nargs="+", default=[1, 2], help="-j of the CLI runs")
    ap.add_argument("--rate", type=float, default=1000.0, help="output rate (Hz)")
    ap.add_argument("--warmup-lines", type=int, default=3000,
                    help="lines of each file planned once before measuring (0: no warm-up)")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per CLI run")
    ap.add_argument("--min-print-s", type=float, default=60.0,
                    help="prints shorter than this are left out of the median and worst")
    args = ap.parse_args(argv)
    if 1 not in args.jobs:
        ap.error("--jobs must include 1 (planning CPU is read from the -j 1 run)")

    d = gcode_dir()
    if args.files:
        files = [Path(f) if Path(f).is_file() else d / f for f in args.files]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            sys.exit(f"no such file: {', '.join(missing)}")
    else:
        files = sorted(p for p in d.iterdir() if p.is_file() and p.suffix.lower() != ".md")
    work = Path(tempfile.mkdtemp(prefix="bench_prints_"))
    print(f"bench_prints: {len(files)} files of {d}; cdpr-plan -o CSV --rate {args.rate:g} "
          f"-j {' / '.join(map(str, args.jobs))}; python {sys.version.split()[0]}, "
          f"{os.cpu_count()} CPUs, load {load_average()}, {time.strftime('%Y-%m-%d %H:%M')}")
    try:
        place_argv = [sys.executable, "-c", _PLACE, str(REPO / "tests")]
        for i, f in enumerate(files):
            place_argv += [str(f), str(work / f"cfg{i}")]
        res = subprocess.run(place_argv, capture_output=True, text=True, env=child_env(), cwd=REPO)
        if res.returncode:
            sys.exit(f"placing the prints failed:\n{res.stderr[-4000:]}")
        placed = json.loads(res.stdout.strip().splitlines()[-1])
        todo = []
        for f in files:
            p = placed[str(f)]
            if not p["motion"]:
                print(f"  {f.name}: no motion (not a print): skipped")
                continue
            todo.append((f, p["config"]))
            print(f"  {f.name}: bed origin_m {p['origin_m']}")

        if args.warmup_lines > 0:
            t0 = time.perf_counter()
            for f, cfg in todo:
                g = prefix_file(f, args.warmup_lines, work / "warmup.gcode")
                r = plan_once(g, cfg, 1, args.rate, work, args.timeout)
                if r["code"]:
                    print(f"  warm-up of {f.name} failed (exit {r['code']}): "
                          f"{r['stderr'].strip()[-300:]}")
            print(f"warm-up (first {args.warmup_lines} lines of each print, -j 1; JIT compile "
                  f"or cache load): {time.perf_counter() - t0:.1f} s")

        rows = []
        for f, cfg in todo:
            runs = {j: plan_once(f, cfg, j, args.rate, work, args.timeout) for j in args.jobs}
            rows.append((f, count_lines(f), runs))
            for j, r in runs.items():
                if r["code"]:
                    print(f"  {f.name} -j {j}: exit {r['code']}: {r['stderr'].strip()[-300:]}")

        wall_h = "".join(f" {'wall -j' + str(j) + ' s':>11}" for j in args.jobs)
        rss_h = "".join(f" {'RSS -j' + str(j):>9}" for j in args.jobs)
        print(f"\n{'print':<26} {'lines':>8} {'print s':>8} {'subpaths':>8} {'CPU s':>7} "
              f"{'ms/s':>6}{wall_h}{rss_h} {'j over':>6} {'windows':>7}")
        per_s, short = [], []
        for f, n_lines, runs in rows:
            r1 = runs[1]
            rep = r1.get("report")
            ms = None
            if rep and rep["duration_s"] > 0:
                ms = rep["plan_cpu_s"] * 1e3 / rep["duration_s"]
                if rep["duration_s"] >= args.min_print_s:
                    per_s.append((ms, f.name))
                else:
                    short.append(f.name)
            walls = "".join(f" {_cell(runs[j], lambda r: format(r['wall_s'], '.1f')):>11}"
                            for j in args.jobs)
            rss = "".join(f" {_cell(runs[j], lambda r: format(r['maxrss_mib'], '.0f') + ' MiB'):>9}"
                          for j in args.jobs)
            print(f"{f.name[:26]:<26} {n_lines:>8,} "
                  f"{_cell(r1, lambda r: format(r['report']['duration_s'], '.1f')):>8} "
                  f"{_cell(r1, lambda r: format(r['report']['subpaths'], ',')):>8} "
                  f"{_cell(r1, lambda r: format(r['report']['plan_cpu_s'], '.2f')):>7} "
                  f"{(format(ms, '.3f') if ms is not None else '-'):>6}{walls}{rss} "
                  f"{_cell(r1, lambda r: str(r['report']['jerk_excess_samples'])):>6} "
                  f"{_cell(r1, lambda r: str(r['report']['jcon_windows_left'])):>7}")
        print("columns: print s = planned duration; CPU s = plan_cpu_s of the -j 1 run "
              "(PATHSPLIT + MTTS, every chunk); ms/s = CPU ms per second of print; wall = the "
              "whole CLI process; RSS = ru_maxrss of the CLI and its workers; j over = "
              "samples above the jerk limit; windows = JCON windows left where the samples read "
              "within it")
        if short:
            print(f"not in the median (print shorter than {args.min_print_s:g} s: start-up "
                  f"dominates): {', '.join(short)}")
        if per_s:
            med = statistics.median(v for v, _ in per_s)
            worst, name = max(per_s)
            ratio = worst / med if med > 0 else float("inf")
            print(f"ms of planning CPU per print second over {len(per_s)} prints: median "
                  f"{med:.3f} ms (goal <= 0.5: {'met' if med <= 0.5 else 'NOT met'}), worst "
                  f"{worst:.3f} ms ({name}) = {ratio:.2f}x the median (goal <= 2: "
                  f"{'met' if ratio <= 2.0 else 'NOT met'})")
        print(f"load average at the end: {load_average()} (on {os.cpu_count()} CPUs)")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
