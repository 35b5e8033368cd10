#!/usr/bin/env python3
"""Time-optimal reference for the "speed and tension only" case, computed with TOPP-RA.

The paper (section 3) compares MTTS (4.544 s) with the bang-bang optimum (4.432 s) on its
test path split at the sharp corner, with v <= 2 m/s and 2 <= tau <= 8 N/kg and no
acceleration or jerk limit. This module computes that optimum with TOPP-RA (toppra >= 0.6)
so that the project's planner can be judged by duration / optimum.

    toppra_min_time(subpaths, anchors_m, vmax_mps, tau_min_npkg, tau_max_npkg)

Each subpath starts and ends at rest and is either a dense (n, 3) polyline (interpolated by a
cubic spline in its chord length, toppra.SplineInterpolator) or any
toppra.interpolator.AbstractGeometricPath (for instance the exact paper geometry, see
paper_analytic_subpaths()).

Model (docs/model.md): robot frame z down, g = (0, 0, +g); e_k = (p - a_k)/|p - a_k|,
M = [e1 e2 e3], tau = M^-1 (g - p''), per unit mass. Along a path p(s),
p'' = p'(s) s_dd + p''(s) s_d^2, so tau = -W p' u - W p'' x + W g with u = s_dd, x = s_d^2:
TOPP-RA's canonical linear constraint a u + b x + c = v, F v <= h. The speed limit is on the
norm |p'(s)| s_d <= vmax, i.e. x <= vmax^2 / |p'(s)|^2 (toppra's own velocity constraint is
per axis, which would allow sqrt(3) vmax diagonally).

The duration is integrated exactly from TOPP-RA's profile: u is constant on each stage, so
x is linear in s and dt = 2 ds / (s_d[i] + s_d[i+1]).

    python benchmarks/toppra_reference.py      # paper path, spline and analytic variants

No side effects at import; toppra is imported inside the functions.
"""
from __future__ import annotations

import importlib.util
import math
import os
import sys
import time

import numpy as np

_HERE = os.path.dirname(os.path.abspath(__file__))
_REPO = os.path.dirname(_HERE)
PAPER_SCRIPT = os.path.join(_REPO, "samples", "make_paper_path.py")
PAPER_CSV = os.path.join(_REPO, "samples", "paper_path.csv")
MIN_GRIDPOINTS = 5000


# --- helpers (own use only; the project has its own PATHSPLIT and resampling) ----------------
def split_at_corners(points, beta_max_rad=math.pi / 6):
    """Split a polyline at every interior point where the turn angle exceeds beta_max_rad.

    The corner point belongs to both neighbouring subpaths. Returns a list of (n_i, 3) arrays.
    """
    p = np.asarray(points, float)
    d = np.diff(p, axis=0)
    nrm = np.linalg.norm(d, axis=1)
    keep = nrm > 0
    if not keep.all():                       # drop repeated points
        p = p[np.concatenate([[True], keep])]
        d = np.diff(p, axis=0)
        nrm = np.linalg.norm(d, axis=1)
    cosb = np.einsum("ij,ij->i", d[:-1], d[1:]) / (nrm[:-1] * nrm[1:])
    beta = np.arccos(np.clip(cosb, -1.0, 1.0))
    cuts = np.nonzero(beta > beta_max_rad)[0] + 1
    bounds = [0, *cuts.tolist(), len(p) - 1]
    return [p[a:b + 1].copy() for a, b in zip(bounds[:-1], bounds[1:])]


def resample_polyline(points, seg_len_m=0.001):
    """Equal-length segments by linear interpolation in chord length; count rounded up."""
    p = np.asarray(points, float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    n = max(1, int(math.ceil(s[-1] / seg_len_m - 1e-9)))
    t = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(t, s, p[:, k]) for k in range(p.shape[1])], axis=1)


def _load_paper_module():
    name = "_cdpr_samples_make_paper_path"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, PAPER_SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


