"""AREST (arest.py, paper 2.4): the sweeps from and to rest in time, and the AREST stage of
the planner (``plan.stages[j]["arest"]``).

* every AREST curve starts at rest at s = 0 and ends at rest at s = L, s increasing, v >= 0;
* no motion from rest is faster than the hardest acceleration the limits allow: with
  tangential jerk <= j and |s''| <= a, after a distance d from rest
      v_up(d) = j t^2 / 2 with d = j t^3 / 6            while t <= a / j,
      then v1 + a tau with d = s1 + v1 tau + a tau^2 / 2 (s1 = a^3 / 6 j^2, v1 = a^2 / 2 j),
  and (time reversal) no motion can be faster than v_up(L - s) before stopping at L;
* on a straight line without a jerk limit, the sweeps give the trapezoid: duration
  L / v + v / a.
"""
from __future__ import annotations

import numpy as np
import pytest

from cdpr_slice2traj.mtts import arest
from cdpr_slice2traj.mtts.bounds import build_bounds
from cdpr_slice2traj.mtts.geometry import fit_geometry
from cdpr_slice2traj.mtts.jcon import jcon
from cdpr_slice2traj.mtts.profile import duration_s

DT = 0.001
LAVAL = {"speed_mps": 2.0, "accel_mps2": 4.0, "tangential_jerk_mps3": 50.0,
         "tension_min_npkg": 2.0, "tension_max_npkg": 8.0}


def v_up(d, a, j=None):
    """Fastest speed a distance d from rest under |s''| <= a and |s'''| <= j."""
    d = np.maximum(np.asarray(d, float), 0.0)
    if j is None:
        return np.sqrt(2.0 * a * d)
    t1 = a / j
    s1, v1 = j * t1 ** 3 / 6.0, j * t1 ** 2 / 2.0
    early = j * np.cbrt(6.0 * np.minimum(d, s1) / j) ** 2 / 2.0
    tau = (-v1 + np.sqrt(v1 * v1 + 2.0 * a * np.maximum(d - s1, 0.0))) / a
    return np.where(d <= s1, early, v1 + a * tau)


def line_bounds(helpers, limits, L=0.6):
    cfg = helpers.make_config(limits)
    sub = helpers.subpaths_of([(-L / 2, 0.0, 5.0), (L / 2, 0.0, 5.0)], cfg)
    g = fit_geometry(sub.points_m, sub.offsets)
    return build_bounds(g, sub.speed_cap_mps, cfg), g.s_m


def assert_rest_to_rest(s, v, L):
    assert s[0] == 0.0 and s[-1] == pytest.approx(L, abs=1e-9)
    assert v[0] == 0.0 and v[-1] == 0.0
    assert np.all(np.diff(s) > 0) and np.all(v >= 0.0) and np.all(np.isfinite(v))


# ------------------------------------------------------------------------- the sweeps

def test_sweeps_on_a_straight_line_give_the_trapezoid(helpers):
    L, vmax, amax = 0.6, 0.5, 2.0
    bd, s = line_bounds(helpers, {"speed_mps": vmax, "accel_mps2": amax}, L)
    n = len(s)
    es, ev, tail = arest.end_curve(bd, s, 0, n, s, np.full(n, vmax), DT, None)
    assert ev[-1] == 0.0 and es[-1] == pytest.approx(L, abs=1e-12)
    # the stop: v = sqrt(2 a (L - s)) up to the ceiling, never faster
    assert np.all(ev <= np.minimum(vmax, v_up(L - es, amax)) * (1 + 1e-9) + 1e-12)
    assert tail == pytest.approx(L - vmax ** 2 / (2 * amax), abs=2 * vmax * DT)
    fs, fv = arest.forward_curve(bd, s, 0, n, es, ev, DT, None, splice_from_s=tail)
    assert_rest_to_rest(fs, fv, L)
    assert np.all(fv <= np.minimum(vmax, np.minimum(v_up(fs, amax), v_up(L - fs, amax)))
                  * (1 + 1e-9) + 1e-12)
    # time-optimal: L / v + v / a = 1.45 s (exactly: without a jerk limit the
    # acceleration jumps to its limit at the first knot)
    assert duration_s(fs, fv) == pytest.approx(L / vmax + vmax / amax, rel=1e-9)
    assert duration_s(fs, fv) >= (L / vmax + vmax / amax) * (1 - 1e-9)


