"""The output time law s(t) of a profile, and its resampling in time.

The law is the piecewise cubic Hermite spline through the profile's knots: values s_i at
their exact times t_i, slopes the knot speeds v_i. On each piece of a sweep's or JCON's
profile the acceleration is constant, and the Hermite cubic through those end values and
slopes is then exactly the planned quadratic (on a piece of the secondary technique's
S-curve the jerk is constant, and the cubic is that piece exactly, given its times), so
resampling at any rate (k / rate) reproduces the planned speed and acceleration with no
overshoot (an interpolating C2 spline through the same knots rings by several percent
in acceleration wherever the planned acceleration changes quickly, which is exactly
where the limits bind). The sweeps place knots one planner step apart, so a
change of acceleration between knots is a jerk the sweeps bounded.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .profile import knot_times


@nb.njit(cache=True, inline="always")
def _hermite_coefs(t, y, dy, k):
    """(c2, c3) of piece k: y_k + tau (dy_k + tau (c2 + tau c3)), tau = t - t_k (h > 0)."""
    h = t[k + 1] - t[k]
    d = (y[k + 1] - y[k]) / h
    return (3.0 * d - 2.0 * dy[k] - dy[k + 1]) / h, (dy[k] + dy[k + 1] - 2.0 * d) / (h * h)


@nb.njit(cache=True)
def eval_hermite(t, y, dy, tq):
    """s, s', s'' and the jerk of the piecewise cubic Hermite (t, y, dy) at sorted tq."""
    q = len(tq)
    s = np.empty(q)
    v = np.empty(q)
    a = np.empty(q)
    j = np.empty(q)
    k = 0
    n = len(t)
    # the piece whose coefficients c2, c3 hold (queries are sorted: each piece's are
    # computed once)
    kc = -1
    c2 = 0.0
    c3 = 0.0
    for i in range(q):
        x = tq[i]
        while k < n - 2 and t[k + 1] <= x:
            k += 1
        h = t[k + 1] - t[k]
        if h <= 0.0:
            s[i] = y[k + 1]
            v[i] = dy[k + 1]
            a[i] = 0.0
            j[i] = 0.0
            continue
        if k != kc:
            c2, c3 = _hermite_coefs(t, y, dy, k)
            kc = k
        tau = min(max(x - t[k], 0.0), h)
        s[i] = y[k] + tau * (dy[k] + tau * (c2 + tau * c3))
        v[i] = dy[k] + tau * (2.0 * c2 + 3.0 * tau * c3)
        a[i] = 2.0 * c2 + 6.0 * tau * c3
        j[i] = 6.0 * c3
    return s, v, a, j


def time_law(s_m: np.ndarray, v_mps: np.ndarray, t_s: np.ndarray | None = None):
    """(t_knots (K,), s_knots (K,), v_knots (K,)) of the profile's output time law; the
    knot times are the profile's own (constant acceleration between knots) unless given."""
    s = np.ascontiguousarray(s_m, float)
    v = np.ascontiguousarray(v_mps, float)
    t = knot_times(s, v) if t_s is None else np.ascontiguousarray(t_s, float)
    return t, s, v


def sample(law, t_query_s: np.ndarray):
    """s, s', s'', s''' at the query times (clipped to the law's span)."""
    t, s, v = law
    tq = np.clip(np.ascontiguousarray(t_query_s, float), t[0], t[-1])
    return eval_hermite(t, s, v, tq)


def polyline(t_s: np.ndarray, s_m: np.ndarray, v_mps: np.ndarray, step_s: float):
    """The law (t, s, v) as (s, v) knots: its own knots and samples every ``step_s``."""
    law = (np.asarray(t_s, float), np.asarray(s_m, float), np.asarray(v_mps, float))
    tq = np.union1d(law[0], np.arange(0.0, float(law[0][-1]), step_s))
    s, v, _, _ = sample(law, tq)
    keep = np.concatenate([[True], np.diff(s) > 0])
    s, v = s[keep], np.maximum(v[keep], 0.0)
    s[-1], v[-1] = law[1][-1], law[2][-1]       # the end exactly (no round-off of the cubic)
    return s, v


@nb.njit(cache=True, inline="always")
def _time_at(y0, d0, c2, c3, h, sq):
    """tau in [0, h] where y0 + tau (d0 + tau (c2 + tau c3)) = sq, the cubic increasing on
    [0, h] and sq between its ends: Newton's steps from the chord's guess, a bisection of
    the bracket where a step would leave it, until the cubic meets sq to its own
    round-off (or tau moves by less than 1e-12 h)."""
    lo = 0.0
    hi = h
    y1 = y0 + h * (d0 + h * (c2 + h * c3))
    tau = h * min(max((sq - y0) / (y1 - y0), 0.0), 1.0) if y1 > y0 else 0.5 * h
    noise = 1e-15 * max(abs(sq), abs(y0))
    for _ in range(60):
        f = y0 + tau * (d0 + tau * (c2 + tau * c3)) - sq
        if abs(f) <= noise:
            return tau
        if f < 0.0:
            lo = tau
        else:
            hi = tau
        df = d0 + tau * (2.0 * c2 + 3.0 * tau * c3)
        step = f / df if df > 0.0 else 0.0
        nxt = tau - step
        if not (lo < nxt < hi):
            nxt = 0.5 * (lo + hi)
        if abs(nxt - tau) <= 1e-12 * h or hi - lo <= 1e-12 * h:
            return nxt
        tau = nxt
    return tau


@nb.njit(cache=True)
def law_on_grid(prof_t, prof_s, prof_v, prof_off, s_grid, offsets):
    """x = s'^2 and u = s'' (M,) of each subpath's time law (ragged, prof_off) at its grid
    points (ragged, offsets; s from 0 at each subpath's start): on each Hermite piece the
    time of s_grid[i] is solved for (s(t) increases on it)."""
    m = len(s_grid)
    x = np.zeros(m)
    u = np.zeros(m)
    for j in range(len(offsets) - 1):
        k0 = prof_off[j]
        k1 = prof_off[j + 1]
        if k1 - k0 < 2:
            continue
        k = k0
        for i in range(offsets[j], offsets[j + 1]):
            sq = min(max(s_grid[i], prof_s[k0]), prof_s[k1 - 1])
            while k < k1 - 2 and prof_s[k + 1] < sq:
                k += 1
            h = prof_t[k + 1] - prof_t[k]
            if not h > 0.0:
                x[i] = prof_v[k + 1] ** 2
                continue
            y0 = prof_s[k]
            d0 = prof_v[k]
            c2, c3 = _hermite_coefs(prof_t, prof_s, prof_v, k)
            tau = _time_at(y0, d0, c2, c3, h, sq)
            v = max(d0 + tau * (2.0 * c2 + 3.0 * tau * c3), 0.0)
            x[i] = v * v
            u[i] = 2.0 * c2 + 6.0 * tau * c3
    return x, u
