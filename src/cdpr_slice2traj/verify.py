"""The planner's own check of a planned subpath, on its output time law.

Samples the cubic-spline time law at the planner step, maps it through the geometry and
recomputes speed, total acceleration and cable tensions (tau = W (g - a)) from scratch.
Where a limit is exceeded the planner lowers its ceiling there and plans the subpath
again (planner.py). This is not the user-facing `check`, which reads the written file.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .timelaw import eval_hermite


@nb.njit(cache=True)
def _inv3(m):
    a, b, c = m[0, 0], m[0, 1], m[0, 2]
    d, e, f = m[1, 0], m[1, 1], m[1, 2]
    g, h, i = m[2, 0], m[2, 1], m[2, 2]
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    out = np.empty((3, 3))
    out[0, 0] = (e * i - f * h) / det
    out[0, 1] = (c * h - b * i) / det
    out[0, 2] = (b * f - c * e) / det
    out[1, 0] = (f * g - d * i) / det
    out[1, 1] = (a * i - c * g) / det
    out[1, 2] = (c * d - a * f) / det
    out[2, 0] = (d * h - e * g) / det
    out[2, 1] = (b * g - a * h) / det
    out[2, 2] = (a * e - b * d) / det
    return out


@nb.njit(cache=True)
def excess(points, s_knots, d2, a, b, t_law, s_law, v_law, dt, anchors, gravity,
           tau_min, tau_max, amax, vmax, rel_tol):
    """Per sample: the largest relative excess over a limit (<= 0: all within).

    Returns (s of each sample (K,), excess (K,)). Limits given as inf are skipped.
    """
    total = t_law[-1]
    K = int(np.ceil(total / dt)) + 1
    tq = np.minimum(np.arange(K) * dt, total)
    ss, sd, sdd, _ = eval_hermite(t_law, s_law, v_law, tq)
    ex = np.zeros(K)
    j = a
    m = np.empty((3, 3))
    span = tau_max - tau_min if tau_max < np.inf else 1.0
    for q in range(K):
        x = min(max(ss[q], 0.0), s_knots[b - 1])
        while j < b - 2 and s_knots[j + 1] < x:
            j += 1
        h = s_knots[j + 1] - s_knots[j]
        t = x - s_knots[j]
        p = np.empty(3)
        p1 = np.empty(3)
        p2 = np.empty(3)
        for k in range(3):
            slope = (points[j + 1, k] - points[j, k]) / h
            c1 = slope - h * (2.0 * d2[j, k] + d2[j + 1, k]) / 6.0
            c3 = (d2[j + 1, k] - d2[j, k]) / (6.0 * h)
            p[k] = points[j, k] + t * (c1 + t * (0.5 * d2[j, k] + t * c3))
            p1[k] = c1 + t * (d2[j, k] + 3.0 * t * c3)
            p2[k] = d2[j, k] + 6.0 * t * c3
        acc = p1 * sdd[q] + p2 * sd[q] * sd[q]
        worst = -1.0
        if vmax < np.inf:
            v = np.sqrt(np.sum(p1 * p1)) * abs(sd[q])
            worst = max(worst, v / vmax - 1.0 - rel_tol)
        if amax < np.inf:
            worst = max(worst, np.sqrt(np.sum(acc * acc)) / amax - 1.0 - rel_tol)
        for c in range(3):
            dv = p - anchors[c]
            nrm = np.sqrt(np.sum(dv * dv))
            for k in range(3):
                m[k, c] = dv[k] / nrm
        w = _inv3(m)
        for c in range(3):
            tau = w[c, 2] * gravity - (w[c, 0] * acc[0] + w[c, 1] * acc[1] + w[c, 2] * acc[2])
            worst = max(worst, (tau_min - tau) / span - rel_tol)
            if tau_max < np.inf:
                worst = max(worst, (tau - tau_max) / span - rel_tol)
        ex[q] = worst
    return ss, ex
