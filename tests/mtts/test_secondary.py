"""JCON's secondary technique (jcon.py, "the secondary technique"), against analytic answers.

* ``scurve(L, vmax, amax, jmax)``: the fastest rest-to-rest move over L under
  |s'| <= vmax, |s''| <= amax, |s'''| <= jmax is the symmetric 7-phase profile whose
  minimum time is ``scurve_min_time`` (tests/analytic.py) (the same closed form as test_planner.py):
  accelerating from rest to a peak speed vp takes T(vp) = vp / a + a / j if a is reached
  (vp j >= a^2), else 2 sqrt(vp / j), and covers vp T(vp) / 2; cruise if L >= vp T(v), else
  the peak vp < v solves vp T(vp) = L. Its knots are its phase ends with their times,
  whose last is that time (to 1e-12); it ends exactly at L, at rest, never above vmax;
  sampled through the output time law (timelaw.time_law with the knot times + sample) at
  1 kHz, at several sample phases, the acceleration is within amax and the third
  differences of s within jmax (+1e-6: the law is the constant-jerk pieces themselves).
* ``safe_limits``: on the bounds of a real subpath (built as the planner builds them:
  pathsplit -> fit_geometry -> build_bounds -> vcon), the returned a_max is such that the
  feasible u-interval (_bounds_kernels.u_interval) contains [-a_max, a_max] at every point
  and every x in [0, x_lim] (a grid), and no larger value is: at 1.01 a_max some (point, x)
  of the grid fails.
* ``secondary``: its profile keeps under those limits on its subpath and is the fastest of
  its x_lim fractions.
* The planner (pipeline, laval limits of configs/laval-3dof.yaml) on short straight moves
  and a tight U-turn: checked from the 1 kHz output positions alone by finite differences
  (speed and acceleration +2 %, tangential jerk as third differences of the sampled arc
  length +10 %, the tolerances of test_planner_e2e.py), the duration between the analytic
  jerk-limited minimum and 3x it, and no jerk excess left unresolved.
"""
from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest

from cdpr_slice2traj import pipeline
from cdpr_slice2traj.mtts import timelaw
from cdpr_slice2traj.mtts.intervals import u_interval
from cdpr_slice2traj.mtts.bounds import build_bounds
from cdpr_slice2traj.config import load_config
from cdpr_slice2traj.mtts.geometry import fit_geometry
from cdpr_slice2traj.mtts.kernel_args import rows_of
from cdpr_slice2traj.mtts.secondary import _fewest_steps, _unbeatable_secondary
from cdpr_slice2traj.mtts.jcon import (SCURVE_MARGIN, SECONDARY_MAX_SLOWDOWN,
                                  SECONDARY_SPEED_FRACTIONS, jcon, safe_limits, scurve, secondary)
from cdpr_slice2traj.mtts.pathsplit import pathsplit
from cdpr_slice2traj.mtts.profile import knot_times
from cdpr_slice2traj.types import Toolpaths
from cdpr_slice2traj.mtts.vcon import vcon
from analytic import scurve_min_time

ROOT = Path(__file__).resolve().parents[2]
DT = 0.001
RATE = 1000.0
CENTRE = np.array([0.0, 0.0, 4.5])          # inside the laval workspace (z down)
VMAX, AMAX, JMAX = 2.0, 4.0, 50.0           # configs/laval-3dof.yaml limits
REL_TOL, JERK_REL_TOL = 0.02, 0.10          # as test_planner_e2e.py / cdpr-plan check




def regime(L, v, a, j):
    """(vmax reached, amax reached) of the optimal rest-to-rest profile."""
    def phase_dist(vp):
        T = vp / a + a / j if vp * j >= a * a else 2.0 * math.sqrt(vp / j)
        return 0.5 * vp * T
    if 2.0 * phase_dist(v) <= L:
        return True, v * j >= a * a
    # peak vp < v; a is reached iff the distance at vp = a^2 / j is still below L / 2
    return False, 2.0 * phase_dist(a * a / j) <= L


