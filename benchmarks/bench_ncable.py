#!/usr/bin/env python3
"""More than three cables, speed and tension only: duration against the TOPP-RA optimum.

    python benchmarks/bench_ncable.py                 # every bundled config with N > 3
    python benchmarks/bench_ncable.py --vmax 1.0 --repeat 5

For each bundled config with more than three anchors: the paper's test path
(samples/paper_path.csv) scaled about its middle and moved into the config's workspace
(PLACEMENT: the largest scale it holds; ``--scale`` overrides), planned with the config's tension limits and only a
speed limit ``--vmax`` (accel_mps2 and tangential_jerk_mps3 set to None), then TOPP-RA in
this process on the SAME subpaths (PATHSPLIT's resampled points, per subpath, a cubic
spline through them; benchmarks/toppra_reference.py) with the exact tension polygon as
toppra linear constraints: for every pair of cables i < j the slab
-h(-n) <= n . (g - p' u - p'' x) <= h(n), n = e_i x e_j / |e_i x e_j|,
h(n) = sum_k max(tau_min n.e_k, tau_max n.e_k), computed here with numpy (not with the
planner's wrench.py). Reports T / T* (target <= 1.005) and the planning time (median of
``--repeat`` warm runs) beside TOPP-RA's solve time.

Every subpath starts and ends at rest and its duration is a whole number of planner steps
(1 ms): on a short path these end effects are a larger share (the paper path at scale
0.3, 0.85 s on the Hangprinter: T/T* 1.0054 at 1 ms steps, 1.0018 with
``--time-step 0.00025``).
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
PAPER_CSV = REPO / "samples" / "paper_path.csv"
RATIO_TARGET = 1.005
# per bundled config: where the scaled path's middle goes (robot frame, m) and the
# largest scale of the paper path that the workspace holds there
PLACEMENT = {"hangprinter-4.yaml": ((0.0, 0.0, 0.35), 0.5),
             "suspended-4.yaml": ((0.0, 0.0, 1.5), 1.0)}


def polygon_constraint(anchors_m, g_z, tau_min, tau_max):
    """The exact polygon as a toppra LinearConstraint (interpolation discretization)."""
    from toppra.constraint import DiscretizationType, LinearConstraint
    from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

    an = np.asarray(anchors_m, float)
    N = len(an)
    pairs = [(i, j) for i in range(N) for j in range(i + 1, N)]

    class PolygonConstraint(LinearConstraint):
        def __init__(self):
            super().__init__()
            self.dof = 3
            self.identical = True
            self.set_discretization_type(DiscretizationType.Interpolation)

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            p = np.asarray(path(gridpoints, 0)).reshape(-1, 3)
            ps = np.asarray(path(gridpoints, 1)).reshape(-1, 3)
            pss = np.asarray(path(gridpoints, 2)).reshape(-1, 3)
            d = p[:, None, :] - an[None]
            e = d / np.linalg.norm(d, axis=2, keepdims=True)                  # (n, N, 3)
            nv = np.stack([np.cross(e[:, i], e[:, j]) for i, j in pairs], axis=1)
            ln = np.linalg.norm(nv, axis=2, keepdims=True)
            ok = ln[..., 0] > 1e-9
            nv = np.where(ok[..., None], nv / np.maximum(ln, 1e-300), 0.0)
            ne = np.einsum("npi,nki->npk", nv, e)
            for q, (i, j) in enumerate(pairs):
                ne[:, q, [i, j]] = 0.0
            hp = np.sum(np.maximum(tau_min * ne, tau_max * ne), axis=2)
            hm = np.sum(np.maximum(-tau_min * ne, -tau_max * ne), axis=2)
            n1 = np.einsum("npi,ni->np", nv, ps)
            n2 = np.einsum("npi,ni->np", nv, pss)
            ng = nv[:, :, 2] * g_z
            big = np.where(ok, 0.0, 1e9)                 # a parallel pair: no row
            a = np.concatenate([-n1, n1], axis=1)
            b = np.concatenate([-n2, n2], axis=1)
            c = np.concatenate([ng - hp - big, -ng - hm - big], axis=1)
            m = a.shape[1]
            F, h = np.eye(m), np.zeros(m)
            return canlinear_colloc_to_interpolate(a, b, c, F, h, None, None, gridpoints,
                                                   identical=True)

    return PolygonConstraint()


def toppra_time(polys, cfg, vmax, gridpoints):
    """(total duration, per-subpath durations, solve time) of TOPP-RA on the polylines."""
    import toppra.algorithm as algo

    sys.path.insert(0, str(HERE))
    import toppra_reference as tr

    cls = tr._toppra_classes()
    lo, hi = cfg.tension_bounds_npkg()
    durs = []
    t0 = time.perf_counter()
    for pts in polys:
        path = tr._spline_path(pts)
        grid = tr._gridpoints_for(path, gridpoints)
        cons = [cls["SpeedNormConstraint"](vmax),
                polygon_constraint(cfg.anchors(), cfg.gravity_z_mps2, lo, hi)]
        inst = algo.TOPPRA(cons, path, gridpoints=grid, solver_wrapper="seidel")
        _, sd, _ = inst.compute_parameterization(0.0, 0.0)
        if sd is None:
            raise RuntimeError(f"TOPP-RA failed: {inst.problem_data.return_code}")
        durs.append(tr._profile_duration(grid, np.asarray(sd, float)))
    return sum(durs), durs, time.perf_counter() - t0


def scaled_paper_path(centre, scale):
    p = np.loadtxt(PAPER_CSV, delimiter=",", skiprows=1)
    mid = 0.5 * (p.min(axis=0) + p.max(axis=0))
    return (p - mid) * scale + np.asarray(centre, float)


def bench_config(path: Path, args) -> dict:
    from cdpr_slice2traj import pipeline
    from cdpr_slice2traj.config import load_config

    cfg = load_config(path)
    planner = cfg.planner if args.time_step is None else dataclasses.replace(
        cfg.planner, time_step_s=args.time_step)
    cfg = dataclasses.replace(cfg, planner=planner, limits=dataclasses.replace(
        cfg.limits, speed_mps=args.vmax, accel_mps2=None, tangential_jerk_mps3=None))
    centre, scale = PLACEMENT[path.name]
    scale = scale if args.scale is None else args.scale
    tp = pipeline.toolpaths_from_points(scaled_paper_path(centre, scale))
    job = pipeline.plan_toolpaths(tp, cfg)                     # warm-up (compile / cache)
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        job = pipeline.plan_toolpaths(tp, cfg)
        times.append(time.perf_counter() - t0)
    sub = job.subpaths
    polys = [sub.points_m[sub.offsets[j]:sub.offsets[j + 1]] for j in range(sub.n)]
    per = np.concatenate([p.duration_s for p in job.plans])
    t_ref, per_ref, t_solve = toppra_time(polys, cfg, args.vmax, args.gridpoints)
    return dict(name=path.name, n_cables=cfg.n_cables, scale=scale, duration_s=job.duration_s,
                per_subpath=per.tolist(), toppra_s=t_ref, toppra_per_subpath=per_ref,
                ratio=job.duration_s / t_ref, plan_s=statistics.median(times),
                toppra_solve_s=t_solve, subpaths=sub.n, points=len(sub.points_m))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vmax", type=float, default=2.0, help="speed limit, m/s (the paper's)")
    ap.add_argument("--scale", type=float, default=None,
                    help="paper path scale factor (default: per config, PLACEMENT)")
    ap.add_argument("--time-step", type=float, default=None,
                    help="planner time step, s (default: the config's)")
    ap.add_argument("--repeat", type=int, default=3, help="warm planning runs (median)")
    ap.add_argument("--gridpoints", type=int, default=None,
                    help="TOPP-RA gridpoints per subpath (default toppra_reference's)")
    args = ap.parse_args(argv)
    logging.getLogger("toppra").setLevel(logging.ERROR)
    sys.path.insert(0, str(REPO / "src"))
    configs = [REPO / "configs" / n for n in sorted(PLACEMENT)]
    ok = True
    print(f"paper path, speed <= {args.vmax} m/s and tension only; "
          f"target T/T* <= {RATIO_TARGET}")
    for path in configs:
        r = bench_config(path, args)
        good = r["ratio"] <= RATIO_TARGET
        ok &= good
        subs = ", ".join(f"{a / b:.4f}" for a, b in zip(r["per_subpath"], r["toppra_per_subpath"]))
        print(f"{r['name']:<20s} N={r['n_cables']}  path x{r['scale']:g}, {r['subpaths']} subpaths, {r['points']} points: "
              f"T {r['duration_s']:.4f} s, TOPP-RA T* {r['toppra_s']:.4f} s, T/T* {r['ratio']:.4f} "
              f"(per subpath {subs}) -> {'PASS' if good else 'FAIL'}; planning "
              f"{r['plan_s'] * 1e3:.1f} ms (median of {args.repeat}), TOPP-RA "
              f"{r['toppra_solve_s']:.2f} s")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
