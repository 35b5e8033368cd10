"""Smoothing of fill paths (paper 2.1): boundary and travel paths are never changed.

Methods (``cfg.gcode.smoothing.method``):

* ``none``: nothing changes.
* ``blend``: every interior corner turning between 1 and 179 degrees is replaced by a
  circular arc tangent to both segments, ``d`` before and after the vertex, with
  ``d <= half of each adjacent segment`` and the vertex-to-arc distance ``d tan(turn/4)``
  within the tolerance; the arc is sampled every 12 degrees of turn at most (and always at
  its middle). Only corners get new points.
* ``moving_average``: the path is resampled at a spacing ``h`` near its corners (straight
  stretches keep no interior points), then every point is replaced by the mean of the
  ``2k+1`` points around it (``k = window // 2``, so an even window is rounded up to the
  next odd size; the window shrinks symmetrically near the ends, which stay fixed).
  ``h`` is chosen per path from its sharpest corner so the corner deviation is within the
  tolerance.
* ``spline``: a cubic smoothing spline per coordinate against arc length, discretised on
  the same kind of resampling (step b/2, out to 6 b from each corner; minimise
  ``sum w_i |x_i - y_i|^2 + lambda sum c_i |x''_i|^2`` with trapezoid weights and second
  divided differences, ``lambda = b^4`` for a bandwidth ``b`` chosen per path from its
  sharpest corner), solved as one pentadiagonal system per path; end points fixed. The
  result keeps only the points its shape needs (chords within 1 % of the tolerance of the
  solution, at most 12 degrees of turn per chord).

Whatever the method, the deviation from the G-code polyline is measured both ways (every
smoothed point to the original polyline, every original vertex to the smoothed polyline)
and must not exceed ``tolerance_mm``; a path over it is redone with half the smoothing
strength, up to 7 times, and then left as it was. The distance is measured to the part of
the other polyline within reach of the same arc length (the smoothing is local), which is
never less than the true point-to-polyline distance: the reported
``Toolpaths.smoothing_deviation_m`` (max over fill paths) is an upper bound of the
Hausdorff distance. Path end points stay exact; e_mm is interpolated along the original
arc length; line and speed cap come from the original segment(s) a new segment spans
(the smallest cap of them).
"""
from __future__ import annotations

import dataclasses
import math

import numba as nb
import numpy as np

from ..config import Config
from ..types import FILL, Toolpaths

TURN_MIN_RAD = math.radians(1.0)     # gentler corners are left alone
TURN_MAX_RAD = math.radians(179.0)   # hairpins are left sharp (PATHSPLIT stops there)
ARC_STEP_RAD = math.radians(12.0)    # largest turn per chord of a blend arc
DEDUP_M = 1e-6                       # consecutive points closer than this (1 um) are merged
MAX_ROUNDS = 8                       # first try + 7 halvings of the strength
ZONE_MA = 2                          # moving average: resampled zone = (2k + ZONE_MA) points
SPLINE_ZONE_B = 6.0                  # spline: resampled zone reaches 6 b from each corner
SPLINE_STEP_B = 0.5                  # spline: resampling step b / 2 near corners
SPLINE_CORNER_GAIN = 0.7             # spline: vertex deviation ~ gain * b * sin(turn / 2)
FLAT_FRACTION = 1e-2                 # spline: output polyline within 1e-2 tol of the solution


# ---------------------------------------------------------------- small helpers

@nb.njit(cache=True)
def _norm3(x, y, z):
    return math.sqrt(x * x + y * y + z * z)


@nb.njit(cache=True)
def _arclength(pts, off):
    s = np.zeros(len(pts))
    for p in range(len(off) - 1):
        for i in range(off[p] + 1, off[p + 1]):
            s[i] = s[i - 1] + _norm3(pts[i, 0] - pts[i - 1, 0], pts[i, 1] - pts[i - 1, 1],
                                     pts[i, 2] - pts[i - 1, 2])
    return s


