"""ACON (paper 2.3): the fastest curve under the VCON envelope meeting every
acceleration-level limit in both directions of travel.

Implemented as a backward then a forward pass on x = s'^2 over the knots, in place of
the paper's local-minimum sweeps. With constant s'' = u on
each segment, x[i+1] = x[i] + 2 h u; the bounds at point i are evaluated with (u[i], x[i]).

* Backward: B[i] is the largest x at i from which the rest of the subpath can still be
  followed, B[-1] = 0. Each step is closed form per linear row, a quadratic root for the
  acceleration norm, and a monotone bisection for the jerk ramp.
* Forward: from x[0] = 0, take the largest u allowed at the point, capped by the jerk
  ramp u[i] <= u[i-1] + j dt, and never above B[i+1].

Tension depends on the direction of travel through the sign of u; acceleration and
jerk limits do not. The jerk ramps bound speed-increase jerk in both time directions
(the start of an acceleration and the end of a deceleration); speed-decrease jerk where
a ramp meets the envelope is left to JCON, as in the paper.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .intervals import reader, u_interval
from .kernel_args import rows_of

INF = np.inf


@nb.njit(cache=True)
def _backward(rows, xenv, s, a, b, jmax):
    """The backward bound x (b - a,) of rows a:b under the envelope xenv (M,)."""
    A, B, C, Q, R = rows
    n = b - a
    bx = np.zeros(n)
    u_next = 0.0
    for ii in range(n - 2, -1, -1):
        i = a + ii
        h = s[i + 1] - s[i]
        X = bx[ii + 1]
        hi = _backward_step(A, B, C, Q, R, xenv, i, h, X, u_next, jmax)
        bx[ii] = hi
        # the ramp applies to braking only: where the bound rises to the right it is
        # not a motion anyone follows, and ramping from it would dig false dips
        u_next = min((X - hi) / (2.0 * h), 0.0)
    return bx


@reader
def _backward_step(A, B, C, Q, R, xenv, i, h, X, u_next, jmax):
    """The backward bound at point i (segment length h) from X at point i + 1: a reader,
    so that the rows are not counted in and out of each u_interval (numba's reference
    counts) at every point."""
    hi = xenv[i]
    # the segment's deceleration must also be allowed at its far knot, at speed X
    lo_far, hi_far = u_interval(A, B, C, Q, R, i + 1, X)
    if lo_far <= hi_far and lo_far > -INF:
        v = X - 2.0 * h * lo_far
        if v < hi:
            hi = v
    # linear rows with a < 0 bound u from below: x + 2h (c - b x)/a <= X
    for j in range(A.shape[1]):
        aj = A[i, j]
        if aj < -1e-300:
            k = 1.0 - 2.0 * h * B[i, j] / aj
            if k > 1e-15:
                v = (X - 2.0 * h * C[i, j] / aj) / k
                if v < hi:
                    hi = v
    if hi < 0.0:
        hi = 0.0
    # acceleration norm (and anything else) checked on the exact interval
    lo_u, hi_u = u_interval(A, B, C, Q, R, i, hi)
    if not (hi + 2.0 * h * lo_u <= X * (1 + 1e-12) + 1e-15 and lo_u <= hi_u):
        lo_x = 0.0
        up_x = hi
        for _ in range(60):
            mid = 0.5 * (lo_x + up_x)
            l2, h2 = u_interval(A, B, C, Q, R, i, mid)
            if mid + 2.0 * h * l2 <= X and l2 <= h2:
                lo_x = mid
            else:
                up_x = mid
        hi = lo_x
    if jmax < INF:
        # reverse ramp: u[i] >= u[i+1] - jmax dt, dt = 2h / (sqrt x + sqrt X)
        def_ok = hi + 2.0 * h * u_next - 4.0 * h * h * jmax / (np.sqrt(hi) + np.sqrt(X) + 1e-300) <= X
        if not def_ok:
            zero_ok = 2.0 * h * u_next - 4.0 * h * h * jmax / (np.sqrt(X) + 1e-300) <= X
            if zero_ok:
                lo_x = 0.0
                up_x = hi
                for _ in range(60):
                    mid = 0.5 * (lo_x + up_x)
                    if mid + 2.0 * h * u_next - 4.0 * h * h * jmax / (np.sqrt(mid) + np.sqrt(X) + 1e-300) <= X:
                        lo_x = mid
                    else:
                        up_x = mid
                hi = lo_x
    return hi


@nb.njit(cache=True)
def _forward(rows, bx, s, a, b, jmax):
    """The forward pass x (b - a,) of rows a:b from rest, under the backward bound bx."""
    A, B, C, Q, R = rows
    n = b - a
    x = np.zeros(n)
    u_prev = 0.0
    for ii in range(n - 1):
        i = a + ii
        h = s[i + 1] - s[i]
        xi = x[ii]
        hi_u = _forward_step(A, B, C, Q, R, i, h, xi, u_prev, jmax)
        xn = xi + 2.0 * h * hi_u
        if xn > bx[ii + 1]:
            xn = bx[ii + 1]
        if xn < 0.0:
            xn = 0.0
        x[ii + 1] = xn
        u_prev = (xn - xi) / (2.0 * h)
    return x


@reader
def _forward_step(A, B, C, Q, R, i, h, xi, u_prev, jmax):
    """The forward pass's u at point i (segment length h, x = xi there) after u_prev: a
    reader, as _backward_step is."""
    lo_u, hi_u = u_interval(A, B, C, Q, R, i, xi)
    if lo_u > hi_u:  # numerically just outside: brake as hard as the rows allow
        hi_u = lo_u
    floor_u = -xi / (2.0 * h)
    if jmax < INF and hi_u > floor_u:
        def psi(u):
            return u - u_prev - jmax * 2.0 * h / (np.sqrt(xi) + np.sqrt(max(xi + 2.0 * h * u, 0.0)) + 1e-300)
        if psi(hi_u) > 0.0:
            lo = max(lo_u, floor_u)
            if psi(lo) < 0.0:
                up = hi_u
                for _ in range(60):
                    mid = 0.5 * (lo + up)
                    if psi(mid) <= 0.0:
                        lo = mid
                    else:
                        up = mid
            hi_u = lo
    return hi_u


@nb.njit(cache=True)
def _acon_all(rows, xenv, s, offsets, jmax):
    x = np.zeros(len(s))
    bx_all = np.zeros(len(s))
    for p in range(len(offsets) - 1):
        a, b = offsets[p], offsets[p + 1]
        bx = _backward(rows, xenv, s, a, b, jmax)
        x[a:b] = _forward(rows, bx, s, a, b, jmax)
        bx_all[a:b] = bx
    return x, bx_all


@nb.njit(cache=True)
def acon_one(rows, xenv, s, a, b):
    """ACON (both passes, no jerk ramp) x (b - a,) of rows a:b under ``xenv`` (M,)."""
    bx = _backward(rows, xenv, s, a, b, INF)
    return _forward(rows, bx, s, a, b, INF)


def acon(bounds, x_env: np.ndarray, s_m: np.ndarray, offsets: np.ndarray,
         tangential_jerk_mps3: float | None) -> tuple[np.ndarray, np.ndarray]:
    """ACON on every subpath: returns (x after ACON, the backward bound) as (M,) arrays."""
    j = np.inf if tangential_jerk_mps3 is None else float(tangential_jerk_mps3)
    return _acon_all(rows_of(bounds), x_env, s_m, np.asarray(offsets, np.int64), j)
