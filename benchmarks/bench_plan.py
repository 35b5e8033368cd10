"""Planner speed, optimality and cost per metre (issue 2 targets).

    python benchmarks/bench_plan.py                  # everything, about a minute on 2 cores
    python benchmarks/bench_plan.py --repeat 9       # more warm runs per median
    python benchmarks/bench_plan.py --no-cold --no-toppra --lengths 5 25   # quick look

(a) samples/paper_path.csv with every limit of configs/laval-3dof.yaml: trajectory
    duration; warm planning time (``plan_toolpaths``: PATHSPLIT + MTTS, median of
    ``--repeat`` >= 5 runs after one warm-up); first run in a FRESH process (interpreter,
    imports, read the CSV, plan once), once with an empty numba cache (NUMBA_CACHE_DIR = a
    new temporary directory, so every kernel is JIT-compiled) and once more with that
    cache filled (kernels loaded from it). The repository's own cache is not touched.
    Target: warm <= 50 ms.
(b) speed and tension only (``accel_mps2`` and ``tangential_jerk_mps3`` set to None):
    duration, warm planning time, and the TOPP-RA optimum (benchmarks/toppra_reference.py)
    computed in this process on the SAME subpaths the planner plans (PATHSPLIT's output:
    resampled 1 mm points, split per subpath) and on the exact paper geometry. Target:
    duration / TOPP-RA optimum <= 1.01.
(c) linear cost: a 100 m smooth 3D curve (lines and 0.2 m arcs of a rounded square in
    plan, height varying as a sine along the path, 4 sharp 90-degree corners), statically
    feasible (checked), planned with every limit for its first 5, 25, 50 and 100 m:
    planning time (median of ``--repeat-long``) and time per metre.

A compact table of every figure against its target ends the output.
"""
from __future__ import annotations

import argparse
import dataclasses
import glob
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
CONFIG = REPO / "configs" / "laval-3dof.yaml"
PAPER_CSV = REPO / "samples" / "paper_path.csv"

WARM_TARGET_S = 0.050
RATIO_TARGET = 1.01
PAPER = {"all limits": 5.104, "speed+tension": 4.544, "bang-bang": 4.432, "matlab_s": 2.3}

# one fresh process: interpreter start is timed by the parent; the child times its imports
# and its first (compiling or cache-loading) plan
_FIRST_RUN = r"""
import sys, time, json
t0 = time.perf_counter()
from cdpr_slice2traj.config import load_config
from cdpr_slice2traj import pipeline
from cdpr_slice2traj.frontend.pathcsv import read_path_csv
t1 = time.perf_counter()
cfg = load_config(sys.argv[1])
tp = pipeline.toolpaths_from_points(read_path_csv(sys.argv[2]))
t2 = time.perf_counter()
job = pipeline.plan_toolpaths(tp, cfg)
t3 = time.perf_counter()
job2 = pipeline.plan_toolpaths(tp, cfg)
t4 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "read_s": t2 - t1, "first_plan_s": t3 - t2,
                  "second_plan_s": t4 - t3, "duration_s": job.duration_s}))
"""


# ---------------------------------------------------------------------------- helpers
def _median_time(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times), out


def _cache_files(d):
    return sorted(glob.glob(os.path.join(d, "**", "*.nb[ic]"), recursive=True))


def _fresh_process(cache_dir, csv):
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", _FIRST_RUN, str(CONFIG), str(csv)], env=env,
                         capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        sys.exit(f"fresh-process run failed:\n{res.stderr}")
    r = json.loads(res.stdout.strip().splitlines()[-1])
    r["wall_s"] = wall
    return r


def cold_runs(csv):
    """First run in a fresh process with an empty, then a filled, numba cache."""
    with tempfile.TemporaryDirectory(prefix="bench_plan_numba_") as tmp:
        empty = _fresh_process(tmp, csv)
        n_after_empty = len(_cache_files(tmp))
        before = {f: os.path.getmtime(f) for f in _cache_files(tmp)}
        warm = _fresh_process(tmp, csv)
        after = {f: os.path.getmtime(f) for f in _cache_files(tmp)}
        rewritten = sum(1 for f, m in after.items() if before.get(f) != m)
    return empty, warm, n_after_empty, rewritten


def _fmt_first(tag, r):
    rest = r["wall_s"] - r["import_s"] - r["read_s"] - r["first_plan_s"] - r["second_plan_s"]
    return (f"  first run, {tag}: {r['wall_s']:6.2f} s process wall = interpreter+exit "
            f"{rest:.2f} + imports {r['import_s']:.2f} + read {r['read_s']:.3f} + first plan "
            f"{r['first_plan_s']:.2f} (+ second plan {r['second_plan_s'] * 1e3:.1f} ms)")


