"""N cables (3 <= N <= 8): the exact tension polygon, static feasibility, the tension
distribution.

Point mass, e_k = (p - a_k) / |p - a_k| the columns of M (3, N); Newton per unit mass
M tau = w, w = G - a, G = (0, 0, g_z) (g_z = +g in a z-down frame, -g in a z-up one).
A state is feasible iff some tau in the box [tau_min, tau_max]^N gives M tau = w, i.e. iff
w lies in Z = M box, a zonotope with generators d_k e_k (d_k = tau_max_k - tau_min_k).
Every facet of a 3-D zonotope is spanned by two generators, so its normals are among the
n_ij = e_i x e_j (non-parallel i < j) and, when the e_k span R^3,

    Z = {w : -h(-n_ij) <= n_ij . w <= h(n_ij) for all i < j},

h(n) = sum_k max(tau_min_k n.e_k, tau_max_k n.e_k) the support function (a cable without
upper limit makes h infinite where n.e_k > 0: that side of the slab is open). With
a = p' u + p'' x along a path each slab gives two rows ``A u + B x <= C`` (bounds.py):
N (N - 1) rows, exact, with unit n_ij so that C at rest is the distance (N/kg) from G to
the slab's face. Where the e_k do not span R^3 (the point is in a plane with every
anchor) Z is flat and no state is feasible but on a set of measure zero: such a point
gets one row 0 <= -1, which VCON reports as outside the workspace.

The tension distribution commands, per sample, the feasible tau closest to a target
pretension tau_t: min |tau - tau_t|^2 s.t. M tau = w, box. Its KKT conditions say
tau = clip(tau_t + M^T y) for a multiplier y in R^3 with M clip(tau_t + M^T y) = w: for
N = 4 the null space of M is one line and the solution is the unconstrained one moved
along it into the box (a clamp); for N > 4 a semismooth Newton ascent on the concave dual
in y (3 unknowns, warm-started from the previous sample) reaches the exact active set.
The solution of a strictly convex QP is unique and continuous in (M, w) where the box
meets the affine set in its relative interior: no jumps between samples.
"""
from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from .kinematics import _tensions3

# |e_i x e_j| below this: the generators are parallel (the pair spans no facet)
PARALLEL_EPS = 1e-9
# every |det(e_i, e_j, e_k)| below this: the e_k do not span R^3 (flat zonotope)
FLAT_EPS = 1e-9
# |n . e_k| below this counts as zero (a generator lying in the slab's plane)
ZERO_EPS = 1e-12
# the dual Newton iteration's residual tolerance |w - M tau| (N/kg) and iteration cap
DIST_TOL = 1e-11
DIST_ITERS = 60


class Tension(NamedTuple):
    """Per-cable tension box and target, per unit mass (N/kg), each (N,)."""

    tau_min: np.ndarray
    tau_max: np.ndarray
    target: np.ndarray


@nb.njit(cache=True, inline="always")
def _unit_dirs(p, an, e):
    """e[k] = (p - a_k) / |p - a_k| for the N anchors an (N, 3), into e (N, 3)."""
    for k in range(an.shape[0]):
        dx = p[0] - an[k, 0]
        dy = p[1] - an[k, 1]
        dz = p[2] - an[k, 2]
        r = np.sqrt(dx * dx + dy * dy + dz * dz)
        e[k, 0] = dx / r
        e[k, 1] = dy / r
        e[k, 2] = dz / r


@nb.njit(cache=True, inline="always")
def _support(n, e, tau_min, tau_max):
    """(h(n), h(-n)) of the box image. The generators i, j span the face (n . e = 0 up
    to rounding, skipped below ZERO_EPS whatever their limits); on a nearly parallel pair
    the rounding of n is larger and their terms count: the slab stays valid for the n
    it has."""
    hp = 0.0
    hm = 0.0
    for k in range(e.shape[0]):
        ne = n[0] * e[k, 0] + n[1] * e[k, 1] + n[2] * e[k, 2]
        if ne > ZERO_EPS:
            hp += tau_max[k] * ne
            hm -= tau_min[k] * ne
        elif ne < -ZERO_EPS:
            hp += tau_min[k] * ne
            hm -= tau_max[k] * ne
    return hp, hm


@nb.njit(cache=True, inline="always")
def _is_flat(e):
    """True if no three of the unit vectors e (N, 3) span R^3."""
    N = e.shape[0]
    for i in range(N):
        for j in range(i + 1, N):
            cx = e[i, 1] * e[j, 2] - e[i, 2] * e[j, 1]
            cy = e[i, 2] * e[j, 0] - e[i, 0] * e[j, 2]
            cz = e[i, 0] * e[j, 1] - e[i, 1] * e[j, 0]
            for k in range(j + 1, N):
                if abs(cx * e[k, 0] + cy * e[k, 1] + cz * e[k, 2]) > FLAT_EPS:
                    return False
    return True