def test_scurve_min_time_by_hand():
    assert scurve_min_time(0.6, 0.5, 2.0, 10.0) == pytest.approx(1.65, abs=1e-12)
    assert scurve_min_time(0.6, 0.5, 4.0, 10.0) == pytest.approx(1.2 + 2 * math.sqrt(0.05), abs=1e-12)
    # neither reached: four jerk ramps of tau, j tau^3 = L / 2
    assert scurve_min_time(1e-4, 2.0, 4.0, 50.0) == pytest.approx(4 * (1e-4 / 100.0) ** (1 / 3), rel=1e-9)
    # v not reached, a reached: vp solves vp (vp/a + a/j) = L
    L, a, j = 1.0, 4.0, 50.0
    vp = (-(a / j) + math.sqrt((a / j) ** 2 + 4 * L / a)) / (2 / a)
    assert scurve_min_time(L, 2.0, a, j) == pytest.approx(2 * (vp / a + a / j), rel=1e-9)


# (L, vmax, amax, jmax, vmax reached, amax reached)
SCURVE_CASES = [
    pytest.param(0.6, 0.5, 2.0, 10.0, True, True, id="v-reached-a-reached"),
    pytest.param(0.6, 0.5, 4.0, 10.0, True, False, id="v-reached-a-not"),
    pytest.param(0.3, 0.2, 4.0, 50.0, True, False, id="v-reached-a-not-laval"),
    pytest.param(1.0, 2.0, 4.0, 50.0, False, True, id="v-not-a-reached"),
    pytest.param(0.1, 2.0, 4.0, 50.0, False, True, id="v-not-a-reached-10cm"),
    pytest.param(0.05, 2.0, 4.0, 50.0, False, False, id="v-not-a-not-5cm"),
    pytest.param(0.01, 2.0, 4.0, 50.0, False, False, id="v-not-a-not-1cm"),
    pytest.param(1e-4, 2.0, 4.0, 50.0, False, False, id="v-not-a-not-0.1mm"),
]


@pytest.mark.parametrize("L, vmax, amax, jmax, v_hit, a_hit", SCURVE_CASES)
def test_scurve_case_regime(L, vmax, amax, jmax, v_hit, a_hit):
    assert regime(L, vmax, amax, jmax) == (v_hit, a_hit)


@pytest.mark.parametrize("L, vmax, amax, jmax, v_hit, a_hit", SCURVE_CASES)
def test_scurve_duration_is_the_analytic_minimum(L, vmax, amax, jmax, v_hit, a_hit):
    s, v, t = scurve(L, vmax, amax, jmax)
    want = scurve_min_time(L, vmax, amax, jmax)
    assert t[0] == 0.0 and np.all(np.diff(t) > 0.0) and len(t) <= 8
    assert t[-1] == pytest.approx(want, rel=1e-12), f"{t[-1]:.12f} s vs analytic {want:.12f} s"
    # on each piece the law's jerk is one of 0, +-jmax (the Hermite cubic is the piece)
    _, _, _, jk = timelaw.sample((t, s, v), 0.5 * (t[1:] + t[:-1]))
    assert np.all(np.isclose(np.abs(jk), jmax, rtol=1e-6) | (np.abs(jk) <= 1e-6 * jmax)), jk


@pytest.mark.parametrize("L, vmax, amax, jmax, v_hit, a_hit", SCURVE_CASES)
def test_scurve_ends_exactly_at_L(L, vmax, amax, jmax, v_hit, a_hit):
    s, _, _ = scurve(L, vmax, amax, jmax)
    assert s[0] == 0.0
    assert s[-1] == L, f"s[-1] - L = {s[-1] - L:.3g} m"