@nb.njit(cache=True)
def _turn(pts, i):
    """Turn angle at interior vertex i (0 = straight)."""
    ax, ay, az = pts[i, 0] - pts[i - 1, 0], pts[i, 1] - pts[i - 1, 1], pts[i, 2] - pts[i - 1, 2]
    bx, by, bz = pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1], pts[i + 1, 2] - pts[i, 2]
    la, lb = _norm3(ax, ay, az), _norm3(bx, by, bz)
    if la <= 0.0 or lb <= 0.0:
        return 0.0
    c = (ax * bx + ay * by + az * bz) / (la * lb)
    return math.acos(min(1.0, max(-1.0, c)))


@nb.njit(cache=True)
def _max_turn(pts, starts, ends):
    out = np.zeros(len(starts))
    for p in range(len(starts)):
        t = 0.0
        for i in range(starts[p] + 1, ends[p] - 1):
            t = max(t, _turn(pts, i))
        out[p] = t
    return out


@nb.njit(cache=True)
def _pt_seg(q, a, b):
    """Distance from point q to segment ab (rows of 3)."""
    dx, dy, dz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    wx, wy, wz = q[0] - a[0], q[1] - a[1], q[2] - a[2]
    l2 = dx * dx + dy * dy + dz * dz
    t = 0.0
    if l2 > 0.0:
        t = min(1.0, max(0.0, (wx * dx + wy * dy + wz * dz) / l2))
    return _norm3(wx - t * dx, wy - t * dy, wz - t * dz)


@nb.njit(cache=True)
def _dist_window(q, s, pts, sv, a, b, reach):
    """Distance from q to the segments of polyline pts[a:b] whose arc length meets s +- reach."""
    best = np.inf
    if b - a == 1:
        return _norm3(q[0] - pts[a, 0], q[1] - pts[a, 1], q[2] - pts[a, 2])
    lo = np.searchsorted(sv[a:b], s - reach) + a - 1
    lo = min(max(lo, a), b - 2)
    k = lo
    while k <= b - 2 and sv[k] <= s + reach:
        best = min(best, _pt_seg(q, pts[k], pts[k + 1]))
        k += 1
    if best == np.inf:
        best = _pt_seg(q, pts[lo], pts[lo + 1])
    return best


@nb.njit(cache=True)
def _deviation(o_pts, o_s, starts, ends, q_pts, q_s, q_off, reach):
    """Per path: max distance smoothed points -> original and original vertices -> smoothed."""
    n = len(starts)
    dev = np.zeros(n)
    for p in range(n):
        a, b = starts[p], ends[p]
        c, d = q_off[p], q_off[p + 1]
        worst = 0.0
        for t in range(c, d):
            worst = max(worst, _dist_window(q_pts[t], q_s[t], o_pts, o_s, a, b, reach[p]))
        for v in range(a, b):
            worst = max(worst, _dist_window(o_pts[v], o_s[v], q_pts, q_s, c, d, reach[p]))
        dev[p] = worst
    return dev


@nb.njit(cache=True)
def _attributes(o_s, o_e, o_line, o_cap, starts, ends, q_s, q_off):
    """e (interpolated), line and speed cap for every smoothed point."""
    m = len(q_s)
    e = np.empty(m)
    line = np.empty(m, np.int64)
    cap = np.empty(m)
    for p in range(len(starts)):
        a, b = starts[p], ends[p]
        c, d = q_off[p], q_off[p + 1]
        sv = o_s[a:b]
        e[c], line[c], cap[c] = o_e[a], o_line[a], o_cap[min(a + 1, b - 1)]
        for t in range(c + 1, d):
            s = q_s[t]
            i = min(max(np.searchsorted(sv, s) + a, a + 1), b - 1)       # segment holding s (left)
            j = min(max(np.searchsorted(sv, q_s[t - 1], side="right") + a, a + 1), i)
            ln = o_s[i] - o_s[i - 1]
            f = min(1.0, max(0.0, (s - o_s[i - 1]) / ln)) if ln > 0 else 1.0
            e[t] = o_e[i - 1] + f * (o_e[i] - o_e[i - 1])
            line[t] = o_line[i]
            cm = o_cap[i]
            for k in range(j, i):
                cm = min(cm, o_cap[k])
            cap[t] = cm
        e[d - 1], line[d - 1] = o_e[b - 1], o_line[b - 1]
    return e, line, cap