# --- toppra pieces (classes are built lazily so that importing needs no toppra) -------------
_CLASSES = {}


def _toppra_classes():
    if _CLASSES:
        return _CLASSES
    import toppra  # noqa: F401
    from toppra.constraint import DiscretizationType, LinearConstraint
    from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate
    from toppra.interpolator import AbstractGeometricPath

    class SpeedNormConstraint(LinearConstraint):
        """|p'(s)| s_d <= vmax, as a bound on x = s_d^2 (collocated at each gridpoint)."""

        def __init__(self, vmax_mps):
            super().__init__()
            self.vmax = float(vmax_mps)
            self.dof = 3
            self._format_string = f"    speed norm <= {self.vmax} m/s\n"

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            ps = np.asarray(path(gridpoints, 1)).reshape(-1, path.dof)
            n2 = np.einsum("ij,ij->i", ps, ps)
            xbound = np.zeros((len(gridpoints), 2))
            xbound[:, 1] = self.vmax ** 2 / np.maximum(n2, 1e-300)
            return None, None, None, None, None, None, xbound

    class CableTensionConstraint(LinearConstraint):
        """tau_min <= W (g - p' u - p'' x) <= tau_max for each cable, W = M^-1."""

        def __init__(self, anchors_m, tau_min, tau_max, g=9.81, interpolation=True):
            super().__init__()
            self.anchors = np.asarray(anchors_m, float)
            self.ncab = self.anchors.shape[0]
            if self.ncab != 3:
                raise ValueError("point-mass model with exactly 3 cables")
            self.tau_min, self.tau_max, self.g = float(tau_min), float(tau_max), float(g)
            self.dof = 3
            self.identical = True
            self.set_discretization_type(DiscretizationType.Interpolation if interpolation
                                         else DiscretizationType.Collocation)
            self._format_string = f"    cable tension in [{tau_min}, {tau_max}] N/kg\n"

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            p = np.asarray(path(gridpoints, 0)).reshape(-1, 3)
            ps = np.asarray(path(gridpoints, 1)).reshape(-1, 3)
            pss = np.asarray(path(gridpoints, 2)).reshape(-1, 3)
            w = inverse_structure(p, self.anchors)
            a = -np.einsum("nij,nj->ni", w, ps)
            b = -np.einsum("nij,nj->ni", w, pss)
            c = w[:, :, 2] * self.g
            m = self.ncab
            F = np.vstack([np.eye(m), -np.eye(m)])
            h = np.concatenate([np.full(m, self.tau_max), np.full(m, -self.tau_min)])
            if self.discretization_type == DiscretizationType.Collocation:
                return a, b, c, F, h, None, None
            return canlinear_colloc_to_interpolate(a, b, c, F, h, None, None, gridpoints,
                                                   identical=True)

    class PaperSubpath(AbstractGeometricPath):
        """Exact geometry of samples/make_paper_path.py between xz arc lengths l0 and l1.

        The path parameter is the xz arc length l (not the 3D arc length): lines, the 0.1 m
        fillet and y = 0.5 cos(7 pi l / (2 L)) have exact first and second derivatives in l.
        """

        def __init__(self, paper, l0, l1, first_piece, last_piece):
            self.paper = paper
            self.mod = _load_paper_module()
            self.l0, self.l1 = float(l0), float(l1)
            self.first_piece, self.last_piece = first_piece, last_piece
            # breakpoints inside (l0, l1): curvature jumps at the line/arc joins
            starts = [pc["l0"] for pc in paper["pieces"][first_piece + 1:last_piece + 1]]
            self.breakpoints = np.array([self.l0, *starts, self.l1])

        def __call__(self, path_positions, order=0):
            scalar = np.ndim(path_positions) == 0
            out = self.mod.evaluate(self.paper, path_positions, order,
                                    self.first_piece, self.last_piece)
            return out[0] if scalar else out

        @property
        def dof(self):
            return 3

        @property
        def path_interval(self):
            return np.array([self.l0, self.l1])

    _CLASSES.update(SpeedNormConstraint=SpeedNormConstraint,
                    CableTensionConstraint=CableTensionConstraint,
                    PaperSubpath=PaperSubpath)
    return _CLASSES