@nb.njit(cache=True, inline="always")
def _slab(e, i, j, n):
    """The unit normal of e_i x e_j into n (3,); False if the pair is parallel."""
    cx = e[i, 1] * e[j, 2] - e[i, 2] * e[j, 1]
    cy = e[i, 2] * e[j, 0] - e[i, 0] * e[j, 2]
    cz = e[i, 0] * e[j, 1] - e[i, 1] * e[j, 0]
    ln = np.sqrt(cx * cx + cy * cy + cz * cz)
    if ln < PARALLEL_EPS:
        return False
    n[0] = cx / ln
    n[1] = cy / ln
    n[2] = cz / ln
    return True


@nb.njit(cache=True)
def zonotope_rows(points, d1, d2, anchors, g_z, tau_min, tau_max):
    """Rows A u + B x <= C (K, N (N - 1)) of the exact polygon at K path points.

    points, d1 = p', d2 = p'' (K, 3); anchors (N, 3); tau_min, tau_max (N,) N/kg. Row
    2 q (q the q-th pair i < j): n.w <= h(n); row 2 q + 1: -n.w <= h(-n). Parallel
    pairs are padded (0, 0, inf); a flat point gets its first row (0, 0, -1).
    """
    K = points.shape[0]
    N = anchors.shape[0]
    P = N * (N - 1)
    A = np.zeros((K, P))
    B = np.zeros((K, P))
    C = np.full((K, P), np.inf)
    e = np.empty((N, 3))
    n = np.empty(3)
    for m in range(K):
        _unit_dirs(points[m], anchors, e)
        if _is_flat(e):
            C[m, 0] = -1.0
            continue
        r = 0
        for i in range(N):
            for j in range(i + 1, N):
                if _slab(e, i, j, n):
                    hp, hm = _support(n, e, tau_min, tau_max)
                    n1 = n[0] * d1[m, 0] + n[1] * d1[m, 1] + n[2] * d1[m, 2]
                    n2 = n[0] * d2[m, 0] + n[1] * d2[m, 1] + n[2] * d2[m, 2]
                    ng = n[2] * g_z
                    # n.w = n.G - n1 u - n2 x
                    A[m, r], B[m, r], C[m, r] = -n1, -n2, hp - ng
                    A[m, r + 1], B[m, r + 1], C[m, r + 1] = n1, n2, hm + ng
                r += 2
    return A, B, C


@nb.njit(cache=True)
def wrench_excess(points, acc, anchors, g_z, tau_min, tau_max):
    """Per sample (K,): the largest distance (N/kg) by which w = G - acc lies outside a
    slab of Z (<= 0: a feasible tension exists; inf at a flat point)."""
    K = points.shape[0]
    N = anchors.shape[0]
    out = np.empty(K)
    e = np.empty((N, 3))
    n = np.empty(3)
    for q in range(K):
        _unit_dirs(points[q], anchors, e)
        if _is_flat(e):
            out[q] = np.inf
            continue
        wx = -acc[q, 0]
        wy = -acc[q, 1]
        wz = g_z - acc[q, 2]
        worst = -np.inf
        for i in range(N):
            for j in range(i + 1, N):
                if _slab(e, i, j, n):
                    hp, hm = _support(n, e, tau_min, tau_max)
                    nw = n[0] * wx + n[1] * wy + n[2] * wz
                    worst = max(worst, nw - hp, -nw - hm)
        out[q] = worst
    return out


def static_margin_npkg(points_m, anchors_m, g_z, tau_min, tau_max) -> np.ndarray:
    """Distance (N/kg, > 0 inside) from the gravity wrench to the boundary of Z at rest,
    per point (K,): the wrench-feasible workspace is where it is positive."""
    p = np.ascontiguousarray(points_m, float).reshape(-1, 3)
    return -wrench_excess(p, np.zeros_like(p), np.ascontiguousarray(anchors_m, float),
                          float(g_z), *_boxes(anchors_m, tau_min, tau_max))


def _boxes(anchors_m, tau_min, tau_max):
    n = len(anchors_m)
    return (np.broadcast_to(np.asarray(tau_min, float), (n,)).copy(),
            np.broadcast_to(np.asarray(tau_max, float), (n,)).copy())


@nb.njit(cache=True)
def tension_excess(points, acc, anchors, g_z, tau_min, tau_max, span):
    """Per sample (K,): the tension limits' largest excess relative to ``span`` (<= 0:
    within), each cable against its own limits tau_min, tau_max (N,). Three cables: the
    unique tensions W (g - a) against the limits; more: the distance outside the polygon
    (wrench_excess)."""
    K = points.shape[0]
    N = anchors.shape[0]
    out = np.full(K, -np.inf)
    if N == 3:
        tau = _tensions3(points, acc, anchors, g_z)
        for q in range(K):
            for c in range(3):
                out[q] = max(out[q], (tau_min[c] - tau[q, c]) / span)
                if tau_max[c] < np.inf:
                    out[q] = max(out[q], (tau[q, c] - tau_max[c]) / span)
        return out
    ex = wrench_excess(points, acc, anchors, g_z, tau_min, tau_max)
    for q in range(K):
        out[q] = ex[q] / span
    return out


