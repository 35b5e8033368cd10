"""JCON (jcon.py, paper 2.5): spreading tangential jerk with the eq. 40 cubics.

The input is what AREST hands over on a straight line: a start from rest ramping the
acceleration at the jerk limit up to a_max, then a kink (the acceleration drops to 0 within
one step where v_max is reached), a cruise, a second kink (braking at -a_max begins at
once) and a jerk-limited stop; when v_max is not reached, one kink from +a_max to -a_max.
Sampled every 1 ms, a kink is a third difference of about a_max / dt = 2000-4000 m/s^3.
JCON must return a profile that

* starts and ends at rest and covers the same distance (to 1 nm, the output's resolution);
* is nowhere faster than its input (x = v^2 linear in s between knots, the profiles'
  convention), compared at the input's and the output's knots and on the output's 1 ms
  samples, to the slack JCON itself allows when it accepts a window as "at or below the
  old speed" (jcon._try_window): 1e-5 relative + 1 um/s;
* takes no less time than its input, nor than the analytic jerk-limited minimum
  (``scurve_min_time``, as in test_planner.py);
* when it reports no unresolved window, has a tangential jerk (third differences of s at
  1 ms, stretched to a whole number of steps as the planner does, with the rest before and
  after) within the limit plus JCON's own 5 % tolerance; and any sample above that is
  reported as unresolved.

With no jerk limit it changes nothing.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cdpr_slice2traj.mtts import timelaw
from cdpr_slice2traj.mtts.jcon import jcon
from cdpr_slice2traj.mtts.profile import duration_s, interp_x
from analytic import scurve_min_time

DT = 0.001
JCON_TOL = 0.05           # jcon()'s default tolerance on the third differences
SPEED_TOL_REL, SPEED_TOL_ABS = 1e-5, 1e-6
DIST_TOL = 1e-9
KNOT_DT = 1e-4            # input knots every 0.1 ms: the profile convention (constant s''
                          # between knots) then represents the jerk ramps to 0.1 %


def integrate(pieces, dt=KNOT_DT):
    """Knots every dt (and at the end) of a motion from rest given as pieces
    (duration, acceleration at the start of the piece, jerk); also the end distance and
    the duration."""
    t_end = np.cumsum([p[0] for p in pieces])
    T = t_end[-1]
    t = np.arange(0.0, T, dt)
    t = np.r_[t, T] if T - t[-1] > 1e-12 else t
    s = np.zeros(len(t))
    v = np.zeros(len(t))
    s0 = v0 = t0 = 0.0
    for (d, a0, j), t1 in zip(pieces, t_end):
        m = (t >= t0 - 1e-15) & (t <= t1 + 1e-15)
        tau = t[m] - t0
        s[m] = s0 + v0 * tau + a0 * tau ** 2 / 2 + j * tau ** 3 / 6
        v[m] = v0 + a0 * tau + j * tau ** 2 / 2
        s0, v0, t0 = s0 + v0 * d + a0 * d * d / 2 + j * d ** 3 / 6, v0 + a0 * d + j * d * d / 2, t1
    v[-1] = 0.0
    return s, np.maximum(v, 0.0), s0, T


def arest_like(L, vmax, amax, jmax):
    """Jerk-limited start and stop, kinks where the acceleration meets v_max (or turns)."""
    t1 = amax / jmax
    v1 = amax * t1 / 2                          # speed after the jerk ramp
    d1 = jmax * t1 ** 3 / 6

    def accel_dist(vp):                         # ramp, then a_max up to vp
        t2 = (vp - v1) / amax
        return d1 + v1 * t2 + amax * t2 * t2 / 2, t2

    vp = vmax
    if 2 * accel_dist(vmax)[0] > L:             # v_max not reached: peak where they meet
        lo, hi = v1, vmax
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if 2 * accel_dist(mid)[0] <= L else (lo, mid)
        vp = lo
    da, t2 = accel_dist(vp)
    assert t2 >= 0.0, "a_max must be reached for this input"
    cruise = (L - 2 * da) / vp
    pieces = [(t1, 0.0, jmax), (t2, amax, 0.0)]
    if cruise > 1e-12:
        pieces.append((cruise, 0.0, 0.0))
    pieces += [(t2, -amax, 0.0), (t1, -amax, jmax)]
    s, v, end, T = integrate(pieces)
    assert end == pytest.approx(L, abs=1e-12)
    s[-1] = L
    return s, v, T




def output_jerk(s, v, dt=DT, pad=3):
    """|third differences| / dt^3 of the profile stretched to whole steps and sampled
    every dt, with ``pad`` samples at rest before and after (the output holds the ends)."""
    T = duration_s(s, v)
    n = max(1, math.ceil(T / dt - 1e-9))
    ss, _, _, _ = timelaw.sample(timelaw.time_law(s, v * (T / (n * dt))), np.arange(n + 1) * dt)
    ss = np.r_[np.full(pad, ss[0]), ss, np.full(pad, ss[-1])]
    return np.abs(np.diff(ss, 3)) / dt ** 3


# JCON has only the paper's primary (cubic) technique: a kink with the acceleration
# already ramping at the full jerk limit on both sides is reported, not fixed (the
# secondary technique of the paper's Fig. 9 is not implemented yet)
CASES = [(0.6, 0.5, 2.0, 10.0), (0.6, 0.5, 2.0, 50.0), (0.1, 2.0, 4.0, 50.0),
         (1.0, 2.0, 4.0, 50.0), (0.3, 2.0, 4.0, 50.0)]
CASES_RESOLVED = CASES     # the first case needed the secondary technique until JCON's first window
                          # spanned the stencil that read the kink (jcon._find_window)


@pytest.mark.parametrize("L, vmax, amax, jmax", CASES)
def test_the_input_has_kinks_and_jerk_limited_ends(L, vmax, amax, jmax):
    s, v, T = arest_like(L, vmax, amax, jmax)
    j3 = output_jerk(s, v)
    assert j3.max() > 20 * jmax                         # the kinks
    n = int(amax / jmax / DT)                           # the start: the jerk ramp
    assert j3[:n].max() <= jmax * (1 + 1e-2)
    assert j3[-n:].max() <= jmax * (1 + 1e-2)
    assert duration_s(s, v) == pytest.approx(T, rel=1e-3)
    # faster than the jerk-limited optimum (the kinks are infinite jerk)
    assert T < scurve_min_time(L, vmax, amax, jmax)


@pytest.mark.parametrize("L, vmax, amax, jmax", CASES)
def test_jcon_output_is_rest_to_rest_over_the_same_distance(L, vmax, amax, jmax):
    s, v, _ = arest_like(L, vmax, amax, jmax)
    js, jv, _ = jcon(s, v, DT, jmax)
    assert js[0] == 0.0 and jv[0] == 0.0 and jv[-1] == 0.0
    assert np.all(np.diff(js) > 0) and np.all(jv >= 0.0)
    assert abs(js[-1] - L) <= DIST_TOL, f"ends {L - js[-1]:.3g} m short of {L} m"


@pytest.mark.parametrize("L, vmax, amax, jmax", CASES)
def test_jcon_is_never_faster_than_its_input(L, vmax, amax, jmax):
    s, v, _ = arest_like(L, vmax, amax, jmax)
    js, jv, _ = jcon(s, v, DT, jmax)
    allowed = np.sqrt(interp_x(s, v, np.clip(js, 0.0, L)))
    assert np.all(jv <= allowed * (1 + SPEED_TOL_REL) + SPEED_TOL_ABS), float(np.max(jv - allowed))
    back = np.sqrt(interp_x(js, jv, np.clip(s, 0.0, js[-1])))
    assert np.all(back <= v * (1 + SPEED_TOL_REL) + SPEED_TOL_ABS), float(np.max(back - v))
    ss, sd, _, _ = timelaw.sample(timelaw.time_law(js, jv), np.arange(0.0, duration_s(js, jv), DT))
    allowed = np.sqrt(interp_x(s, v, np.clip(ss, 0.0, L)))
    assert np.all(sd <= allowed * (1 + SPEED_TOL_REL) + SPEED_TOL_ABS), float(np.max(sd - allowed))


@pytest.mark.parametrize("L, vmax, amax, jmax", CASES_RESOLVED)
def test_jcon_is_no_faster_than_the_jerk_limited_optimum(L, vmax, amax, jmax):
    s, v, _ = arest_like(L, vmax, amax, jmax)
    js, jv, _ = jcon(s, v, DT, jmax)
    T = duration_s(js, jv)
    assert T >= duration_s(s, v) * (1 - 1e-12)
    assert T >= scurve_min_time(L, vmax, amax, jmax) * (1 - 1e-6)


@pytest.mark.parametrize("L, vmax, amax, jmax", CASES)
def test_jcon_leaves_no_unreported_jerk(L, vmax, amax, jmax):
    s, v, _ = arest_like(L, vmax, amax, jmax)
    js, jv, unresolved = jcon(s, v, DT, jmax)
    j3 = output_jerk(js, jv)
    over = j3 > jmax * (1 + JCON_TOL)
    assert unresolved >= 0
    assert not over.any() or unresolved > 0, (
        f"{int(over.sum())} samples over {jmax * (1 + JCON_TOL):g} m/s^3 (max {j3.max():.1f}), "
        f"none reported")


@pytest.mark.parametrize("L, vmax, amax, jmax", CASES_RESOLVED)
def test_jcon_resolves_the_kinks_of_a_straight_line(L, vmax, amax, jmax):
    """Two kinks on a straight line with room around them: JCON should fix both."""
    s, v, _ = arest_like(L, vmax, amax, jmax)
    js, jv, unresolved = jcon(s, v, DT, jmax)
    j3 = output_jerk(js, jv)
    assert unresolved == 0
    assert j3.max() <= jmax * (1 + JCON_TOL), (float(j3.max()), int(np.sum(j3 > jmax * (1 + JCON_TOL))))


def test_no_jerk_limit_changes_nothing():
    s, v, _ = arest_like(0.6, 0.5, 2.0, 10.0)
    js, jv, unresolved = jcon(s, v, DT, None)
    assert unresolved == 0
    assert np.array_equal(js, s) and np.array_equal(jv, v)