# ---------------------------------------------------------------------------- (c) 100 m path
SQUARE_HALF_M = 0.5      # rounded square in plan: x, y in [-0.5, 0.5]
FILLET_M = 0.2
Z_CENTRE_M, Z_AMPL_M, Z_PERIOD_M = 4.75, 0.30, 20.0
SHARP_LAPS = (0, 7, 14, 21)   # laps whose first corner is left sharp (a 90-degree turn)


def _lap_xy(sharp_first, ds):
    """One lap of the rounded square, counter-clockwise from the middle of its bottom side,
    sampled about every ``ds`` metres. The start point is omitted (the previous lap's end)."""
    import numpy as np
    h, r = SQUARE_HALF_M, FILLET_M
    corners = [np.array(c, float) for c in ((h, -h), (h, h), (-h, h), (-h, -h))]
    dirs = [np.array(d, float) for d in ((1, 0), (0, 1), (-1, 0), (0, -1))]
    pts = []
    cur = np.array([0.0, -h])

    def line(p0, p1):
        n = max(1, int(math.ceil(np.linalg.norm(p1 - p0) / ds)))
        f = np.arange(1, n + 1)[:, None] / n
        pts.append(p0 + f * (p1 - p0))
        return p1

    for k in range(4):
        c, din, dout = corners[k], dirs[k], dirs[(k + 1) % 4]
        if sharp_first and k == 0:
            cur = line(cur, c)
            continue
        cur = line(cur, c - r * din)
        centre = c - r * din + r * dout
        a0 = math.atan2(*(cur - centre)[::-1])
        n = max(2, int(math.ceil(r * math.pi / 2 / ds)))
        ang = a0 + (math.pi / 2) * np.arange(1, n + 1) / n
        pts.append(centre + r * np.column_stack([np.cos(ang), np.sin(ang)]))
        cur = pts[-1][-1].copy()
    line(cur, np.array([0.0, -h]))
    return np.concatenate(pts)


def long_path(length_m=100.0, ds=0.0005):
    """(N, 3) polyline of at least ``length_m`` of 3D length, robot frame (z down)."""
    import numpy as np
    laps, total, lap = [np.array([[0.0, -SQUARE_HALF_M]])], 0.0, 0
    while total < length_m * 1.02:
        xy = _lap_xy(lap in SHARP_LAPS, ds)
        laps.append(xy)
        total += float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
        lap += 1
    xy = np.concatenate(laps)
    sxy = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    z = Z_CENTRE_M + Z_AMPL_M * np.sin(2 * np.pi * sxy / Z_PERIOD_M)
    return np.column_stack([xy, z])


def prefix(points, length_m):
    """The polyline cut at 3D arc length ``length_m`` (end point interpolated)."""
    import numpy as np
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    k = int(np.searchsorted(s, length_m))
    if k >= len(s):
        raise ValueError(f"path only {s[-1]:.2f} m long")
    f = (length_m - s[k - 1]) / (s[k] - s[k - 1])
    end = points[k - 1] + f * (points[k] - points[k - 1])
    return np.vstack([points[:k], end])


def static_tensions(points, anchors, g):
    """f = M^-1 (0, 0, g) per point (N/kg), M's columns the unit cable vectors."""
    import numpy as np
    d = points[:, None, :] - anchors[None, :, :]
    e = d / np.linalg.norm(d, axis=2, keepdims=True)
    return np.linalg.solve(np.transpose(e, (0, 2, 1)), np.broadcast_to([0.0, 0.0, g], (len(points), 3))[..., None])[..., 0]


def turn_angles_deg(points):
    import numpy as np
    d = np.diff(points, axis=0)
    n = np.linalg.norm(d, axis=1)
    c = np.einsum("ij,ij->i", d[:-1], d[1:]) / (n[:-1] * n[1:])
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


