"""The planner's own check of a planned subpath, on its output time law.

Samples the cubic-spline time law of the output profile (stretched to whole samples) at
the planner step, maps it through the geometry and recomputes speed, total acceleration
and cable tensions (tau = W (g - a)) from scratch; where the step is the output period
the same evaluation gives the tangential jerk reading of sampled_jerk.py. Where a limit
is exceeded the planner lowers its ceiling there and plans the subpath again
(_plan_kernel). This is not the user-facing `check`, which reads the written file.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .geometry import eval_arcs
from .sampled_jerk import PAD, check_reading
from .timelaw import eval_hermite


@nb.njit(cache=True)
def excess(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law, dt, anchors, gravity,
           tau_min, tau_max, amax, vmax, rel_tol):
    """Per sample: the largest relative excess over a limit (<= 0: all within).

    Returns (s of each sample (K,), excess (K,)). Limits given as inf are skipped.
    """
    K = int(np.ceil(t_law[-1] / dt)) + 1
    return _excess(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law, dt, K, anchors,
                   gravity, tau_min, tau_max, amax, vmax, rel_tol, np.empty((0, 3)), 0)


@nb.njit(cache=True)
def output_check(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law, dt, anchors, gravity,
                 tau_min, tau_max, amax, vmax, rel_tol, jerk_limit):
    """excess and the tangential jerk reading (sampled_jerk.py) of one output profile from
    one evaluation of its samples: the profile lasts a whole number n of steps dt, its
    samples are k dt, k = 0 .. n. Returns (s (n+1,), excess (n+1,), samples whose jerk
    reads above ``jerk_limit``)."""
    ss, ex, _, over = _read_samples(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law,
                                    dt, anchors, gravity, tau_min, tau_max, amax, vmax, rel_tol,
                                    jerk_limit)
    return ss, ex, over


@nb.njit(cache=True)
def sampled_jerk(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law, dt, jerk_limit):
    """(worst reading, samples over ``jerk_limit``) of the tangential jerk of the profile's
    output samples, from the sample before its start to the one after its end."""
    _, _, worst, over = _read_samples(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law,
                                      dt, np.zeros((3, 3)), 0.0, -np.inf, np.inf, np.inf, np.inf,
                                      0.0, jerk_limit)
    return worst, over


# on a piece of constant speed (a cruise) every quantity the check reads is a smooth
# function of the position alone: there it reads one sample (with the four around it the
# jerk reading needs) per CRUISE_CHECK_DS_M of path, and every sample within
# CRUISE_MARGIN samples of the piece's ends and of the geometry's knots (where the
# path's third derivative jumps)
CRUISE_CHECK_DS_M = 50e-6
CRUISE_MARGIN = 6


@nb.njit(cache=True)
def _checked_runs(t_law, v_law, ss, s_knots, a, b, dt, K):
    """Runs [start, end) of the samples 0 .. K-1 the check evaluates: all of them, but on
    cruise pieces slow enough to take more than 5 samples for CRUISE_CHECK_DS_M (below
    8 mm/s at 1 kHz) only a sparse subset."""
    dense = np.ones(K, np.bool_)
    n_p = len(t_law)
    p = 0
    top = 0.0
    for q in range(n_p):
        top = max(top, v_law[q])
    cruise_any = False
    for k in range(K):
        tk = k * dt
        while p < n_p - 2 and t_law[p + 1] <= tk:
            p += 1
        v = v_law[p]
        if (v > 0.0 and abs(v_law[p + 1] - v) <= 1e-12 * top
                and tk - t_law[p] > CRUISE_MARGIN * dt and t_law[p + 1] - tk > CRUISE_MARGIN * dt):
            every = int(CRUISE_CHECK_DS_M / (v * dt))
            if every > 5:
                # a sample of the sparse subset, or a neighbour the jerk reading needs
                off = int(np.floor((tk - t_law[p]) / dt + 1e-9)) % every
                dense[k] = off <= 2 or off >= every - 2
                cruise_any = True
    if cruise_any:
        j = a
        for k in range(1, K):
            while j < b - 2 and s_knots[j + 1] < ss[k]:
                j += 1
                for q in range(max(0, k - CRUISE_MARGIN), min(K, k + CRUISE_MARGIN + 1)):
                    dense[q] = True
    starts = np.empty(K, np.int64)
    ends = np.empty(K, np.int64)
    n_runs = 0
    k = 0
    while k < K:
        if not dense[k]:
            k += 1
            continue
        starts[n_runs] = k
        while k < K and dense[k]:
            k += 1
        ends[n_runs] = k
        n_runs += 1
    return starts[:n_runs], ends[:n_runs]


@nb.njit(cache=True)
def _read_samples(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law, dt, anchors,
                  gravity, tau_min, tau_max, amax, vmax, rel_tol, jerk_limit):
    """(s, excess, worst jerk reading, samples over jerk_limit) of the profile's samples
    k dt, k = 0 .. n (those _checked_runs gives), padded with rest on both sides for the
    reading."""
    n = max(int(np.ceil(t_law[-1] / dt - 1e-6)), 1)
    K = n + 1
    tq = np.minimum(np.arange(K) * dt, t_law[-1])
    ss, sd, sdd, _ = eval_hermite(t_law, s_law, v_law, tq)
    starts, ends = _checked_runs(t_law, v_law, ss, s_knots, a, b, dt, K)
    if len(starts) == 1:
        sel_s, sel_v, sel_a = ss, sd, sdd
    else:
        n_sel = 0
        for r in range(len(starts)):
            n_sel += ends[r] - starts[r]
        sel_s = np.empty(n_sel)
        sel_v = np.empty(n_sel)
        sel_a = np.empty(n_sel)
        w = 0
        for r in range(len(starts)):
            for k in range(starts[r], ends[r]):
                sel_s[w] = ss[k]
                sel_v[w] = sd[k]
                sel_a[w] = sdd[k]
                w += 1
    m = len(sel_s)
    # the runs one after another, with rest before the first sample and after the last
    P = np.empty((m + 2 * PAD, 3))
    ex = _excess_of(points, u_knots, s_knots, d2u, a, b, sel_s, sel_v, sel_a, anchors, gravity,
                    tau_min, tau_max, amax, vmax, rel_tol, P[PAD:PAD + m])
    for q in range(PAD):
        P[q] = P[PAD]
        P[PAD + m + q] = P[PAD + m - 1]
    jt = check_reading(P, dt)
    worst = 0.0
    over = 0
    row = PAD
    for r in range(len(starts)):
        length = ends[r] - starts[r]
        # where the run's own samples give the reading: from the sample before the start
        # (its resting neighbour) and to the one after the end, else inside the run
        lo = PAD - 1 if starts[r] == 0 else row + 2
        hi = PAD + m + 1 if ends[r] == K else row + length - 2
        for k in range(lo, hi):
            worst = max(worst, jt[k])
            if jt[k] > jerk_limit:
                over += 1
        row += length
    return sel_s, ex, worst, over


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
    span = tau_max - tau_min if tau_max < np.inf else 1.0
    D1 = np.empty((K, 3))
    D2 = np.empty((K, 3))
    eval_arcs(points, u_knots, s_knots, d2u, a, b, ss, pos, D1, D2)
    acc = np.empty(3)
    m = np.empty((3, 3))
    for q in range(K):
        p = pos[q]
        p1 = D1[q]
        p2 = D2[q]
        for k in range(3):
            acc[k] = p1[k] * sdd[q] + p2[k] * sd[q] * sd[q]
        worst = -1.0
        if vmax < np.inf:
            v = np.sqrt(p1[0] * p1[0] + p1[1] * p1[1] + p1[2] * p1[2]) * abs(sd[q])
            worst = max(worst, v / vmax - 1.0 - rel_tol)
        if amax < np.inf:
            an = np.sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2])
            worst = max(worst, an / amax - 1.0 - rel_tol)
        if tau_min > -np.inf or tau_max < np.inf:
            # tau = W^-1 (g - a), W's columns the unit vectors d_c / |d_c| to the anchors:
            # tau_c = |d_c| (d_c+1 x d_c+2) . (g - a) / det[d_0 d_1 d_2]
            for c in range(3):
                for k in range(3):
                    m[c, k] = p[k] - anchors[c, k]
            gx = -acc[0]
            gy = -acc[1]
            gz = gravity - acc[2]
            det = 0.0
            for c in range(3):
                e = m[(c + 1) % 3]
                f = m[(c + 2) % 3]
                cx = e[1] * f[2] - e[2] * f[1]
                cy = e[2] * f[0] - e[0] * f[2]
                cz = e[0] * f[1] - e[1] * f[0]
                if c == 0:
                    det = m[0, 0] * cx + m[0, 1] * cy + m[0, 2] * cz
                nrm = np.sqrt(m[c, 0] * m[c, 0] + m[c, 1] * m[c, 1] + m[c, 2] * m[c, 2])
                tau = nrm * (cx * gx + cy * gy + cz * gz) / det
                worst = max(worst, (tau_min - tau) / span - rel_tol)
                if tau_max < np.inf:
                    worst = max(worst, (tau - tau_max) / span - rel_tol)
        ex[q] = worst
    return ex
