"""Every limit on the written samples, and the jerk chatter (issue 11 targets).

    python benchmarks/bench_limits.py                         # paths + every shared print
    python benchmarks/bench_limits.py --files none            # the three paths only
    python benchmarks/bench_limits.py --files screw.gcode --lines 12000
    python benchmarks/bench_limits.py --no-paths --lines -1   # the e2e test's prefixes
    python benchmarks/bench_limits.py --save before.json      # store the figures ...
    python benchmarks/bench_limits.py --before before.json    # ... and compare with them

Inputs, all with configs/laval-3dof.yaml (every limit): samples/paper_path.csv; a 3-turn
helix (radius 0.5 m, 0.3 m descent per turn, 9.5 m, its middle 3.5 m below the anchors'
centroid); a 12-corner path (a 1 m square perimeter, then an inset step and 8 zigzag legs
across it: 10.6 m, 12 sharp corners) given as an xyz path; every shared print in
/work/shared/gcode, placed as tests/test_e2e_shared_gcode.py places it (``--lines N``
plans only the first N lines of each).

Figures, read from the samples as written (cable lengths to 9 decimals turned back into
positions), at ``--rate`` (1 kHz default):

* worst tangential jerk / limit, with the stride-h reading of docs/model.md
  (h = max(1, round(0.002 rate)); |p'''| below 1 mm/s);
* least and peak planned tension (N/kg, from the planned acceleration: the tensions the
  writers report);
* reversals: the signed tangential jerk of the written positions at 1 kHz, stride 1:
  (a_t,k+1 - a_t,k-1) / 2 dt (below 1 mm/s the magnitude of the 5-point third
  difference: every rest-to-rest S-curve starts and ends at +jerk), passed through
  a zigzag filter of threshold REVERSAL_SWING (10 m/s^3): a reversal is a turn of that
  filter, a leg of at least 10 m/s^3 one way followed by one of at least 10 the other.
  Counted per second of motion (the print time less its dwells) and per subpath. A
  straight rest-to-rest S-curve has 5.
* print time, and with ``--before`` the change against stored figures (main's code: run
  this file with PYTHONPATH=/work/main/src --save FILE once);
* T / T*(TOPP-RA) on the paper path with speed and tension only (bench_plan's reference,
  on the same subpaths): target <= 1.005.
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import math
import sys
import tempfile
import time
from pathlib import Path

from shared_prints import gcode_dir

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
CONFIG = REPO / "configs" / "laval-3dof.yaml"
PAPER_CSV = REPO / "samples" / "paper_path.csv"
REVERSAL_RATE_HZ = 1000.0
REVERSAL_SWING = 10.0
SLOW_MPS = 1e-3


def helix_points(step_m: float = 5e-4) -> np.ndarray:
    """(N, 3) the issue's helix: 3 turns of radius 0.5 m, 0.3 m descent per turn, its
    middle 3.5 m below the anchors' centroid (z down)."""
    turns, r, pitch = 3.0, 0.5, 0.3
    length = turns * math.hypot(2 * math.pi * r, pitch)
    th = np.linspace(0.0, 2 * math.pi * turns, int(length / step_m) + 1)
    z = 3.5 - 0.5 * turns * pitch + pitch * th / (2 * math.pi)
    return np.column_stack([r * np.cos(th), r * np.sin(th), z])


def corner_points(step_m: float = 5e-4, z_m: float = 5.0) -> np.ndarray:
    """(N, 3) a 1 m square perimeter (corners at its 4 vertices), an inset step of
    0.1 m in x and y, and 8 zigzag legs between y = 0.1 and 0.9 advancing 0.1 m in x
    each: 10.59 m, 12 sharp corners, centred on x = y = 0 at depth z_m."""
    v = [(0, 0), (1, 0), (1, 1), (0, 1), (0, 0), (0.1, 0.1)]
    for k in range(8):
        v.append((0.1 + 0.1 * (k + 1), 0.9 if k % 2 == 0 else 0.1))
    v = np.array(v, float) - 0.5
    pts = [v[:1]]
    for p, q in zip(v[:-1], v[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(q - p) / step_m)))
        f = np.arange(1, n + 1)[:, None] / n
        pts.append(p + f * (q - p))
    xy = np.vstack(pts)
    return np.column_stack([xy, np.full(len(xy), z_m)])


