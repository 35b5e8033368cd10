#!/usr/bin/env python3
"""The MTTS paper's case-study test path, rebuilt analytically.

Barnett & Gosselin, "Time-Optimal Trajectory Planning of Cable-Driven Parallel Mechanisms
for Fully Specified Paths With G1-Discontinuities", section 3 (Fig. 10, eqs. 41-42), robot of
Table 1. The paper gives the path only in words and figures:

- a 3D curve 5.143 m long;
- its xz projection (Fig. 10c) is made of straight lines, one 0.1 m round and one abrupt change
  in direction (the G1 discontinuity that PATHSPLIT splits at); the round is near s = 1.5 m;
- y = 0.5 cos(7 pi sigma / 2), sigma the normalized arc length of the xz curve (eq. 41).

The xz polyline below is our reading of Fig. 10c (see samples/README.md): a zigzag
V0 -> V1 -> V2 -> V3, down-right, up-right, down-right, with a 0.1 m circular fillet at V1
and a sharp corner at V2. It is scaled uniformly about the centre of the static workspace so
that the 3D length is exactly 5.143 m (the fillet radius stays 0.1 m).

Everything is in the robot frame of the paper: origin at the centroid of the spool attachment
points, z pointing DOWN, gravity (0, 0, +9.81) m/s^2, metres.

    python samples/make_paper_path.py                 # writes samples/paper_path.csv
    python samples/make_paper_path.py --out FILE.csv  # writes FILE.csv instead

The CSV has the header ``x,y,z`` and one point per row (12 decimals), every 0.5 mm of 3D arc
length plus the two fillet tangent points and the corner point. Re-running the script gives
identical bytes. Only numpy and scipy are needed.
"""
from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np
from scipy.optimize import brentq
from scipy.special import ellipeinc

# --- the paper's data (Table 1, eqs. 41-42) -------------------------------------------------
ANCHORS_M = np.array([
    [5.0655, -1.9978, -0.0652],
    [-5.1958, -2.3085, -0.0096],
    [0.1302, 4.3064, 0.0747],
])
GRAVITY_MPS2 = 9.81
TAU_MIN_NPKG = 2.0
TAU_MAX_NPKG = 8.0
LENGTH_3D_M = 5.143
FILLET_RADIUS_M = 0.1
Y_AMPLITUDE_M = 0.5
Y_OMEGA = 7.0 * math.pi / 2.0          # y = A cos(Y_OMEGA * sigma)
BETA_MAX_RAD = math.pi / 6.0

# --- our reading of Fig. 10c ----------------------------------------------------------------
# Unit-shape vertices (x, z) about CENTER_XZ; the path is CENTER_XZ + scale * SHAPE_XZ.
# z is down: V0 upper left, V1 bottom (0.1 m fillet), V2 top (sharp corner), V3 lower right.
CENTER_XZ = np.array([0.0, 4.25])
SHAPE_XZ = np.array([
    [-1.00, -0.70],
    [-0.35, 0.70],
    [0.35, -0.70],
    [1.00, 0.70],
])
FILLET_VERTEX = 1      # index of the rounded vertex
CORNER_VERTEX = 2      # index of the sharp vertex

DEFAULT_DS_M = 0.0005
CSV_DECIMALS = 12
_MIN_GAP_FRACTION = 0.1   # grid points closer than this * ds to a special point are dropped


# --- the y law and its arc length -----------------------------------------------------------
def length_3d_from_xz_length(xz_length_m: float) -> float:
    """3D length of the curve whose xz projection is xz_length_m long (eq. 41 for y).

    With phi = Y_OMEGA * l / L and c = A * Y_OMEGA / L, ds/dl = sqrt(1 + c^2 sin^2 phi), so
    s(l) = (L / Y_OMEGA) E(phi | -c^2), an incomplete elliptic integral of the second kind.
    """
    lxz = float(xz_length_m)
    c = Y_AMPLITUDE_M * Y_OMEGA / lxz
    return lxz / Y_OMEGA * float(ellipeinc(Y_OMEGA, -c * c))


def xz_length_for_3d_length(length_m: float = LENGTH_3D_M) -> float:
    """The xz length giving a 3D length of length_m (the 3D length depends on nothing else)."""
    return brentq(lambda lxz: length_3d_from_xz_length(lxz) - length_m,
                  1e-3, length_m, xtol=1e-14, rtol=4 * np.finfo(float).eps, maxiter=200)


# --- geometry --------------------------------------------------------------------------------
def _unit(v):
    return v / np.linalg.norm(v)


