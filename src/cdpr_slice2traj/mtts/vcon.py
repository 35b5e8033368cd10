"""VCON (paper 2.2): the maximum-speed envelope, every limit at zero tangential acceleration.

With u = 0 each point's bounds reduce to caps on x = s'^2: the velocity-level caps
(speed, feedrate, cable speed, geometric jerk) and, from the acceleration rows, the
curvature-induced acceleration (tension, cable acceleration, total acceleration). A point
whose static tension is outside the limits (a row with C < 0 at rest) cannot be followed
at any speed: the caller reports it as a workspace error.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .intervals import u_interval
from .bounds import Bounds


@nb.njit(cache=True)
def _envelope(B, C, Q, R, xcap):
    n, m = B.shape
    x = xcap.copy()
    bad = np.zeros(n, np.bool_)
    for i in range(n):
        for j in range(m):
            c = C[i, j]
            if c <= 0.0:
                bad[i] = True
            b = B[i, j]
            if b > 0.0:
                v = c / b
                if v < x[i]:
                    x[i] = v
        if R[i] < np.inf and Q[i, 2] > 0.0:
            v = np.sqrt(R[i] / Q[i, 2])
            if v < x[i]:
                x[i] = v
        if x[i] < 0.0:
            x[i] = 0.0
    return x, bad


@nb.njit(cache=True)
def _with_acceleration(A, B, C, Q, R, xcap, x0):
    """The envelope where some tangential acceleration is allowed, not only u = 0.

    Where the rows couple u and x (tension, cable acceleration), the largest x at which
    an interval of u remains can lie above the u = 0 value (the paper's VCON), and the
    time-optimal curve passes there with u != 0. The feasible x at a point form an
    interval [0, x*] (the rows are linear in (u, x), the norm bound convex), so x* is
    found by bisection between the u = 0 value and the velocity-level cap.
    """
    n = len(x0)
    x = x0.copy()
    for i in range(n):
        lo_x = x0[i]
        hi_x = xcap[i]
        if not (hi_x > lo_x * (1.0 + 1e-9)):
            continue
        if not np.isfinite(hi_x):
            hi_x = 4.0 * lo_x + 1.0
        l, h = u_interval(A, B, C, Q, R, i, lo_x)
        if l > h:
            continue
        l, h = u_interval(A, B, C, Q, R, i, hi_x)
        if l <= h:
            x[i] = hi_x if np.isfinite(xcap[i]) else lo_x
            continue
        for _ in range(48):
            mid = 0.5 * (lo_x + hi_x)
            l, h = u_interval(A, B, C, Q, R, i, mid)
            if l <= h:
                lo_x = mid
            else:
                hi_x = mid
        x[i] = lo_x
    return x


@nb.njit(cache=True)
def _neighbour_min(x, offsets):
    out = x.copy()
    for p in range(len(offsets) - 1):
        a, b = offsets[p], offsets[p + 1]
        for i in range(a, b):
            if i > a and x[i - 1] < out[i]:
                out[i] = x[i - 1]
            if i < b - 1 and x[i + 1] < out[i]:
                out[i] = x[i + 1]
    return out


def vcon(bounds: Bounds, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Envelope x_env = s'^2 (M,) and a mask (M,) of statically infeasible points.

    Each knot's value is also capped by its neighbours', so that a speed anywhere
    between two knots (linear in x) is within both knots' envelopes: the sweeps evaluate
    the bounds of both ends of the segment they are on.
    """
    x, bad = _envelope(bounds.B, bounds.C, bounds.Q, bounds.R, bounds.xcap)
    x = _with_acceleration(bounds.A, bounds.B, bounds.C, bounds.Q, bounds.R, bounds.xcap, x)
    return _neighbour_min(x, np.asarray(offsets, np.int64)), bad
