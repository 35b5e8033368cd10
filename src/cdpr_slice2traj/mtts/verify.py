"""The planner's own check of a planned subpath, on its output time law.

Samples the cubic-spline time law of the output profile (stretched to whole samples) at
the planner step, maps it through the geometry and recomputes speed, total acceleration
and cable tensions (wrench.tension_excess, each cable against its own limits: tau =
W (g - a) for three cables, the exact polygon for more) from scratch; where the step is
the output period the same evaluation gives the tangential jerk reading of
sampled_jerk.py. Where a limit
is exceeded the planner lowers its ceiling there and plans the subpath again
(driver._repaired). This is not the user-facing `check`, which reads the written file.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .bounds import BLOCK_POINTS
from .geometry import eval_arcs
from .intervals import reader
from .wrench import tension_excess
from .sampled_jerk import check_reading, held, pad_rows, stride
from .timelaw import eval_hermite

# rows the check evaluates at once
READ_WINDOW = 1 << 16

# what the planner's check allows over a limit: relative for speed and acceleration
# (the output holds them to 0.1 %), and for the tensions this much (N/kg: the planned
# tensions hold to 1e-4 N/kg)
CHECK_TOL = 1e-3
TENSION_TOL_NPKG = 5e-5
# the sweeps hold the bounds at the grid's knots; between knots the geometry's
# derivatives move on, and the tension there differs by up to about 0.006 N/kg (the
# acceleration norm by 1e-4 relative). The planner plans inside the limits by these
# margins (the tension's: TENSION_MARGIN_REL of the room a row leaves at rest, at most
# TENSION_MARGIN_NPKG), so the strict check above finds little to repair
TENSION_MARGIN_NPKG = 0.01
TENSION_MARGIN_REL = 0.004
ACCEL_MARGIN = 2e-4


def planning_bounds(bounds):
    """``bounds`` (bounds.Bounds, fresh from build_bounds: tightened in place) with the
    tension rows (the leading columns labelled "tension ...") inside the band by the
    margins above (a point feasible at rest stays so), and the acceleration norm
    ACCEL_MARGIN inside. In place, a block of rows at a time: a copy, or whole-array
    temporaries, would double the largest arrays while they are made."""
    C, R = bounds.C, bounds.R
    n = sum(1 for label in bounds.labels if label.startswith("tension"))
    for lo in range(0, len(C), BLOCK_POINTS):
        t = C[lo:lo + BLOCK_POINTS, :n]
        t -= np.minimum(TENSION_MARGIN_NPKG, TENSION_MARGIN_REL * np.maximum(t, 0.0))
    R *= (1.0 - ACCEL_MARGIN) ** 2
    return bounds


@nb.njit(cache=True, inline="always")
def excess(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law, dt, anchors, gravity,
           tau_min, tau_max, amax, vmax, rel_tol):
    """Per sample: the largest relative excess over a limit (<= 0: all within).

    tau_min, tau_max (N,): each cable's tension limits. Returns (s of each sample (K,),
    excess (K,)). Limits given as inf are skipped.
    """
    K = int(np.ceil(t_law[-1] / dt)) + 1
    return _excess(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law, dt, K, anchors,
                   gravity, tau_min, tau_max, amax, vmax, rel_tol, np.empty((0, 3)), np.int64(0))


@nb.njit(cache=True, inline="always")
def output_check(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law, dt, anchors, gravity,
                 tau_min, tau_max, amax, vmax, rel_tol, jerk_limit):
    """excess and the tangential jerk reading (sampled_jerk.py) of one output profile from
    one evaluation of its samples: the profile lasts a whole number n of steps dt, its
    samples are k dt, k = 0 .. n. Returns (s, excess of the samples exceeding a limit,
    samples whose jerk reads above ``jerk_limit``, the worst jerk reading, the times of the
    first and last of those samples)."""
    # np.bool_ (here and below), as the tests pass it from Python: a literal False would
    # compile the whole check once more for them
    ss, ex, worst, over, span = _read_samples(points, u_knots, s_knots, d2u, a, b, t_law, s_law,
                                              v_law, dt, anchors, gravity, tau_min, tau_max, amax,
                                              vmax, rel_tol, jerk_limit, np.bool_(False))
    return ss, ex, over, worst, span


@nb.njit(cache=True, inline="always")
def sampled_jerk(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law, dt, jerk_limit):
    """(worst reading, samples over ``jerk_limit``, the times of the first and last of
    them) of the tangential jerk of the profile's output samples, from the sample before
    its start to the one after its end."""
    _, _, worst, over, span = _read_samples(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law,
                                      dt, np.zeros((3, 3)), 0.0, np.full(3, -np.inf),
                                      np.full(3, np.inf), np.inf, np.inf, 0.0, jerk_limit,
                                      np.bool_(False))
    return worst, over, span


# on a piece of constant speed (a cruise) every quantity the check reads is a smooth
# function of the position alone: there it reads one sample (with the four around it the
# jerk reading needs) per CRUISE_CHECK_DS_M of path, and every sample within
# CRUISE_MARGIN samples of the piece's ends and of the geometry's knots (where the
# path's third derivative jumps)
CRUISE_CHECK_DS_M = 100e-6
CRUISE_MARGIN = 6


@nb.njit(cache=True)
def _checked_samples(t_law, s_law, v_law, s_knots, a, b, dt, K):
    """Which of the samples 0 .. K-1 the check evaluates, (K,) bool: all of them, but
    on cruise pieces slow enough to take more than 4h + 1 samples (h: the jerk reading's
    stride) for CRUISE_CHECK_DS_M (below 8 mm/s at 1 kHz) only a sparse subset: runs of
    4h + 1 consecutive samples, one jerk reading each."""
    dense = np.ones(K, np.bool_)
    h = stride(dt)
    margin = max(CRUISE_MARGIN, 2 * h + 2)
    top = 0.0
    for q in range(len(v_law)):
        top = max(top, v_law[q])
    j = a
    for p in range(len(t_law) - 1):
        v = v_law[p]
        if not (v > 0.0 and abs(v_law[p + 1] - v) <= 1e-12 * top):
            continue
        every = int(CRUISE_CHECK_DS_M / (v * dt))
        # the piece's samples, but its first and last CRUISE_MARGIN
        k0 = int(np.ceil(t_law[p] / dt - 1e-9)) + margin
        k1 = min(int(np.floor(t_law[p + 1] / dt + 1e-9)) - margin, K - 1)
        if every <= 4 * h + 1 or k1 - k0 < 2 * every:
            continue
        for k in range(k0, k1 + 1):
            off = (k - k0) % every
            dense[k] = off <= 2 * h or off >= every - 2 * h
        # the geometry's knots on the piece (s linear in t on a cruise)
        while j < b - 1 and s_knots[j] <= s_law[p]:
            j += 1
        while j < b - 1 and s_knots[j] < s_law[p + 1]:
            kc = int((t_law[p] + (s_knots[j] - s_law[p]) / v) / dt)
            for k in range(max(k0, kc - margin), min(k1, kc + margin) + 1):
                dense[k] = True
            j += 1
    return dense


@nb.njit(cache=True)
def _ranks(dense, at, lo, hi):
    """The sample indices of the evaluated samples lo .. hi-1 (the lo-th True of ``dense``
    (K,) on), found from ``at`` = [a sample, the rank of the first evaluated one at or
    after it], which moves to rank lo: each call's lo must be at least the last one's."""
    p, r = at[0], at[1]
    while r < lo:
        if dense[p]:
            r += 1
        p += 1
    at[0], at[1] = p, r
    out = np.empty(hi - lo, np.int64)
    w = 0
    while w < hi - lo:
        if dense[p]:
            out[w] = p
            w += 1
        p += 1
    return out


@reader
def _sample_of(widx, lo, m, last, c):
    """The sample at row c of the m evaluated samples (the last one ``last``), the rest
    rows before and after them counted on; widx: the samples of rows lo .. (c's among
    them when 0 <= c < m)."""
    if c < 0:
        return c
    if c >= m:
        return last + c - m + 1
    return widx[c - lo]


@nb.njit(cache=True)
def _read_samples(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law, dt, anchors,
                  gravity, tau_min, tau_max, amax, vmax, rel_tol, jerk_limit, every):
    """(s, excess of the samples exceeding a limit (every sample with ``every``), worst
    jerk reading, samples over jerk_limit, (times of the first and last of them: inf, -inf
    if none)) of the profile's samples k dt, k = 0 .. n (those
    _checked_samples gives), padded with rest on both sides for the reading. Read
    READ_WINDOW rows at a time, each window's sample indices found as it is read: a
    subpath (a spiral vase) can last hours."""
    n = max(int(np.ceil(t_law[-1] / dt - 1e-6)), 1)
    dense = _checked_samples(t_law, s_law, v_law, s_knots, a, b, dt, n + 1)
    m = 0
    last = 0
    for k in range(n + 1):
        if dense[k]:
            m += 1
            last = k
    at = np.zeros(2, np.int64)
    h = stride(dt)
    pad = pad_rows(dt)
    rows = m + 2 * pad          # the evaluated samples with pad rest rows on each side
    worst = 0.0
    over = 0
    t_first = np.inf
    t_last = -np.inf
    out_s, out_ex = np.empty(0), np.empty(0)
    w = 0
    # the readings of rows 1 .. rows - 2 (the samples 2h before the first to 2h after
    # the last), each from the rows within 2h of it
    for r0 in range(1, rows - 1, READ_WINDOW):
        r1 = min(r0 + READ_WINDOW, rows - 1)
        w0, w1 = max(r0 - 2 * h, 0), min(r1 + 2 * h, rows)
        lo, hi = _clip(w0 - pad, m), _clip(w1 - 1 - pad, m) + 1
        widx = _ranks(dense, at, lo, hi)
        tq = np.minimum(widx * dt, t_law[-1])
        sel_s, sel_v, sel_a, _ = eval_hermite(t_law, s_law, v_law, tq)
        pos = np.empty((hi - lo, 3))
        ex = _excess_of(points, u_knots, s_knots, d2u, a, b, sel_s, sel_v, sel_a, anchors,
                        gravity, tau_min, tau_max, amax, vmax, rel_tol, pos)
        P = np.empty((w1 - w0, 3))
        for r in range(w0, w1):
            P[r - w0] = pos[_clip(r - pad, m) - lo]
        jt, j1 = check_reading(P, dt)
        for r in range(r0, r1):
            q = r - pad
            # the reading at a sample needs 2h neighbours on each side: read where they
            # are its neighbours among the samples (the resting rows around them
            # included: the readings whose stencils reach into the subpath from either side)
            if (_sample_of(widx, lo, m, last, q + 2 * h)
                    - _sample_of(widx, lo, m, last, q - 2 * h) != 4 * h):
                continue
            k = _sample_of(widx, lo, m, last, q)
            reading = held(jt[r - w0], j1[r - w0], k, n, dt)
            worst = max(worst, reading)
            if reading > jerk_limit:
                over += 1
                t_first = min(t_first, k * dt)
                t_last = max(t_last, k * dt)
        # the window's own samples
        e0, e1 = max(r0 - pad, 0), min(r1 - pad, m)
        keep = np.arange(e0, e1) if every else e0 + np.flatnonzero(ex[e0 - lo:e1 - lo] > 0.0)
        out_s = _put(out_s, w, sel_s[keep - lo])
        out_ex = _put(out_ex, w, ex[keep - lo])
        w += len(keep)
    return out_s[:w], out_ex[:w], worst, over, (t_first, t_last)


@nb.njit(cache=True, inline="always")
def _clip(q, m):
    return min(max(q, 0), m - 1)


@nb.njit(cache=True)
def _put(buf, w, x):
    """buf with x written at w, grown (doubled) if it is too short."""
    if w + len(x) > len(buf):
        new = np.empty(max(2 * len(buf), w + len(x)))
        new[:w] = buf[:w]
        buf = new
    buf[w:w + len(x)] = x
    return buf


@nb.njit(cache=True)
def _excess(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law, dt, K, anchors, gravity,
            tau_min, tau_max, amax, vmax, rel_tol, P, pad):
    """excess at K samples k dt (clipped to the law's end); with P (K + 2 pad, 3) not
    empty, the sample positions go to its rows pad .. pad + K - 1."""
    tq = np.minimum(np.arange(K) * dt, t_law[-1])
    ss, sd, sdd, _ = eval_hermite(t_law, s_law, v_law, tq)
    pos = P[pad:pad + K] if len(P) > 0 else np.empty((K, 3))
    return ss, _excess_of(points, u_knots, s_knots, d2u, a, b, ss, sd, sdd, anchors, gravity,
                          tau_min, tau_max, amax, vmax, rel_tol, pos)


@nb.njit(cache=True)
def _excess_of(points, u_knots, s_knots, d2u, a, b, ss, sd, sdd, anchors, gravity, tau_min,
               tau_max, amax, vmax, rel_tol, pos):
    """The largest relative excess (K,) at the samples s, s', s'' (K,) each; their
    positions go to ``pos`` (K, 3)."""
    K = len(ss)
    ex = np.zeros(K)
    # the excess's scale: the band's width (common to the cables: their envelope's)
    span = np.max(tau_max) - np.min(tau_min) if np.max(tau_max) < np.inf else 1.0
    D1 = np.empty((K, 3))
    D2 = np.empty((K, 3))
    eval_arcs(points, u_knots, s_knots, d2u, a, b, ss, pos, D1, D2)
    acc = np.empty((K, 3))
    for q in range(K):
        for k in range(3):
            acc[q, k] = D1[q, k] * sdd[q] + D2[q, k] * sd[q] * sd[q]
    tension_limited = np.max(tau_min) > -np.inf or np.min(tau_max) < np.inf
    tex = tension_excess(pos, acc, anchors, gravity, tau_min, tau_max, span) if tension_limited \
        else np.empty(0)
    for q in range(K):
        worst = -1.0
        if vmax < np.inf:
            v = np.sqrt(D1[q, 0] ** 2 + D1[q, 1] ** 2 + D1[q, 2] ** 2) * abs(sd[q])
            worst = max(worst, v / vmax - 1.0 - rel_tol)
        if amax < np.inf:
            an = np.sqrt(acc[q, 0] ** 2 + acc[q, 1] ** 2 + acc[q, 2] ** 2)
            worst = max(worst, an / amax - 1.0 - rel_tol)
        if tension_limited:
            worst = max(worst, tex[q] - TENSION_TOL_NPKG / span)
        ex[q] = worst
    return ex