def _fillet_geometry(v0, v1, v2, radius):
    """Tangent points, centre and turn angle of a circular fillet at v1 between v0-v1 and v1-v2."""
    d1 = _unit(v1 - v0)
    d2 = _unit(v2 - v1)
    cross = d1[0] * d2[1] - d1[1] * d2[0]
    theta = math.atan2(abs(cross), float(d1 @ d2))      # turn angle, 0..pi
    side = 1.0 if cross > 0 else -1.0                    # +1: turns counter-clockwise in (x, z)
    trim = radius * math.tan(theta / 2.0)
    t1 = v1 - trim * d1
    t2 = v1 + trim * d2
    normal = side * np.array([-d1[1], d1[0]])            # from t1 towards the centre
    centre = t1 + radius * normal
    return dict(t1=t1, t2=t2, centre=centre, theta=theta, side=side, trim=trim, d1=d1, d2=d2)


def _xz_length_of_scale(scale: float) -> float:
    v = CENTER_XZ + scale * SHAPE_XZ
    seg = np.linalg.norm(np.diff(v, axis=0), axis=1).sum()
    f = _fillet_geometry(v[FILLET_VERTEX - 1], v[FILLET_VERTEX], v[FILLET_VERTEX + 1],
                         FILLET_RADIUS_M)
    return float(seg - 2.0 * f["trim"] + FILLET_RADIUS_M * f["theta"])