def inverse_structure(points_m, anchors_m):
    """W = M^-1 at each point, (n, 3, 3); M columns e_k = (p - a_k)/|p - a_k|."""
    d = np.asarray(points_m, float)[:, None, :] - np.asarray(anchors_m, float)[None, :, :]
    e = d / np.linalg.norm(d, axis=2, keepdims=True)
    return np.linalg.inv(np.transpose(e, (0, 2, 1)))


def paper_analytic_subpaths(paper=None):
    """The paper path as two exact toppra paths, split at its sharp corner."""
    cls = _toppra_classes()["PaperSubpath"]
    if paper is None:
        paper = _load_paper_module().paper_path(ds_m=None)
    n = len(paper["pieces"])
    lc = paper["corner_l"]
    icorner = next(i for i, pc in enumerate(paper["pieces"]) if pc["l0"] == lc)
    return [cls(paper, 0.0, lc, 0, icorner - 1),
            cls(paper, lc, paper["xz_length_m"], icorner, n - 1)]


def _spline_path(points):
    import toppra
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 4:
        raise ValueError("a subpath must be an (n >= 4, 3) array")
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    return toppra.SplineInterpolator(ss, p)


def _gridpoints_for(path, spec):
    """Gridpoints: None -> >= MIN_GRIDPOINTS (spline knots subdivided evenly, or a uniform
    grid plus the path's breakpoints); int -> at least that many the same way; "knots" ->
    the spline's knots; array -> as given."""
    lo, hi = (float(v) for v in path.path_interval)
    if spec is not None and not isinstance(spec, (int, np.integer, str)):
        return np.asarray(spec, float)
    wp = getattr(path, "waypoints", None)
    knots = np.asarray(wp[0], float) if wp is not None else None
    if spec == "knots":
        if knots is None:
            raise ValueError("'knots' gridpoints need a spline path")
        return knots
    nmin = MIN_GRIDPOINTS if spec is None else int(spec)
    if knots is not None:
        k = max(1, int(math.ceil((nmin - 1) / (len(knots) - 1))))
        frac = np.arange(k) / k
        g = (knots[:-1, None] + np.diff(knots)[:, None] * frac[None, :]).ravel()
        return np.concatenate([g, knots[-1:]])
    g = np.linspace(lo, hi, nmin)
    bps = getattr(path, "breakpoints", None)
    if bps is not None:
        g = np.union1d(g, np.asarray(bps, float))
        g = g[(g >= lo) & (g <= hi)]
        # drop uniform points that nearly coincide with a breakpoint
        step = (hi - lo) / (nmin - 1)
        near = np.zeros(g.size, bool)
        for bp in bps:
            near |= (np.abs(g - bp) < 1e-3 * step) & (g != bp)
        g = g[~near]
    return g


def _profile_duration(gridpoints, sd):
    ds = np.diff(gridpoints)
    den = sd[:-1] + sd[1:]
    if np.any(den <= 0):
        raise RuntimeError("TOPP-RA profile stalls (zero speed inside the path)")
    return float(np.sum(2.0 * ds / den))


def _check_profile(path, grid, sd, sdd, anchors, vmax, tau_min, tau_max, g):
    """Speed and tension of the profile at every gridpoint, with each stage's u at both ends."""
    p = path(grid, 0)
    ps = path(grid, 1)
    pss = path(grid, 2)
    x = sd ** 2
    speed = sd * np.linalg.norm(ps, axis=1)
    w = inverse_structure(p, anchors)
    grav = np.array([0.0, 0.0, g])
    worst = 0.0
    for idx, u in ((np.arange(len(grid) - 1), sdd), (np.arange(1, len(grid)), sdd)):
        acc = ps[idx] * u[:, None] + pss[idx] * x[idx, None]
        tau = np.einsum("nij,nj->ni", w[idx], grav - acc)
        worst = max(worst, float(np.max(tau_min - tau)), float(np.max(tau - tau_max)))
    return dict(max_speed_mps=float(speed.max()), max_tension_violation_npkg=max(worst, 0.0))