# ---------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="warm runs per median (>= 5)")
    ap.add_argument("--repeat-long", type=int, default=3, help="runs per median in (c)")
    ap.add_argument("--lengths", type=float, nargs="+", default=[5, 25, 50, 100])
    ap.add_argument("--no-cold", action="store_true", help="skip the fresh-process runs")
    ap.add_argument("--no-toppra", action="store_true", help="skip the TOPP-RA optimum")
    args = ap.parse_args(argv)
    if args.repeat < 5:
        ap.error("--repeat must be >= 5")

    import numpy as np
    import numba
    print(f"bench_plan: python {sys.version.split()[0]}, numpy {np.__version__}, numba "
          f"{numba.__version__}, {os.cpu_count()} CPUs, {time.strftime('%Y-%m-%d %H:%M')}")
    table = []

    # -- (a) first runs, before this process compiles anything (only the child does)
    if not args.no_cold:
        print("(a) paper path, all limits: first run in a fresh process")
        empty, warmc, n_files, rewritten = cold_runs(PAPER_CSV)
        print(_fmt_first("empty numba cache (JIT compiles)", empty))
        print(_fmt_first("numba cache filled (loads)     ", warmc))
        print(f"  numba cache: {n_files} index/data files written by the first run; "
              f"{rewritten} rewritten by the second (0 = everything was loaded)")
        table += [("(a) first run, empty cache: imports + first plan",
                   f"{empty['import_s'] + empty['first_plan_s']:.2f} s", "-", ""),
                  ("(a) first run, warm cache: imports + first plan",
                   f"{warmc['import_s'] + warmc['first_plan_s']:.2f} s", "-", "")]

    from cdpr_slice2traj import pipeline
    from cdpr_slice2traj.config import load_config
    from cdpr_slice2traj.mtts.pathsplit import pathsplit
    from cdpr_slice2traj.frontend.pathcsv import read_path_csv
    from cdpr_slice2traj.frontend.workspace import static_workspace_violations

    cfg = load_config(CONFIG)
    lim = cfg.limits
    tp = pipeline.toolpaths_from_points(read_path_csv(PAPER_CSV))
    pipeline.plan_toolpaths(tp, cfg)                       # warm-up (compile / cache load)
    med, best, job = _median_time(lambda: pipeline.plan_toolpaths(tp, cfg), args.repeat)
    print(f"(a) paper path, all limits (v {lim.speed_mps}, a {lim.accel_mps2}, jerk "
          f"{lim.tangential_jerk_mps3}, tension {cfg.tension_bounds_npkg()}):")
    print(f"  duration {job.duration_s:.3f} s (paper: {PAPER['all limits']} s); "
          f"{job.subpaths.n} subpaths, {len(job.subpaths.points_m)} points; "
          f"warm plan median {med * 1e3:.1f} ms (best {best * 1e3:.1f}) of {args.repeat}; "
          f"target <= {WARM_TARGET_S * 1e3:.0f} ms -> {'PASS' if med <= WARM_TARGET_S else 'FAIL'}")
    table += [("(a) duration, all limits", f"{job.duration_s:.3f} s", f"paper {PAPER['all limits']}", ""),
              ("(a) warm planning time", f"{med * 1e3:.1f} ms", "<= 50 ms",
               "PASS" if med <= WARM_TARGET_S else "FAIL")]

    # -- (b) speed and tension only
    cfg_st = dataclasses.replace(cfg, limits=dataclasses.replace(
        lim, accel_mps2=None, tangential_jerk_mps3=None))
    pipeline.plan_toolpaths(tp, cfg_st)
    med_st, best_st, job_st = _median_time(lambda: pipeline.plan_toolpaths(tp, cfg_st), args.repeat)
    per_sub = np.concatenate([p.duration_s for p in job_st.plans])
    print("(b) paper path, speed and tension only:")
    print(f"  duration {job_st.duration_s:.3f} s ({' + '.join(f'{d:.3f}' for d in per_sub)}); "
          f"paper MTTS {PAPER['speed+tension']} s, bang-bang {PAPER['bang-bang']} s; "
          f"warm plan median {med_st * 1e3:.1f} ms (best {best_st * 1e3:.1f})")
    table += [("(b) duration, speed+tension", f"{job_st.duration_s:.3f} s",
               f"paper {PAPER['speed+tension']}", ""),
              ("(b) warm planning time", f"{med_st * 1e3:.1f} ms", "-", "")]
    if not args.no_toppra:
        import logging
        logging.getLogger("toppra").setLevel(logging.ERROR)
        sys.path.insert(0, str(HERE))
        import toppra_reference as tr
        sub = pathsplit(tp, math.radians(cfg.planner.beta_max_deg), cfg.planner.segment_length_m)
        assert np.array_equal(sub.offsets, job_st.subpaths.offsets)
        polys = [sub.points_m[sub.offsets[j]:sub.offsets[j + 1]] for j in range(sub.n)]
        lo, hi = cfg.tension_bounds_npkg()
        kw = dict(vmax_mps=lim.speed_mps, tau_min_npkg=lo, tau_max_npkg=hi,
                  g=cfg.robot.gravity_mps2)
        ref = tr.toppra_min_time(polys, cfg.anchors(), **kw)
        ref_d = [p["duration_s"] for p in ref["per_subpath"]]
        r1 = job_st.duration_s / ref["duration_s"]
        print(f"  TOPP-RA on the planner's subpaths (spline through {'+'.join(str(len(p)) for p in polys)} "
              f"points): {ref['duration_s']:.4f} s ({' + '.join(f'{d:.4f}' for d in ref_d)}), "
              f"solve {ref['solve_time_s']:.2f} s")
        print(f"  ratio duration / optimum {r1:.4f} (per subpath "
              f"{', '.join(f'{a / b:.4f}' for a, b in zip(per_sub, ref_d))}); target <= "
              f"{RATIO_TARGET} -> {'PASS' if r1 <= RATIO_TARGET else 'FAIL'}")
        table.append(("(b) TOPP-RA optimum, planner's subpaths", f"{ref['duration_s']:.4f} s", "", ""))
        table.append(("(b) ratio duration / TOPP-RA (same subpaths)", f"{r1:.4f}", "<= 1.01",
                      "PASS" if r1 <= RATIO_TARGET else "FAIL"))
        if Path(PAPER_CSV).name == "paper_path.csv":
            exact = tr.toppra_min_time(tr.paper_analytic_subpaths(), cfg.anchors(), **kw)
            r2 = job_st.duration_s / exact["duration_s"]
            parts = " + ".join(f"{p['duration_s']:.4f}" for p in exact["per_subpath"])
            print(f"  TOPP-RA on the exact paper geometry: {exact['duration_s']:.4f} s "
                  f"({parts}); "
                  f"ratio {r2:.4f}")
            table.append(("(b) TOPP-RA optimum, exact geometry", f"{exact['duration_s']:.4f} s", "", ""))
            table.append(("(b) ratio duration / TOPP-RA (exact)", f"{r2:.4f}", "<= 1.01",
                          "PASS" if r2 <= RATIO_TARGET else "FAIL"))

    # -- (c) linear cost on a long path
    pts = long_path(max(args.lengths))
    lo, hi = cfg.tension_bounds_npkg()
    bad, _, f = static_workspace_violations(pts, cfg.anchors(), lo, hi, cfg.robot.gravity_mps2)
    if bad.any():
        sys.exit(f"(c) long path leaves the static workspace at {int(bad.sum())} points")
    fs = static_tensions(pts, cfg.anchors(), cfg.robot.gravity_mps2)
    turns = turn_angles_deg(pts)
    print(f"(c) long path: {len(pts)} points (0.5 mm), x,y in [{pts[:, 0].min():.2f}, "
          f"{pts[:, 0].max():.2f}], z in [{pts[:, 2].min():.2f}, {pts[:, 2].max():.2f}] m; "
          f"static tensions {fs.min():.2f}..{fs.max():.2f} N/kg (limits {lo:g}..{hi:g}); "
          f"{int((turns > cfg.planner.beta_max_deg).sum())} sharp corners, other turns "
          f"<= {turns[turns <= cfg.planner.beta_max_deg].max():.2f} deg; all limits")
    print(f"  {'length':>8} {'points':>8} {'subpaths':>8} {'duration':>10} {'plan (med)':>11} "
          f"{'ms/m':>7} {'vs first':>8} {'repaired':>8} {'jerk left':>9}")
    base = None
    for L in args.lengths:
        tpl = pipeline.toolpaths_from_points(prefix(pts, L))
        pipeline.plan_toolpaths(tpl, cfg)
        m, _, jl = _median_time(lambda: pipeline.plan_toolpaths(tpl, cfg), args.repeat_long)
        per_m = m / L
        base = base or per_m
        print(f"  {L:7.0f}m {len(jl.subpaths.points_m):8d} {jl.subpaths.n:8d} "
              f"{jl.duration_s:9.3f}s {m * 1e3:9.1f}ms {per_m * 1e3:7.2f} {per_m / base:8.2f} "
              f"{sum(getattr(p, 'repaired', 0) for p in jl.plans):8d} {jl.unresolved_jerk:9d}")
        table.append((f"(c) {L:g} m path: planning time", f"{m * 1e3:.0f} ms ({per_m * 1e3:.2f} ms/m)",
                      "linear", ""))

    print("\nsummary")
    w = max(len(r[0]) for r in table)
    for name, val, target, verdict in table:
        print(f"  {name:<{w}}  {val:>22}  {target:>14}  {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