@pytest.mark.parametrize("L, vmax, amax, jmax, v_hit, a_hit", SCURVE_CASES)
def test_scurve_ends_and_speed(L, vmax, amax, jmax, v_hit, a_hit):
    s, v, _ = scurve(L, vmax, amax, jmax)
    assert s[-1] == pytest.approx(L, rel=1e-12)
    assert v[0] == 0.0 and v[-1] == 0.0
    assert np.all(np.diff(s) > 0.0) and np.all(v >= 0.0)
    assert v.max() <= vmax * (1 + 1e-12)
    if v_hit:
        assert v.max() == pytest.approx(vmax, rel=1e-9)
    else:
        assert v.max() < vmax * (1 - 1e-3)


@pytest.mark.parametrize("phase", [0.0, 0.0003, 0.0007])
@pytest.mark.parametrize("L, vmax, amax, jmax, v_hit, a_hit", SCURVE_CASES)
def test_scurve_sampled_limits(L, vmax, amax, jmax, v_hit, a_hit, phase):
    law = timelaw.time_law(*scurve(L, vmax, amax, jmax))
    T = float(law[0][-1])
    # samples at phase + k dt, with a few at rest before and after (clipped to the span)
    tq = phase + DT * np.arange(-4, int(math.ceil(T / DT)) + 5)
    ss, sd, sa, _ = timelaw.sample(law, tq)
    assert sd.max() <= vmax * (1 + 1e-9)
    assert np.abs(sa).max() <= amax * (1 + 1e-6), float(np.abs(sa).max())
    a2 = np.abs(np.diff(ss, 2)) / DT ** 2
    assert a2.max() <= amax * (1 + 1e-6), float(a2.max())
    j3 = np.abs(np.diff(ss, 3)) / DT ** 3
    assert j3.max() <= jmax * (1 + 1e-6), f"third differences {j3.max():.6f} > {jmax} m/s^3"
    if a_hit:
        assert np.abs(sa).max() >= amax * (1 - 1e-3)


# ------------------------------------------------------------------------- safe_limits

@pytest.fixture(scope="module")
def laval(helpers):
    return load_config(helpers.ROOT / "configs" / "laval-3dof.yaml")


def quarter_arc(r, n):
    th = np.linspace(0.0, math.pi / 2, n + 1)
    return CENTRE + np.c_[r * np.sin(th), r * (1 - np.cos(th)), np.zeros(n + 1)]


SUBPATHS = {
    "line-3mm": np.array([CENTRE - [1.5e-3, 0, 0], CENTRE + [1.5e-3, 0, 0]]),
    "arc-r5mm": quarter_arc(5e-3, 8),       # 11.25 deg steps: one subpath
    "vertical-10mm": np.array([CENTRE, CENTRE + [0, 0, 0.01]]),
}


def planner_bounds(points, cfg):
    """Subpath 0 of ``points`` as the planner sees it: (bounds, x_env, s, a, b)."""
    sub = pathsplit(Toolpaths.single(np.asarray(points, float)), math.radians(cfg.planner.beta_max_deg),
                    cfg.planner.segment_length_m)
    geom = fit_geometry(sub.points_m, sub.offsets)
    bd = build_bounds(geom, sub.speed_cap_mps, cfg)
    x_env, bad = vcon(bd, sub.offsets)
    assert not bad.any() and sub.n == 1
    return bd, x_env, geom.s_m, int(sub.offsets[0]), int(sub.offsets[1])


def intervals(bd, a, b, xs):
    """(lo, hi) arrays (b - a, len(xs)) of u_interval."""
    lo = np.empty((b - a, len(xs)))
    hi = np.empty_like(lo)
    for i in range(a, b):
        for q, x in enumerate(xs):
            lo[i - a, q], hi[i - a, q] = u_interval(bd.A, bd.B, bd.C, bd.Q, bd.R, i, float(x))
    return lo, hi