def stride(rate_hz: float) -> int:
    return max(1, int(round(0.002 * rate_hz)))


def tangential_jerk(P: np.ndarray, dt: float, h: int, signed: bool = False) -> np.ndarray:
    """docs/model.md's reading at rows 2h .. m-2h-1 of P (m, 3) (NaN elsewhere); ``signed``: the
    sign of d a_t / dt where |v| >= 1 mm/s (|p'''| below)."""
    m = len(P)
    H = h * dt
    out = np.full(m, np.nan)
    if m < 4 * h + 1:
        return out
    v = np.full((m, 3), np.nan)
    a = np.full((m, 3), np.nan)
    v[h:m - h] = (P[2 * h:] - P[:m - 2 * h]) / (2 * H)
    a[h:m - h] = (P[2 * h:] - 2 * P[h:m - h] + P[:m - 2 * h]) / H ** 2
    sp = np.linalg.norm(v, axis=1)
    at = np.einsum("ij,ij->i", v, a) / np.maximum(sp, 1e-300)
    k = np.arange(2 * h, m - 2 * h)
    jt = (at[k + h] - at[k - h]) / (2 * H)
    j5 = np.linalg.norm(P[k + 2 * h] - 2 * P[k + h] + 2 * P[k - h] - P[k - 2 * h], axis=1) / (2 * H ** 3)
    slow = sp[k] < SLOW_MPS
    out[k] = np.where(slow, j5, jt if signed else np.abs(jt))
    return out


def reversals(j: np.ndarray, swing: float = REVERSAL_SWING) -> int:
    """Turns of the zigzag filter of threshold ``swing`` through the series j (NaN skipped)."""
    return int(_zigzag(np.ascontiguousarray(j[np.isfinite(j)], float), float(swing)))


def _zigzag_py(j, swing):
    n = 0
    direction = 0
    if len(j) == 0:
        return 0
    hi = j[0]
    lo = j[0]
    for x in j:
        if direction >= 0:
            if x > hi:
                hi = x
            if x <= hi - swing:
                if direction > 0:
                    n += 1
                direction = -1
                lo = x
        if direction <= 0:
            if x < lo:
                lo = x
            if x >= lo + swing:
                if direction < 0:
                    n += 1
                direction = 1
                hi = x
    return n


try:
    import numba as _nb
    _zigzag = _nb.njit(cache=False)(_zigzag_py)
except ImportError:     # pragma: no cover
    _zigzag = _zigzag_py


def as_written(P, lengths, anchors):
    """The positions a reader of the file gets: the cable lengths to 9 decimals, solved
    for the position by Newton from the planned one (the rounding moves it ~1 nm)."""
    an = np.asarray(anchors, float)
    L = np.round(lengths, 9)
    Q = np.array(P, float)
    for _ in range(3):
        d = Q[:, None, :] - an[None]
        r = np.linalg.norm(d, axis=2)
        Q = Q - np.linalg.solve(d / r[:, :, None], (r - L)[:, :, None])[:, :, 0]
    return Q


