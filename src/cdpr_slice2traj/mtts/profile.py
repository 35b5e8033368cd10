"""Speed profiles v(s) and their time laws.

A profile is a polyline in the s-s' plane: knots (s_k, v_k), v >= 0, with constant
tangential acceleration between knots (x = v^2 linear in s). Its time law is exact:
dt = 2 ds / (v_k + v_k+1) and s(t) is quadratic on each piece. Profiles are the common
currency of VCON, ACON, AREST and JCON, and what the library returns for each stage
(the data of the paper's Fig. 11).

The planner's final profiles carry their knot times too (Plan.prof_t): knot_times of the
above for the sweeps' and JCON's, and for the secondary technique's S-curve its phase
ends at their exact times, with constant jerk between them (timelaw.py).
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .intervals import reader


@nb.njit(cache=True)
def knot_times(s, v):
    """Times at the knots, (K,) -> (K,), from rest at s[0]."""
    t = np.zeros(len(s))
    for k in range(len(s) - 1):
        ds = s[k + 1] - s[k]
        vs = v[k] + v[k + 1]
        t[k + 1] = t[k] + (2.0 * ds / vs if vs > 0.0 else (0.0 if ds <= 0.0 else np.inf))
    return t


@nb.njit(cache=True)
def interp_x(s_knots, v_knots, s_query):
    """x = v^2 of the profile (s_knots, v_knots), linear in s between knots, at sorted
    queries; outside -> inf. The first query's interval is found by bisection (a JCON
    window reads a short stretch of a long profile), each later one by walking on."""
    out = np.empty(len(s_query))
    k = -1
    for i in range(len(s_query)):
        out[i], k = x_at(s_knots, v_knots, s_query[i], k)
    return out


@reader
def x_at(s_knots, v_knots, sq, k):
    """interp_x at the query sq, after the queries before it (k: the interval the last
    one found, -1 before the first): (x, k)."""
    n = len(s_knots)
    if n == 0 or sq < s_knots[0] - 1e-15 or sq > s_knots[n - 1] + 1e-15:
        return np.inf, k
    if n == 1:
        return v_knots[0] * v_knots[0], k
    if k < 0:
        # the first k with s_knots[k + 1] >= sq (at most n - 2)
        k = min(max(np.searchsorted(s_knots, sq) - 1, 0), n - 2)
    while k < n - 2 and s_knots[k + 1] < sq:
        k += 1
    ds = s_knots[k + 1] - s_knots[k]
    f = (sq - s_knots[k]) / ds if ds > 0 else 0.0
    f = min(max(f, 0.0), 1.0)
    x0 = v_knots[k] * v_knots[k]
    return x0 + f * (v_knots[k + 1] * v_knots[k + 1] - x0), k


def duration_s(s: np.ndarray, v: np.ndarray) -> float:
    return float(knot_times(s, v)[-1])