@pytest.mark.parametrize("frac", [0.98, 0.9, 0.5, 0.15])
@pytest.mark.parametrize("name", sorted(SUBPATHS))
def test_safe_limits_hold_everywhere_and_are_the_largest(laval, name, frac):
    bd, x_env, _, a, b = planner_bounds(SUBPATHS[name], laval)
    x_lim = frac * float(x_env[a:b].min())
    amax = safe_limits(bd.A, bd.B, bd.C, bd.Q, bd.R, a, b, x_lim)
    assert np.isfinite(amax)
    xs = np.linspace(0.0, x_lim, 41)
    lo, hi = intervals(bd, a, b, xs)
    # the grid includes both corners x = 0 and x_lim, where the minimum over x is
    # (hi concave, lo convex in x): the result is the grid's min of (hi, -lo)
    grid_min = float(np.minimum(hi, -lo).min())
    assert amax == pytest.approx(grid_min, rel=1e-12, abs=1e-12)
    if amax <= 0.0:
        # near the envelope the interval need not contain u = 0 (e.g. the tension rows on
        # an arc allow only braking at some point): no symmetric limit exists, and the
        # secondary technique skips this fraction (it requires amax > 1e-3)
        assert ((hi < 0.0) | (lo > 0.0)).any()
        return
    slack = 1e-12 * amax
    # contains [-amax, amax] at every point and x of the grid
    bad_hi = hi < amax - slack
    bad_lo = lo > -amax + slack
    assert not bad_hi.any() and not bad_lo.any(), (
        f"amax {amax:.6f}: min hi {hi.min():.6f}, max lo {lo.max():.6f}")
    # and no larger value does
    big = 1.01 * amax
    assert ((hi < big) | (lo > -big)).any(), (
        f"1.01 amax = {big:.6f} still allowed everywhere: min hi {hi.min():.6f}, "
        f"max lo {lo.max():.6f}")


@pytest.mark.parametrize("frac", [0.9, 0.5])
def test_safe_limits_on_the_arc_see_the_centripetal_acceleration(laval, frac):
    """On the 5 mm arc part of the 4 m/s^2 is centripetal: |u| <= sqrt(a_max^2 - (x kappa)^2)
    at the point and x where that is smallest (the tension rows may cut it further)."""
    bd, x_env, _, a, b = planner_bounds(SUBPATHS["arc-r5mm"], laval)
    x_lim = frac * float(x_env[a:b].min())
    amax = safe_limits(bd.A, bd.B, bd.C, bd.Q, bd.R, a, b, x_lim)
    kappa = np.sqrt(bd.Q[a:b, 2])          # |d2p/ds2| at the knots (|dp/ds| = 1)
    assert np.allclose(bd.Q[a:b, 0], 1.0, atol=1e-9)
    centripetal = float((x_lim * kappa).max())
    assert 0.0 < centripetal <= AMAX
    assert 0.0 < amax <= math.sqrt(AMAX ** 2 - centripetal ** 2) * (1 + 1e-9), (amax, centripetal)