def toppra_min_time(subpaths, anchors_m, vmax_mps, tau_min_npkg, tau_max_npkg, g=9.81,
                    gridpoints=None, discretization="interpolation", solver_wrapper="seidel"):
    """Minimum time over rest-to-rest subpaths under |v| <= vmax and tau_min <= tau <= tau_max.

    subpaths: list of (n, 3) polylines (dense, ~1 mm, robot frame, m) or toppra
        AbstractGeometricPath objects. Polylines are interpolated by a not-a-knot cubic spline
        in chord length (which overshoots curvature next to line/arc joins: compare with the
        exact geometry when there is one).
    gridpoints: None (>= 5000 per subpath: the spline knots subdivided evenly, or a uniform
        grid plus the path's breakpoints), an int (at least that many), "knots" (exactly the
        polyline's own points), or a list with one array per subpath.
    discretization: "interpolation" (TOPP-RA's first-order scheme: each stage's constraints
        hold at both of its ends) or "collocation" (only at the stage's start).

    Returns dict(duration_s, per_subpath=[dict(duration_s, n_gridpoints, solve_time_s, ...)],
    solve_time_s) where the durations are integrated exactly from TOPP-RA's s_d profile.
    """
    import toppra
    import toppra.algorithm as algo

    cls = _toppra_classes()
    anchors = np.asarray(anchors_m, float)
    per = []
    t_all = time.perf_counter()
    for k, sp in enumerate(subpaths):
        t0 = time.perf_counter()
        if isinstance(sp, toppra.interpolator.AbstractGeometricPath):
            path, kind = sp, type(sp).__name__
        else:
            path, kind = _spline_path(sp), "spline"
        spec = gridpoints[k] if isinstance(gridpoints, (list, tuple)) else gridpoints
        grid = _gridpoints_for(path, spec)
        cons = [cls["SpeedNormConstraint"](vmax_mps),
                cls["CableTensionConstraint"](anchors, tau_min_npkg, tau_max_npkg, g,
                                              interpolation=(discretization == "interpolation"))]
        inst = algo.TOPPRA(cons, path, gridpoints=grid, solver_wrapper=solver_wrapper)
        sdd, sd, _ = inst.compute_parameterization(0.0, 0.0)
        t_solve = time.perf_counter() - t0
        if sd is None or np.any(~np.isfinite(sd)):
            raise RuntimeError(f"TOPP-RA failed on subpath {k}: "
                               f"{inst.problem_data.return_code}")
        sd = np.asarray(sd, float)
        dur = _profile_duration(grid, sd)
        chk = _check_profile(path, grid, sd, np.asarray(sdd, float), anchors, vmax_mps,
                             tau_min_npkg, tau_max_npkg, g)
        per.append(dict(duration_s=dur, n_gridpoints=int(len(grid)), solve_time_s=t_solve,
                        kind=kind, path_interval=tuple(float(v) for v in path.path_interval),
                        gridpoints=grid, sd=sd, sdd=np.asarray(sdd, float), **chk))
    return dict(duration_s=float(sum(p["duration_s"] for p in per)), per_subpath=per,
                solve_time_s=time.perf_counter() - t_all)


# --- the paper's case ------------------------------------------------------------------------
def _summary(name, res):
    grids = "+".join(str(p["n_gridpoints"]) for p in res["per_subpath"])
    durs = " + ".join(f"{p['duration_s']:.4f}" for p in res["per_subpath"])
    viol = max(p["max_tension_violation_npkg"] for p in res["per_subpath"])
    vmax = max(p["max_speed_mps"] for p in res["per_subpath"])
    return (f"{name:<34s} {res['duration_s']:.4f} s  ({durs})  gridpoints {grids}  "
            f"solve {res['solve_time_s']:.2f} s  [max speed {vmax:.4f} m/s, "
            f"tension overrun {viol:.1e} N/kg]")


