"""Corner blending: every interior corner turning between 1 and 179 degrees is replaced by
a circular arc tangent to both segments, ``d`` before and after the vertex, with ``d <= half
of each adjacent segment`` and the vertex-to-arc distance ``d tan(turn/4)`` within the
tolerance; the arc is sampled every 12 degrees of turn at most (and always at its middle).
Only corners get new points.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from .polyline import ARC_STEP_RAD, norm3, turn

TURN_MIN_RAD = math.radians(1.0)     # gentler corners are left alone
TURN_MAX_RAD = math.radians(179.0)   # hairpins are left sharp (PATHSPLIT stops there)


def initial_tolerance(n_paths: int, tol: float) -> np.ndarray:
    """(P,) m: the vertex-to-arc distance of the first round, just inside the tolerance."""
    return np.full(n_paths, tol * (1.0 - 1e-6))


@nb.njit(cache=True)
def _blend_plan(pts, i, tol):
    """(turn, d, n chords) of the blend at vertex i; n = 0: no blend."""
    th = turn(pts, i)
    if th < TURN_MIN_RAD or th > TURN_MAX_RAD:
        return th, 0.0, 0
    la = norm3(pts[i, 0] - pts[i - 1, 0], pts[i, 1] - pts[i - 1, 1], pts[i, 2] - pts[i - 1, 2])
    lb = norm3(pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1], pts[i + 1, 2] - pts[i, 2])
    d = min(0.5 * la, 0.5 * lb, tol / math.tan(0.25 * th))
    n = max(2, int(math.ceil(th / ARC_STEP_RAD)))
    n += n % 2
    return th, d, n


@nb.njit(cache=True)
def blend(pts, s, starts, ends, tol):
    """Blend the corners of paths starts:ends, vertex-to-arc distance tol[p] (P,) m.

    Returns the points (M, 3), the original arc length at each, their offsets (P + 1,),
    and per path the largest d (the reach of the change along the path)."""
    n_paths = len(starts)
    counts = np.zeros(n_paths, np.int64)
    for p in range(n_paths):
        c = 2
        for i in range(starts[p] + 1, ends[p] - 1):
            th, d, n = _blend_plan(pts, i, tol[p])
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
            th, d, n = _blend_plan(pts, i, tol[p])
            if n == 0:
                q[w] = pts[i]
                qs[w] = s[i] - s[a]
                w += 1
                continue
            reach[p] = max(reach[p], d)
            w = _put_arc(pts, s, a, i, th, d, n, q, qs, w)
        q[w] = pts[b - 1]
        qs[w] = s[b - 1] - s[a]
    return q, qs, q_off, reach


@nb.njit(cache=True)
def _put_arc(pts, s, a, i, th, d, n, q, qs, w):
    """The n + 1 points of the arc at vertex i of the path starting at a, from row w of
    q and qs; returns the next row."""
    la = s[i] - s[i - 1]
    lb = s[i + 1] - s[i]
    uin = (pts[i] - pts[i - 1]) / la
    uout = (pts[i + 1] - pts[i]) / lb
    cth = math.cos(th)
    nv = uout - cth * uin
    nv = nv / norm3(nv[0], nv[1], nv[2])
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
    return w