@pytest.mark.parametrize("name", sorted(SUBPATHS))
def test_secondary_profile_keeps_under_the_safe_limits(laval, name):
    bd, x_env, s_all, a, b = planner_bounds(SUBPATHS[name], laval)
    L = float(s_all[b - 1] - s_all[a])
    ss, sv, st = secondary(bd.A, bd.B, bd.C, bd.Q, bd.R, a, b, L, x_env, JMAX)
    assert len(ss) >= 2
    assert ss[0] == 0.0 and ss[-1] == pytest.approx(L, rel=1e-12)
    assert sv[0] == 0.0 and sv[-1] == 0.0
    x_top = float(x_env[a:b].min())
    assert (sv * sv).max() <= x_top * (1 + 1e-12)
    # it is the fastest of its fractions (recomputed here from the documented recipe)
    T = float(st[-1])
    times = []
    for f in SECONDARY_SPEED_FRACTIONS:
        am = safe_limits(bd.A, bd.B, bd.C, bd.Q, bd.R, a, b, f * x_top)
        if am > 1e-3 and np.isfinite(am):
            law = scurve(L, math.sqrt(f * x_top), SCURVE_MARGIN * am, SCURVE_MARGIN * JMAX)
            times.append(float(law[2][-1]))
    assert T == pytest.approx(min(times), rel=1e-12)
    # its law's acceleration, read every 0.1 ms with its speed, is allowed at the grid
    # points on both sides
    tq = np.union1d(st, np.arange(0.0, T, 1e-4))
    s, v, u, _ = timelaw.sample((st, ss, sv), tq)
    idx = np.clip(np.searchsorted(s_all[a:b] - s_all[a], s, side="right") - 1, 0, b - a - 1) + a
    worst = 0.0
    for k in range(len(tq)):
        for i in {int(idx[k]), min(int(idx[k]) + 1, b - 1)}:
            lo, hi = u_interval(bd.A, bd.B, bd.C, bd.Q, bd.R, i, float(v[k] ** 2))
            worst = max(worst, u[k] - hi, lo - u[k])
    assert worst <= 1e-9, f"the acceleration is outside its interval by {worst:.3g} m/s^2"


@pytest.mark.parametrize("name", sorted(SUBPATHS))
def test_secondary_no_faster_than_the_analytic_minimum(laval, name):
    """Its limits are within the global ones (v, a, j of the config), so its duration can
    not be below the analytic jerk-limited minimum under those."""
    bd, x_env, s_all, a, b = planner_bounds(SUBPATHS[name], laval)
    L = float(s_all[b - 1] - s_all[a])
    _, _, st = secondary(bd.A, bd.B, bd.C, bd.Q, bd.R, a, b, L, x_env, JMAX)
    T = float(st[-1])
    want = scurve_min_time(L, VMAX, AMAX, JMAX)
    assert T >= want * (1 - 1e-12), (
        f"secondary {T:.6f} s < analytic minimum {want:.6f} s under the global limits "
        f"({(T - want) * 1e6:+.1f} us)")


# ------------------------------------------------------------------------- planner level

@functools.lru_cache(maxsize=None)
def _run(key):
    cfg = load_config(ROOT / "configs" / "laval-3dof.yaml")
    job = pipeline.plan_toolpaths(pipeline.toolpaths_from_points(PATHS[key]), cfg, rate_hz=RATE)
    blocks = list(pipeline.iter_samples(job))
    p = np.concatenate([blk.position_m for blk in blocks])
    return job, p


def straight(L):
    return np.array([CENTRE - [L / 2, 0, 0], CENTRE + [L / 2, 0, 0]])


def u_turn(r=5e-5, n=20, leg=5e-3):
    """5 mm along +x, a semicircle of radius r (n points), 5 mm back along -x."""
    th = np.linspace(0.0, math.pi, n)
    arc = CENTRE + np.c_[r * np.sin(th), -r * np.cos(th), np.zeros(n)]
    return np.vstack([CENTRE + [-leg, -r, 0], arc, CENTRE + [-leg, r, 0]])


LENGTHS = (2e-4, 5e-4, 1e-3, 3e-3)
PATHS = {f"line-{L * 1e3:g}mm": straight(L) for L in LENGTHS}
PATHS["u-turn"] = u_turn()


def finite_differences(p):
    v = (p[2:] - p[:-2]) / (2 * DT)
    acc = (p[2:] - 2 * p[1:-1] + p[:-2]) / DT ** 2
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    jerk_s = np.abs(s[3:] - 3 * s[2:-1] + 3 * s[1:-2] - s[:-3]) / DT ** 3
    return np.linalg.norm(v, axis=1), np.linalg.norm(acc, axis=1), jerk_s


