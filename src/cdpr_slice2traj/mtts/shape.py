"""One subpath's profile under its ceiling: AREST (the reverse sweep from rest at the end,
then the forward sweep from rest at the start under it), JCON's windows on the forward
curve, and the secondary technique where it wins (secondary.py)."""
from __future__ import annotations

import numba as nb
import numpy as np

from .arest import _sweep
from .jcon import _jcon
from .profile import knot_times
from .secondary import _unbeatable_secondary, _use_secondary

# what a law of ``shape`` is: the sweeps' with JCON's windows; the secondary technique's
# S-curve (unbeatable, or a planner step faster); that S-curve in place of the windows
# JCON left unresolved
SWEEPS = 0
SCURVE = 1
SCURVE_FOR_WINDOWS = 2


@nb.njit(cache=True)
def lifted(xb, env):
    """The sweeps' ceiling: the ACON bound xb (K,) with its resting end points replaced
    (AREST takes the ends), under the envelope env (K,)."""
    out = xb.copy()
    n = len(xb)
    if n >= 3:
        out[0] = xb[1]
        out[n - 1] = xb[n - 2]
    else:
        for i in range(n):
            out[i] = env[i]
    for i in range(n):
        if env[i] < out[i]:
            out[i] = env[i]
    return out


@nb.njit(cache=True, inline="always")
def arest(rows, s_all, a, b, ceiling, dt, jmax):
    """AREST on rows a:b under ``ceiling`` (x (b - a,) at the knots): the forward sweep's
    curve (s, v) (K,), which from where the reverse sweep first met the ceiling takes the
    reverse curve (a jerk-limited stop) to the end."""
    s = s_all[a:b]
    cv = np.sqrt(np.maximum(ceiling, 0.0))
    # np.bool_: a literal True or False would compile the sweep once for each
    es, ev, touch = _sweep(rows.A, rows.B, rows.C, rows.Q, rows.R, s_all, a, b, s, cv * cv, dt,
                           jmax, np.bool_(True), np.inf)
    tail = (s_all[b - 1] - s_all[a]) - touch
    fs, fv, _ = _sweep(rows.A, rows.B, rows.C, rows.Q, rows.R, s_all, a, b, es, ev * ev, dt,
                       jmax, np.bool_(False), tail)
    return fs, fv


@nb.njit(cache=True, inline="always")
def shape(rows, s_all, task, jmax, steps, record):
    """AREST, JCON and the secondary technique on the task's rows under its ceiling, at
    jerk limit ``jmax`` (inf: none): (s, v, knot times, jerk excesses left, AREST's s, v,
    what the law is: SWEEPS, SCURVE or SCURVE_FOR_WINDOWS).
    Where the secondary S-curve is unbeatable the sweeps are skipped; with ``record`` they
    run all the same for AREST's curve (else it is empty), and the result is the same."""
    a = task.a
    b = task.b
    empty = np.zeros(0)
    if jmax < np.inf:
        ss, sv, st, ok = _unbeatable_secondary(rows, s_all, a, b, task.env, jmax, steps.dt)
        if ok:
            if record:
                ms, mv = arest(rows, s_all, a, b, task.ceiling, steps.dt, jmax)
                return ss, sv, st, 0, ms, mv, SCURVE
            return ss, sv, st, 0, empty, empty, SCURVE
    fs, fv = arest(rows, s_all, a, b, task.ceiling, steps.dt, jmax)
    ms = fs if record else empty
    mv = fv if record else empty
    if jmax < np.inf:
        js, jv, left = _jcon(fs, fv, steps.dt, jmax, steps.jcon_tol,
                             (rows.A, rows.B, rows.C, rows.Q, rows.R, s_all, a, b))
        L = s_all[b - 1] - s_all[a]
        rs, rv, rt, left2, scurve = _use_secondary(rows, task, L, jmax, steps.dt, js, jv, left)
        kind = SWEEPS if not scurve else (SCURVE_FOR_WINDOWS if left > 0 else SCURVE)
        return rs, rv, rt, left2, ms, mv, kind
    return fs, fv, knot_times(fs, fv), 0, ms, mv, SWEEPS
