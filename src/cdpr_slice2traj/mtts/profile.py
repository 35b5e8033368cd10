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
def interp_x(s_knots, x_knots, s_query):
    """x = v^2 linear in s between knots, at sorted queries; outside -> inf."""
    out = np.empty(len(s_query))
    k = 0
    n = len(s_knots)
    for i in range(len(s_query)):
        sq = s_query[i]
        if n == 0 or sq < s_knots[0] - 1e-15 or sq > s_knots[n - 1] + 1e-15:
            out[i] = np.inf
            continue
        while k < n - 2 and s_knots[k + 1] < sq:
            k += 1
        if n == 1:
            out[i] = x_knots[0]
            continue
        ds = s_knots[k + 1] - s_knots[k]
        f = (sq - s_knots[k]) / ds if ds > 0 else 0.0
        f = min(max(f, 0.0), 1.0)
        out[i] = x_knots[k] + f * (x_knots[k + 1] - x_knots[k])
    return out


def duration_s(s: np.ndarray, v: np.ndarray) -> float:
    return float(knot_times(s, v)[-1])
