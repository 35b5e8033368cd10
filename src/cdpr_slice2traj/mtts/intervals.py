"""Numba helpers shared by the sweeps: the feasible u-interval of one point's bounds."""
from __future__ import annotations

import numba as nb
import numpy as np

INF = np.inf

# the compiled readers of the bounds the sweeps call at every step: without numba's
# reference counting, which counted each array argument in and out of every call with an
# atomic operation (a fifth of the paper path's planning time). A reader only reads the
# arrays it is given and returns numbers; numba refuses to compile one that allocates
reader = nb.njit(cache=True, _nrt=False)


@nb.njit(cache=True, inline="always")
def u_interval(A, B, C, Q, R, i, x):
    """[u_min, u_max] allowed at point i and x = s'^2 (u_min > u_max: infeasible)."""
    lo, hi, _, _ = binding_interval(A, B, C, Q, R, i, x)
    return lo, hi


# the acceleration norm, as the binding "row" of binding_interval (-2: none)
NORM = -1


@nb.njit(cache=True, inline="always")
def binding_interval(A, B, C, Q, R, i, x):
    """u_interval and the rows that bind it: (u_min, u_max, the row of u_min, the row of
    u_max; NORM: the acceleration norm's quadratic)."""
    lo = -INF
    hi = INF
    down = -2
    up = -2
    for j in range(A.shape[1]):
        a = A[i, j]
        r = C[i, j] - B[i, j] * x
        if a > 1e-300:
            v = r / a
            if v < hi:
                hi = v
                up = j
        elif a < -1e-300:
            v = r / a
            if v > lo:
                lo = v
                down = j
        elif r < 0.0:
            return INF, -INF, -2, -2
    if R[i] < INF and Q[i, 0] > 0.0:
        q0 = Q[i, 0]
        q1 = Q[i, 1] * x
        q2 = Q[i, 2] * x * x - R[i]
        disc = q1 * q1 - 4.0 * q0 * q2
        if disc < 0.0:
            return INF, -INF, -2, -2
        sq = np.sqrt(disc)
        r_hi = (-q1 + sq) / (2.0 * q0)
        r_lo = (-q1 - sq) / (2.0 * q0)
        if r_hi < hi:
            hi = r_hi
            up = NORM
        if r_lo > lo:
            lo = r_lo
            down = NORM
    return lo, hi, down, up


@reader
def span_interval(A, B, C, Q, R, i_from, i_to, x):
    """u-interval valid at every knot i_from..i_to (inclusive) at x, finite values.

    A time step of the sweeps covers up to a few knots; the acceleration it holds must be
    allowed on all of them (the curvature can jump inside the step). Empty: the hardest
    braking any of them asks for, bounded.
    """
    lo = -INF
    hi = INF
    for i in range(i_from, i_to + 1):
        l2, h2 = u_interval(A, B, C, Q, R, i, x)
        if l2 > lo:
            lo = l2
        if h2 < hi:
            hi = h2
    if lo <= hi:
        return lo, hi
    brake = min(max(min(hi, lo), -20.0), 20.0) if np.isfinite(min(hi, lo)) else 0.0
    return brake, brake
