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
from .jcon import (SECONDARY_MAX_EXTRA_S, SECONDARY_MAX_SLOWDOWN, _jcon, chosen_scurve,
                   scurve_time, secondary, secondary_choice)
from .profile import knot_times
from .vcon import _neighbour_min
from .sampled_jerk import SAMPLED_JERK_TOL
from .verify import excess, output_check, sampled_jerk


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
    """AREST, JCON and the secondary technique on rows a:b: (s, v, knot times, jerk
    excesses left)."""
    if jmax < np.inf:
        ss, sv, st, ok = _unbeatable_secondary(A, B, C, Q, R, s_all, a, b, ceiling_env, jmax, dt)
        if ok:
            return ss, sv, st, 0
    s = s_all[a:b]
    cv = np.sqrt(np.maximum(ceiling, 0.0))
    es, ev, touch = _sweep(A, B, C, Q, R, s_all, a, b, s, cv * cv, dt, jmax, True, True, np.inf,
                           20_000_000)
    L = s_all[b - 1] - s_all[a]
    tail = L - touch
    fs, fv, _ = _sweep(A, B, C, Q, R, s_all, a, b, es, ev * ev, dt, jmax, False, True, tail,
                       20_000_000)
    if jmax < np.inf:
        js, jv, left = _jcon(fs, fv, dt, jmax, jcon_tol, 12, 4000, (A, B, C, Q, R, s_all, a, b))
        return _use_secondary(A, B, C, Q, R, a, b, L, ceiling_env, jmax, dt, js, jv, left)
    return fs, fv, knot_times(fs, fv), 0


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
def _unbeatable_secondary(A, B, C, Q, R, s_all, a, b, env, jmax, dt):
    """JCON's secondary S-curve for rows a:b, if it takes no more planner steps than
    _fewest_steps (then the sweeps and the windows cannot do better, and are skipped:
    most of a print's short moves are settled here): (s, v, t, True), else (_, _, _, False)."""
    L = s_all[b - 1] - s_all[a]
    t_min = _fewest_steps(Q, R, a, b, L, env, jmax, dt) * dt
    t_sec, x_lim, a_lim = secondary_choice(A, B, C, Q, R, a, b, L, env, jmax, t_min)
    if t_sec <= t_min:
        ss, sv, st = chosen_scurve(L, t_sec, x_lim, a_lim, jmax)
        if len(ss) >= 2 and st[-1] <= t_min + 1e-9 * dt:
            return ss, sv, st, True
    return np.zeros(0), np.zeros(0), np.zeros(0), False


@nb.njit(cache=True)
def _use_secondary(A, B, C, Q, R, a, b, L, env, jmax, dt, js, jv, left):
    """JCON's secondary technique (a jerk-limited S-curve within every limit): taken where
    it saves at least one planner step over JCON's result (on a short straight move it is
    the optimum, which the sweeps' steps approach only to a few percent; a smaller gain
    vanishes when the duration is rounded up to whole samples), and for a subpath JCON
    left with jerk excess when it costs at most SECONDARY_MAX_SLOWDOWN of the subpath's
    time or SECONDARY_MAX_EXTRA_S. The S-curve's time is known before its knots are made.
    Returns (s, v, knot times, excesses left)."""
    jt = knot_times(js, jv)
    t_old = jt[-1]
    if left > 0:
        slowest = max(SECONDARY_MAX_SLOWDOWN * t_old, t_old + SECONDARY_MAX_EXTRA_S)
    else:
        slowest = (np.ceil(t_old / dt - 1e-9) - 1.0) * dt
    t_sec, x_lim, a_lim = secondary_choice(A, B, C, Q, R, a, b, L, env, jmax, slowest)
    if not t_sec <= slowest:
        return js, jv, jt, left
    ss, sv, st = chosen_scurve(L, t_sec, x_lim, a_lim, jmax)
    if len(ss) >= 2 and st[-1] <= slowest + 1e-9 * dt:
        return ss, sv, st, 0
    return js, jv, jt, left


