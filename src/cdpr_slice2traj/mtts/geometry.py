"""The geometric curve of each subpath: a C2 cubic spline through its points, in arc length.

The spline is fitted with the points at their chord-length parameter ``u``, so the curve
passes through every point (every kept G-code vertex) exactly and is straight wherever
the points are collinear. Planning uses the curve's true arc length ``s`` instead: near a
small-angle corner |dp/du| varies by about 1 % within a 1 mm segment, and in ``u`` that
variation would add a geometric term |dp/du|'' s'^3 to the tangential jerk that the
planner does not see (twice the limit at 7 cm/s). So ``s_m`` is arc length, the knot
derivatives are dp/ds and d2p/ds2, and evaluation maps s to u (Gauss-Legendre arc length
per segment, Newton's method within it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np


@dataclass(frozen=True)
class Geometry:
    """Spline data at the knots, ragged like the subpaths: points_m (M, 3); s_m (M,) arc
    length from 0 at each subpath start; u_m (M,) the spline's chord-length knots; d2u
    (M, 3) its knot second derivatives d2p/du2. All that evaluation (eval_arcs) reads: the
    knot derivatives the bounds need are made for a block of knots at a time (a spiral
    vase's one subpath has 10^5-10^6 points, and whole arrays of them would be held
    while the bounds are built).
    """

    points_m: np.ndarray
    offsets: np.ndarray
    s_m: np.ndarray
    u_m: np.ndarray
    d2u: np.ndarray

    def knot_derivatives(self, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        """(dp/ds, d2p/ds2) (hi - lo, 3) each at the knots lo:hi."""
        return _knot_derivatives(self.points_m, self.u_m, self.d2u, self.offsets, lo, hi)

    def d3(self, lo: int, hi: int) -> np.ndarray:
        """(hi - lo, 3) third derivative on the interval starting at each knot lo:hi (0 at
        ends, and at rows outside 0:M; d3p/du3, within about 1 % of d3p/ds3)."""
        return _third(self.u_m, self.d2u, self.offsets, lo, hi)


@nb.njit(cache=True)
def _natural_spline(points, offsets):
    n = len(points)
    s = np.zeros(n)
    d1 = np.zeros((n, 3))
    d2 = np.zeros((n, 3))
    for p in range(len(offsets) - 1):
        a, b = offsets[p], offsets[p + 1]
        m = b - a
        for i in range(a + 1, b):
            # the squares summed from zero in order, as np.sum of the difference would
            d = 0.0
            for k in range(3):
                d += (points[i, k] - points[i - 1, k]) ** 2
            s[i] = s[i - 1] + np.sqrt(d)
        if m < 2:
            continue
        if m == 2:
            h = s[a + 1] - s[a]
            for k in range(3):
                d1[a, k] = d1[a + 1, k] = (points[a + 1, k] - points[a, k]) / h
            continue
        # tridiagonal system for interior second derivatives (natural ends: M = 0)
        k_int = m - 2
        diag = np.empty(k_int)
        up = np.empty(k_int)
        rhs = np.empty((k_int, 3))
        for j in range(k_int):
            i = a + 1 + j
            h0 = s[i] - s[i - 1]
            h1 = s[i + 1] - s[i]
            diag[j] = 2.0 * (h0 + h1)
            up[j] = h1
            for k in range(3):
                rhs[j, k] = 6.0 * ((points[i + 1, k] - points[i, k]) / h1
                                   - (points[i, k] - points[i - 1, k]) / h0)
        for j in range(1, k_int):  # Thomas algorithm, sub-diagonal = h0 of row j
            i = a + 1 + j
            low = s[i] - s[i - 1]
            w = low / diag[j - 1]
            diag[j] -= w * up[j - 1]
            for k in range(3):
                rhs[j, k] -= w * rhs[j - 1, k]
        for j in range(k_int - 1, -1, -1):
            i = a + 1 + j
            for k in range(3):
                nxt = d2[i + 1, k] if j < k_int - 1 else 0.0
                d2[i, k] = (rhs[j, k] - up[j] * nxt) / diag[j]
        for i in range(a, b):
            if i < b - 1:
                h = s[i + 1] - s[i]
                for k in range(3):
                    d1[i, k] = ((points[i + 1, k] - points[i, k]) / h
                                - h * (2.0 * d2[i, k] + d2[i + 1, k]) / 6.0)
            else:
                h = s[i] - s[i - 1]
                for k in range(3):
                    d1[i, k] = ((points[i, k] - points[i - 1, k]) / h
                                + h * (d2[i - 1, k] + 2.0 * d2[i, k]) / 6.0)
    return s, d1, d2


@nb.njit(cache=True)
def _first_subpath(offsets, lo):
    """The subpath (offsets (S + 1,)) whose rows hold row lo, or the first after it."""
    return max(np.searchsorted(offsets, lo, side="right") - 1, 0)


@nb.njit(cache=True)
def _third(s, d2, offsets, lo, hi):
    d3 = np.zeros((hi - lo, d2.shape[1]))
    p = _first_subpath(offsets, lo)
    while p < len(offsets) - 1 and offsets[p] < hi:
        a, b = offsets[p], offsets[p + 1]
        for i in range(max(a, lo), min(b - 1, hi)):
            # by element: a row expression makes a temporary array per point
            for k in range(d2.shape[1]):
                d3[i - lo, k] = (d2[i + 1, k] - d2[i, k]) / (s[i + 1] - s[i])
        p += 1
    return d3


# 8-point Gauss-Legendre nodes and weights on [0, 1]
_GL_X = np.array([0.019855071751231856, 0.10166676129318664, 0.2372337950418355,
                  0.4082826787521751, 0.5917173212478249, 0.7627662049581645,
                  0.8983332387068134, 0.9801449282487681])
_GL_W = np.array([0.05061426814518813, 0.11119051722668724, 0.15685332293894363,
                  0.18134189168918100, 0.18134189168918100, 0.15685332293894363,
                  0.11119051722668724, 0.05061426814518813])


@nb.njit(cache=True, inline="always")
def _du(points, u, d2u, j, t, out):
    """dp/du on segment j at offset t (0..h) into ``out`` (3,); returns |dp/du|."""
    h = u[j + 1] - u[j]
    n2 = 0.0
    for k in range(3):
        slope = (points[j + 1, k] - points[j, k]) / h
        c1 = slope - h * (2.0 * d2u[j, k] + d2u[j + 1, k]) / 6.0
        c3 = (d2u[j + 1, k] - d2u[j, k]) / (6.0 * h)
        out[k] = c1 + t * (d2u[j, k] + 3.0 * t * c3)
        n2 += out[k] * out[k]
    return np.sqrt(n2)


@nb.njit(cache=True)
def _partial_length(points, u, d2u, j, t, tmp):
    """Arc length of segment j from its start to offset t."""
    acc = 0.0
    for q in range(8):
        acc += _GL_W[q] * _du(points, u, d2u, j, t * _GL_X[q], tmp)
    return acc * t


@nb.njit(cache=True)
def _arc_lengths(points, u, d2u, offsets):
    """Arc length s (M,) at the knots, from 0 at each subpath start."""
    s = np.zeros(len(u))
    tmp = np.empty(3)
    for p in range(len(offsets) - 1):
        a, b = offsets[p], offsets[p + 1]
        for j in range(a, b - 1):
            s[j + 1] = s[j] + _partial_length(points, u, d2u, j, u[j + 1] - u[j], tmp)
    return s


@nb.njit(cache=True, inline="always")
def _coefs(points, u, d2u, j):
    """Segment j's cubic in u: p = p_j + t (c1 + t (d2u_j / 2 + t c3)); (c1, c3), each (3,)
    as scalars (the expressions of _du, so values are bit for bit the same)."""
    h = u[j + 1] - u[j]
    c1x = (points[j + 1, 0] - points[j, 0]) / h - h * (2.0 * d2u[j, 0] + d2u[j + 1, 0]) / 6.0
    c1y = (points[j + 1, 1] - points[j, 1]) / h - h * (2.0 * d2u[j, 1] + d2u[j + 1, 1]) / 6.0
    c1z = (points[j + 1, 2] - points[j, 2]) / h - h * (2.0 * d2u[j, 2] + d2u[j + 1, 2]) / 6.0
    c3x = (d2u[j + 1, 0] - d2u[j, 0]) / (6.0 * h)
    c3y = (d2u[j + 1, 1] - d2u[j, 1]) / (6.0 * h)
    c3z = (d2u[j + 1, 2] - d2u[j, 2]) / (6.0 * h)
    return c1x, c1y, c1z, c3x, c3y, c3z


@nb.njit(cache=True, inline="always")
def _speed_u(c, d2u, j, t):
    """|dp/du| at offset t of segment j, from its _coefs."""
    x = c[0] + t * (d2u[j, 0] + 3.0 * t * c[3])
    y = c[1] + t * (d2u[j, 1] + 3.0 * t * c[4])
    z = c[2] + t * (d2u[j, 2] + 3.0 * t * c[5])
    return np.sqrt(x * x + y * y + z * z)


@nb.njit(cache=True, inline="always")
def _segment_of(s, a, b, j, sq):
    """The segment of rows a:b holding arc length sq, from the hint j (a query at a knot
    belongs to the segment that ends there)."""
    while j < b - 2 and s[j + 1] < sq:
        j += 1
    while j > a and s[j] > sq:
        j -= 1
    return j


@nb.njit(cache=True, inline="always")
def _u_curvature(c, d2u, j, t, g):
    """d2u/ds2 at offset t of segment j, given g = 1/|p_u| there: -(p_u . p_uu) g^4."""
    pp = 0.0
    for k in range(3):
        pp += (c[k] + t * (d2u[j, k] + 3.0 * t * c[3 + k])) * (d2u[j, k] + 6.0 * t * c[3 + k])
    return -pp * g ** 4


@nb.njit(cache=True, inline="always")
def _quintic_u(x, h, ds, g0, g1, k0, k1):
    """u - u_j at the fraction x of segment j's arc length: the quintic Hermite through
    u and its first two derivatives in s at both ends."""
    x2 = x * x
    x3 = x2 * x
    x4 = x3 * x
    x5 = x4 * x
    h1 = x - 6.0 * x3 + 8.0 * x4 - 3.0 * x5
    h2 = 0.5 * x2 - 1.5 * x3 + 1.5 * x4 - 0.5 * x5
    h3 = 0.5 * x3 - x4 + 0.5 * x5
    h4 = -4.0 * x3 + 7.0 * x4 - 3.0 * x5
    h5 = 10.0 * x3 - 15.0 * x4 + 6.0 * x5
    return ds * (g0 * h1 + g1 * h4) + ds * ds * (k0 * h2 + k1 * h3) + h * h5


@nb.njit(cache=True, inline="always")
def _newton_u(c, d2u, j, h, t, target):
    """One Newton step of u - u_j towards the arc length ``target`` into segment j (its
    length by 8-point Gauss-Legendre)."""
    acc = 0.0
    for q in range(8):
        acc += _GL_W[q] * _speed_u(c, d2u, j, t * _GL_X[q])
    sp = _speed_u(c, d2u, j, t)
    if sp <= 0.0:
        return t
    return min(max(t - (acc * t - target) / sp, 0.0), h)


# the quintic guess of u(s) is used as is where, at the segment's middle, it is within
# this fraction of the segment's u-length of Newton's answer (the step squares an error)
QUINTIC_TOL = 1e-13


@nb.njit(cache=True, inline="always")
def _segment_data(points, u, s, d2u, j):
    """(c: _coefs, (1/|p_u| at both ends, d2u/ds2 at both ends), Newton steps) of segment
    j: where the quintic guess of u(s) is exact to QUINTIC_TOL at the middle (a straight
    or evenly bent segment, most of any path) it is u(s); elsewhere a cubic guess and a
    Newton step (8 evaluations of |p_u|)."""
    h = u[j + 1] - u[j]
    ds = s[j + 1] - s[j]
    c = _coefs(points, u, d2u, j)
    g0 = 1.0 / max(_speed_u(c, d2u, j, 0.0), 1e-300)
    g1 = 1.0 / max(_speed_u(c, d2u, j, h), 1e-300)
    k0 = _u_curvature(c, d2u, j, 0.0, g0)
    k1 = _u_curvature(c, d2u, j, h, g1)
    steps = 1
    if ds > 0.0:
        tm = _quintic_u(0.5, h, ds, g0, g1, k0, k1)
        if abs(_newton_u(c, d2u, j, h, tm, 0.5 * ds) - tm) <= QUINTIC_TOL * h:
            steps = 0
    return c, (g0, g1, k0, k1), steps


@nb.njit(cache=True, inline="always")
def _on_segment(points, u, s, d2u, j, seg, sq, out, with_d2):
    """Point, dp/ds and (``with_d2``) d2p/ds2 at arc length sq on segment j (seg: its
    _segment_data) into out = (p (3,), d1 (3,), d2 (3,))."""
    c, gk, steps = seg
    out_p, out_d1, out_d2 = out
    h = u[j + 1] - u[j]
    ds = s[j + 1] - s[j]
    target = min(max(sq - s[j], 0.0), ds)
    t = target * h / ds if ds > 0.0 else 0.0
    if ds > 0.0 and 0.0 < target < ds:
        x = target / ds
        if steps == 0:
            t = min(max(_quintic_u(x, h, ds, gk[0], gk[1], gk[2], gk[3]), 0.0), h)
        else:
            # the cubic Hermite guess with the end slopes du/ds = 1/|p_u| (|p_u| varies by
            # about 1 % within a segment, so the guess is close and the step squares its
            # error)
            h10 = x ** 3 - 2 * x ** 2 + x
            h01 = -2 * x ** 3 + 3 * x ** 2
            h11 = x ** 3 - x ** 2
            t = min(max(h10 * ds * gk[0] + h01 * h + h11 * ds * gk[1], 0.0), h)
            t = _newton_u(c, d2u, j, h, t, target)
    sp = 0.0
    pp = 0.0
    d1u = out_d1
    for k in range(3):
        c1 = c[k]
        c3 = c[3 + k]
        out_p[k] = points[j, k] + t * (c1 + t * (0.5 * d2u[j, k] + t * c3))
        d1u[k] = c1 + t * (d2u[j, k] + 3.0 * t * c3)
        sp += d1u[k] * d1u[k]
        if with_d2:
            out_d2[k] = d2u[j, k] + 6.0 * t * c3
            pp += d1u[k] * out_d2[k]
    sp = np.sqrt(sp)
    # d/ds = (1/|p_u|) d/du:  p_s = p_u/|p_u|,  p_ss = (p_uu - (p_u.p_uu/|p_u|^2) p_u)/|p_u|^2
    if sp > 0.0:
        for k in range(3):
            if with_d2:
                out_d2[k] = (out_d2[k] - pp / (sp * sp) * d1u[k]) / (sp * sp)
            out_d1[k] = d1u[k] / sp


@nb.njit(cache=True, inline="always")
def _eval(points, u, s, d2u, a, b, sq, out_p, out_d1, out_d2, with_d2):
    """eval_arcs; without ``with_d2`` (a constant where inlined: the branches fold away)
    out_d2 is neither computed nor written."""
    j = a
    jd = -1
    seg = ((0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 0)
    p = np.empty(3)
    d1 = np.empty(3)
    d2 = np.empty(3)
    for q in range(len(sq)):
        x = min(max(sq[q], 0.0), s[b - 1])
        j = _segment_of(s, a, b, j, x)
        if j != jd:
            seg = _segment_data(points, u, s, d2u, j)
            jd = j
        _on_segment(points, u, s, d2u, j, seg, x, (p, d1, d2), with_d2)
        for k in range(3):
            out_p[q, k] = p[k]
            out_d1[q, k] = d1[k]
            if with_d2:
                out_d2[q, k] = d2[k]


@nb.njit(cache=True)
def eval_arcs(points, u, s, d2u, a, b, sq, out_p, out_d1, out_d2):
    """Points, dp/ds and d2p/ds2 at the arc lengths sq (K,) (clipped to rows a:b) into the
    out arrays (K, 3). Nondecreasing queries are fastest: each segment's data is then
    computed once."""
    _eval(points, u, s, d2u, a, b, sq, out_p, out_d1, out_d2, True)


@nb.njit(cache=True)
def eval_tangents(points, u, s, d2u, a, b, sq, out_p, out_d1):
    """eval_arcs without d2p/ds2 (the writers need the points and dp/ds alone)."""
    _eval(points, u, s, d2u, a, b, sq, out_p, out_d1, out_d1, False)


@nb.njit(cache=True)
def _knot_derivatives(points, u, d2u, offsets, lo, hi):
    """dp/ds and d2p/ds2 at the knots lo:hi."""
    d1 = np.zeros((hi - lo, 3))
    d2 = np.zeros((hi - lo, 3))
    tmp = np.empty(3)
    p = _first_subpath(offsets, lo)
    while p < len(offsets) - 1 and offsets[p] < hi:
        a, b = offsets[p], offsets[p + 1]
        p += 1
        if b - a < 2:
            continue
        for i in range(max(a, lo), min(b, hi)):
            j = i if i < b - 1 else i - 1
            t = 0.0 if i < b - 1 else u[b - 1] - u[b - 2]
            sp = _du(points, u, d2u, j, t, tmp)
            pp = 0.0
            for k in range(3):
                pp += tmp[k] * d2u[i, k]
            for k in range(3):
                d1[i - lo, k] = tmp[k] / sp
                d2[i - lo, k] = (d2u[i, k] - pp / (sp * sp) * tmp[k]) / (sp * sp)
    return d1, d2


def fit_geometry(points_m: np.ndarray, offsets: np.ndarray) -> Geometry:
    """Natural cubic spline through each subpath's points, in arc length; (M, 3) -> Geometry."""
    # the caller's own array where it is one already: an unpickled array's dtype is an
    # instance of its own, for which np.ascontiguousarray(.., dtype=float) makes a view,
    # and a plan sent back from a worker would carry the points twice
    p = np.asarray(points_m)
    if not (p.dtype == np.float64 and p.flags.c_contiguous):
        p = np.ascontiguousarray(p, dtype=float)
    off = np.ascontiguousarray(offsets, dtype=np.int64)
    u, _, d2u = _natural_spline(p, off)
    s = _arc_lengths(p, u, d2u, off)
    return Geometry(p, off, s, u, d2u)


def evaluate(geom: Geometry, j: int, s_query_m: np.ndarray, with_derivatives: bool = False):
    """Points of subpath ``j`` at sorted arc lengths ``s_query_m`` (K,) -> (K, 3).

    With ``with_derivatives``, also dp/ds and d2p/ds2, each (K, 3).
    """
    a, b = int(geom.offsets[j]), int(geom.offsets[j + 1])
    sq = np.clip(np.ascontiguousarray(s_query_m, dtype=float), 0.0, geom.s_m[b - 1])
    out = np.empty((len(sq), 3))
    d1 = np.empty((len(sq), 3))
    d2 = np.empty((len(sq), 3))
    if b - a < 2:
        out[:] = geom.points_m[a]
        d1[:] = 0.0
        d2[:] = 0.0
    else:
        eval_arcs(geom.points_m, geom.u_m, geom.s_m, geom.d2u, a, b, sq, out, d1, d2)
    return (out, d1, d2) if with_derivatives else out
