"""Polyline helpers shared by the smoothing methods: lengths and turns, the resampling
near corners, and the merging of points closer than 1 um.

Paths are rows of one points array (N, 3) m: path p is ``pts[starts[p]:ends[p]]`` or, for
the methods' outputs, ``pts[off[p]:off[p + 1]]``; ``s`` (N,) m is the arc length from the
start of each path.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

ARC_STEP_RAD = math.radians(12.0)    # largest turn per chord of a smoothed corner
DEDUP_M = 1e-6                       # consecutive points closer than this (1 um) are merged


@nb.njit(cache=True)
def norm3(x, y, z):
    return math.sqrt(x * x + y * y + z * z)


@nb.njit(cache=True)
def arclength(pts, off):
    """(N,) m: arc length of every point from the start of its path (paths by ``off``)."""
    s = np.zeros(len(pts))
    for p in range(len(off) - 1):
        for i in range(off[p] + 1, off[p + 1]):
            s[i] = s[i - 1] + norm3(pts[i, 0] - pts[i - 1, 0], pts[i, 1] - pts[i - 1, 1],
                                    pts[i, 2] - pts[i - 1, 2])
    return s


@nb.njit(cache=True)
def turn(pts, i):
    """Turn angle at interior vertex i (0 = straight)."""
    ax, ay, az = pts[i, 0] - pts[i - 1, 0], pts[i, 1] - pts[i - 1, 1], pts[i, 2] - pts[i - 1, 2]
    bx, by, bz = pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1], pts[i + 1, 2] - pts[i, 2]
    la, lb = norm3(ax, ay, az), norm3(bx, by, bz)
    if la <= 0.0 or lb <= 0.0:
        return 0.0
    c = (ax * bx + ay * by + az * bz) / (la * lb)
    return math.acos(min(1.0, max(-1.0, c)))


@nb.njit(cache=True)
def max_turn(pts, starts, ends):
    """(P,) rad: the sharpest interior turn of each path."""
    out = np.zeros(len(starts))
    for p in range(len(starts)):
        t = 0.0
        for i in range(starts[p] + 1, ends[p] - 1):
            t = max(t, turn(pts, i))
        out[p] = t
    return out


@nb.njit(cache=True)
def point_segment_distance(q, a, b):
    """Distance from point q to segment ab (rows of 3)."""
    dx, dy, dz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    wx, wy, wz = q[0] - a[0], q[1] - a[1], q[2] - a[2]
    l2 = dx * dx + dy * dy + dz * dz
    t = 0.0
    if l2 > 0.0:
        t = min(1.0, max(0.0, (wx * dx + wy * dy + wz * dz) / l2))
    return norm3(wx - t * dx, wy - t * dy, wz - t * dz)


# ---------------------------------------------------------------- resampling near corners

@nb.njit(cache=True)
def _zone_count(s, a, b, h, zone):
    c = 1
    for i in range(a + 1, b):
        L = s[i] - s[i - 1]
        c += min(max(1, int(math.ceil(L / h - 1e-9))), 2 * zone + 1)
    return c


@nb.njit(cache=True)
def resampled_outputs(s, starts, ends, h, zone, keep_all):
    """What a method writes for paths starts:ends resampled at step h[p] (P,): their
    offsets (P + 1,) as :func:`resample` makes them, and room for M points (M, 3), their
    arc length (M,), which to keep (M,) (all if keep_all, else none yet) and the reach (P,)."""
    r_off = np.zeros(len(starts) + 1, np.int64)
    for p in range(len(starts)):
        r_off[p + 1] = r_off[p] + _zone_count(s, starts[p], ends[p], h[p], zone)
    n = r_off[-1]
    return (r_off, np.empty((n, 3)), np.empty(n), np.full(n, keep_all, np.bool_),
            np.empty(len(starts)))


@nb.njit(cache=True)
def resample(pts, s, a, b, h, zone, m):
    """Path a:b resampled into m points (from :func:`resampled_outputs`): up to ``zone`` points
    at step h from each end of every segment (uniform if the segment is short).

    Returns the points (m, 3), their arc length (m,) from the path's start, and the row of
    each original vertex (b - a,)."""
    out = np.empty((m, 3))
    out_s = np.empty(m)
    vert_at = np.empty(b - a, np.int64)
    out[0] = pts[a]
    out_s[0] = 0.0
    vert_at[0] = 0
    w = 1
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
    return out, out_s, vert_at


# ---------------------------------------------------------------- merging close points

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


def compact(pts, s, off, keep):
    """The rows ``keep`` (each path's ends always, no two within DEDUP_M): (points, s,
    offsets)."""
    keep = _keep_dedup(pts, off, keep)
    if len(off) > 1:
        counts = np.add.reduceat(keep.astype(np.int64), off[:-1])
    else:
        counts = np.zeros(0, np.int64)
    new_off = np.zeros(len(off), np.int64)
    np.cumsum(counts, out=new_off[1:])
    if keep.all():      # (blending keeps every point: no copy of a print's fill)
        return pts, s, new_off
    return pts[keep], s[keep], new_off
