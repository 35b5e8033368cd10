"""What a smoothed path is measured by and what it carries: its deviation from the G-code
polyline both ways, and e, line and speed cap for every new point.

The distance is measured to the part of the other polyline within ``reach`` of the same arc
length (the smoothing is local), which is never less than the true point-to-polyline
distance, so the deviation is an upper bound of the Hausdorff distance. Original paths are
``o_pts[starts[p]:ends[p]]`` with arc length ``o_s``; smoothed ones ``q_pts[q_off[p]:q_off[p
+ 1]]`` with ``q_s``, the arc length of the original at which each point was made.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .polyline import norm3, point_segment_distance


@nb.njit(cache=True)
def _dist_window(q, s, pts, sv, a, b, reach):
    """Distance from q to the segments of polyline pts[a:b] whose arc length meets s +- reach."""
    best = np.inf
    if b - a == 1:
        return norm3(q[0] - pts[a, 0], q[1] - pts[a, 1], q[2] - pts[a, 2])
    lo = np.searchsorted(sv[a:b], s - reach) + a - 1
    lo = min(max(lo, a), b - 2)
    k = lo
    while k <= b - 2 and sv[k] <= s + reach:
        best = min(best, point_segment_distance(q, pts[k], pts[k + 1]))
        k += 1
    if best == np.inf:
        best = point_segment_distance(q, pts[lo], pts[lo + 1])
    return best


@nb.njit(cache=True)
def deviation(o_pts, o_s, starts, ends, q_pts, q_s, q_off, reach):
    """(P,) m per path: max distance smoothed points -> original and original vertices ->
    smoothed, within reach[p] of arc length."""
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
def attributes(o_s, o_e, o_line, o_cap, starts, ends, q_s, q_off):
    """e (interpolated along the original arc length), line and speed cap (the smallest of
    the original segments a new segment spans) for every smoothed point."""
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