def test_jerk_limited_sweeps_never_beat_the_jerk_limited_start(helpers):
    L, vmax, amax, jmax = 0.6, 0.5, 2.0, 10.0
    bd, s = line_bounds(helpers, {"speed_mps": vmax, "accel_mps2": amax,
                                  "tangential_jerk_mps3": jmax}, L)
    n = len(s)
    es, ev, tail = arest.end_curve(bd, s, 0, n, s, np.full(n, vmax), DT, jmax)
    assert ev[-1] == 0.0
    assert np.all(ev <= v_up(L - es, amax, jmax) * (1 + 1e-6) + 1e-9)
    fs, fv = arest.forward_curve(bd, s, 0, n, es, ev, DT, jmax, splice_from_s=tail)
    assert_rest_to_rest(fs, fv, L)
    bound = np.minimum(vmax, np.minimum(v_up(fs, amax, jmax), v_up(L - fs, amax, jmax)))
    assert np.all(fv <= bound * (1 + 1e-6) + 1e-9), float(np.max(fv - bound))
    # it does accelerate: the speed limit is reached
    assert fv.max() >= vmax * (1 - 1e-3)


# ------------------------------------------------------------------------- the planner's stage

def stage_cases(helpers):
    c = np.array([0.0, -0.9, 5.0])
    return {
        "line": ([(-0.3, 0.0, 5.0), (0.3, 0.0, 5.0)], False),
        "vertical": ([(0.0, -1.2, 4.5), (0.0, -1.2, 5.5)], False),
        "circle": (helpers.circle_arc(c, 0.2, 300.0), True),
        "L-corner": ([(0.0, 0.0, 4.5), (0.1, 0.0, 4.5), (0.1, 0.1, 4.6)], False),
    }


@pytest.mark.parametrize("case", ["line", "vertical", "circle", "L-corner"])
def test_arest_stage_starts_and_ends_at_rest(helpers, case):
    pts, exact = stage_cases(helpers)[case]
    cfg = helpers.make_config(LAVAL)
    plan = helpers.plan_points(pts, cfg, exact=exact)
    # the planner follows the spline through the points: its arc length, not the polyline's
    off = plan.geom.offsets
    lengths = plan.geom.s_m[off[1:] - 1]
    for j in range(plan.sub.n):
        s, v = plan.stages[j]["arest"]
        assert_rest_to_rest(s, v, lengths[j])
        # and no faster than the jerk- and acceleration-limited start and stop allow
        bound = np.minimum(v_up(s, 4.0, 50.0), v_up(lengths[j] - s, 4.0, 50.0))
        assert np.all(v <= bound * (1 + 1e-6) + 1e-9), (j, float(np.max(v - bound)))
        assert v.max() <= 2.0 * (1 + 1e-9)


@pytest.mark.parametrize("L", [1e-3, 1.5e-3, 2e-3])
def test_a_short_moves_sweeps_meet_on_a_kink_jcon_spreads(helpers, L):
    """On a short move the reverse sweep's stop is the forward sweep's ceiling, and its
    acceleration falls ahead of the forward sweep's ramp (both ramp at SWEEP_JERK_MARGIN
    of the limit). Caught up with at CATCH_UP_JERK of the limit, the forward sweep meets
    it on a kink that JCON's cubic windows spread; met at the sweep's own jerk, the
    acceleration stepped down between two ramps at that jerk, which no cubic window
    spreads (a cubic's jerk is linear in time), and 1 to 2 mm moves kept 2 excesses."""
    jmax = LAVAL["tangential_jerk_mps3"]
    bd, s = line_bounds(helpers, LAVAL, L)
    n = len(s)
    es, ev, tail = arest.end_curve(bd, s, 0, n, s, np.full(n, 2.0), DT, jmax)
    fs, fv = arest.forward_curve(bd, s, 0, n, es, ev, DT, jmax, splice_from_s=tail)
    assert_rest_to_rest(fs, fv, L)
    assert np.all(fv ** 2 <= np.interp(fs, es, ev ** 2) * (1 + 1e-9) + 1e-12)
    assert jcon(fs, fv, DT, jmax)[2] == 0