@pytest.mark.parametrize("key", sorted(PATHS))
def test_planner_output_within_limits(key):
    job, p = _run(key)
    pts = PATHS[key]
    assert np.allclose(p[0], pts[0], atol=1e-9) and np.allclose(p[-1], pts[-1], atol=1e-9)
    speed, acc, jerk = finite_differences(p)
    msg = (f"{key}: max speed {speed.max():.4f} m/s, acc {acc.max():.4f} m/s^2, "
           f"tangential jerk {jerk.max():.3f} m/s^3 ({len(p)} samples)")
    assert speed.max() <= VMAX * (1 + REL_TOL), msg
    assert acc.max() <= AMAX * (1 + REL_TOL), msg
    assert jerk.max() <= JMAX * (1 + JERK_REL_TOL), msg


@pytest.mark.parametrize("L", LENGTHS)
def test_planner_straight_duration_near_the_analytic_minimum(L):
    job, _ = _run(f"line-{L * 1e3:g}mm")
    assert job.subpaths.n == 1
    T = job.duration_s
    want = scurve_min_time(L, VMAX, AMAX, JMAX)
    assert want * (1 - 1e-9) <= T <= 3.0 * want, f"{T:.4f} s vs analytic {want:.4f} s ({T / want:.3f}x)"


def test_planner_u_turn_duration_lower_bound():
    """The U-turn is split at its arc, so both 5 mm legs run from rest to rest."""
    job, _ = _run("u-turn")
    assert job.subpaths.n > 2
    assert job.duration_s >= 2 * scurve_min_time(5e-3, VMAX, AMAX, JMAX) * (1 - 1e-9)


@pytest.mark.parametrize("key", sorted(PATHS))
def test_planner_leaves_no_jerk_excess(key):
    job, _ = _run(key)
    assert job.unresolved_jerk == 0


def semicircle(r, n):
    """n chords of a half circle of radius r, about CENTRE."""
    th = np.linspace(0.0, math.pi, n + 1)
    return CENTRE + np.c_[r * np.sin(th), r * (1 - np.cos(th)), np.zeros(n + 1)]


# short moves on which JCON's cubic windows alone may leave an excess: which of them do
# depends on where the sweeps meet their ceilings, so the test asks that some do
WINDOW_EXCESS_PATHS = {"line-3mm": straight(3e-3), "semicircle-r3mm-4": semicircle(3e-3, 4),
                       "semicircle-r3mm-16": semicircle(3e-3, 16),
                       "arc-r10mm-270deg": CENTRE + np.c_[
                           1e-2 * np.sin(np.linspace(0, 1.5 * math.pi, 9)),
                           1e-2 * (1 - np.cos(np.linspace(0, 1.5 * math.pi, 9))), np.zeros(9)]}


def test_the_secondary_technique_is_exercised(helpers, laval):
    """Where JCON's windows on AREST (keeping the bounds, as the driver's do) leave an
    excess, the planner's final profile (with the secondary technique) has none and costs
    <= SECONDARY_MAX_SLOWDOWN of the windows' time; on some of these paths they do."""
    exercised = 0
    for name, pts in WINDOW_EXCESS_PATHS.items():
        plan = helpers.plan_points(pts, laval, keep_stages=True)
        assert plan.unresolved_jerk == 0, name
        for j in range(plan.sub.n):
            ms, mv = plan.stages[j]["arest"]
            rows = (int(plan.sub.offsets[j]), int(plan.sub.offsets[j + 1]))
            js, jv, left = jcon(ms, mv, laval.planner.time_step_s, JMAX, bounds=plan.bounds,
                                s_grid=plan.geom.s_m, rows=rows)
            if left > 0:
                exercised += 1
                windows_s = float(knot_times(js, jv)[-1])
                assert float(plan.duration_s[j]) <= SECONDARY_MAX_SLOWDOWN * windows_s + 0.001, name
    assert exercised > 0


# ------------------------------------------------------------------------- the bound that skips the sweeps