@nb.njit(cache=True, inline="always")
def _solve3(J, r, out):
    """out = J^-1 r for a symmetric 3x3 J (Cramer's rule; False if singular)."""
    c00 = J[1, 1] * J[2, 2] - J[1, 2] * J[2, 1]
    c01 = J[1, 2] * J[2, 0] - J[1, 0] * J[2, 2]
    c02 = J[1, 0] * J[2, 1] - J[1, 1] * J[2, 0]
    det = J[0, 0] * c00 + J[0, 1] * c01 + J[0, 2] * c02
    if not abs(det) > 0.0:
        return False
    c11 = J[0, 0] * J[2, 2] - J[0, 2] * J[2, 0]
    c12 = J[0, 2] * J[1, 0] - J[0, 0] * J[1, 2]
    c22 = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
    out[0] = (c00 * r[0] + c01 * r[1] + c02 * r[2]) / det
    out[1] = (c01 * r[0] + c11 * r[1] + c12 * r[2]) / det
    out[2] = (c02 * r[0] + c12 * r[1] + c22 * r[2]) / det
    return True


@nb.njit(cache=True, inline="always")
def _clip_tau(e, y, target, tau_min, tau_max, tau):
    """tau = clip(target + M^T y) (the dual's primal point); returns the dual value
    1/2 |tau - target|^2 - y . (M tau) (the y . w term is the caller's)."""
    val = 0.0
    for k in range(e.shape[0]):
        z = target[k] + e[k, 0] * y[0] + e[k, 1] * y[1] + e[k, 2] * y[2]
        t = min(max(z, tau_min[k]), tau_max[k])
        tau[k] = t
        d = t - target[k]
        val += 0.5 * d * d - t * (e[k, 0] * y[0] + e[k, 1] * y[1] + e[k, 2] * y[2])
    return val


@nb.njit(cache=True)
def _dual_newton(e, w, tau_min, tau_max, target, y, tau):
    """The QP by semismooth Newton ascent on its dual from y (3,), updated in place;
    tau (N,) gets clip(target + M^T y). Returns the residual |w - M tau|."""
    N = e.shape[0]
    J = np.empty((3, 3))
    r = np.empty(3)
    d = np.empty(3)
    yn = np.empty(3)
    tn = np.empty(N)
    tol = DIST_TOL * (1.0 + np.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2))
    val = _clip_tau(e, y, target, tau_min, tau_max, tau) + y[0] * w[0] + y[1] * w[1] + y[2] * w[2]
    res = np.inf
    for _ in range(DIST_ITERS):
        r[:] = w
        J[:] = 0.0
        for k in range(N):
            for a in range(3):
                r[a] -= e[k, a] * tau[k]
            z = target[k] + e[k, 0] * y[0] + e[k, 1] * y[1] + e[k, 2] * y[2]
            if tau_min[k] < z < tau_max[k]:
                for a in range(3):
                    for b in range(3):
                        J[a, b] += e[k, a] * e[k, b]
        res = np.sqrt(r[0] ** 2 + r[1] ** 2 + r[2] ** 2)
        if res <= tol:
            break
        for a in range(3):
            J[a, a] += 1e-10
        if not _solve3(J, r, d):
            break
        slope = r[0] * d[0] + r[1] * d[1] + r[2] * d[2]
        step = 1.0
        for _ls in range(60):
            for a in range(3):
                yn[a] = y[a] + step * d[a]
            vn = _clip_tau(e, yn, target, tau_min, tau_max, tn) + yn[0] * w[0] + yn[1] * w[1] \
                + yn[2] * w[2]
            if vn >= val + 1e-4 * step * slope:
                break
            step *= 0.5
        y[:] = yn
        tau[:] = tn
        val = vn
    return res


