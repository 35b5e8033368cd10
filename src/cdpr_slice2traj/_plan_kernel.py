"""All subpaths in one compiled loop: AREST sweeps, JCON, the planner's check and
repair, and the rounding up of each duration (planner.py is the readable driver and
calls the same stage kernels; this file only removes the per-subpath Python overhead,
which otherwise dominates a print of 10^5 subpaths)."""
from __future__ import annotations

import numba as nb
import numpy as np
from numba.typed import List

from .acon import _backward, _forward
from .arest import _sweep
from .jcon import SECONDARY_MAX_EXTRA_S, SECONDARY_MAX_SLOWDOWN, _jcon, secondary
from .profile import knot_times
from .vcon import _neighbour_min
from .verify import excess


@nb.njit(cache=True)
def _lifted(xb, env):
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


@nb.njit(cache=True)
def _shape(A, B, C, Q, R, s_all, a, b, ceiling, dt, jmax, jcon_tol, ceiling_env):
    s = s_all[a:b]
    cv = np.sqrt(np.maximum(ceiling, 0.0))
    es, ev, touch = _sweep(A, B, C, Q, R, s_all, a, b, s, cv * cv, dt, jmax, True, True, np.inf,
                           20_000_000)
    L = s_all[b - 1] - s_all[a]
    tail = L - touch
    fs, fv, _ = _sweep(A, B, C, Q, R, s_all, a, b, es, ev * ev, dt, jmax, False, True, tail,
                       20_000_000)
    if jmax < np.inf:
        js, jv, left = _jcon(fs, fv, dt, jmax, jcon_tol, 12, 4000)
        if left > 0:
            js, jv, left = _use_secondary(A, B, C, Q, R, a, b, L, ceiling_env, jmax, dt,
                                          js, jv, left)
    else:
        js, jv, left = fs, fv, 0
    return js, jv, left


@nb.njit(cache=True)
def _use_secondary(A, B, C, Q, R, a, b, L, env, jmax, dt, js, jv, left):
    """JCON's secondary technique for a subpath it left with jerk excess, taken when it
    costs at most SECONDARY_MAX_SLOWDOWN of the subpath's time or SECONDARY_MAX_EXTRA_S."""
    ss, sv = secondary(A, B, C, Q, R, a, b, L, env, jmax, dt)
    if len(ss) >= 2:
        t_old = knot_times(js, jv)[-1]
        t_new = knot_times(ss, sv)[-1]
        if t_new <= max(SECONDARY_MAX_SLOWDOWN * t_old, t_old + SECONDARY_MAX_EXTRA_S):
            return ss, sv, 0
    return js, jv, left


@nb.njit(cache=True)
def _lower_near(s, env, bad_s, factor, current, reach):
    out = env.copy()
    n = len(s)
    for q in range(len(bad_s)):
        lo = np.searchsorted(s, bad_s[q] - reach)
        hi = np.searchsorted(s, bad_s[q] + reach, side="right")
        for i in range(lo, min(hi, n)):
            if current[i] > 1e-4:
                target = max(factor * current[i], 0.2 * env[i])
                if target < out[i]:
                    out[i] = target
    return out


@nb.njit(cache=True)
def plan_all(A, B, C, Q, R, points, s_all, u_all, d2u, offsets, x_env, x_ceil, dt, quantum, jmax,
             anchors, gravity, tau_min, tau_max, amax, vmax, check_tol, repair_rounds, jcon_tol):
    """Final profiles of every subpath: (list of s, list of v, durations, unresolved, repaired)."""
    n_sub = len(offsets) - 1
    out_s = List()
    out_v = List()
    durations = np.zeros(n_sub)
    unresolved = 0
    repaired = 0
    for j in range(n_sub):
        a = offsets[j]
        b = offsets[j + 1]
        s = s_all[a:b]
        # the chunk's envelope, copied only when a repair lowers it (a copy per subpath
        # would move the whole chunk's array 10^4 times)
        env = x_env
        own_env = False
        ceiling = _lifted(x_ceil[a:b], x_env[a:b])
        js, jv, left = _shape(A, B, C, Q, R, s_all, a, b, ceiling, dt, jmax, jcon_tol, env)
        for attempt in range(repair_rounds):
            t = knot_times(js, jv)
            ss, ex = excess(points, u_all, s_all, d2u, a, b, t, js, jv, dt, anchors, gravity,
                            tau_min, tau_max, amax, vmax, check_tol)
            n_bad = 0
            for q in range(len(ex)):
                if ex[q] > 0.0:
                    n_bad += 1
            if n_bad == 0:
                break
            bad_s = np.empty(n_bad)
            w = 0
            for q in range(len(ex)):
                if ex[q] > 0.0:
                    bad_s[w] = ss[q]
                    w += 1
            if not own_env:
                env = x_env.copy()
                own_env = True
            cur = np.empty(b - a)
            xq = np.interp(s, js, jv * jv)
            for i in range(b - a):
                cur[i] = min(env[a + i], xq[i])
            lowered = _lower_near(s, env[a:b], bad_s, 0.9, cur, 0.01)
            env[a:b] = _neighbour_min(lowered, np.array([0, b - a], np.int64))
            xb = _backward(A, B, C, Q, R, env, s_all, a, b, np.inf)
            ceiling = _lifted(_forward(A, B, C, Q, R, xb, s_all, a, b, np.inf), env[a:b])
            js, jv, left = _shape(A, B, C, Q, R, s_all, a, b, ceiling, dt, jmax, jcon_tol, env)
            repaired += 1
        unresolved += left
        T = knot_times(js, jv)[-1]
        if not np.isfinite(T) or T <= 0.0:
            durations[j] = -1.0
            out_s.append(js)
            out_v.append(jv)
            continue
        steps = max(1, int(np.ceil(T / quantum - 1e-9)))
        scale = T / (steps * quantum)
        out_s.append(js)
        out_v.append(jv * scale)
        durations[j] = steps * quantum
    return out_s, out_v, durations, unresolved, repaired