@nb.njit(cache=True)
def _keep_dedup(pts, off, keep):
    """Drop kept points closer than DEDUP_M to the previous kept one; the last point stays."""
    tol2 = DEDUP_M * DEDUP_M
    for p in range(len(off) - 1):
        a, b = off[p], off[p + 1]
        keep[a] = True
        keep[b - 1] = True
        last = a
        for i in range(a + 1, b):
            if not keep[i]:
                continue
            d2 = 0.0
            for k in range(3):
                d2 += (pts[i, k] - pts[last, k]) ** 2
            if d2 <= tol2:
                if i == b - 1:
                    if last != a:
                        keep[last] = False
                else:
                    keep[i] = False
                    continue
            last = i
    return keep


def _compact(pts, s, off, keep):
    keep = _keep_dedup(pts, off, keep)
    if len(off) > 1:
        counts = np.add.reduceat(keep.astype(np.int64), off[:-1])
    else:
        counts = np.zeros(0, np.int64)
    new_off = np.zeros(len(off), np.int64)
    np.cumsum(counts, out=new_off[1:])
    return pts[keep], s[keep], new_off


# ---------------------------------------------------------------- blend

@nb.njit(cache=True)
def _blend_plan(pts, i, tol, tmin, tmax, step):
    """(turn, d, n chords) of the blend at vertex i; n = 0: no blend."""
    th = _turn(pts, i)
    if th < tmin or th > tmax:
        return th, 0.0, 0
    la = _norm3(pts[i, 0] - pts[i - 1, 0], pts[i, 1] - pts[i - 1, 1], pts[i, 2] - pts[i - 1, 2])
    lb = _norm3(pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1], pts[i + 1, 2] - pts[i, 2])
    d = min(0.5 * la, 0.5 * lb, tol / math.tan(0.25 * th))
    n = max(2, int(math.ceil(th / step)))
    n += n % 2
    return th, d, n


@nb.njit(cache=True)
def _blend(pts, s, starts, ends, tol, tmin, tmax, step):
    n_paths = len(starts)
    counts = np.zeros(n_paths, np.int64)
    for p in range(n_paths):
        a, b = starts[p], ends[p]
        c = 2
        for i in range(a + 1, b - 1):
            th, d, n = _blend_plan(pts, i, tol[p], tmin, tmax, step)
            c += n + 1 if n > 0 else 1
        counts[p] = c
    q_off = np.zeros(n_paths + 1, np.int64)
    for p in range(n_paths):
        q_off[p + 1] = q_off[p] + counts[p]
    q = np.empty((q_off[-1], 3))
    qs = np.empty(q_off[-1])
    reach = np.zeros(n_paths)
    for p in range(n_paths):
        a, b = starts[p], ends[p]
        w = q_off[p]
        q[w] = pts[a]
        qs[w] = 0.0
        w += 1
        for i in range(a + 1, b - 1):
            th, d, n = _blend_plan(pts, i, tol[p], tmin, tmax, step)
            if n == 0:
                q[w] = pts[i]
                qs[w] = s[i] - s[a]
                w += 1
                continue
            reach[p] = max(reach[p], d)
            la = s[i] - s[i - 1]
            lb = s[i + 1] - s[i]
            uin = (pts[i] - pts[i - 1]) / la
            uout = (pts[i + 1] - pts[i]) / lb
            cth = math.cos(th)
            nv = uout - cth * uin
            nv = nv / _norm3(nv[0], nv[1], nv[2])
            r = d / math.tan(0.5 * th)
            t1 = pts[i] - d * uin
            ctr = t1 + r * nv
            for j in range(n + 1):
                if j == 0:
                    q[w] = t1
                elif j == n:
                    q[w] = pts[i] + d * uout
                else:
                    ph = th * j / n
                    q[w] = ctr + r * (math.sin(ph) * uin - math.cos(ph) * nv)
                qs[w] = s[i] - s[a] - d + 2.0 * d * j / n
                w += 1
        q[w] = pts[b - 1]
        qs[w] = s[b - 1] - s[a]
    return q, qs, q_off, reach


