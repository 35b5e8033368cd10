"""Every limit as per-point bounds in one form, so the sweeps never see the physics.

At path point i, with x = s'^2 and u = s'' (the acceleration on the segment that leaves
the point), the end-effector acceleration is a = p' u + p'' x. Each limit contributes:

* linear rows ``A[i, j] u + B[i, j] x <= C[i, j]`` (tension, cable acceleration); the
  tension rows: three cables W (g - a) within the limits, 2N rows; more cables the
  exact polygon of wrench.py, N (N - 1) rows;
* a velocity-level cap ``x <= xcap[i]`` (speed, feedrate, cable speed, geometric jerk);
* the acceleration norm ``|p' u + p'' x|^2 <= amax^2`` as the quadratic
  ``Q[i,0] u^2 + Q[i,1] u x + Q[i,2] x^2 <= R[i]`` (R = inf: not limited).

A new limit is one new function returning rows or a cap. Rows padded with (0, 0, inf).
"""
from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from ..config import Config
from . import wrench
from .geometry import Geometry


@dataclass(frozen=True)
class Bounds:
    """Canonical per-point bounds, ragged like the geometry. See the module docstring.

    A, B, C: (M, m); xcap: (M,); Q: (M, 3); R: (M,); labels: (m,) names of the linear rows
    (for reports); cap_labels for xcap sources. The tensions at rest the tension rows are
    made around: static_tensions_npkg.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    xcap: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    labels: tuple[str, ...]
    cap_source: np.ndarray   # (M,) int8 index into CAP_NAMES of the binding cap


CAP_NAMES = ("none", "speed", "feedrate", "cable speed", "total jerk", "cable jerk")


def _speed_cap(g, vmax):
    return vmax ** 2 / np.maximum(np.einsum("ij,ij->i", g.d1, g.d1), 1e-12)


def _geometric_jerk_cap(d3_norm, jmax):
    with np.errstate(divide="ignore"):
        return np.where(d3_norm > 1e-12, (jmax / np.maximum(d3_norm, 1e-300)) ** (2.0 / 3.0), np.inf)


def tension_rows(g, anchors_m, gravity, tau_min, tau_max):
    """tau = f - W a with a = d1 u + d2 x; tau_min <= tau <= tau_max -> 2N rows, at the
    points g.points_m with their g.d1, g.d2 (M, 3) each (three cables; the limits scalars
    or (3,)).

    Returns (A, B, C, f) with shapes (M, 2N) and f (M, N) the static tensions.
    """
    # copies: a (3,) array broadcast is a read-only view, a scalar a new array, and the
    # kernel would be compiled once for each
    lo = np.array(np.broadcast_to(np.asarray(tau_min, float), (3,)))
    hi = np.array(np.broadcast_to(np.asarray(tau_max, float), (3,)))
    return _tension_rows3(*_knot_arrays(g), np.ascontiguousarray(anchors_m, float),
                          float(gravity), lo, hi)


def _knot_arrays(g):
    return tuple(np.ascontiguousarray(x, float) for x in (g.points_m, g.d1, g.d2))


# the order in which numpy's einsum sums a product of three terms (the rows are the same
# as its, bit for bit)
@nb.njit(cache=True, inline="always")
def _dot3(x0, x1, x2, y0, y1, y2):
    return (x0 * y0 + x2 * y2) + x1 * y1


@nb.njit(cache=True, inline="always")
def _unit(p, an, m, c):
    """(the unit vector of cable c at point m, the cable's length)."""
    dx = p[m, 0] - an[c, 0]
    dy = p[m, 1] - an[c, 1]
    dz = p[m, 2] - an[c, 2]
    rho = np.sqrt(dx * dx + dy * dy + dz * dz)
    return (dx / rho, dy / rho, dz / rho), rho


@nb.njit(cache=True, inline="always")
def _cross(u, w):
    return (u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0])


@nb.njit(cache=True)
def _tension_rows3(p, d1, d2, an, g, tau_min, tau_max):
    """tension_rows point by point: W = M^-1, whose rows are the cross products
    e1 x e2, e2 x e0, e0 x e1 of M's columns (the unit cable vectors) over det M."""
    n = p.shape[0]
    A = np.empty((n, 6))
    B = np.empty((n, 6))
    C = np.empty((n, 6))
    f = np.empty((n, 3))
    for m in range(n):
        e0, e1, e2 = _unit(p, an, m, 0)[0], _unit(p, an, m, 1)[0], _unit(p, an, m, 2)[0]
        rows = (_cross(e1, e2), _cross(e2, e0), _cross(e0, e1))
        w0 = rows[0]
        det = e0[0] * w0[0] + e0[1] * w0[1] + e0[2] * w0[2]
        # lower: f - wd1 u - wd2 x >= tau_min  ->  wd1 u + wd2 x <= f - tau_min
        # upper: f - wd1 u - wd2 x <= tau_max  -> -wd1 u - wd2 x <= tau_max - f
        for c in range(3):
            w = rows[c]
            wx, wy, wz = w[0] / det, w[1] / det, w[2] / det
            fc = wz * g
            w1 = _dot3(wx, wy, wz, d1[m, 0], d1[m, 1], d1[m, 2])
            w2 = _dot3(wx, wy, wz, d2[m, 0], d2[m, 1], d2[m, 2])
            f[m, c] = fc
            A[m, c] = w1
            A[m, c + 3] = -w1
            B[m, c] = w2
            B[m, c + 3] = -w2
            C[m, c] = fc - tau_min[c]
            C[m, c + 3] = tau_max[c] - fc
    return A, B, C, f


