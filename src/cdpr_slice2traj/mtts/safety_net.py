"""The planner's check of a subpath's output law and its safety net: the profile
stretched to whole quanta (``to_quantum``), read at its samples for speed, acceleration,
tension (verify.excess) and the tangential jerk as the output check reads it
(verify.sampled_jerk), and where the jerk reads above the limit the fastest candidate
that reads within it: the law itself slowed around the samples that read over, or
uniformly, the subpath planned again at a lower jerk, or the secondary technique's
S-curve."""
from __future__ import annotations

import numba as nb
import numpy as np

from .jcon import secondary
from .secondary import _fewest_steps
from .shape import SCURVE_FOR_WINDOWS, SWEEPS, shape
from .sampled_jerk import SAMPLED_JERK_TOL
from .timelaw import eval_hermite
from .verify import excess, output_check, sampled_jerk

# the safety net's first candidate: the law itself slowed uniformly in time by k, which
# keeps every speed, acceleration and tension limit (the tension set is convex and
# contains rest), up to STRETCH_TRIES times. Its reading falls as k^-p: p = 3 where the
# samples see the law's own jerk (every third derivative scales so), down to 2 where the
# stencil spans a kink (a step of acceleration reads as its size over the stencil, and
# the stencil is fixed in time). The first try takes p = 3; each later one p from the
# last two readings (within STRETCH_POWER), and every try aims STRETCH_AIM below the limit:
# the samples fall at other points of the law as it stretches, and the worst reading
# moves by up to about half a percent with them. Where it costs at most
# STRETCH_TAKEN_UP_TO of the law's time it is taken as it is: a re-plan at a lower jerk
# slows the whole subpath, and is rarely faster. Where the law is the S-curve in place of
# JCON's unresolved windows the re-plans are tried even if it reads within, and a stretch
# of it is only the best so far: at a lower jerk JCON often resolves the windows, and on
# the vase those re-plans are 40 % faster than the S-curve
STRETCH_TRIES = 4
STRETCH_POWER = (2.0, 3.0)
STRETCH_AIM = 5e-3
STRETCH_TAKEN_UP_TO = 0.02
# before it, where JCON left no windows on the law (its excess is then the path's
# curvature in the reading's stencil, near rest, not a kink of the time law), the law
# slowed by K around its samples that read over alone: within WARP_REACH_S of them
# (the reading's stencil spans 4 ms on each side), K reached over a ramp of WARP_RAMP_S
# on each side (a quintic smoothstep, so the speed's slope and curvature stay
# continuous), K tried as the stretch tries its k. It is taken where it costs at most
# STRETCH_TAKEN_UP_TO (on the vase: 1,125 of 1,136 such laws, and the print 3.8 s
# shorter). Where JCON left windows it is a candidate after the stretch, which it must
# beat: a re-plan at a lower jerk may remove the kink, and is often faster than the law
# itself (on the vase the print is 4.3 s shorter for it). The slowing k(t) adds
# -v k' / k^3 to the acceleration on the ramps, which a law riding a limit may not have
# room for: a longer ramp adds less
WARP_REACH_S = 0.01
WARP_RAMP_S = (0.2, 0.5, 1.0, 2.0, 4.0)
# then AREST and JCON again at these fractions of the jerk limit (near rest on a curl of
# the path the check's |p'''| holds curvature terms that grow with the jerk squared), then
# the S-curve at these
RESHAPE_JERK = (0.8, 0.6, 0.45, 0.3, 0.2)
FALLBACK_JERK = (1.0, 0.7, 0.5, 0.35, 0.25, 0.15, 0.1)
# each reshape re-plans the whole subpath: on one longer than this (s) only the first is
# tried before the S-curves (on a 34 s subpath the other four cost 0.8 s and all failed)
RESHAPE_ALL_UP_TO_S = 5.0
# a lower jerk is not always slower (JCON's windows, and its hand-over to the S-curve,
# differ from one jerk to the next), so the candidates go on past a passing one; they stop
# once the best is the sweeps' and JCON's (not an S-curve) and the next does not beat it