# the safety net's candidates, fastest first: AREST and JCON again at these fractions of
# the jerk limit (near rest on a curl of the path the check's |p'''| holds curvature
# terms that grow with the jerk squared), then the S-curve at these
RESHAPE_JERK = (0.8, 0.6, 0.45, 0.3, 0.2)
FALLBACK_JERK = (1.0, 0.7, 0.5, 0.35, 0.25, 0.15, 0.1)
# each reshape re-plans the whole subpath: on one longer than this (s) only the first is
# tried before the S-curves (on a 34 s subpath the other four cost 0.8 s and all failed)
RESHAPE_ALL_UP_TO_S = 5.0


@nb.njit(cache=True)
def _to_quantum(jv, jt, quantum):
    """The profile (v, knot times) stretched to a whole number of quanta: (v, t, duration)."""
    T = jt[-1]
    steps = max(1, int(np.ceil(T / quantum - 1e-9)))
    k = T / (steps * quantum)
    return jv * k, jt / k, steps * quantum


@nb.njit(cache=True)
def _checked(points, u_all, s_all, d2u, a, b, js, jv, jt, dt, quantum, anchors, gravity, tau_min,
             tau_max, amax, vmax, check_tol, jerk_limit):
    """The output profile of (js, jv, jt), stretched to whole quanta, checked by the
    planner: (v, t, duration, s of the samples exceeding speed, acceleration or tension,
    samples whose tangential jerk reads above ``jerk_limit`` or -1 if not read). The
    check samples at the planner step; where that is the quantum (the output period) one
    evaluation of the samples also gives the jerk reading."""
    sv, st, dur = _to_quantum(jv, jt, quantum)
    if abs(quantum - dt) <= 1e-12 * dt:
        ss, ex, over = output_check(points, u_all, s_all, d2u, a, b, st, js, sv, dt, anchors,
                                    gravity, tau_min, tau_max, amax, vmax, check_tol, jerk_limit)
    else:
        ss, ex = excess(points, u_all, s_all, d2u, a, b, st, js, sv, dt, anchors,
                        gravity, tau_min, tau_max, amax, vmax, check_tol)
        over = -1
    n_bad = 0
    for q in range(len(ex)):
        if ex[q] > 0.0:
            n_bad += 1
    bad_s = np.empty(n_bad)
    w = 0
    for q in range(len(ex)):
        if ex[q] > 0.0:
            bad_s[w] = ss[q]
            w += 1
    return sv, st, dur, bad_s, over