class _Reader:
    """Streams the written samples: positions from the 9-decimal lengths, the jerk
    readings with their stencils across block ends."""

    def __init__(self, cfg, rate_hz):
        self.anchors = cfg.anchors()
        self.rate = rate_hz
        self.h = stride(rate_hz)
        self.every = max(1, int(round(rate_hz / REVERSAL_RATE_HZ)))
        self.tail = np.zeros((0, 3))
        self.tail_r = np.zeros((0, 3))
        self.worst = 0.0
        self.worst_t = 0.0
        self.n_read = 0
        self.signed = []
        self.tau_lo = math.inf
        self.tau_hi = -math.inf
        self.k0 = 0

    def feed(self, blk, mass):
        P = as_written(blk.position_m, blk.length_m, self.anchors)
        tau = blk.tension_n / mass
        if len(tau):
            self.tau_lo = min(self.tau_lo, float(tau.min()))
            self.tau_hi = max(self.tau_hi, float(tau.max()))
        Q = np.vstack([self.tail, P])
        keep = 4 * self.h
        j = tangential_jerk(Q, 1.0 / self.rate, self.h)
        fin = np.isfinite(j)
        if fin.any():
            q = int(np.nanargmax(j))
            if j[q] > self.worst:
                self.worst = float(j[q])
                self.worst_t = (self.k0 - len(self.tail) + q) / self.rate
        # the 1 kHz series for the reversals
        Pr = P[(self.k0 + np.arange(len(P))) % self.every == 0]
        R = np.vstack([self.tail_r, Pr])
        js = tangential_jerk(R, 1.0 / REVERSAL_RATE_HZ, 1, signed=True)
        self.signed.append(js[np.isfinite(js)])
        self.tail = Q[-keep:] if len(Q) >= keep else Q
        self.tail_r = R[-4:] if len(R) >= 4 else R
        self.k0 += len(P)


def run_job(job, cfg, rate_hz):
    """(figures) of a planned job's written samples."""
    from cdpr_slice2traj import pipeline
    rd = _Reader(cfg, rate_hz)
    for blk in pipeline.iter_samples(job):
        rd.feed(blk, cfg.robot.mass_kg)
    js = np.concatenate(rd.signed) if rd.signed else np.zeros(0)
    n_rev = reversals(js)
    dwell = float(np.ceil(job.toolpaths.dwells.duration_s * rate_hz - 1e-9).sum() / rate_hz)
    motion = max(job.duration_s - dwell, 1e-9)
    lim = cfg.limits.tangential_jerk_mps3
    return {"duration_s": job.duration_s, "motion_s": motion, "subpaths": int(job.subpaths.n),
            "jerk_ratio": rd.worst / lim, "jerk_at_s": rd.worst_t,
            "tension_min_npkg": rd.tau_lo, "tension_max_npkg": rd.tau_hi,
            "reversals": n_rev, "rev_per_s": n_rev / motion,
            "rev_per_subpath": n_rev / max(int(job.subpaths.n), 1)}


def path_case(points, cfg, rate_hz):
    from cdpr_slice2traj import pipeline
    t0 = time.perf_counter()
    job = pipeline.plan_toolpaths(pipeline.toolpaths_from_points(points), cfg, rate_hz=rate_hz)
    plan_s = time.perf_counter() - t0
    out = run_job(job, cfg, rate_hz)
    out["plan_s"] = plan_s
    return out