@nb.njit(cache=True, inline="always")
def to_quantum(jv, jt, quantum):
    """The profile (v, knot times) stretched to a whole number of quanta: (v, t, duration)."""
    T = jt[-1]
    steps = max(1, int(np.ceil(T / quantum - 1e-9)))
    k = T / (steps * quantum)
    return jv * k, jt / k, steps * quantum


@nb.njit(cache=True, inline="always")
def jerk_reading(geom, a, b, law, quantum, limit):
    """(output samples (every ``quantum``) of ``law`` (s, v, t) whose tangential jerk reads
    above ``limit``, the worst reading, the times of the first and last of them)
    (verify.sampled_jerk)."""
    s, v, t = law
    worst, over, span = sampled_jerk(geom.points, geom.u, geom.s, geom.d2u, a, b, t, s, v,
                                     quantum, limit)
    return over, worst, span


@nb.njit(cache=True, inline="always")
def _excess_at(geom, phys, a, b, law, dt, limit):
    """(s of the samples every dt (with the jerk read: those exceeding a limit), their
    excess over speed, acceleration or tension, the samples reading above the jerk
    ``limit`` or -1 if not read, the worst jerk reading or 0 if not read, the times of
    the first and last samples reading above it)."""
    s, v, t = law
    if limit > -np.inf:
        return output_check(geom.points, geom.u, geom.s, geom.d2u, a, b, t, s, v, dt,
                            phys.anchors, phys.gravity, phys.tau_min, phys.tau_max, phys.amax,
                            phys.vmax, phys.check_tol, limit)
    ss, ex = excess(geom.points, geom.u, geom.s, geom.d2u, a, b, t, s, v, dt, phys.anchors,
                    phys.gravity, phys.tau_min, phys.tau_max, phys.amax, phys.vmax, phys.check_tol)
    return ss, ex, -1, 0.0, (np.inf, -np.inf)


@nb.njit(cache=True, inline="always")
def checked(geom, phys, steps, a, b, js, jv, jt):
    """The output profile of (js, jv, jt), stretched to whole quanta, checked by the
    planner: (v, t, duration, s of the samples exceeding speed, acceleration or tension,
    samples whose tangential jerk reads above the limit (with SAMPLED_JERK_TOL) or -1 if
    not read, the worst jerk reading (0 if not read), the times of the first and last of
    those samples). The check samples at the planner
    step; where that is the quantum (the output period) one evaluation of the samples also
    gives the jerk reading."""
    sv, st, dur = to_quantum(jv, jt, steps.quantum)
    one_pass = abs(steps.quantum - steps.dt) <= 1e-12 * steps.dt
    limit = phys.jerk * (1.0 + SAMPLED_JERK_TOL) if one_pass else -np.inf
    ss, ex, over, worst, span = _excess_at(geom, phys, a, b, (js, sv, st), steps.dt, limit)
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
    return sv, st, dur, bad_s, over, worst, span


@nb.njit(cache=True, inline="always")
def _reading(geom, phys, steps, task, law):
    """The law (s, v, t) stretched to whole quanta and checked by the planner, with its
    jerk read: (v, t, duration, passes every limit, the worst jerk reading)."""
    js, jv, jt = law
    sv, st, dur, bad_s, over, worst, _ = checked(geom, phys, steps, task.a, task.b, js, jv, jt)
    if over < 0:
        over, worst, _ = jerk_reading(geom, task.a, task.b, (js, sv, st), steps.quantum,
                                      phys.jerk * (1.0 + SAMPLED_JERK_TOL))
    return sv, st, dur, over == 0 and len(bad_s) == 0, worst


@nb.njit(cache=True, inline="always")
def _next_factor(k_last, reading, aim, power):
    """The next slowing factor of a law read at ``reading`` when slowed by ``k_last``:
    the one at which a reading falling as k^-power lands on ``aim``."""
    return k_last * max(reading / aim, 1.0) ** (1.0 / power) * (1.0 + 1e-6)


@nb.njit(cache=True, inline="always")
def _power_of(last, reading, k, k_last):
    """The power p (within STRETCH_POWER) of the fall of the reading from ``last`` at
    the factor k_last to ``reading`` at k."""
    return min(max(np.log(last / reading) / np.log(k / k_last), STRETCH_POWER[0]),
               STRETCH_POWER[1])


