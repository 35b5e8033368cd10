"""Peak memory of long prints written end to end through the CLI at 1 kHz (issue 5).

    python benchmarks/bench_memory.py                     # 0.25, 0.5, 1, 2, 4 h; CSV and MCAP
    python benchmarks/bench_memory.py --hours 1 4 --formats mcap
    python benchmarks/bench_memory.py --jobs 2            # the CLI's default on 2 cores
    python benchmarks/bench_memory.py --spiral 5 20 80    # also one-subpath spirals (minutes)

Input: the largest real print in shared/gcode (``<repo>/../shared``, or /work/shared), first
run as it is (the "real print" row), then made longer: the whole file is repeated with
every Z of its G0/G1 moves raised by the part height per copy (so the copies stack; each
copy's own ``G92 E0`` resets the extruder), and the last copy is cut at a layer boundary
(``;LAYER:`` comments, or else each new Z) so that the print lasts about each of
``--hours``. The number of layers is estimated from the real print's planned duration and
the slicer's ``;TIME_ELAPSED:`` comments (or line counts). Robot: configs/laval-3dof.yaml
with the bed placed so that the part's centre is at robot x = y = 0, z = 5.0 m.

With ``--spiral``: the same for spiral vases whose whole print is one subpath (a smooth
helix of 0.2 mm pitch, radius 30 mm, 1 degree segments at 30 mm/s, centred on the bed of
configs/laval-3dof.yaml as it is), lasting about each number of minutes given: whether the
peak is flat in the length of a subpath, not only of a print.

After an unreported warm-up (the first layer alone, so numba's cache is filled), each case
is ``cdpr-plan IN.gcode -c CFG.yaml -o /tmp/.../out.{csv,mcap} -j N --report R -q`` run in
a FRESH process (a small wrapper calls the CLI's ``main`` in-process, so it can
read its own ``resource.getrusage``). Reported: print duration and samples (from the
report), wall time of the CLI call (planning + sampling + writing), samples/s, and peak
RSS: ``ru_maxrss`` of the process (and of its worker processes, with -j > 1) and
/proc VmHWM, plus the RSS after the imports (the fixed cost). ru_maxrss is inherited across
exec, so this parent stays small (no numpy, no planning here) to keep it meaningful.
G-code, config, outputs and reports live in one temporary directory under /tmp that is
deleted at the end.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from shared_prints import largest_print

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "configs" / "laval-3dof.yaml"

_WRAPPER = r"""
import json, os, resource, sys, time
def vm(key):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key):
                return int(line.split()[1]) / 1024
t0 = time.perf_counter()
import numpy, numba
from cdpr_slice2traj import cli
from cdpr_slice2traj import pipeline
from cdpr_slice2traj.output import csvfile as output_csv
from cdpr_slice2traj.output import mcap as output_mcap
base = vm("VmRSS:")
t1 = time.perf_counter()
code = 0
try:
    cli.main(sys.argv[1:], prog_name="cdpr-plan", standalone_mode=False)
except SystemExit as exc:
    code = exc.code or 0
t2 = time.perf_counter()
me = resource.getrusage(resource.RUSAGE_SELF)
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"code": code, "import_s": t1 - t0, "run_s": t2 - t1, "base_rss_mib": base,
                  "maxrss_mib": me.ru_maxrss / 1024, "children_maxrss_mib": kids.ru_maxrss / 1024,
                  "hwm_mib": vm("VmHWM:"), "cpu_s": me.ru_utime + me.ru_stime}))