def _e2e():
    spec = importlib.util.spec_from_file_location("e2e", REPO / "tests" / "test_e2e_shared_gcode.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def print_case(path, rate_hz, lines, jobs):
    from cdpr_slice2traj import pipeline
    e2e = _e2e()
    data = path.read_bytes()
    if lines < 0:
        data = e2e.prefix(path)[0]
    elif lines:
        parts = data.split(b"\n")
        if len(parts) > lines:
            data = b"\n".join(parts[:lines]) + b"\n"
    with tempfile.TemporaryDirectory() as tmp:
        _, cfg, moves = e2e.placed_config(data, path.name, Path(tmp))
    if not np.any(moves.kind == e2e.MOTION):
        return None
    t0 = time.perf_counter()
    tp, _ = pipeline.toolpaths_from_gcode(data, cfg, path.name)
    job = pipeline.plan_toolpaths(tp, cfg, rate_hz=rate_hz, jobs=jobs)
    plan_s = time.perf_counter() - t0
    out = run_job(job, cfg, rate_hz)
    out["plan_s"] = plan_s
    return out


def toppra_ratio(cfg):
    """(T, T*): speed and tension only on the paper path, the planner's duration and the
    TOPP-RA optimum on the same subpaths (benchmarks/toppra_reference.py)."""
    import logging
    from cdpr_slice2traj import pipeline
    from cdpr_slice2traj.frontend.pathcsv import read_path_csv
    logging.getLogger("toppra").setLevel(logging.ERROR)
    sys.path.insert(0, str(HERE))
    import toppra_reference as tr
    lim = dataclasses.replace(cfg.limits, accel_mps2=None, tangential_jerk_mps3=None)
    cfg_st = dataclasses.replace(cfg, limits=lim)
    job = pipeline.plan_toolpaths(pipeline.toolpaths_from_points(read_path_csv(PAPER_CSV)),
                                  cfg_st)
    sub = job.subpaths
    polys = [sub.points_m[sub.offsets[j]:sub.offsets[j + 1]] for j in range(sub.n)]
    lo, hi = cfg.tension_bounds_npkg()
    ref = tr.toppra_min_time(polys, cfg.anchors(), vmax_mps=lim.speed_mps, tau_min_npkg=lo,
                             tau_max_npkg=hi, g=cfg.robot.gravity_mps2)
    return job.duration_s, ref["duration_s"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--files", nargs="*", default=None,
                    help="shared prints to run (names in /work/shared/gcode; 'none': no print)")
    ap.add_argument("--lines", type=int, default=0,
                    help="plan only the first N lines of each print (-1: the prefixes of "
                         "tests/test_e2e_shared_gcode.py)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-paths", action="store_true", help="skip the paper path, helix, corners")
    ap.add_argument("--no-toppra", action="store_true")
    ap.add_argument("--save", help="write the figures to this JSON file")
    ap.add_argument("--before", help="JSON of stored figures to compare the print times with")
    args = ap.parse_args(argv)

    from cdpr_slice2traj.config import load_config
    from cdpr_slice2traj.frontend.pathcsv import read_path_csv
    cfg = load_config(CONFIG)
    rows = {}
    if not args.no_paths:
        rows["paper_path"] = path_case(read_path_csv(PAPER_CSV), cfg, args.rate)
        rows["helix"] = path_case(helix_points(), cfg, args.rate)
        rows["12 corners"] = path_case(corner_points(), cfg, args.rate)
    if args.files is None:
        files = sorted(p for p in gcode_dir().iterdir() if p.is_file() and p.suffix.lower() != ".md")
    elif args.files == ["none"]:
        files = []
    else:
        files = [gcode_dir() / f for f in args.files]
    for p in files:
        r = print_case(p, args.rate, args.lines, args.jobs)
        if r is not None:
            rows[p.name] = r
    before = json.loads(Path(args.before).read_text()) if args.before else {}
    print(f"rate {args.rate:g} Hz, stride h = {stride(args.rate)}, limits {CONFIG.name}"
          + (f", prints: first {args.lines} lines" if args.lines > 0 else
             ", prints: the e2e test's prefixes" if args.lines < 0 else ""))
    print(f"{'case':<24}{'jerk/lim':>9}{'tau min':>9}{'tau max':>9}{'rev/s':>8}{'rev/sub':>8}"
          f"{'T (s)':>11}{'T before':>11}{'dT %':>8}{'plan s':>8}")
    for name, r in rows.items():
        b = before.get("rows", {}).get(name, {}).get("duration_s")
        dT = f"{100 * (r['duration_s'] / b - 1):+8.3f}" if b else f"{'':>8}"
        print(f"{name[:23]:<24}{r['jerk_ratio']:9.4f}{r['tension_min_npkg']:9.4f}"
              f"{r['tension_max_npkg']:9.4f}{r['rev_per_s']:8.1f}{r['rev_per_subpath']:8.2f}"
              f"{r['duration_s']:11.3f}{(b or float('nan')):11.3f}{dT}{r['plan_s']:8.2f}")
    out = {"rate_hz": args.rate, "lines": args.lines, "rows": rows}
    if not args.no_toppra and not args.no_paths:
        T, t_star = toppra_ratio(cfg)
        out["toppra"] = {"T_s": T, "T_star_s": t_star}
        if t_star:
            print(f"paper path, speed+tension: T = {T:.4f} s, TOPP-RA T* = {t_star:.4f} s, "
                  f"T/T* = {T / t_star:.4f} (target <= 1.005)")
    if args.save:
        Path(args.save).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