# ---------------------------------------------------------------- resampling near corners

@nb.njit(cache=True)
def _zone_count(s, a, b, h, zone):
    c = 1
    for i in range(a + 1, b):
        L = s[i] - s[i - 1]
        c += min(max(1, int(math.ceil(L / h - 1e-9))), 2 * zone + 1)
    return c


@nb.njit(cache=True)
def _zone_fill(pts, s, a, b, h, zone, out, out_s, vert_at, w0):
    """Resample path a:b: up to `zone` points at step h from each end of every segment
    (uniform if the segment is short). vert_at[i - a] = output row of vertex i."""
    w = w0
    out[w] = pts[a]
    out_s[w] = 0.0
    vert_at[0] = w
    w += 1
    for i in range(a + 1, b):
        L = s[i] - s[i - 1]
        nfull = max(1, int(math.ceil(L / h - 1e-9)))
        if nfull <= 2 * zone + 1:
            for j in range(1, nfull):
                f = j / nfull
                out[w] = pts[i - 1] + f * (pts[i] - pts[i - 1])
                out_s[w] = s[i - 1] - s[a] + f * L
                w += 1
        else:
            for j in range(1, zone + 1):
                f = j * h / L
                out[w] = pts[i - 1] + f * (pts[i] - pts[i - 1])
                out_s[w] = s[i - 1] - s[a] + j * h
                w += 1
            for j in range(zone, 0, -1):
                f = 1.0 - j * h / L
                out[w] = pts[i - 1] + f * (pts[i] - pts[i - 1])
                out_s[w] = s[i] - s[a] - j * h
                w += 1
        out[w] = pts[i]
        out_s[w] = s[i] - s[a]
        vert_at[i - a] = w
        w += 1
    return w


# ---------------------------------------------------------------- moving average

@nb.njit(cache=True)
def _moving_average(pts, s, starts, ends, h, k):
    n_paths = len(starts)
    zone = 2 * k + ZONE_MA
    r_off = np.zeros(n_paths + 1, np.int64)
    for p in range(n_paths):
        r_off[p + 1] = r_off[p] + _zone_count(s, starts[p], ends[p], h[p], zone)
    n = r_off[-1]
    q = np.empty((n, 3))
    qs = np.empty(n)
    keep = np.zeros(n, np.bool_)
    reach = np.empty(n_paths)
    for p in range(n_paths):
        a, b = starts[p], ends[p]
        c, d = r_off[p], r_off[p + 1]
        raw = np.empty((d - c, 3))
        raw_s = np.empty(d - c)
        vert_at = np.empty(b - a, np.int64)
        _zone_fill(pts, s, a, b, h[p], zone, raw, raw_s, vert_at, 0)
        m = d - c
        for i in range(m):
            kk = min(k, i, m - 1 - i)
            sx = 0.0
            sy = 0.0
            sz = 0.0
            ss = 0.0
            for j in range(i - kk, i + kk + 1):
                sx += raw[j, 0]
                sy += raw[j, 1]
                sz += raw[j, 2]
                ss += raw_s[j]
            cnt = 2 * kk + 1
            q[c + i, 0] = sx / cnt
            q[c + i, 1] = sy / cnt
            q[c + i, 2] = sz / cnt
            qs[c + i] = ss / cnt
        q[c] = pts[a]
        qs[c] = 0.0
        q[d - 1] = pts[b - 1]
        qs[d - 1] = s[b - 1] - s[a]
        # points farther than k + 1 from every interior vertex stay on their segment
        for v in range(1, b - a - 1):
            r = vert_at[v]
            for j in range(max(0, r - k - 1), min(m, r + k + 2)):
                keep[c + j] = True
        reach[p] = (k + 1) * h[p]
    return q, qs, r_off, keep, reach