"""

# bed origin (needs numpy and the parser: done in a helper process to keep this one small)
_ORIGIN = r"""
import json, sys
sys.path.insert(0, sys.argv[3])
import bench_print as bp
from cdpr_slice2traj.config import load_config
from cdpr_slice2traj.frontend.gcode import parse_gcode
cfg = load_config(sys.argv[2])
data = open(sys.argv[1], "rb").read()
c, lo, hi = bp.centred_config(cfg, parse_gcode(data, sys.argv[1]), 5.0)
print(json.dumps(list(c.gcode.bed.origin_m)))
"""

_Z_WORD = re.compile(r"([Zz])\s*([-+]?(?:\d+\.?\d*|\.\d+))")
_MOVE = re.compile(r"^\s*(?:[Nn]\d+\s*)?[Gg]0*[01](?!\d)")




def _shift_z(line: str, dz: float) -> str:
    if dz == 0.0 or not _MOVE.match(line):
        return line
    code, sep, comment = line.partition(";")
    code = _Z_WORD.sub(lambda m: f"{m.group(1)}{float(m.group(2)) + dz:.4f}", code)
    return code + sep + comment


def layer_starts(lines):
    """Line indices where each layer starts: ';LAYER:' comments, else each new highest Z."""
    marks = [i for i, ln in enumerate(lines) if ln.startswith(";LAYER:")]
    if marks:
        return marks
    top, out = -math.inf, []
    for i, ln in enumerate(lines):
        if _MOVE.match(ln):
            m = _Z_WORD.search(ln.partition(";")[0])
            if m and float(m.group(2)) > top + 1e-9:
                top = float(m.group(2))
                out.append(i)
    return out


def part_height(lines) -> float:
    zs = [float(m.group(2)) for ln in lines if _MOVE.match(ln)
          for m in [_Z_WORD.search(ln.partition(";")[0])] if m]
    return max(zs) if zs else 0.0


def layer_fractions(lines, starts):
    """Fraction of the print done at each layer start, and 1.0 at the end.

    From ';TIME_ELAPSED:' (Cura) comments when there is one per layer, else by line count."""
    ends = [float(ln.split(":", 1)[1]) for ln in lines if ln.startswith(";TIME_ELAPSED:")]
    if len(ends) == len(starts) and ends[-1] > 0:
        return [0.0] + [e / ends[-1] for e in ends[:-1]] + [1.0]
    n = len(lines)
    return [s / n for s in starts] + [1.0]


def synthetic(lines, copies_layers, starts, dz_per_copy):
    """Text of ``copies_layers`` = (whole copies, extra layers) stacked copies of ``lines``."""
    whole, extra = copies_layers
    out = []
    for k in range(whole):
        out.extend(_shift_z(ln, k * dz_per_copy) for ln in lines)
    if extra:
        cut = starts[extra] if extra < len(starts) else len(lines)
        out.extend(_shift_z(ln, whole * dz_per_copy) for ln in lines[:cut])
    return "\n".join(out) + "\n"


def spiral_vase(minutes: float) -> str:
    """G-code of one smooth helix (one subpath) that prints for about ``minutes``."""
    seg, r_mm, pitch_mm = 360, 30.0, 0.2
    turn_s = 2.0 * math.pi * r_mm / 30.0
    steps = max(seg, int(minutes * 60.0 / turn_s * seg))
    k = np.arange(1, steps + 1)
    a = 2.0 * math.pi * k / seg
    x, y, z = r_mm * np.cos(a), r_mm * np.sin(a), 0.2 + pitch_mm * k / seg
    e = 0.05 * np.cumsum(np.hypot(np.diff(x, prepend=r_mm), np.diff(y, prepend=0.0)))
    head = f"G21\nG90\nM82\nG92 E0\nG1 F1800\nG0 X{r_mm:.3f} Y0 Z0.2\n"
    return head + "".join(f"G1 X{xi:.3f} Y{yi:.3f} Z{zi:.4f} E{ei:.5f}\n"
                          for xi, yi, zi, ei in zip(x, y, z, e))


def plan_layers(target_s, base_s, fractions):
    """(whole copies, extra layers) whose estimated duration is closest to target_s."""
    n_layers = len(fractions) - 1
    best = None
    for whole in range(int(target_s // base_s) + 2):
        for extra in range(n_layers):
            if whole == 0 and extra == 0:
                continue
            est = base_s * (whole + fractions[extra])
            if best is None or abs(est - target_s) < best[0]:
                best = (abs(est - target_s), (whole, extra), est)
    return best[1], best[2]


def run_case(gcode, cfg, fmt, jobs, work):
    out = work / f"out.{fmt}"
    report = work / "report.json"
    argv = [sys.executable, "-c", _WRAPPER, str(gcode), "-c", str(cfg), "-o", str(out),
            "-j", str(jobs), "--report", str(report), "--overwrite", "-q"]
    t0 = time.perf_counter()
    res = subprocess.run(argv, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    try:
        r = json.loads(res.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        sys.exit(f"case failed ({gcode.name}, {fmt}):\n{res.stdout[-2000:]}\n{res.stderr[-4000:]}")
    if r["code"]:
        sys.exit(f"cdpr-plan exited {r['code']} ({gcode.name}, {fmt}):\n{res.stderr[-4000:]}")
    summ = json.loads(report.read_text())
    r.update(wall_s=wall, bytes=out.stat().st_size, duration_s=summ["duration_s"],
             samples=summ["samples"], plan_s=summ["plan_time_s"],
             front_s=summ["front_end_time_s"], subpaths=summ["subpaths"])
    out.unlink()
    report.unlink()
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("gcode", nargs="?", type=Path, default=None)
    ap.add_argument("--hours", type=float, nargs="+", default=[0.25, 0.5, 1, 2, 4],
                    help="target print durations of the synthetic prints")
    ap.add_argument("--formats", nargs="+", choices=["csv", "mcap"], default=["csv", "mcap"])
    ap.add_argument("--jobs", type=int, default=1, help="cdpr-plan -j (default 1)")
    ap.add_argument("--spiral", type=float, nargs="*", default=[],
                    help="also one-subpath spiral vases of about these print minutes")
    ap.add_argument("--keep", action="store_true", help="keep the temporary directory")
    args = ap.parse_args(argv)

    src = args.gcode or largest_print()
    lines = src.read_text(errors="replace").splitlines()
    starts = layer_starts(lines)
    fr = layer_fractions(lines, starts)
    dz = part_height(lines)
    work = Path(tempfile.mkdtemp(prefix="bench_memory_", dir=tempfile.gettempdir()))
    print(f"bench_memory: {src.name} ({len(lines):,} lines, {len(starts)} layers, part "
          f"{dz:g} mm high); cdpr-plan -j {args.jobs}, 1 kHz; work dir {work}; python "
          f"{sys.version.split()[0]}, {os.cpu_count()} CPUs, {time.strftime('%Y-%m-%d %H:%M')}")
    try:
        import yaml
        origin = json.loads(subprocess.run(
            [sys.executable, "-c", _ORIGIN, str(src), str(CONFIG), str(Path(__file__).parent)],
            capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1])
        cfg_data = yaml.safe_load(CONFIG.read_text())
        cfg_data["gcode"]["bed"]["origin_m"] = origin
        cfg = work / "robot.yaml"
        cfg.write_text(yaml.safe_dump(cfg_data, sort_keys=False))
        print(f"bed origin_m {[round(v, 4) for v in origin]}; this process: peak RSS "
              f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")
        hdr = (f"{'case':<22} {'fmt':<4} {'G-code lines':>12} {'print':>8} {'samples':>11} "
               f"{'wall s':>7} {'plan s':>7} {'samples/s':>10} {'MB out':>7} "
               f"{'maxrss':>7} {'VmHWM':>6} {'import':>6}")
        rows = []

        def show(name, n_lines, fmt, r, kind="prints"):
            peak = max(r["maxrss_mib"], r["children_maxrss_mib"])
            print(f"{name:<22} {fmt:<4} {n_lines:>12,} {r['duration_s'] / 3600:>7.2f}h "
                  f"{r['samples']:>11,} {r['run_s']:>7.1f} {r['front_s'] + r['plan_s']:>7.1f} "
                  f"{r['samples'] / r['run_s']:>10,.0f} {r['bytes'] / 1e6:>7.0f} "
                  f"{peak:>6.0f}M {r['hwm_mib']:>5.0f}M {r['base_rss_mib']:>5.0f}M", flush=True)
            rows.append((kind, fmt, r))

        # warm-up: fill the numba cache if the sources changed (not reported as a case)
        g = work / "warmup.gcode"
        g.write_text(synthetic(lines, (0, 1), starts, dz))
        t0 = time.perf_counter()
        for fmt in args.formats:
            run_case(g, cfg, fmt, args.jobs, work)
        g.unlink()
        print(f"warm-up (first layer, each format, JIT compile or cache load): "
              f"{time.perf_counter() - t0:.1f} s")
        print(hdr)
        base = {}
        for fmt in args.formats:
            base[fmt] = run_case(src, cfg, fmt, args.jobs, work)
            show("real print (1 copy)", len(lines), fmt, base[fmt])
        base_s = base[args.formats[0]]["duration_s"]
        for h in args.hours:
            (whole, extra), est = plan_layers(h * 3600.0, base_s, fr)
            text = synthetic(lines, (whole, extra), starts, dz)
            g = work / f"synthetic_{h:g}h.gcode"
            g.write_text(text)
            n_lines = text.count("\n")
            name = f"{h:g} h: {whole}+{extra}/{len(starts)}"
            for fmt in args.formats:
                show(name, n_lines, fmt, run_case(g, cfg, fmt, args.jobs, work))
            g.unlink()
        for minutes in args.spiral:
            g = work / f"spiral_{minutes:g}min.gcode"
            text = spiral_vase(minutes)
            g.write_text(text)
            for fmt in args.formats:
                show(f"spiral {minutes:g} min", text.count("\n"), fmt,
                     run_case(g, CONFIG, fmt, args.jobs, work), kind="spirals")
            g.unlink()
        print("columns: print = planned duration; wall s = the CLI call in the fresh process "
              "(imports excluded); plan s = front end + PATHSPLIT/MTTS (inside wall); "
              "maxrss = ru_maxrss (max of process and workers); VmHWM = /proc high-water mark; "
              "import = RSS after imports")
        for fmt in args.formats:
            for kind in ("prints", "spirals"):
                rs = [r for k, f, r in rows if f == fmt and k == kind]
                if len(rs) >= 2:
                    rs.sort(key=lambda r: r["samples"])
                    a, b = rs[0], rs[-1]
                    slope = ((b["maxrss_mib"] - a["maxrss_mib"]) /
                             ((b["duration_s"] - a["duration_s"]) / 3600.0))
                    print(f"{fmt}, {kind}: peak RSS {a['maxrss_mib']:.0f} MiB at "
                          f"{a['duration_s'] / 3600:.2f} h -> {b['maxrss_mib']:.0f} MiB at "
                          f"{b['duration_s'] / 3600:.2f} h: {slope:+.0f} MiB per print hour")
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
