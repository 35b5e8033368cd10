"""The MTTS driver: every subpath of a chunk in one compiled loop, stage by stage.

Per subpath (rows a:b, from rest to rest, independent of the others), on the VCON
envelope and the ACON curve made for the whole chunk (planner.py):

1. ``shape.shape``: AREST's sweeps under the ACON ceiling, JCON's windows, the secondary
   technique where it wins (secondary.py);
2. ``safety_net.checked``: the planner's check of the output law (stretched to whole
   quanta) for speed, acceleration and tension; where it finds an excess the envelope
   is lowered there, ACON redone on the subpath and step 1 repeated (``_repaired``, up to
   ``steps.repair_rounds`` times);
3. ``safety_net.to_quantum``: the duration rounded up to whole quanta (a uniformly slower
   law keeps every tension limit: the tension set is convex and contains rest);
4. ``safety_net.safety_net``: the output samples' tangential jerk reading, and a slower
   candidate where it reads above the limit.

With ``record`` the loop also keeps each subpath's AREST curve (the stage curves of
``Plan.stages``); the laws are the same with and without it.

The loop's thin layers (``_plan_one``; shape.shape and shape.arest; the safety net's
checks and readings; verify's entry points) are ``inline="always"``: numba links each
compiled callee into its caller's module and optimizes and emits that module again, so
every layer that is a kernel of its own compiles the whole planner below it once more.
Inlined, they add no module: a first run compiles 11 % less (the arithmetic, and so every
law, is bit for bit the same).
"""
from __future__ import annotations

import numba as nb
import numpy as np
from numba.typed import List

from .acon import acon_one
from .kernel_args import Task
from .safety_net import checked, safety_net, to_quantum
from .shape import lifted, shape
from .vcon import _neighbour_min

# a repair caps the envelope at this fraction of the planned x = v^2 within this reach (m)
# of each spot the check found
REPAIR_FACTOR = 0.9
REPAIR_REACH_M = 0.01


@nb.njit(cache=True)
def _lower_near(s, env, bad_s, factor, current, reach):
    """The envelope env (K,) capped at ``factor`` x the planned x ``current`` (K,) within
    ``reach`` m of the positions bad_s; near rest (x <= 1e-4) it is left (AREST shapes the
    ends), and never below a fifth of itself."""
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
def _repaired(rows, s_all, task, js, jv, bad_s):
    """The task with its envelope lowered near the excesses bad_s of the profile (js, jv)
    and its ceiling made again (ACON on the lowered envelope, which keeps it one that can
    always be braked from). The task's envelope must be the subpath's own copy: it is
    lowered in place."""
    a = task.a
    b = task.b
    env = task.env
    s = s_all[a:b]
    cur = np.empty(b - a)
    xq = np.interp(s, js, jv * jv)
    for i in range(b - a):
        cur[i] = min(env[a + i], xq[i])
    lowered = _lower_near(s, env[a:b], bad_s, REPAIR_FACTOR, cur, REPAIR_REACH_M)
    env[a:b] = _neighbour_min(lowered, np.array([0, b - a], np.int64))
    return Task(a, b, env, lifted(acon_one(rows, env, s_all, a, b), env[a:b]))


@nb.njit(cache=True, inline="always")
def _plan_one(rows, geom, phys, steps, task, record):
    """Steps 1-4 on one subpath: (s, v, t of its law, duration (-1: none finite),
    JCON windows left (the samples read within the jerk limit there), samples still
    reading above it, repairs, fell back, AREST's s, v)."""
    js, jv, jt, left, ms, mv, kind = shape(rows, geom.s, task, phys.jerk, steps, record)
    over = -1
    worst = 0.0
    span = (np.inf, -np.inf)
    repairs = 0
    # the chunk's envelope is copied only when a repair lowers it (a copy per subpath
    # would move the whole chunk's array 10^4 times)
    own_env = False
    for _ in range(steps.repair_rounds):
        T = jt[-1]
        if not np.isfinite(T) or T <= 0.0:
            break
        _, _, _, bad_s, over, worst, span = checked(geom, phys, steps, task.a, task.b, js, jv,
                                                    jt)
        if len(bad_s) == 0:
            break
        over = -1
        if not own_env:
            task = Task(task.a, task.b, task.env.copy(), task.ceiling)
            own_env = True
        task = _repaired(rows, geom.s, task, js, jv, bad_s)
        js, jv, jt, left, ms, mv, kind = shape(rows, geom.s, task, phys.jerk, steps, record)
        repairs += 1
    T = jt[-1]
    if not np.isfinite(T) or T <= 0.0:
        return js, jv, jt, -1.0, left, 0, repairs, False, ms, mv
    sv, st, dur = to_quantum(jv, jt, steps.quantum)
    fs, fv, ft, dur, over, fell = safety_net(rows, geom, phys, steps, task, (js, sv, st), dur,
                                             (over, worst, span), kind, left)
    # a law the net replaced has no windows; one still over counts its samples
    windows = 0 if fell or over > 0 else left
    return fs, fv, ft, dur, windows, over, repairs, fell, ms, mv


@nb.njit(cache=True)
def plan_all(rows, geom, phys, steps, offsets, x_env, x_ceil, record):
    """Final laws of every subpath (offsets (S + 1,) into the chunk's M points) on the
    envelope x_env (M,) under the ACON curve x_ceil (M,): (s, v, t, offsets: ragged laws;
    durations (S,) (-1: none finite), JCON windows left where the samples read within
    the jerk limit, samples still reading above it, repairs, subpaths the safety net
    replaced, AREST's s, v and their offsets (empty unless ``record``))."""
    n_sub = len(offsets) - 1
    out_s, out_v, out_t = List(), List(), List()
    rec_s, rec_v = List(), List()
    durations = np.zeros(n_sub)
    windows_left = 0
    jerk_over = 0
    repaired = 0
    fallbacks = 0
    for j in range(n_sub):
        a = offsets[j]
        b = offsets[j + 1]
        task = Task(a, b, x_env, lifted(x_ceil[a:b], x_env[a:b]))
        fs, fv, ft, dur, left, over, repairs, fell, ms, mv = _plan_one(rows, geom, phys, steps,
                                                                      task, record)
        windows_left += left
        jerk_over += over
        repaired += repairs
        fallbacks += 1 if fell else 0
        durations[j] = dur
        out_s.append(fs)
        out_v.append(fv)
        out_t.append(ft)
        if record:
            rec_s.append(ms)
            rec_v.append(mv)
    prof_s, prof_off = _flatten(out_s)
    prof_v, _ = _flatten(out_v)
    prof_t, _ = _flatten(out_t)
    arest_s, arest_off = _flatten(rec_s)
    arest_v, _ = _flatten(rec_v)
    return (prof_s, prof_v, prof_t, prof_off, durations, windows_left, jerk_over, repaired,
            fallbacks, arest_s, arest_v, arest_off)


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
