"""JCON's secondary technique in the driver: a jerk-limited S-curve within every limit
(jcon.secondary_choice, jcon.chosen_scurve) in place of the sweeps and JCON's windows,
where it is unbeatable, where it saves a planner step, or where the windows left a jerk
excess."""
from __future__ import annotations

import numba as nb
import numpy as np

from .jcon import (SECONDARY_MAX_EXTRA_S, SECONDARY_MAX_SLOWDOWN, chosen_scurve, scurve_time,
                   secondary_choice)
from .profile import knot_times


@nb.njit(cache=True)
def _fewest_steps(Q, R, a, b, L, env, jmax, dt):
    """Planner steps below which no profile of rows a:b within the limits can come: the
    S-curve over L under the highest envelope speed of the rows, the largest tangential
    acceleration any row's acceleration-norm ellipse allows, and the jerk limit."""
    x_top = 0.0
    u_top = 0.0
    for i in range(a, b):
        x_top = max(x_top, env[i])
        if not R[i] < np.inf:
            u_top = np.inf
            continue
        # max |u| on Q0 u^2 + Q1 u x + Q2 x^2 <= R over all x (x = 0 if the ellipse is flat)
        det = Q[i, 0] * Q[i, 2] - 0.25 * Q[i, 1] * Q[i, 1]
        if det > 1e-12 * Q[i, 0] * Q[i, 2] and det > 0.0:
            u_top = max(u_top, np.sqrt(R[i] * Q[i, 2] / det))
        elif Q[i, 1] == 0.0 and Q[i, 0] > 0.0:
            u_top = max(u_top, np.sqrt(R[i] / Q[i, 0]))
        else:
            u_top = np.inf
    t = scurve_time(L, np.sqrt(x_top), u_top, jmax)
    return max(1.0, np.ceil(t / dt - 1e-9)) if np.isfinite(t) else np.inf


@nb.njit(cache=True)
def _choice(rows, a, b, L, env, jmax, t_max):
    return secondary_choice(rows.A, rows.B, rows.C, rows.Q, rows.R, a, b, L, env, jmax, t_max)


@nb.njit(cache=True)
def _unbeatable_secondary(rows, s_all, a, b, env, jmax, dt):
    """JCON's secondary S-curve for rows a:b, if it takes no more planner steps than
    _fewest_steps (then the sweeps and the windows cannot do better, and are skipped:
    most of a print's short moves are settled here): (s, v, t, True), else (_, _, _, False)."""
    L = s_all[b - 1] - s_all[a]
    t_min = _fewest_steps(rows.Q, rows.R, a, b, L, env, jmax, dt) * dt
    t_sec, x_lim, a_lim = _choice(rows, a, b, L, env, jmax, t_min)
    if t_sec <= t_min:
        ss, sv, st = chosen_scurve(L, t_sec, x_lim, a_lim, jmax)
        if len(ss) >= 2 and st[-1] <= t_min + 1e-9 * dt:
            return ss, sv, st, True
    return np.zeros(0), np.zeros(0), np.zeros(0), False


@nb.njit(cache=True)
def _use_secondary(rows, task, L, jmax, dt, js, jv, left):
    """JCON's secondary technique (a jerk-limited S-curve within every limit) for the
    task's rows (length L m, under its envelope): taken where it saves at least one
    planner step over JCON's result (js, jv) (on a short straight move it is the optimum,
    which the sweeps' steps approach only to a few percent; a smaller gain vanishes when
    the duration is rounded up to whole samples), and for a subpath JCON left with
    ``left`` jerk excesses when it costs at most SECONDARY_MAX_SLOWDOWN of the subpath's
    time or SECONDARY_MAX_EXTRA_S. The S-curve's time is known before its knots are made.
    Returns (s, v, knot times, excesses left, whether the S-curve was taken)."""
    jt = knot_times(js, jv)
    t_old = jt[-1]
    if left > 0:
        slowest = max(SECONDARY_MAX_SLOWDOWN * t_old, t_old + SECONDARY_MAX_EXTRA_S)
    else:
        slowest = (np.ceil(t_old / dt - 1e-9) - 1.0) * dt
    t_sec, x_lim, a_lim = _choice(rows, task.a, task.b, L, task.env, jmax, slowest)
    if not t_sec <= slowest:
        return js, jv, jt, left, False
    ss, sv, st = chosen_scurve(L, t_sec, x_lim, a_lim, jmax)
    if len(ss) >= 2 and st[-1] <= slowest + 1e-9 * dt:
        return ss, sv, st, 0, True
    return js, jv, jt, left, False