@nb.njit(cache=True, inline="always")
def _stretched(geom, phys, steps, task, law, worst):
    """The law (s, v, t; whole quanta) with its worst jerk reading ``worst`` slowed
    uniformly until it passes (STRETCH_TRIES times at most): (v, t, duration) (duration
    inf: none passed)."""
    js, jv, jt = law
    limit = phys.jerk * (1.0 + SAMPLED_JERK_TOL)
    aim = limit * (1.0 - STRETCH_AIM)
    k_last = 1.0
    power = STRETCH_POWER[1]
    for _ in range(STRETCH_TRIES):
        k = _next_factor(k_last, worst, aim, power)
        sv, st, d, ok, reading = _reading(geom, phys, steps, task, (js, jv / k, jt * k))
        if ok:
            return sv, st, d
        k_got = d / jt[-1]      # the stretch the quanta gave
        if reading < worst and k_got > k_last:
            power = _power_of(worst, reading, k_got, k_last)
        k_last = k_got
        worst = reading
    return jv, jt, np.inf


@nb.njit(cache=True, inline="always")
def _smoothstep(x):
    """The quintic smoothstep on [0, 1]: 0 to 1, its first two derivatives 0 at both ends."""
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


@nb.njit(cache=True, inline="always")
def _smoothstep_integral(x):
    """The integral of _smoothstep from 0 to x in [0, 1]."""
    return x ** 4 * (2.5 + x * (-3.0 + x))


@nb.njit(cache=True)
def _bump(t, t0, t1, ramp):
    """(w(t), its integral from -inf to t): w 0 before t0 - ramp, rising to 1 at t0
    (_smoothstep), 1 up to t1, falling to 0 at t1 + ramp (t0 <= t1, all in s)."""
    x = min(max((t - (t0 - ramp)) / ramp, 0.0), 1.0)
    y = min(max((t - t1) / ramp, 0.0), 1.0)
    w = _smoothstep(x) if t < t0 else 1.0 - _smoothstep(y)
    # the smoothstep is odd about (1/2, 1/2): the falling ramp's integral is y - its own
    area = ramp * _smoothstep_integral(x) + min(max(t - t0, 0.0), t1 - t0) + ramp * (
        y - _smoothstep_integral(y))
    return w, area


@nb.njit(cache=True)
def _warp_knots(jt, t0, t1, ramp, dt):
    """The law's knot times jt (K,) and, on the ramps of _bump within [0, jt[-1]], one
    every dt / 2 (none within dt / 8 of another): sorted (K2,)."""
    T = jt[-1]
    half = 0.5 * dt
    near = 0.125 * dt
    ends = ((max(t0 - ramp, 0.0), min(t0, T)), (max(t1, 0.0), min(t1 + ramp, T)))
    n_fine = 0
    for lo, hi in ends:
        if hi > lo:
            n_fine += int(np.ceil((hi - lo) / half)) + 1
    out = np.empty(len(jt) + n_fine)
    w = 0
    p = 0
    n = len(jt)
    for lo, hi in ends:
        if not hi > lo:
            continue
        for i in range(int(np.ceil((hi - lo) / half)) + 1):
            f = min(lo + i * half, hi)
            while p < n and jt[p] <= f:
                out[w] = jt[p]
                w += 1
                p += 1
            if (w > 0 and f - out[w - 1] < near) or (p < n and jt[p] - f < near):
                continue
            out[w] = f
            w += 1
    while p < n:
        out[w] = jt[p]
        w += 1
        p += 1
    return out[:w]


@nb.njit(cache=True)
def _warped(law, t0, t1, K, ramp, dt):
    """The law (s, v, t) slowed by k(t) = 1 + (K - 1) w(t) (_bump(t, t0, t1, ramp)):
    knots at its own times and every dt / 2 on the ramps (_warp_knots), the new times
    the integral of k from 0, the speeds v / k: (s, v, t). Off the ramps the law is the
    same (before them) or slowed uniformly by K (between them) or shifted (after), so its
    cubic pieces there are exactly the warped law's."""
    js, jv, jt = law
    tk = _warp_knots(jt, t0, t1, ramp, dt)
    s, v, _, _ = eval_hermite(jt, js, jv, tk)
    s[-1] = js[-1]
    v[-1] = jv[-1]
    area0 = _bump(0.0, t0, t1, ramp)[1]
    tau = np.empty(len(tk))
    for i in range(len(tk)):
        w, area = _bump(tk[i], t0, t1, ramp)
        tau[i] = tk[i] + (K - 1.0) * (area - area0)
        v[i] = max(v[i] / (1.0 + (K - 1.0) * w), 0.0)
    return s, v, tau


