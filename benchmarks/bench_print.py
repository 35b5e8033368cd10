"""A real print end to end through the planner (issue 3 figures).

    python benchmarks/bench_print.py                      # the largest print in shared/gcode
    python benchmarks/bench_print.py --repeat 1 FILE.gcode
    python benchmarks/bench_print.py --profile            # also cProfile of one -j 1 plan

The print is the largest ``*.gcode`` file in shared/gcode (``<repo>/../shared``, or
/work/shared). Robot: configs/laval-3dof.yaml with the bed placed so that the centre of
the part's extruding moves is at robot x = y = 0, z = ``--z`` (5.0 m) (``gcode.bed.origin_m``
computed here; the config's own origin is not used).

Figures, all warm (after one untimed run of the whole pipeline, so numba kernels are
compiled or loaded):

* parse alone: ``parse_gcode`` on bytes in memory, G-code lines per second (best and
  median of ``--repeat-parse``);
* paths (front end) and subpaths (PATHSPLIT), resampled points, path length;
* print duration with fill smoothing ``none`` and ``blend`` (``cfg.gcode.smoothing.method``);
* planning time of ``plan_file(path, cfg, jobs=N)`` for N = 1 and 2 (median of
  ``--repeat``), split into front end (parse, segment, smooth, workspace) and PATHSPLIT +
  MTTS, and in seconds per million G-code lines; the -j 1 and -j 2 durations must be
  identical (every subpath's).
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time
from pathlib import Path

from shared_prints import largest_print

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "configs" / "laval-3dof.yaml"




def centred_config(cfg, moves, z_m):
    """cfg with gcode.bed.origin_m putting the centre of the extruding moves at (0, 0, z_m)."""
    import numpy as np
    from cdpr_slice2traj.frontend.gcode import MOTION
    from cdpr_slice2traj.frontend.segment import bed_matrix
    de = np.diff(np.concatenate([[moves.start_e_mm], moves.e_mm]))
    ext = (moves.kind == MOTION) & (de > 0)
    p = moves.pos_mm[ext] if ext.any() else moves.pos_mm
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0])
    origin = np.array([0.0, 0.0, z_m]) - bed_matrix(cfg.gcode.bed) @ centre / 1000.0
    bed = dataclasses.replace(cfg.gcode.bed, origin_m=tuple(float(v) for v in origin))
    return dataclasses.replace(cfg, gcode=dataclasses.replace(cfg.gcode, bed=bed)), lo, hi


def with_smoothing(cfg, method):
    sm = dataclasses.replace(cfg.gcode.smoothing, method=method)
    return dataclasses.replace(cfg, gcode=dataclasses.replace(cfg.gcode, smoothing=sm))


def _durations(job):
    import numpy as np
    return np.concatenate([p.duration_s for p in job.plans]) if job.plans else np.zeros(0)


def _n_chunks(job):
    return len(job.plans) if isinstance(job.plans, list) else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("gcode", nargs="?", type=Path, default=None)
    ap.add_argument("--z", type=float, default=5.0, help="robot z of the bed (m, down)")
    ap.add_argument("--repeat", type=int, default=3, help="plan_file runs per median")
    ap.add_argument("--repeat-parse", type=int, default=7)
    ap.add_argument("--profile", action="store_true",
                    help="cProfile one plan_file(jobs=1) with smoothing none; top functions")
    args = ap.parse_args(argv)

    import numpy as np
    from cdpr_slice2traj import pipeline
    from cdpr_slice2traj.config import load_config
    from cdpr_slice2traj.frontend.gcode import parse_gcode

    path = args.gcode or largest_print()
    data = path.read_bytes()
    cfg0 = load_config(CONFIG)
    print(f"bench_print: {path} ({len(data):,} bytes); python {sys.version.split()[0]}, "
          f"{os.cpu_count()} CPUs, {time.strftime('%Y-%m-%d %H:%M')}")
    pkw = dict(home_mm=cfg0.gcode.home_mm, arc_segment_mm=cfg0.planner.segment_length_m * 1e3)
    moves = parse_gcode(data, str(path), **pkw)             # also compiles / loads the kernel
    cfg, lo, hi = centred_config(cfg0, moves, args.z)
    print(f"part (extruding moves) x {lo[0]:.1f}..{hi[0]:.1f}, y {lo[1]:.1f}..{hi[1]:.1f}, "
          f"z {lo[2]:.2f}..{hi[2]:.2f} mm; bed origin_m = "
          f"({', '.join(f'{v:.4f}' for v in cfg.gcode.bed.origin_m)}) "
          f"(config file: {cfg0.gcode.bed.origin_m})")

    # -- parse alone
    times = []
    for _ in range(args.repeat_parse):
        t0 = time.perf_counter()
        m = parse_gcode(data, str(path), **pkw)
        times.append(time.perf_counter() - t0)
    n_lines = m.n_lines
    print(f"parse alone: {n_lines:,} lines, {len(m):,} records; best {min(times) * 1e3:.1f} ms "
          f"= {n_lines / min(times):,.0f} lines/s, median {statistics.median(times) * 1e3:.1f} ms "
          f"= {n_lines / statistics.median(times):,.0f} lines/s")

    # -- warm-up: one whole run (front end, PATHSPLIT, MTTS) per smoothing method
    cfgs = {meth: with_smoothing(cfg, meth) for meth in ("none", "blend")}
    t0 = time.perf_counter()
    for c in cfgs.values():
        pipeline.plan_file(str(path), c, jobs=1, data=data)
    print(f"warm-up (one plan per smoothing method, JIT compile or cache load): "
          f"{time.perf_counter() - t0:.1f} s")

    rows, results = [], {}
    for meth, c in cfgs.items():
        for jobs in (1, 2):
            walls, cpus, fronts, plans, job = [], [], [], [], None
            for _ in range(args.repeat):
                c0, t0 = os.times(), time.perf_counter()
                job = pipeline.plan_file(str(path), c, jobs=jobs, data=data)
                walls.append(time.perf_counter() - t0)
                c1 = os.times()
                cpus.append(sum(c1[k] - c0[k] for k in range(4)))   # user, sys, children
                fronts.append(job.front_time_s)
                plans.append(job.plan_time_s)
            results[meth, jobs] = job
            rows.append((meth, jobs, job, statistics.median(walls), statistics.median(fronts),
                         statistics.median(plans), statistics.median(cpus)))

    print(f"\n{'smoothing':<9} {'-j':>2} {'paths':>6} {'subpaths':>8} {'points':>8} {'length m':>9} "
          f"{'dev mm':>7} {'duration s':>11} {'front s':>8} {'MTTS s':>7} {'total s':>8} "
          f"{'cpu s':>6} {'s/Mline':>8} {'chunks':>6}")
    for meth, jobs, job, wall, front, plan, cpu in rows:
        sub = job.subpaths
        print(f"{meth:<9} {jobs:>2} {job.toolpaths.n_paths:>6} {sub.n:>8} {len(sub.points_m):>8} "
              f"{sub.lengths_m().sum():>9.2f} {job.toolpaths.smoothing_deviation_m * 1e3:>7.3f} "
              f"{job.duration_s:>11.3f} {front:>8.2f} {plan:>7.2f} {wall:>8.2f} {cpu:>6.2f} "
              f"{wall / n_lines * 1e6:>8.1f} {_n_chunks(job) or '?':>6}")
    print(f"(median of {args.repeat}; total = plan_file wall; cpu = CPU time of this process "
          f"and its workers; s/Mline = total per million G-code lines)")

    for meth in cfgs:
        j1, j2 = results[meth, 1], results[meth, 2]
        same = np.array_equal(_durations(j1), _durations(j2))
        print(f"-j 1 vs -j 2, smoothing {meth}: durations {j1.duration_s!r} / {j2.duration_s!r} "
              f"-> {'IDENTICAL' if same else 'DIFFERENT'} (every subpath compared)")
    dn, db = results["none", 1].duration_s, results["blend", 1].duration_s
    print(f"fill smoothing: none {dn:.3f} s, blend {db:.3f} s ({(db / dn - 1) * 100:+.2f} %); "
          f"paper-scale limits of laval-3dof.yaml (v 2 m/s, a 4 m/s^2, jerk 50 m/s^3)")
    chunks = _n_chunks(results["none", 2])
    if chunks == 1:
        print("note: PATHSPLIT output fits in one planning chunk, so -j 2 runs serially")

    if args.profile:
        import cProfile
        import pstats
        pr = cProfile.Profile()
        pr.enable()
        pipeline.plan_file(str(path), cfgs["none"], jobs=1, data=data)
        pr.disable()
        print("\ncProfile of plan_file(jobs=1), smoothing none: top 15 by own time")
        pstats.Stats(pr).sort_stats("tottime").print_stats(15)
    return 0


if __name__ == "__main__":
    sys.exit(main())