def main(argv=None):
    import argparse
    import logging

    ap = argparse.ArgumentParser(description="TOPP-RA optimum for the paper's test path")
    ap.add_argument("--csv", default=PAPER_CSV)
    ap.add_argument("--vmax", type=float, default=2.0)
    ap.add_argument("--tau-min", type=float, default=2.0)
    ap.add_argument("--tau-max", type=float, default=8.0)
    ap.add_argument("--seg", type=float, default=0.001, help="resampling step, m (1 mm)")
    ap.add_argument("--gridpoints", type=int, default=None,
                    help=f"minimum gridpoints per subpath (default {MIN_GRIDPOINTS})")
    ap.add_argument("--discretization", choices=["interpolation", "collocation"],
                    default="interpolation")
    ap.add_argument("--all", action="store_true",
                    help="also run the knots-only grid, the other discretization and a 4x grid")
    args = ap.parse_args(argv)
    logging.getLogger("toppra").setLevel(logging.ERROR)

    mod = _load_paper_module()
    anchors = mod.ANCHORS_M
    pts = np.loadtxt(args.csv, delimiter=",", skiprows=1)
    raw = split_at_corners(pts, mod.BETA_MAX_RAD)
    subs = [resample_polyline(s, args.seg) for s in raw]
    lens = [float(np.linalg.norm(np.diff(s, axis=0), axis=1).sum()) for s in subs]
    print(f"{os.path.relpath(args.csv)}: {len(pts)} points, split at {len(raw) - 1} corner(s) "
          f"into subpaths of {' + '.join(f'{v:.4f}' for v in lens)} m, resampled to "
          f"{args.seg * 1e3:g} mm ({' + '.join(str(len(s)) for s in subs)} points)")
    print(f"limits: |v| <= {args.vmax} m/s, {args.tau_min} <= tau <= {args.tau_max} N/kg; "
          f"TOPP-RA discretization: {args.discretization}; duration = sum 2 ds/(sd_i + sd_i+1)")
    kw = dict(vmax_mps=args.vmax, tau_min_npkg=args.tau_min, tau_max_npkg=args.tau_max,
              discretization=args.discretization)
    res_spline = toppra_min_time(subs, anchors, gridpoints=args.gridpoints, **kw)
    print(_summary("spline through the 1 mm polyline", res_spline))
    paper = mod.paper_path(ds_m=None)
    res_exact = toppra_min_time(paper_analytic_subpaths(paper), anchors,
                                gridpoints=args.gridpoints, **kw)
    print(_summary("analytic geometry", res_exact))
    if args.all:
        other = "collocation" if args.discretization == "interpolation" else "interpolation"
        runs = [("spline, knots only", subs, "knots", args.discretization),
                (f"spline, {other}", subs, args.gridpoints, other),
                (f"analytic, {other}", None, args.gridpoints, other),
                ("spline, 4x gridpoints", subs, 4 * (args.gridpoints or MIN_GRIDPOINTS),
                 args.discretization),
                ("analytic, 4x gridpoints", None, 4 * (args.gridpoints or MIN_GRIDPOINTS),
                 args.discretization)]
        for name, sp, grid, disc in runs:
            sp = paper_analytic_subpaths(paper) if sp is None else sp
            r = toppra_min_time(sp, anchors, gridpoints=grid, **{**kw, "discretization": disc})
            print(_summary(name, r))
    print(f"paper: bang-bang 4.432 s, MTTS 4.544 s (ratio 1.025); spline/analytic "
          f"{res_spline['duration_s'] / res_exact['duration_s']:.5f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
