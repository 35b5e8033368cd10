"""Smoothing spline: a cubic smoothing spline per coordinate against arc length,
discretised on the corner resampling of :mod:`.polyline` (step b/2, out to 6 b from each
corner; minimise ``sum w_i |x_i - y_i|^2 + lambda sum c_i |x''_i|^2`` with trapezoid
weights and second divided differences, ``lambda = b^4`` for a bandwidth ``b`` chosen per
path from its sharpest corner), solved as one pentadiagonal system per path; end points
fixed. The result keeps only the points its shape needs (chords within 1 % of the
tolerance of the solution, at most 12 degrees of turn per chord).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from .polyline import (ARC_STEP_RAD, point_segment_distance, resample, resampled_outputs,
                       turn)

SPLINE_ZONE_B = 6.0                  # resampled zone reaches 6 b from each corner
SPLINE_STEP_B = 0.5                  # resampling step b / 2 near corners
SPLINE_CORNER_GAIN = 0.7             # vertex deviation ~ gain * b * sin(turn / 2)
FLAT_FRACTION = 1e-2                 # output polyline within 1e-2 tol of the solution
_ZONE = int(math.ceil(SPLINE_ZONE_B / SPLINE_STEP_B))


def initial_bandwidth(sin_half: np.ndarray, tol: float) -> np.ndarray:
    """(P,) m: the bandwidth b of the first round, from sin(sharpest turn / 2) (P,)."""
    b = 0.9 * tol / (SPLINE_CORNER_GAIN * sin_half)
    return np.minimum(b, 25.0 * tol)


@nb.njit(cache=True)
def _penta_solve(a0, a1, a2, rhs):
    """Solve the symmetric positive definite pentadiagonal system (LDL^T), rhs (m, 3)."""
    m = len(a0)
    dd = np.empty(m)
    l1 = np.zeros(m)
    l2 = np.zeros(m)
    for i in range(m):
        v = a0[i]
        if i >= 1:
            v -= l1[i - 1] ** 2 * dd[i - 1]
        if i >= 2:
            v -= l2[i - 2] ** 2 * dd[i - 2]
        dd[i] = v
        if i + 1 < m:
            u = a1[i]
            if i >= 1:
                u -= l2[i - 1] * l1[i - 1] * dd[i - 1]
            l1[i] = u / v
        if i + 2 < m:
            l2[i] = a2[i] / v
    x = rhs.copy()
    for i in range(m):
        for k in range(3):
            if i >= 1:
                x[i, k] -= l1[i - 1] * x[i - 1, k]
            if i >= 2:
                x[i, k] -= l2[i - 2] * x[i - 2, k]
    for i in range(m):
        for k in range(3):
            x[i, k] /= dd[i]
    for i in range(m - 1, -1, -1):
        for k in range(3):
            if i + 1 < m:
                x[i, k] -= l1[i] * x[i + 1, k]
            if i + 2 < m:
                x[i, k] -= l2[i] * x[i + 2, k]
    return x


@nb.njit(cache=True)
def _fit(raw, raw_s, lam):
    """The smoothing spline through the m points raw (m, 3) at arc length raw_s (m,):
    the three bands of the normal equations and their right-hand side, solved."""
    m = len(raw_s)
    a0 = np.zeros(m)
    a1 = np.zeros(m)
    a2 = np.zeros(m)
    rhs = np.empty((m, 3))
    for i in range(m):
        hl = raw_s[i] - raw_s[i - 1] if i > 0 else 0.0
        hr = raw_s[i + 1] - raw_s[i] if i + 1 < m else 0.0
        wgt = 0.5 * (hl + hr)
        if i == 0 or i == m - 1:
            wgt *= 1e8
        a0[i] += wgt
        for k in range(3):
            rhs[i, k] = wgt * raw[i, k]
    for i in range(1, m - 1):
        h0 = raw_s[i] - raw_s[i - 1]
        h1 = raw_s[i + 1] - raw_s[i]
        cw = 0.5 * (h0 + h1)
        al = 2.0 / ((h0 + h1) * h0)
        ga = 2.0 / ((h0 + h1) * h1)
        be = -(al + ga)
        f = lam * cw
        a0[i - 1] += f * al * al
        a0[i] += f * be * be
        a0[i + 1] += f * ga * ga
        a1[i - 1] += f * al * be
        a1[i] += f * be * ga
        a2[i - 1] += f * al * ga
    return _penta_solve(a0, a1, a2, rhs)


@nb.njit(cache=True)
def _thin(x, flat_tol, keep):
    """Clear keep (m,) where x (m, 3) needs no point: drop a point while every skipped
    point stays within flat_tol of the chord and the skipped points turn less than one
    arc step in all."""
    anchor = 0
    acc = 0.0
    for j in range(1, len(x) - 1):
        acc += turn(x, j)
        ok = acc <= ARC_STEP_RAD
        i = anchor + 1
        while ok and i <= j:
            ok = point_segment_distance(x[i], x[anchor], x[j + 1]) <= flat_tol
            i += 1
        if ok:
            keep[j] = False
        else:
            anchor = j
            acc = 0.0


@nb.njit(cache=True)
def spline(pts, s, starts, ends, bw, flat_tol):
    """Smooth paths starts:ends with bandwidth bw[p] (P,) m.

    Returns the points (M, 3), the original arc length at each, their offsets (P + 1,),
    which points to keep and per path the reach."""
    h = SPLINE_STEP_B * bw
    r_off, q, qs, keep, reach = resampled_outputs(s, starts, ends, h, _ZONE, True)
    for p in range(len(starts)):
        a, b = starts[p], ends[p]
        c, d = r_off[p], r_off[p + 1]
        raw, raw_s, _ = resample(pts, s, a, b, h[p], _ZONE, d - c)
        x = _fit(raw, raw_s, bw[p] ** 4)
        x[0] = pts[a]
        x[d - c - 1] = pts[b - 1]
        _thin(x, flat_tol, keep[c:d])
        q[c:d] = x
        qs[c:d] = raw_s
        reach[p] = SPLINE_ZONE_B * bw[p]
    return q, qs, r_off, keep, reach