@nb.njit(cache=True)
def _safety_net(A, B, C, Q, R, points, u_all, s_all, d2u, a, b, env, ceiling, jmax, dt, quantum,
                jcon_tol, anchors, gravity, tau_min, tau_max, amax, vmax, check_tol, js, jv, jt,
                dur, over):
    """The final (stretched) profile of rows a:b, read at its output samples as the output
    check reads the tangential jerk (sampled_jerk.py). Where it exceeds the limit, the
    fastest of the candidates that read within it: AREST + JCON again at a lower jerk
    (RESHAPE_JERK; kept only if the planner's check of speed, acceleration and tensions
    passes too), and the secondary technique's jerk-limited S-curve (within every limit by
    construction) at the limit or lower (FALLBACK_JERK: the first that reads within).
    ``over``: the profile's samples read above the limit by _checked, or -1 (not read).
    Returns (s, v, t, duration, samples still over, fell back)."""
    if not jmax < np.inf:
        return js, jv, jt, dur, 0, False
    limit = jmax * (1.0 + SAMPLED_JERK_TOL)
    if over < 0:
        _, over = sampled_jerk(points, u_all, s_all, d2u, a, b, jt, js, jv, quantum, limit)
    if over == 0:
        return js, jv, jt, dur, 0, False
    best_s = js
    best_v = jv
    best_t = jt
    best_d = np.inf
    for q, f in enumerate(RESHAPE_JERK):
        if q > 0 and dur > RESHAPE_ALL_UP_TO_S:
            break
        rs, rv, rt, left = _shape(A, B, C, Q, R, s_all, a, b, ceiling, dt, jmax * f, jcon_tol, env)
        T = rt[-1]
        if not np.isfinite(T) or T <= 0.0:
            continue
        if _to_quantum(rv, rt, quantum)[2] >= best_d:
            continue
        rv2, rt2, d2, bad_s, o2 = _checked(points, u_all, s_all, d2u, a, b, rs, rv, rt, dt,
                                           quantum, anchors, gravity, tau_min, tau_max, amax,
                                           vmax, check_tol, limit)
        if o2 < 0:
            _, o2 = sampled_jerk(points, u_all, s_all, d2u, a, b, rt2, rs, rv2, quantum, limit)
        if o2 == 0 and len(bad_s) == 0:
            # no break: a lower jerk is not always slower (JCON may hand a subpath to the
            # secondary technique at one jerk and not at another)
            best_s, best_v, best_t, best_d = rs, rv2, rt2, d2
    L = s_all[b - 1] - s_all[a]
    for f in FALLBACK_JERK:
        ss, sv, st = secondary(A, B, C, Q, R, a, b, L, env, jmax * f)
        if len(ss) < 2:
            break
        sv2, st2, d2 = _to_quantum(sv, st, quantum)
        if d2 >= best_d:
            break       # a lower jerk is slower still
        _, o2 = sampled_jerk(points, u_all, s_all, d2u, a, b, st2, ss, sv2, quantum, limit)
        if o2 == 0:
            best_s, best_v, best_t, best_d = ss, sv2, st2, d2
            break
    if best_d < np.inf:
        return best_s, best_v, best_t, best_d, 0, True
    return js, jv, jt, dur, over, False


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
    """Final profiles of every subpath: (s, v, knot times, offsets: ragged profiles;
    durations, unresolved, repaired, fallbacks); fallbacks: subpaths the safety net
    replaced."""
    n_sub = len(offsets) - 1
    out_s = List()
    out_v = List()
    out_t = List()
    durations = np.zeros(n_sub)
    unresolved = 0
    repaired = 0
    fallbacks = 0
    for j in range(n_sub):
        a = offsets[j]
        b = offsets[j + 1]
        s = s_all[a:b]
        # the chunk's envelope, copied only when a repair lowers it (a copy per subpath
        # would move the whole chunk's array 10^4 times)
        env = x_env
        own_env = False
        ceiling = _lifted(x_ceil[a:b], x_env[a:b])
        js, jv, jt, left = _shape(A, B, C, Q, R, s_all, a, b, ceiling, dt, jmax, jcon_tol, env)
        limit = jmax * (1.0 + SAMPLED_JERK_TOL)
        over = -1
        for attempt in range(repair_rounds):
            T = jt[-1]
            if not np.isfinite(T) or T <= 0.0:
                break
            sv, st, dur, bad_s, over = _checked(points, u_all, s_all, d2u, a, b, js, jv, jt, dt,
                                                quantum, anchors, gravity, tau_min, tau_max, amax,
                                                vmax, check_tol, limit)
            if len(bad_s) == 0:
                break
            over = -1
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
            js, jv, jt, left = _shape(A, B, C, Q, R, s_all, a, b, ceiling, dt, jmax, jcon_tol, env)
            repaired += 1
        T = jt[-1]
        if not np.isfinite(T) or T <= 0.0:
            unresolved += left
            durations[j] = -1.0
            out_s.append(js)
            out_v.append(jv)
            out_t.append(jt)
            continue
        sv, st, dur = _to_quantum(jv, jt, quantum)
        fs, fv, ft, dur, over, fell = _safety_net(
            A, B, C, Q, R, points, u_all, s_all, d2u, a, b, env, ceiling, jmax, dt, quantum,
            jcon_tol, anchors, gravity, tau_min, tau_max, amax, vmax, check_tol, js, sv, st, dur,
            over)
        unresolved += 0 if fell else left + over
        fallbacks += 1 if fell else 0
        out_s.append(fs)
        out_v.append(fv)
        out_t.append(ft)
        durations[j] = dur
    prof_s, prof_off = _flatten(out_s)
    prof_v, _ = _flatten(out_v)
    prof_t, _ = _flatten(out_t)
    return prof_s, prof_v, prof_t, prof_off, durations, unresolved, repaired, fallbacks


@nb.njit(cache=True)
def _flatten(arrays):
    """A list of arrays as one array and its offsets (len + 1,)."""
    off = np.zeros(len(arrays) + 1, np.int64)
    for q in range(len(arrays)):
        off[q + 1] = off[q] + len(arrays[q])
    out = np.empty(off[-1])
    for q in range(len(arrays)):
        out[off[q]:off[q + 1]] = arrays[q]
    return out, off