@nb.njit(cache=True, inline="always")
def _warp(geom, phys, steps, task, law, worst, span, cap):
    """The law (s, v, t; whole quanta) with its worst jerk reading ``worst``, read above
    the limit on the samples from span[0] to span[1] (s), slowed there (_warped) until it
    passes: K tried as _stretched tries k, on each ramp of WARP_RAMP_S in turn (a try
    that fails on another limit goes on to the next ramp). None lasting more than ``cap``
    (s) is read. Returns (s, v, t, duration) (duration inf: none passed)."""
    limit = phys.jerk * (1.0 + SAMPLED_JERK_TOL)
    aim = limit * (1.0 - STRETCH_AIM)
    t0 = span[0] - WARP_REACH_S
    t1 = span[1] + WARP_REACH_S
    for ramp in WARP_RAMP_S:
        K_last = 1.0
        last = worst
        power = STRETCH_POWER[1]
        for _ in range(STRETCH_TRIES):
            K = _next_factor(K_last, last, aim, power)
            ws, wv, wt = _warped(law, t0, t1, K, ramp, steps.dt)
            if np.ceil(wt[-1] / steps.quantum - 1e-9) * steps.quantum > cap:
                if K_last == 1.0:
                    return ws, wv, wt, np.inf   # a longer ramp at this K costs more still
                break                           # K only grows on this ramp
            sv, st, d, ok, reading = _reading(geom, phys, steps, task, (ws, wv, wt))
            if ok:
                return ws, sv, st, d
            if reading <= limit:
                break
            if reading < last:
                power = _power_of(last, reading, K, K_last)
            K_last = K
            last = reading
    return law[0], law[1], law[2], np.inf


@nb.njit(cache=True, inline="always")
def _quickest(rows, geom, steps, task, jmax):
    """A lower bound (s, whole quanta) of the duration of any law within the task's limits
    whose jerk stays within ``jmax``: the rest-to-rest S-curve over its length at the
    highest envelope speed and the largest tangential acceleration its limits allow
    (secondary._fewest_steps). A re-plan at that jerk is no faster, so where this does not
    beat the best so far it is not made."""
    L = geom.s[task.b - 1] - geom.s[task.a]
    t = _fewest_steps(rows.Q, rows.R, task.a, task.b, L, task.env, jmax, steps.dt) * steps.dt
    return np.ceil(t / steps.quantum - 1e-9) * steps.quantum


@nb.njit(cache=True, inline="always")
def _best_reshape(rows, geom, phys, steps, task, dur, best):
    """The fastest of ``best`` (s, v, t, duration: the best so far, duration inf: none)
    and AREST + JCON again at RESHAPE_JERK fractions of the limit whose output reads within
    the jerk limit and passes the planner's check, the candidates tried until the rule
    above stops them (a jerk at which not even _quickest beats the best is not planned):
    (s, v, t, duration) (duration inf: none)."""
    best_s, best_v, best_t, best_d = best
    settled = False         # the best is the sweeps' and JCON's
    for q, f in enumerate(RESHAPE_JERK):
        if q > 0 and dur > RESHAPE_ALL_UP_TO_S:
            break
        better = False
        if _quickest(rows, geom, steps, task, phys.jerk * f) < best_d:
            # np.bool_: a literal False would compile shape a second time
            rs, rv, rt, _, _, _, kind = shape(rows, geom.s, task, phys.jerk * f, steps,
                                              np.bool_(False))
            T = rt[-1]
            if np.isfinite(T) and T > 0.0 and to_quantum(rv, rt, steps.quantum)[2] < best_d:
                rv2, rt2, d2, ok, _ = _reading(geom, phys, steps, task, (rs, rv, rt))
                if ok:
                    best_s, best_v, best_t, best_d = rs, rv2, rt2, d2
                    better = True
                    settled = settled or kind == SWEEPS
        if settled and not better:
            break
    return best_s, best_v, best_t, best_d