def _build(length_m: float = LENGTH_3D_M):
    """Solve for the scale and build the list of xz pieces, parametrized by xz arc length l."""
    lxz_target = xz_length_for_3d_length(length_m)
    # The xz length is affine in the scale (the fillet's trim and arc do not scale); solve it
    # with a bracketed root search anyway so that the shape can be edited freely.
    scale = brentq(lambda k: _xz_length_of_scale(k) - lxz_target, 0.05, 10.0,
                   xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
    v = CENTER_XZ + scale * SHAPE_XZ
    f = _fillet_geometry(v[FILLET_VERTEX - 1], v[FILLET_VERTEX], v[FILLET_VERTEX + 1],
                         FILLET_RADIUS_M)
    pieces = []
    l0 = 0.0

    def add_line(p0, p1, name):
        nonlocal l0
        length = float(np.linalg.norm(p1 - p0))
        pieces.append(dict(kind="line", name=name, l0=l0, l1=l0 + length,
                           p0=np.array(p0, float), p1=np.array(p1, float),
                           tangent=_unit(p1 - p0)))
        l0 += length

    add_line(v[0], f["t1"], "line 1 (V0 to fillet)")
    alpha0 = math.atan2(f["t1"][1] - f["centre"][1], f["t1"][0] - f["centre"][0])
    arc_len = FILLET_RADIUS_M * f["theta"]
    pieces.append(dict(kind="arc", name="0.1 m fillet at V1", l0=l0, l1=l0 + arc_len,
                       centre=f["centre"], radius=FILLET_RADIUS_M, alpha0=alpha0,
                       side=f["side"], theta=f["theta"], p0=f["t1"], p1=f["t2"]))
    l0 += arc_len
    add_line(f["t2"], v[2], "line 2 (fillet to sharp corner V2)")
    add_line(v[2], v[3], "line 3 (sharp corner to V3)")
    lxz = pieces[-1]["l1"]
    return dict(scale=scale, vertices_xz=v, fillet=f, pieces=pieces, xz_length_m=lxz,
                xz_length_target_m=lxz_target)


def _piece_index(geom, l, first=0, last=None):
    starts = np.array([p["l0"] for p in geom["pieces"]])
    last = len(starts) - 1 if last is None else last
    idx = np.searchsorted(starts, l, side="right") - 1
    return np.clip(idx, first, last)


def evaluate_xz(geom, l, order=0, first_piece=0, last_piece=None):
    """xz position (order 0) or its derivatives (1, 2) w.r.t. the xz arc length l; (n, 2).

    At a piece boundary the piece on the right is used, unless it is outside
    [first_piece, last_piece] (so a subpath ending at the corner sees its own tangent).
    """
    l = np.atleast_1d(np.asarray(l, float))
    idx = _piece_index(geom, l, first_piece, last_piece)
    out = np.empty((l.size, 2))
    for k, p in enumerate(geom["pieces"]):
        m = idx == k
        if not m.any():
            continue
        u = l[m] - p["l0"]
        if p["kind"] == "line":
            if order == 0:
                out[m] = p["p0"] + u[:, None] * p["tangent"]
            elif order == 1:
                out[m] = p["tangent"]
            else:
                out[m] = 0.0
        else:
            r, sd = p["radius"], p["side"]
            a = p["alpha0"] + sd * u / r
            ca, sa = np.cos(a), np.sin(a)
            if order == 0:
                out[m] = p["centre"] + r * np.stack([ca, sa], axis=1)
            elif order == 1:
                out[m] = sd * np.stack([-sa, ca], axis=1)
            else:
                out[m] = -np.stack([ca, sa], axis=1) / r
    return out


def evaluate(path, l, order=0, first_piece=0, last_piece=None):
    """3D point (x, y, z) or its derivatives w.r.t. the xz arc length l; (n, 3)."""
    l = np.atleast_1d(np.asarray(l, float))
    lxz = path["xz_length_m"]
    xz = evaluate_xz(path, l, order, first_piece, last_piece)
    w = Y_OMEGA / lxz
    if order == 0:
        y = Y_AMPLITUDE_M * np.cos(w * l)
    elif order == 1:
        y = -Y_AMPLITUDE_M * w * np.sin(w * l)
    elif order == 2:
        y = -Y_AMPLITUDE_M * w * w * np.cos(w * l)
    else:
        raise ValueError("order must be 0, 1 or 2")
    return np.stack([xz[:, 0], y, xz[:, 1]], axis=1)


def arc_length_3d(path, l):
    """3D arc length s from the start at xz arc length l (exact, elliptic integral)."""
    lxz = path["xz_length_m"]
    c = Y_AMPLITUDE_M * Y_OMEGA / lxz
    phi = Y_OMEGA * np.asarray(l, float) / lxz
    return lxz / Y_OMEGA * ellipeinc(phi, -c * c)


def xz_arc_length_from_3d(path, s, tol=1e-14):
    """Invert arc_length_3d by Newton's method (ds/dl >= 1, so it converges fast)."""
    s = np.asarray(s, float)
    lxz, stot = path["xz_length_m"], path["length_m"]
    c = Y_AMPLITUDE_M * Y_OMEGA / lxz
    l = s * (lxz / stot)
    for _ in range(50):
        r = arc_length_3d(path, l) - s
        dsdl = np.sqrt(1.0 + (c * np.sin(Y_OMEGA * l / lxz)) ** 2)
        step = r / dsdl
        l = np.clip(l - step, 0.0, lxz)
        if np.max(np.abs(step), initial=0.0) < tol:
            break
    return l


def special_points(path):
    """(l, name) of the points that must be in the sample: fillet tangent points and corner."""
    p = path["pieces"]
    return [(p[1]["l0"], "fillet start"), (p[1]["l1"], "fillet end"),
            (p[3]["l0"], "sharp corner")]


def sample(points_per_m: float = 1.0 / DEFAULT_DS_M, path=None, with_s=False):
    """Dense polyline (n, 3): every 1/points_per_m of 3D arc length, plus the special points.

    Grid points closer than a tenth of the spacing to a special point (or to the end) are
    dropped, so no segment is shorter than 0.1 ds. The special points are evaluated at their
    exact xz arc length: the fillet tangent points and the corner are exact to rounding.
    """
    if path is None:
        path = paper_path(points_per_m=None)
    ds = 1.0 / float(points_per_m)
    stot = path["length_m"]
    n = int(math.floor(stot / ds + 1e-9))
    s_grid = ds * np.arange(n + 1)
    spec = special_points(path)
    l_spec = np.array([lv for lv, _ in spec] + [path["xz_length_m"]])
    s_spec = arc_length_3d(path, l_spec)
    keep = np.ones(s_grid.size, bool)
    for sv in s_spec:
        keep &= np.abs(s_grid - sv) > _MIN_GAP_FRACTION * ds
    s_grid = s_grid[keep]
    l_grid = xz_arc_length_from_3d(path, s_grid)
    l_all = np.concatenate([l_grid, l_spec])
    s_all = np.concatenate([s_grid, s_spec])
    order = np.argsort(s_all, kind="stable")
    l_all, s_all = l_all[order], s_all[order]
    pts = evaluate(path, l_all)
    # the fillet tangent points and the corner: their exact xz coordinates
    pc = path["pieces"]
    for lv, xz in ((pc[1]["l0"], path["fillet"]["t1"]), (pc[1]["l1"], path["fillet"]["t2"]),
                   (pc[3]["l0"], path["vertices_xz"][CORNER_VERTEX])):
        i = int(np.searchsorted(l_all, lv))
        assert l_all[i] == lv
        pts[i, 0], pts[i, 2] = xz[0], xz[1]
    if with_s:
        return pts, s_all, l_all
    return pts


def static_tensions(points_m, anchors_m=ANCHORS_M, g=GRAVITY_MPS2):
    """f = M^-1 (0, 0, g) per point, N/kg; M = [e1 e2 e3], e_k = (p - a_k)/|p - a_k|."""
    p = np.asarray(points_m, float)
    d = p[:, None, :] - np.asarray(anchors_m, float)[None, :, :]
    e = d / np.linalg.norm(d, axis=2, keepdims=True)
    m = np.transpose(e, (0, 2, 1))
    rhs = np.broadcast_to(np.array([0.0, 0.0, g]), p.shape)
    return np.linalg.solve(m, rhs[..., None])[..., 0]


def static_margin(points_m, tau_min=TAU_MIN_NPKG, tau_max=TAU_MAX_NPKG):
    """Smallest distance of any static tension to the limits, N/kg (positive = inside)."""
    f = static_tensions(points_m)
    return float(min(f.min() - tau_min, tau_max - f.max()))


def turn_angles(points_m):
    """Angle between consecutive segments of a polyline, at its interior points (rad)."""
    d = np.diff(np.asarray(points_m, float), axis=0)
    a, b = d[:-1], d[1:]
    cosb = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    return np.arccos(np.clip(cosb, -1.0, 1.0))


def paper_path(ds_m: float | None = DEFAULT_DS_M, points_per_m: float | None = None) -> dict:
    """The analytic path and, unless ds_m is None, its dense sample.

    Keys: anchors_m, gravity_mps2, tau limits, vertices_xz (V0..V3, m), fillet (tangent points
    t1/t2, centre, radius, turn angle theta), pieces (line/arc/line/line, each with its xz arc
    length range l0..l1), scale, xz_length_m, length_m (3D), y_amplitude_m, y_omega,
    corner_l / corner_s (the sharp corner's xz and 3D arc length), special (name -> (l, s)),
    and callables evaluate(l, order), sample(points_per_m). With a sample: points (n, 3),
    s (3D arc length of each point), l (xz arc length of each point), ds_m.
    """
    geom = _build(LENGTH_3D_M)
    path = dict(geom)
    path.update(anchors_m=ANCHORS_M.copy(), gravity_mps2=GRAVITY_MPS2,
                tau_min_npkg=TAU_MIN_NPKG, tau_max_npkg=TAU_MAX_NPKG,
                fillet_radius_m=FILLET_RADIUS_M, y_amplitude_m=Y_AMPLITUDE_M,
                y_omega=Y_OMEGA, beta_max_rad=BETA_MAX_RAD)
    path["length_m"] = float(length_3d_from_xz_length(geom["xz_length_m"]))
    path["corner_l"] = geom["pieces"][3]["l0"]
    path["corner_s"] = float(arc_length_3d(path, path["corner_l"]))
    path["special"] = {name: (lv, float(arc_length_3d(path, lv)))
                       for lv, name in special_points(path)}
    path["evaluate"] = lambda l, order=0, first_piece=0, last_piece=None: evaluate(
        path, l, order, first_piece, last_piece)
    path["sample"] = lambda ppm=1.0 / DEFAULT_DS_M: sample(ppm, path)
    if points_per_m is None and ds_m is not None:
        points_per_m = 1.0 / ds_m
    if points_per_m is not None:
        pts, s, l = sample(points_per_m, path, with_s=True)
        path.update(points=pts, s=s, l=l, ds_m=1.0 / points_per_m)
    return path


def csv_text(points_m) -> str:
    rows = ["x,y,z"]
    q = np.round(np.asarray(points_m, float), CSV_DECIMALS) + 0.0   # no "-0.000000000000"
    fmt = "{:.%df},{:.%df},{:.%df}" % (CSV_DECIMALS, CSV_DECIMALS, CSV_DECIMALS)
    rows += [fmt.format(*r) for r in q.tolist()]
    return "\n".join(rows) + "\n"


def write_csv(points_m, out_path) -> None:
    with open(out_path, "wb") as fh:
        fh.write(csv_text(points_m).encode("ascii"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                  "paper_path.csv"),
                    help="output CSV (default: paper_path.csv next to this script)")
    ap.add_argument("--ds", type=float, default=DEFAULT_DS_M,
                    help="sample spacing along the 3D curve, m (default 0.0005)")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    path = paper_path(args.ds)
    write_csv(path["points"], args.out)
    if not args.quiet:
        pts = path["points"]
        poly_len = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        beta = turn_angles(pts)
        v = path["vertices_xz"]
        print(f"wrote {args.out}: {len(pts)} points")
        print(f"scale {path['scale']:.9f}; vertices (x, z) m: "
              + "; ".join(f"({a:.4f}, {b:.4f})" for a, b in v))
        print(f"xz length {path['xz_length_m']:.9f} m, 3D length {path['length_m']:.9f} m "
              f"(polyline {poly_len:.9f} m)")
        print(f"fillet turn {math.degrees(path['fillet']['theta']):.3f} deg at s = "
              f"{path['special']['fillet start'][1]:.4f}..{path['special']['fillet end'][1]:.4f} m;"
              f" sharp corner at s = {path['corner_s']:.4f} m, 3D turn "
              f"{math.degrees(beta.max()):.3f} deg; turns > 30 deg: "
              f"{int((beta > BETA_MAX_RAD).sum())}")
        f = static_tensions(pts)
        print(f"static tension {f.min():.4f}..{f.max():.4f} N/kg, margin "
              f"{static_margin(pts):.4f} N/kg")
    return 0


if __name__ == "__main__":
    sys.exit(main())