# ---------------------------------------------------------------- smoothing spline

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
def _spline(pts, s, starts, ends, bw, flat_tol):
    n_paths = len(starts)
    r_off = np.zeros(n_paths + 1, np.int64)
    for p in range(n_paths):
        h = SPLINE_STEP_B * bw[p]
        zone = int(math.ceil(SPLINE_ZONE_B / SPLINE_STEP_B))
        r_off[p + 1] = r_off[p] + _zone_count(s, starts[p], ends[p], h, zone)
    n = r_off[-1]
    q = np.empty((n, 3))
    qs = np.empty(n)
    keep = np.ones(n, np.bool_)
    reach = np.empty(n_paths)
    for p in range(n_paths):
        a, b = starts[p], ends[p]
        c, d = r_off[p], r_off[p + 1]
        m = d - c
        h = SPLINE_STEP_B * bw[p]
        zone = int(math.ceil(SPLINE_ZONE_B / SPLINE_STEP_B))
        raw = np.empty((m, 3))
        raw_s = np.empty(m)
        vert_at = np.empty(b - a, np.int64)
        _zone_fill(pts, s, a, b, h, zone, raw, raw_s, vert_at, 0)
        lam = bw[p] ** 4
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
        x = _penta_solve(a0, a1, a2, rhs)
        x[0] = pts[a]
        x[m - 1] = pts[b - 1]
        # keep what the shape needs: drop a point while every skipped point stays within
        # flat_tol of the chord and the skipped points turn less than one arc step in all
        anchor = 0
        acc = 0.0
        for j in range(1, m - 1):
            acc += _turn(x, j)
            ok = acc <= ARC_STEP_RAD
            i = anchor + 1
            while ok and i <= j:
                ok = _pt_seg(x[i], x[anchor], x[j + 1]) <= flat_tol
                i += 1
            if ok:
                keep[c + j] = False
            else:
                anchor = j
                acc = 0.0
        for i in range(m):
            q[c + i] = x[i]
            qs[c + i] = raw_s[i]
        reach[p] = SPLINE_ZONE_B * bw[p]
    return q, qs, r_off, keep, reach


# ---------------------------------------------------------------- driver

def _run(method: str, pts, s, starts, ends, param, k, tol):
    """One smoothing round on paths starts:ends -> (points, source s, offsets, reach)."""
    if method == "blend":
        q, qs, q_off, reach = _blend(pts, s, starts, ends, param, TURN_MIN_RAD, TURN_MAX_RAD,
                                     ARC_STEP_RAD)
        keep = np.ones(len(q), np.bool_)
    elif method == "moving_average":
        q, qs, q_off, keep, reach = _moving_average(pts, s, starts, ends, param, k)
    else:
        q, qs, q_off, keep, reach = _spline(pts, s, starts, ends, param, FLAT_FRACTION * tol)
    q, qs, q_off = _compact(q, qs, q_off, keep)
    return q, qs, q_off, reach


def _initial_param(method: str, pts, starts, ends, tol: float, k: int) -> np.ndarray:
    if method == "blend":
        return np.full(len(starts), tol * (1.0 - 1e-6))
    sin_half = np.maximum(np.sin(0.5 * _max_turn(pts, starts, ends)), 1e-3)
    if method == "moving_average":
        h = 0.95 * tol * (2 * k + 1) / (k * (k + 1) * sin_half)
        return np.minimum(h, 25.0 * tol)
    b = 0.9 * tol / (SPLINE_CORNER_GAIN * sin_half)
    return np.minimum(b, 25.0 * tol)


@nb.njit(cache=True)
def _copy_paths(dst_off, dst_p, dst_e, dst_l, dst_c, dst_x, paths, src_start,
                src_p, src_e, src_l, src_c, src_x):
    """Copy rows src_start[i]: of each path paths[i] to its place dst_off[paths[i]]:."""
    for i in range(len(paths)):
        p = paths[i]
        w, n = dst_off[p], dst_off[p + 1] - dst_off[p]
        r = src_start[i]
        for j in range(n):
            dst_p[w + j] = src_p[r + j]
            dst_e[w + j] = src_e[r + j]
            dst_l[w + j] = src_l[r + j]
            dst_c[w + j] = src_c[r + j]
            dst_x[w + j] = src_x[r + j]