@nb.njit(cache=True, inline="always")
def safety_net(rows, geom, phys, steps, task, law, dur, reading, kind, left):
    """The final law (s, v, t) of the task's rows (stretched, lasting ``dur``; ``kind``:
    shape's; ``left``: JCON's windows left on it), read at its output samples as the
    output check reads the tangential jerk (sampled_jerk.py). Where it exceeds the limit
    and JCON left no windows, the law slowed around the samples that read over (_warp)
    if that costs at most STRETCH_TAKEN_UP_TO; otherwise the fastest of the candidates
    that read within it: the law slowed uniformly (_stretched), or, with windows left,
    around those samples, AREST + JCON again at a lower jerk
    (RESHAPE_JERK; kept only if the planner's check of speed, acceleration and tensions
    passes too), and the secondary technique's jerk-limited S-curve (within every limit
    by construction) at the limit or lower (FALLBACK_JERK: the first that reads within).
    A law that is the S-curve in place of JCON's windows gets the re-plans even where it
    reads within.
    ``reading``: (the law's samples read above the limit by ``checked``, or -1: not read;
    its worst reading; the times of the first and last of those samples). Returns
    (s, v, t, duration, samples still over, fell back)."""
    js, jv, jt = law
    if not phys.jerk < np.inf:
        return js, jv, jt, dur, 0, False
    limit = phys.jerk * (1.0 + SAMPLED_JERK_TOL)
    a = task.a
    b = task.b
    over, worst, span = reading
    if over < 0:
        over, worst, span = jerk_reading(geom, a, b, law, steps.quantum, limit)
    if over == 0:
        if kind != SCURVE_FOR_WINDOWS:
            return js, jv, jt, dur, 0, False
        # the S-curve in place of the windows (up to a second more on a short move)
        best = _best_reshape(rows, geom, phys, steps, task, dur, (js, jv, jt, dur))
        return best[0], best[1], best[2], best[3], 0, best[3] < dur
    cap = (1.0 + STRETCH_TAKEN_UP_TO) * dur
    ws, wv, wt, wd = js, jv, jt, np.inf
    sv, st, sd = jv, jt, np.inf
    # without JCON's windows the warp first (taken within cap), with them the stretch
    # first, which the warp must beat (a kink JCON left is one a re-plan may remove); one
    # call of each, as each is inlined with the whole check at every call
    for stage in range(2):
        if (stage == 0) == (left == 0):
            if kind != SCURVE_FOR_WINDOWS:
                ws, wv, wt, wd = _warp(geom, phys, steps, task, law, worst, span,
                                       cap if left == 0 else sd)
                if left == 0 and wd < np.inf:
                    return ws, wv, wt, wd, 0, True
        else:
            sv, st, sd = _stretched(geom, phys, steps, task, law, worst)
    best = (js, sv, st, sd) if sd <= wd else (ws, wv, wt, wd)
    if sd <= cap and kind != SCURVE_FOR_WINDOWS:
        return best[0], best[1], best[2], best[3], 0, True
    best_s, best_v, best_t, best_d = _best_reshape(rows, geom, phys, steps, task, dur, best)
    L = geom.s[b - 1] - geom.s[a]
    for f in FALLBACK_JERK:
        ss, sv, st = secondary(rows.A, rows.B, rows.C, rows.Q, rows.R, a, b, L, task.env,
                               phys.jerk * f)
        if len(ss) < 2:
            break
        sv2, st2, d2 = to_quantum(sv, st, steps.quantum)
        if d2 >= best_d:
            break       # a lower jerk is slower still
        if jerk_reading(geom, a, b, (ss, sv2, st2), steps.quantum, limit)[0] == 0:
            best_s, best_v, best_t, best_d = ss, sv2, st2, d2
            break
    if best_d < np.inf:
        return best_s, best_v, best_t, best_d, 0, True
    return js, jv, jt, dur, over, False