def polygon_rows(g, anchors_m, g_z, tension: wrench.Tension):
    """N > 3 cables: the exact polygon (wrench.zonotope_rows), N (N - 1) rows."""
    return wrench.zonotope_rows(np.ascontiguousarray(g.points_m, float),
                                np.ascontiguousarray(g.d1, float),
                                np.ascontiguousarray(g.d2, float),
                                np.ascontiguousarray(anchors_m, float), float(g_z),
                                tension.tau_min, tension.tau_max)


def static_tensions_npkg(points_m: np.ndarray, cfg: Config) -> np.ndarray:
    """(K, N) the tensions holding each point (K, 3) at rest that the tension rows are made
    around: W g with three cables, the tension distribution's with more."""
    pts = np.ascontiguousarray(points_m, float)
    zero = np.zeros_like(pts)
    if cfg.n_cables == 3:
        tau_min, tau_max = cfg.cable_tension_bounds_npkg()
        return tension_rows(_Knots(pts, zero, zero), cfg.anchors(), cfg.gravity_z_mps2, tau_min,
                            tau_max)[3]
    f, _ = wrench.distribute(pts, zero, np.ascontiguousarray(cfg.anchors(), float),
                             float(cfg.gravity_z_mps2), *wrench.tension_of(cfg))
    return f


def cable_derivatives(g, anchors_m):
    """rho' and rho'' of every cable w.r.t. s at the points g.points_m (with g.d1, g.d2),
    (M, N) each, and rho (M, N)."""
    return _cable_derivatives(*_knot_arrays(g), np.ascontiguousarray(anchors_m, float))


@nb.njit(cache=True)
def _cable_derivatives(p, d1, d2, an):
    """(rho, rho' = e . p', rho'' = e . p'' + (|p'|^2 - rho'^2) / rho) (M, N) each, e the
    unit cable vectors."""
    n, nc = p.shape[0], an.shape[0]
    rho = np.empty((n, nc))
    r1 = np.empty((n, nc))
    r2 = np.empty((n, nc))
    for m in range(n):
        d1sq = _dot3(d1[m, 0], d1[m, 1], d1[m, 2], d1[m, 0], d1[m, 1], d1[m, 2])
        for c in range(nc):
            (ex, ey, ez), length = _unit(p, an, m, c)
            a1 = _dot3(ex, ey, ez, d1[m, 0], d1[m, 1], d1[m, 2])
            rho[m, c] = length
            r1[m, c] = a1
            r2[m, c] = _dot3(ex, ey, ez, d2[m, 0], d2[m, 1], d2[m, 2]) + (d1sq - a1 ** 2) / length
    return rho, r1, r2


def cable_accel_rows(r1, r2, amax):
    """|rho' u + rho'' x| <= amax -> 2N rows."""
    A = np.concatenate([r1, -r1], axis=1)
    B = np.concatenate([r2, -r2], axis=1)
    C = np.full(A.shape, float(amax))
    return A, B, C


# build_bounds makes the rows this many points at a time: the per-point temporaries (the
# cap stack, the cable derivatives, the rows of the block) then stay a few MB however long
# a subpath is (a spiral vase's one subpath has 10^5-10^6 points)
BLOCK_POINTS = 1 << 14


@dataclass(frozen=True)
class _Knots:
    """The knot data a block of points' limits read: points_m, d1, d2 (K, 3) each."""

    points_m: np.ndarray
    d1: np.ndarray
    d2: np.ndarray


