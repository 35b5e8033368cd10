"""The planner's check of a subpath's output law and its safety net: the profile
stretched to whole quanta (``to_quantum``), read at its samples for speed, acceleration,
tension (verify.excess) and the tangential jerk as the output check reads it
(verify.sampled_jerk), and where the jerk reads above the limit the fastest candidate
that reads within it."""
from __future__ import annotations

import numba as nb
import numpy as np

from .jcon import secondary
from .shape import shape
from .sampled_jerk import SAMPLED_JERK_TOL
from .verify import excess, output_check, sampled_jerk

# the safety net's candidates, fastest first: AREST and JCON again at these fractions of
# the jerk limit (near rest on a curl of the path the check's |p'''| holds curvature
# terms that grow with the jerk squared), then the S-curve at these
RESHAPE_JERK = (0.8, 0.6, 0.45, 0.3, 0.2)
FALLBACK_JERK = (1.0, 0.7, 0.5, 0.35, 0.25, 0.15, 0.1)
# each reshape re-plans the whole subpath: on one longer than this (s) only the first is
# tried before the S-curves (on a 34 s subpath the other four cost 0.8 s and all failed)
RESHAPE_ALL_UP_TO_S = 5.0
# a lower jerk is not always slower (JCON's windows, and its hand-over to the S-curve,
# differ from one jerk to the next), so the candidates go on past a passing one; they stop
# once the best is the sweeps' and JCON's (not an S-curve) and the next does not beat it.
# On the shared prints that skips 15-32 % of the re-plans (0.5 % on benchy arcs) for at
# most 0.02 % of a print's time (the vase's; trying every candidate, the other prints lose
# at most 0.004 %)


@nb.njit(cache=True, inline="always")
def to_quantum(jv, jt, quantum):
    """The profile (v, knot times) stretched to a whole number of quanta: (v, t, duration)."""
    T = jt[-1]
    steps = max(1, int(np.ceil(T / quantum - 1e-9)))
    k = T / (steps * quantum)
    return jv * k, jt / k, steps * quantum


@nb.njit(cache=True, inline="always")
def jerk_reading(geom, a, b, law, quantum, limit):
    """Output samples (every ``quantum``) of ``law`` (s, v, t) whose tangential jerk reads
    above ``limit`` (verify.sampled_jerk)."""
    s, v, t = law
    _, over = sampled_jerk(geom.points, geom.u, geom.s, geom.d2u, a, b, t, s, v, quantum, limit)
    return over


@nb.njit(cache=True, inline="always")
def _excess_at(geom, phys, a, b, law, dt, limit):
    """(s of the samples every dt (with the jerk read: those exceeding a limit), their
    excess over speed, acceleration or tension, the samples reading above the jerk
    ``limit`` or -1 if not read)."""
    s, v, t = law
    if limit > -np.inf:
        return output_check(geom.points, geom.u, geom.s, geom.d2u, a, b, t, s, v, dt,
                            phys.anchors, phys.gravity, phys.tau_min, phys.tau_max, phys.amax,
                            phys.vmax, phys.check_tol, limit)
    ss, ex = excess(geom.points, geom.u, geom.s, geom.d2u, a, b, t, s, v, dt, phys.anchors,
                    phys.gravity, phys.tau_min, phys.tau_max, phys.amax, phys.vmax, phys.check_tol)
    return ss, ex, -1


@nb.njit(cache=True, inline="always")
def checked(geom, phys, steps, a, b, js, jv, jt):
    """The output profile of (js, jv, jt), stretched to whole quanta, checked by the
    planner: (v, t, duration, s of the samples exceeding speed, acceleration or tension,
    samples whose tangential jerk reads above the limit (with SAMPLED_JERK_TOL) or -1 if
    not read). The check samples at the planner step; where that is the quantum (the
    output period) one evaluation of the samples also gives the jerk reading."""
    sv, st, dur = to_quantum(jv, jt, steps.quantum)
    one_pass = abs(steps.quantum - steps.dt) <= 1e-12 * steps.dt
    limit = phys.jerk * (1.0 + SAMPLED_JERK_TOL) if one_pass else -np.inf
    ss, ex, over = _excess_at(geom, phys, a, b, (js, sv, st), steps.dt, limit)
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


