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

from .intervals import NORM, binding_interval, reader, u_interval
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
    found by bisection between the u = 0 value and the velocity-level cap, which reads
    the bounds only at the midpoints inside _bracket's bracket (the same steps and the
    same answer, a few reads in place of BISECTION_STEPS).
    """
    x = x0.copy()
    for i in range(len(x0)):
        x[i] = _top_x(A, B, C, Q, R, i, xcap[i], x0[i])
    return x


@reader
def _top_x(A, B, C, Q, R, i, cap, x_rest):
    """_with_acceleration at point i, between its u = 0 value x_rest and its velocity-level
    cap: a reader, so that the rows are not counted in and out (numba's reference
    counts) at every point."""
    lo_x = x_rest
    hi_x = cap
    if not (hi_x > lo_x * (1.0 + 1e-9)):
        return x_rest
    if not np.isfinite(hi_x):
        hi_x = 4.0 * lo_x + 1.0
    l, h = u_interval(A, B, C, Q, R, i, lo_x)
    if l > h:
        return x_rest
    l, h = u_interval(A, B, C, Q, R, i, hi_x)
    if l <= h:
        return hi_x if np.isfinite(cap) else lo_x
    held, over = _bracket(A, B, C, Q, R, i, lo_x, hi_x)
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo_x + hi_x)
        if mid <= held:
            lo_x = mid
        elif mid >= over:
            hi_x = mid
        else:
            l, h = u_interval(A, B, C, Q, R, i, mid)
            if l <= h:
                lo_x = mid
            else:
                hi_x = mid
    return lo_x


# _with_acceleration's bisection steps; the relative width of the bracket _bracket
# closes around x* first, and the most pairs of binding rows it steps through
BISECTION_STEPS = 48
BRACKET_WIDTH = 1e-14
ROOT_STEPS = 12


@reader
def _bracket(A, B, C, Q, R, i, lo_x, hi_x):
    """(an x with an interval of u, an x above x* without one) in [lo_x, hi_x], about
    BRACKET_WIDTH apart, so that the bisection reads the bounds only at the midpoints
    between them (the others lie on a side of x* it has read: the feasible x form the
    interval [0, x*]). The gap g(x) = u_max - u_min is concave in x: from above x*, the
    root of the pair of rows that binds there (_pair_root) lies between x* and x, so
    stepping to it reaches x* in a step per binding pair. (lo_x, hi_x) where the bracket
    is not confirmed."""
    x = min(hi_x, _norm_limit(Q, R, i))
    for _ in range(ROOT_STEPS):
        xe = x * (1.0 - BRACKET_WIDTH)
        lo, hi, down, up = binding_interval(A, B, C, Q, R, i, xe)
        if hi - lo >= 0.0:
            break
        root = _pair_root(A, B, C, Q, R, i, up, down, xe)
        if not (lo_x < root < x):
            return lo_x, hi_x
        x = root
    p = max(x * (1.0 - BRACKET_WIDTH), lo_x)
    q = min(x * (1.0 + BRACKET_WIDTH), hi_x)
    if not p < q:
        return lo_x, hi_x
    if p > lo_x:
        l, h = u_interval(A, B, C, Q, R, i, p)
        if not l <= h:
            return lo_x, hi_x
    if q < hi_x:
        l, h = u_interval(A, B, C, Q, R, i, q)
        if l <= h:
            return lo_x, hi_x
    return p, q


@nb.njit(cache=True, inline="always")
def _norm_limit(Q, R, i):
    """The largest x at which the acceleration norm's quadratic leaves any u (its
    discriminant (Q1^2 - 4 Q0 Q2) x^2 + 4 Q0 R >= 0), inf where it never ends."""
    if not (R[i] < np.inf and Q[i, 0] > 0.0):
        return np.inf
    k = 4.0 * Q[i, 0] * Q[i, 2] - Q[i, 1] * Q[i, 1]
    if not k > 0.0:
        return np.inf
    return np.sqrt(4.0 * Q[i, 0] * R[i] / k)


@reader
def _pair_root(A, B, C, Q, R, i, up, down, x):
    """The largest x' <= x at which the rows ``up`` (u_max) and ``down`` (u_min) of point
    i meet (-inf: none): a row is u = (C - B x) / A, the norm's edges are
    u = (-Q1 x +- sqrt(D)) / 2 Q0 with D = (Q1^2 - 4 Q0 Q2) x^2 + 4 Q0 R."""
    if up < -1 or down < -1:
        return -np.inf
    if up == NORM and down == NORM:
        return _norm_limit(Q, R, i)
    if up != NORM and down != NORM:
        cu, bu = C[i, up] / A[i, up], B[i, up] / A[i, up]
        cd, bd = C[i, down] / A[i, down], B[i, down] / A[i, down]
        return (cu - cd) / (bu - bd) if bu != bd else -np.inf
    # a row against an edge of the norm: 2 Q0 (c - b x) + Q1 x = +-sqrt(D(x)), squared:
    # (K - beta^2) x^2 - 2 alpha beta x + 4 Q0 R - alpha^2 = 0
    j = down if up == NORM else up
    c, b = C[i, j] / A[i, j], B[i, j] / A[i, j]
    q0 = Q[i, 0]
    alpha = 2.0 * q0 * c
    beta = Q[i, 1] - 2.0 * q0 * b
    k = Q[i, 1] * Q[i, 1] - 4.0 * q0 * Q[i, 2]
    qa = k - beta * beta
    qb = -2.0 * alpha * beta
    qc = 4.0 * q0 * R[i] - alpha * alpha
    best = -np.inf
    if qa == 0.0:
        roots = (-qc / qb if qb != 0.0 else -np.inf, -np.inf)
    else:
        disc = qb * qb - 4.0 * qa * qc
        if disc < 0.0:
            return -np.inf
        sq = np.sqrt(disc)
        roots = ((-qb + sq) / (2.0 * qa), (-qb - sq) / (2.0 * qa))
    for r in roots:
        # the edge the row meets: the upper one where sqrt(D) = alpha + beta x >= 0
        side = alpha + beta * r
        if r <= x and r > best and ((up == NORM and side >= 0.0) or (down == NORM and side <= 0.0)):
            best = r
    return best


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