@pytest.mark.parametrize("L", [3e-3, 0.05, 0.3, 1.0])
def test_fewest_steps_on_a_straight_line_is_the_analytic_minimum(laval, L):
    """On a straight line the envelope is the speed cap and the acceleration norm is the
    tangential acceleration: the bound is the jerk-limited minimum, rounded up to steps."""
    bd, x_env, s_all, a, b = planner_bounds(straight(L), laval)
    assert x_env[a:b].max() == pytest.approx(VMAX ** 2, rel=1e-12)
    Lg = float(s_all[b - 1] - s_all[a])
    want = math.ceil(scurve_min_time(Lg, VMAX, AMAX, JMAX) / DT - 1e-9)
    assert _fewest_steps(bd.Q, bd.R, a, b, Lg, x_env, JMAX, DT) == want


def test_fewest_steps_without_an_acceleration_limit_is_the_jerk_and_speed_bound(helpers):
    cfg = helpers.make_config({"speed_mps": VMAX, "tangential_jerk_mps3": JMAX,
                               "tension_min_npkg": 2.0, "tension_max_npkg": 8.0})
    bd, x_env, s_all, a, b = planner_bounds(straight(0.3), cfg)
    Lg = float(s_all[b - 1] - s_all[a])
    want = math.ceil(scurve_min_time(Lg, VMAX, np.inf, JMAX) / DT - 1e-9)
    assert _fewest_steps(bd.Q, bd.R, a, b, Lg, x_env, JMAX, DT) == want


BOUND_PATHS = {**{f"line-{L * 1e3:g}mm": straight(L) for L in (5e-4, 3e-3, 0.05, 0.3)},
               "arc-r5mm": quarter_arc(5e-3, 8), "arc-r50mm": quarter_arc(5e-2, 40),
               "u-turn": u_turn(), "vertical-10mm": SUBPATHS["vertical-10mm"]}


@pytest.mark.parametrize("name", sorted(BOUND_PATHS))
def test_no_profile_within_the_limits_beats_the_bound(helpers, laval, name):
    """JCON's windows on AREST (the profile the bound lets the planner skip), wherever they
    leave no excess, take at least _fewest_steps steps; the planned profile too."""
    plan = helpers.plan_points(BOUND_PATHS[name], laval, keep_stages=True)
    x_env, _ = vcon(plan.bounds, plan.sub.offsets)
    s_all = plan.geom.s_m
    for j, st in enumerate(plan.stages):
        a, b = int(plan.sub.offsets[j]), int(plan.sub.offsets[j + 1])
        n_min = _fewest_steps(plan.bounds.Q, plan.bounds.R, a, b, float(s_all[b - 1] - s_all[a]),
                              x_env, JMAX, DT)
        js, jv, left = jcon(*st["arest"], DT, JMAX)
        if left == 0:
            assert knot_times(js, jv)[-1] > (n_min - 1) * DT, (j, knot_times(js, jv)[-1], n_min)
        assert plan.duration_s[j] >= n_min * DT - 1e-9


def test_the_unbeatable_secondary_is_the_plan_of_a_short_move(helpers, laval):
    bd, x_env, s_all, a, b = planner_bounds(straight(3e-3), laval)
    ss, sv, st, ok = _unbeatable_secondary(rows_of(bd), s_all, a, b, x_env, JMAX, DT)
    assert ok
    want = secondary(bd.A, bd.B, bd.C, bd.Q, bd.R, a, b, float(s_all[b - 1] - s_all[a]), x_env, JMAX)
    assert all(np.array_equal(x, y) for x, y in zip((ss, sv, st), want))
    plan = helpers.plan_points(straight(3e-3), laval)
    pt, ps, pv = plan.law(0)
    assert np.allclose(ps, ss, rtol=0, atol=1e-15)
    n = math.ceil(st[-1] / DT - 1e-9)
    assert plan.duration_s[0] == pytest.approx(n * DT, abs=1e-12)
    assert pt[-1] == pytest.approx(n * DT, abs=1e-12)      # stretched to whole steps