@nb.njit(cache=True)
def _clamp4(e, w, tau_min, tau_max, target, tau):
    """N = 4: the closest-to-target solution moved along the null vector of M into the
    box (the midpoint of the empty interval if there is none). False if M has no
    one-dimensional null space (a rank-deficient point)."""
    nu = np.empty(4)
    for k in range(4):
        i, j, l = (k + 1) % 4, (k + 2) % 4, (k + 3) % 4
        i, j, l = min(i, j, l), i + j + l - min(i, j, l) - max(i, j, l), max(i, j, l)
        det = (e[i, 0] * (e[j, 1] * e[l, 2] - e[j, 2] * e[l, 1])
               - e[i, 1] * (e[j, 0] * e[l, 2] - e[j, 2] * e[l, 0])
               + e[i, 2] * (e[j, 0] * e[l, 1] - e[j, 1] * e[l, 0]))
        nu[k] = det if k % 2 == 0 else -det
    nn = np.sqrt(nu[0] ** 2 + nu[1] ** 2 + nu[2] ** 2 + nu[3] ** 2)
    if nn < FLAT_EPS:
        return False
    # tau_p = target + M^T (M M^T)^-1 (w - M target): the closest point of M tau = w
    J = np.zeros((3, 3))
    r = w.copy()
    for k in range(4):
        for a in range(3):
            r[a] -= e[k, a] * target[k]
            for b in range(3):
                J[a, b] += e[k, a] * e[k, b]
    y = np.empty(3)
    if not _solve3(J, r, y):
        return False
    lo = -np.inf
    hi = np.inf
    for k in range(4):
        tau[k] = target[k] + e[k, 0] * y[0] + e[k, 1] * y[1] + e[k, 2] * y[2]
        v = nu[k] / nn
        if abs(v) < ZERO_EPS:
            continue
        a = (tau_min[k] - tau[k]) / v
        b = (tau_max[k] - tau[k]) / v
        if v < 0.0:
            a, b = b, a
        lo = max(lo, a)
        hi = min(hi, b)
    lam = min(max(0.0, lo), hi) if lo <= hi else 0.5 * (lo + hi)
    for k in range(4):
        tau[k] += lam * nu[k] / nn
    return True


@nb.njit(cache=True)
def _pull_inside(e, w, w0, tau_min, tau_max, out):
    """out = the point of the segment w0 -> w farthest along it inside Z (w itself if it
    is inside; w0 must be inside)."""
    N = e.shape[0]
    n = np.empty(3)
    t = 1.0
    for i in range(N):
        for j in range(i + 1, N):
            if not _slab(e, i, j, n):
                continue
            hp, hm = _support(n, e, tau_min, tau_max)
            n0 = n[0] * w0[0] + n[1] * w0[1] + n[2] * w0[2]
            dn = n[0] * (w[0] - w0[0]) + n[1] * (w[1] - w0[1]) + n[2] * (w[2] - w0[2])
            if dn > 0.0 and n0 + t * dn > hp:
                t = max(0.0, (hp - n0) / dn)
            elif dn < 0.0 and -n0 - t * dn > hm:
                t = max(0.0, (hm + n0) / -dn)
    for a in range(3):
        out[a] = w0[a] + t * (w[a] - w0[a])


@nb.njit(cache=True)
def distribute(points, acc, anchors, g_z, tau_min, tau_max, target):
    """The commanded tensions: per sample the tau in the box closest to ``target`` with
    M tau = G - acc (per unit mass). points, acc (K, 3); anchors (N, 3), 4 <= N; tau_min,
    tau_max, target (N,). A sample whose wrench lies outside Z (by the planner's
    tolerance) is solved for the nearest wrench inside on the way from M tau_c, tau_c the
    middle of the box (or tau_min + 1 with no upper limit): tensions stay within limits.
    Returns (tau (K, N), residual (K,) |G - acc - M tau| N/kg)."""
    K = points.shape[0]
    N = anchors.shape[0]
    tau = np.empty((K, N))
    res = np.zeros(K)
    e = np.empty((N, 3))
    y = np.zeros(3)
    warm = False
    w = np.empty(3)
    wi = np.empty(3)
    w0 = np.empty(3)
    tq = np.empty(N)
    for q in range(K):
        _unit_dirs(points[q], anchors, e)
        w[0] = -acc[q, 0]
        w[1] = -acc[q, 1]
        w[2] = g_z - acc[q, 2]
        w0[:] = 0.0
        for k in range(N):
            tc = 0.5 * (tau_min[k] + tau_max[k]) if tau_max[k] < np.inf else tau_min[k] + 1.0
            for a in range(3):
                w0[a] += e[k, a] * tc
        _pull_inside(e, w, w0, tau_min, tau_max, wi)
        if not (N == 4 and _clamp4(e, wi, tau_min, tau_max, target, tq)):
            if not warm:
                y[:] = 0.0
            _dual_newton(e, wi, tau_min, tau_max, target, y, tq)
            warm = True
        r2 = 0.0
        for a in range(3):
            v = w[a]
            for k in range(N):
                v -= e[k, a] * tq[k]
            r2 += v * v
        res[q] = np.sqrt(r2)
        tau[q] = tq
    return tau, res


def tension_of(cfg) -> Tension:
    """The tension box and target of ``cfg`` per unit mass, per cable (N,) each."""
    lo, hi = cfg.cable_tension_bounds_npkg()
    return Tension(lo, hi, cfg.tension_target_npkg())