@nb.njit(cache=True, inline="always")
def _best_reshape(rows, geom, phys, steps, task, dur):
    """The fastest of AREST + JCON again at RESHAPE_JERK fractions of the limit whose
    output reads within the jerk limit and passes the planner's check, the candidates
    tried until the rule above stops them: (s, v, t, duration) (duration inf: none)."""
    limit = phys.jerk * (1.0 + SAMPLED_JERK_TOL)
    best_s = np.zeros(0)
    best_v = best_s
    best_t = best_s
    best_d = np.inf
    settled = False         # the best is the sweeps' and JCON's
    for q, f in enumerate(RESHAPE_JERK):
        if q > 0 and dur > RESHAPE_ALL_UP_TO_S:
            break
        # np.bool_: a literal False would compile shape a second time
        rs, rv, rt, _, _, _, scurve = shape(rows, geom.s, task, phys.jerk * f, steps,
                                            np.bool_(False))
        better = False
        T = rt[-1]
        if np.isfinite(T) and T > 0.0 and to_quantum(rv, rt, steps.quantum)[2] < best_d:
            rv2, rt2, d2, bad_s, o2 = checked(geom, phys, steps, task.a, task.b, rs, rv, rt)
            if o2 < 0:
                o2 = jerk_reading(geom, task.a, task.b, (rs, rv2, rt2), steps.quantum, limit)
            if o2 == 0 and len(bad_s) == 0:
                best_s, best_v, best_t, best_d = rs, rv2, rt2, d2
                better = True
                settled = settled or not scurve
        if settled and not better:
            break
    return best_s, best_v, best_t, best_d


@nb.njit(cache=True, inline="always")
def safety_net(rows, geom, phys, steps, task, law, dur, over):
    """The final law (s, v, t) of the task's rows (stretched, lasting ``dur``), read at its
    output samples as the output check reads the tangential jerk (sampled_jerk.py). Where
    it exceeds the limit, the fastest of the candidates that read within it: AREST + JCON
    again at a lower jerk (RESHAPE_JERK; kept only if the planner's check of speed,
    acceleration and tensions passes too), and the secondary technique's jerk-limited
    S-curve (within every limit by construction) at the limit or lower (FALLBACK_JERK: the
    first that reads within). ``over``: the law's samples read above the limit by
    ``checked``, or -1 (not read). Returns (s, v, t, duration, samples still over, fell
    back)."""
    js, jv, jt = law
    if not phys.jerk < np.inf:
        return js, jv, jt, dur, 0, False
    limit = phys.jerk * (1.0 + SAMPLED_JERK_TOL)
    a = task.a
    b = task.b
    if over < 0:
        over = jerk_reading(geom, a, b, law, steps.quantum, limit)
    if over == 0:
        return js, jv, jt, dur, 0, False
    best_s, best_v, best_t, best_d = _best_reshape(rows, geom, phys, steps, task, dur)
    L = geom.s[b - 1] - geom.s[a]
    for f in FALLBACK_JERK:
        ss, sv, st = secondary(rows.A, rows.B, rows.C, rows.Q, rows.R, a, b, L, task.env,
                               phys.jerk * f)
        if len(ss) < 2:
            break
        sv2, st2, d2 = to_quantum(sv, st, steps.quantum)
        if d2 >= best_d:
            break       # a lower jerk is slower still
        if jerk_reading(geom, a, b, (ss, sv2, st2), steps.quantum, limit) == 0:
            best_s, best_v, best_t, best_d = ss, sv2, st2, d2
            break
    if best_d < np.inf:
        return best_s, best_v, best_t, best_d, 0, True
    return js, jv, jt, dur, over, False

