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


@nb.njit(cache=True)
def _read_samples(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law, dt, anchors,
                  gravity, tau_min, tau_max, amax, vmax, rel_tol, jerk_limit):
    """(s, excess, worst jerk reading, samples over jerk_limit) of the profile's samples
    k dt, k = 0 .. n, padded with rest on both sides for the reading."""
    n = max(int(np.ceil(t_law[-1] / dt - 1e-6)), 1)
    P = np.empty((n + 1 + 2 * PAD, 3))
    ss, ex = _excess(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law, dt, n + 1,
                     anchors, gravity, tau_min, tau_max, amax, vmax, rel_tol, P, PAD)
    for q in range(PAD):
        for c in range(3):
            P[q, c] = P[PAD, c]
            P[PAD + n + 1 + q, c] = P[PAD + n, c]
    jt = check_reading(P, dt)
    worst = 0.0
    over = 0
    for k in range(PAD - 1, PAD + n + 2):
        worst = max(worst, jt[k])
        if jt[k] > jerk_limit:
            over += 1
    return ss, ex, worst, over


@nb.njit(cache=True)
def _excess(points, u_knots, s_knots, d2u, a, b, t_law, s_law, v_law, dt, K, anchors, gravity,
            tau_min, tau_max, amax, vmax, rel_tol, P, pad):
    """excess at K samples k dt (clipped to the law's end); with P (K + 2 pad, 3) not
    empty, the sample positions go to its rows pad .. pad + K - 1."""
    total = t_law[-1]
    tq = np.minimum(np.arange(K) * dt, total)
    ss, sd, sdd, _ = eval_hermite(t_law, s_law, v_law, tq)
    ex = np.zeros(K)
    span = tau_max - tau_min if tau_max < np.inf else 1.0
    pos = P[pad:pad + K] if len(P) > 0 else np.empty((K, 3))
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
    return ss, ex