def build_bounds(g: Geometry, speed_cap_mps: np.ndarray, cfg: Config) -> Bounds:
    """All limits of ``cfg`` at every knot of ``g``; ``speed_cap_mps`` (M,) from feedrates.
    Made BLOCK_POINTS points at a time into the full arrays."""
    n_pts = len(g.s_m)
    out = {}
    # (one empty block where there are no points: the arrays and labels still come out)
    for lo in range(0, max(n_pts, 1), BLOCK_POINTS):
        hi = min(lo + BLOCK_POINTS, n_pts)
        part, labels = _block_bounds(g, speed_cap_mps, cfg, lo, hi)
        for k, v in part.items():
            if k not in out:
                out[k] = np.empty((n_pts,) + v.shape[1:], v.dtype)
            out[k][lo:hi] = v
    return Bounds(out["A"], out["B"], out["C"], out["xcap"], out["Q"], out["R"], tuple(labels),
                  out["cap_source"])


def _block_bounds(g: Geometry, speed_cap_mps, cfg: Config, lo: int, hi: int):
    """build_bounds' arrays for the points lo:hi of ``g`` by name, and the row labels. The
    caps that read a neighbour (the jerk on the interval before a point, the cable jerk's
    difference to the next point) read it across the block's edge."""
    lim = cfg.limits
    anchors = cfg.anchors()
    n_pts = hi - lo
    nxt = min(hi + 1, len(g.s_m))      # one point past the block, for the cable jerk
    d1, d2 = g.knot_derivatives(lo, nxt)
    knots = _Knots(g.points_m[lo:hi], d1[:n_pts], d2[:n_pts])
    caps = [np.full(n_pts, np.inf)]
    if lim.speed_mps is not None:
        caps.append(_speed_cap(knots, lim.speed_mps))
    else:
        caps.append(np.full(n_pts, np.inf))
    cap = speed_cap_mps[lo:hi]
    caps.append(np.where(np.isfinite(cap), _speed_cap(knots, np.minimum(cap, 1e6)), np.inf))
    rho, r1, r2 = cable_derivatives(_Knots(g.points_m[lo:nxt], d1, d2), anchors)
    if lim.cable_speed_mps is not None:
        caps.append(np.min(lim.cable_speed_mps ** 2 / np.maximum(r1[:n_pts] ** 2, 1e-300),
                           axis=1))
    else:
        caps.append(np.full(n_pts, np.inf))
    # the interval before each point (none before the first: 0)
    d3 = g.d3(lo - 1, hi)
    d3n = np.linalg.norm(np.maximum(np.abs(d3[1:]), np.abs(d3[:-1])), axis=1)
    caps.append(_geometric_jerk_cap(d3n, lim.total_jerk_mps3) if lim.total_jerk_mps3 is not None
                else np.full(n_pts, np.inf))
    if lim.cable_jerk_mps3 is not None:
        # rho''' ~ d(rho'')/ds (the u-free part of the cable jerk), per interval; the
        # last point's difference is to itself
        r3 = np.abs(np.diff(r2, axis=0, append=r2[-1:])) / np.maximum(
            np.diff(g.s_m[lo:nxt], append=g.s_m[nxt - 1:nxt])[:, None], 1e-9)
        caps.append(np.min(_geometric_jerk_cap(r3[:n_pts], lim.cable_jerk_mps3), axis=1))
    else:
        caps.append(np.full(n_pts, np.inf))
    r1, r2 = r1[:n_pts], r2[:n_pts]
    cap_stack = np.vstack(caps)
    arrays = {"xcap": cap_stack.min(axis=0),
              "cap_source": np.argmin(cap_stack, axis=0).astype(np.int8)}

    nc = anchors.shape[0]
    if nc == 3:
        tau_min, tau_max = cfg.cable_tension_bounds_npkg()
        A, B, C, _ = tension_rows(knots, anchors, cfg.gravity_z_mps2, tau_min, tau_max)
        labels = [f"tension {k + 1} min" for k in range(nc)] + [f"tension {k + 1} max" for k in range(nc)]
    else:
        A, B, C = polygon_rows(knots, anchors, cfg.gravity_z_mps2, wrench.tension_of(cfg))
        labels = ["tension"] * A.shape[1]
    if lim.cable_accel_mps2 is not None:
        A2, B2, C2 = cable_accel_rows(r1, r2, lim.cable_accel_mps2)
        A, B, C = (np.concatenate([A, A2], 1), np.concatenate([B, B2], 1), np.concatenate([C, C2], 1))
        labels += [f"cable {k + 1} accel" for k in range(nc)] * 2
    if lim.accel_mps2 is not None:
        Q = np.stack([np.einsum("ij,ij->i", knots.d1, knots.d1),
                      2 * np.einsum("ij,ij->i", knots.d1, knots.d2),
                      np.einsum("ij,ij->i", knots.d2, knots.d2)], axis=1)
        R = np.full(n_pts, lim.accel_mps2 ** 2)
    else:
        Q = np.zeros((n_pts, 3))
        R = np.full(n_pts, np.inf)
    arrays.update(A=A, B=B, C=C, Q=Q, R=R)
    return arrays, labels