def smooth_fill(tp: Toolpaths, cfg: Config) -> Toolpaths:
    """Smooth the fill paths of ``tp`` (see the module docstring); others are unchanged.

    Returns a new :class:`Toolpaths` whose ``smoothing_deviation_m`` is the largest
    measured deviation of a smoothed fill path from its G-code polyline (<= tolerance).
    """
    sm = cfg.gcode.smoothing
    method = sm.method
    k = int(sm.window) // 2
    off = np.asarray(tp.offsets, np.int64)
    counts = np.diff(off)
    sel = np.flatnonzero((np.asarray(tp.kind) == FILL) & (counts >= 3))
    if method == "none" or len(sel) == 0 or (method == "moving_average" and k < 1):
        return dataclasses.replace(tp, smoothing_deviation_m=0.0)
    if method not in ("blend", "moving_average", "spline"):
        raise ValueError(f"unknown smoothing method {method!r}")
    tol = sm.tolerance_mm * 1e-3

    pts = np.ascontiguousarray(tp.points_m, float)
    s_all = _arclength(pts, off)
    starts, ends = off[:-1][sel], off[1:][sel]
    param = _initial_param(method, pts, starts, ends, tol, k)
    parts: list[tuple] = []
    worst = 0.0
    todo = np.arange(len(sel))
    for _ in range(MAX_ROUNDS):
        a, b = starts[todo], ends[todo]
        q, qs, q_off, reach = _run(method, pts, s_all, a, b, param[todo], k, tol)
        dev = _deviation(pts, s_all, a, b, q, qs, q_off, reach + 2.0 * tol)
        ok = dev <= tol
        if ok.any():
            e, ln, cp = _attributes(s_all, tp.e_mm, tp.line, tp.speed_cap_mps, a, b, qs, q_off)
            x = np.zeros(len(q), bool)
            x[q_off[:-1]] = True
            x[q_off[1:] - 1] = True
            parts.append((sel[todo[ok]], q_off[:-1][ok], np.diff(q_off)[ok], (q, e, ln, cp, x)))
            worst = max(worst, float(dev[ok].max()))
        todo = todo[~ok]
        if len(todo) == 0:
            break
        param[todo] *= 0.5
    warnings = tp.warnings
    if len(todo):
        warnings += (f"{len(todo)} fill paths could not be smoothed within "
                     f"{sm.tolerance_mm:g} mm and are followed as in the G-code",)
    if not parts:
        return dataclasses.replace(tp, smoothing_deviation_m=0.0, warnings=warnings)

    new_counts = counts.copy()
    for paths, _, n, _ in parts:
        new_counts[paths] = n
    new_off = np.zeros(len(off), np.int64)
    np.cumsum(new_counts, out=new_off[1:])
    n = int(new_off[-1])
    out = (np.empty((n, 3)), np.empty(n), np.empty(n, np.int64), np.empty(n), np.empty(n, bool))
    same = np.ones(len(counts), bool)
    for paths, _, _, _ in parts:
        same[paths] = False
    keep = np.flatnonzero(same)
    _copy_paths(new_off, *out, keep, off[:-1][keep], pts, np.asarray(tp.e_mm, float),
                np.asarray(tp.line, np.int64), np.asarray(tp.speed_cap_mps, float),
                np.asarray(tp.exact, bool))
    for paths, rows, _, cols in parts:
        _copy_paths(new_off, *out, paths, rows, *cols)
    return dataclasses.replace(tp, points_m=out[0], offsets=new_off, e_mm=out[1], line=out[2],
                               speed_cap_mps=out[3], exact=out[4], smoothing_deviation_m=worst,
                               warnings=warnings)

__all__ = ["smooth_fill"]