def test_a_ceiling_that_stops_falling_is_followed_without_coming_to_rest(helpers):
    """The ceiling falls (towards the start) at the acceleration limit from vmax to a slow
    stretch, where ending that braking at the jerk limit would take a^2 / 2j = 0.2 m/s of
    speed, more than the 0.05 m/s there: the end curve brakes early enough instead, so
    that it arrives at the slow stretch at its speed, and neither sweep comes to rest
    between the ends. Over the rise it is the jerk-limited acceleration out of the slow
    stretch: v = v0 + j t^2 / 2 after d = v0 t + j t^3 / 6 (RELEASE_JERK of the sweeps' jerk)."""
    L, vmax, amax, jmax, v0, s0 = 0.6, 0.5, 2.0, 10.0, 0.05, 0.3
    bd, s = line_bounds(helpers, {"speed_mps": vmax, "accel_mps2": amax,
                                  "tangential_jerk_mps3": jmax}, L)
    n = len(s)
    cs = np.linspace(0.0, L, 6001)
    cv = np.minimum(vmax, np.sqrt(v0 ** 2 + 2.0 * amax * np.maximum(cs - s0, 0.0)))
    es, ev, tail = arest.end_curve(bd, s, 0, n, cs, cv, DT, jmax)
    assert np.all(ev[1:-1] > 0.0)
    assert np.all(ev <= np.interp(es, cs, cv) * (1 + 1e-9) + 1e-12)
    flat = (es > 0.02) & (es < s0)
    assert np.all(ev[flat] >= 0.99 * v0)
    j = arest.RELEASE_JERK * arest.SWEEP_JERK_MARGIN * jmax
    t = np.linspace(0.0, 0.15, 3001)
    d, v_rise = v0 * t + j * t ** 3 / 6.0, v0 + j * t ** 2 / 2.0
    rise = (es > s0) & (es < s0 + d[-1]) & (ev < 0.95 * np.interp(es, cs, cv))
    assert rise.sum() > 20
    assert np.allclose(ev[rise], np.interp(es[rise] - s0, d, v_rise), rtol=0.02)
    fs, fv = arest.forward_curve(bd, s, 0, n, es, ev, DT, jmax, splice_from_s=tail)
    assert_rest_to_rest(fs, fv, L)
    assert np.all(fv[1:-1] > 0.0)
    assert np.all(fv[(fs > 0.02) & (fs < s0)] >= 0.98 * v0)


# ------------------------------------------------------------- the held acceleration

def _bisection(bd, s, a, b, i, s0, s1, v, acc, u_lo, u_hi, reverse):
    """_held_at_end's answer by its definition: HELD_STEPS halvings of [u_lo, u_hi], each
    midpoint read (held: the bound at the step's end speed is at or above it)."""
    for _ in range(arest.HELD_STEPS):
        mid = 0.5 * (u_lo + u_hi)
        ve = max(v + 0.5 * (acc + mid) * DT, 0.0)
        lo, hi = arest._step_interval(bd.A, bd.B, bd.C, bd.Q, bd.R, s, a, b, i, s0, s1, ve * ve)
        if mid <= (-lo if reverse else hi):
            u_lo = mid
        else:
            u_hi = mid
    return u_lo


@pytest.mark.parametrize("case", ["circle", "L-corner", "vertical"])
def test_the_held_acceleration_is_the_bisections_bit_for_bit(helpers, case):
    """_held_at_end reads the bound at a few points of a bracket around the root and the
    bisection's other midpoints not at all: its answer is the plain bisection's, bit for
    bit, at random steps (speed, acceleration, bracket) along the path, both directions."""
    pts, exact = stage_cases(helpers)[case]
    cfg = helpers.make_config(LAVAL)
    sub = helpers.subpaths_of(pts, cfg, exact=exact)
    g = fit_geometry(sub.points_m, sub.offsets)
    bd = build_bounds(g, sub.speed_cap_mps, cfg)
    s = g.s_m
    a, b = int(sub.offsets[0]), int(sub.offsets[1])
    rng = np.random.default_rng(7)
    reads = 0
    for _ in range(400):
        i = int(rng.integers(a, b - 1))
        s0 = s[i] + rng.uniform(0.0, 1.0) * (s[i + 1] - s[i])
        s1 = min(s0 + rng.uniform(0.0, 2e-3), s[b - 1])
        v, acc = rng.uniform(0.0, 0.6), rng.uniform(-4.0, 4.0)
        reverse = bool(rng.integers(2))
        u_hi = rng.uniform(-6.0, 20.0)
        ve = max(v + 0.5 * (acc + u_hi) * DT, 0.0)
        lo, hi = arest._step_interval(bd.A, bd.B, bd.C, bd.Q, bd.R, s, a, b, i, s0, s1, ve * ve)
        top = -lo if reverse else hi
        if not (np.isfinite(top) and top < u_hi):
            continue
        u_lo = top - rng.uniform(0.0, 0.2)
        got = arest._held_at_end(bd.A, bd.B, bd.C, bd.Q, bd.R, s, a, b, i, s0, s1, v, acc,
                                 u_lo, u_hi, top - u_hi, DT, reverse)
        assert got == _bisection(bd, s, a, b, i, s0, s1, v, acc, u_lo, u_hi, reverse)
        reads += 1
    assert reads > 100
