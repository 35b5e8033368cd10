"""MTTS as a whole (planner.plan_subpaths) against analytic answers.

Expected values, all computed here:

* straight line, |s'| <= v, |s''| <= a: trapezoid T = L / v + v / a, or, when
  v^2 / a > L, triangle T = sqrt(4 L / a);
* straight line with |s'''| <= j as well: the rest-to-rest minimum time of the jerk-limited
  (7-phase) profile, ``scurve_min_time`` (tests/analytic.py);
* long circular arc under |a| <= a_max only: speed sqrt(a_max r) in the middle;
* vertical line near the workspace edge, tension limits binding: for a = (0, 0, a_z) every
  tension is f (1 - a_z / g), so the optimum is the bang-bang solution of
  a_z <= g (1 - tau_min / min f) (accelerating downwards) and
  -a_z <= g (tau_max / max f - 1) (braking), integrated here on a 10 um grid.

Tolerances: a plan may never be faster than the optimum (that would break a limit), by
more than round-off; it may be slower by 0.5 % without a jerk limit and by 2 % with one
(JCON's cubic windows and the sweeps' time steps are not an exact bang-bang in jerk), plus
one quantum (every duration is rounded up to whole 1 ms steps).

Also: each stage only slows down (vcon >= acon >= arest >= jcon pointwise, compared with
x = v^2 linear in s between knots, the profiles' convention, to the slack JCON itself
allows when it accepts a window as "at or below the old speed": 1e-5 relative + 1e-6 m/s),
errors for points outside the workspace and for robots other than three cables.
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from cdpr_slice2traj.mtts import timelaw
from cdpr_slice2traj.errors import WorkspaceError
from cdpr_slice2traj.mtts.jcon import jcon
from cdpr_slice2traj.mtts.planner import STAGES, plan_subpaths
from cdpr_slice2traj.mtts.profile import duration_s, interp_x, knot_times
from analytic import scurve_min_time

Q = 0.001                       # duration quantum (s)
REL_NO_JERK, REL_JERK = 0.005, 0.02
SLOWER_REL, SLOWER_ABS = 1e-5, 1e-6     # "at or below", as jcon._try_window accepts it
LAVAL = {"speed_mps": 2.0, "accel_mps2": 4.0, "tangential_jerk_mps3": 50.0,
         "tension_min_npkg": 2.0, "tension_max_npkg": 8.0}
TOP, BOTTOM = (0.0, -1.2, 4.5), (0.0, -1.2, 5.5)      # cable 3: 2.26 -> 2.03 N/kg at rest




def test_scurve_formula_by_hand():
    # v = 0.5, a = 2, j = 10: a reached (v j = 5 >= 4), T(v) = 0.25 + 0.2 = 0.45 s over
    # 0.1125 m; L = 0.6: 1.2 + 0.45 = 1.65 s
    assert scurve_min_time(0.6, 0.5, 2.0, 10.0) == pytest.approx(1.65, abs=1e-12)
    # a not reached (v j = 5 < 16): T(v) = 2 sqrt(0.05)
    assert scurve_min_time(0.6, 0.5, 4.0, 10.0) == pytest.approx(1.2 + 2 * math.sqrt(0.05), abs=1e-12)
    # neither v nor a reached: four jerk ramps of tau each, peak vp = j tau^2, half the
    # distance vp tau = j tau^3 = L / 2 -> T = 4 (L / (2 j))^(1/3) = 0.04 s for L = 0.1 mm
    assert scurve_min_time(1e-4, 2.0, 4.0, 50.0) == pytest.approx(4 * (1e-4 / (2 * 50.0)) ** (1 / 3), rel=1e-9)
    # jerk limit -> infinity: the trapezoid
    assert scurve_min_time(0.6, 0.5, 2.0, 1e9) == pytest.approx(1.45, abs=1e-6)


def line(L, z=5.0, y=0.0):
    return [(-L / 2, y, z), (L / 2, y, z)]


def assert_duration(T, want, rel):
    assert T >= want * (1 - 1e-6), f"faster than the optimum: {T:.6f} s < {want:.6f} s"
    assert T <= want * (1 + rel) + Q, f"{T:.6f} s vs the optimum {want:.6f} s (+{(T / want - 1) * 100:.2f} %)"


# ------------------------------------------------------------------------- straight lines

@pytest.mark.parametrize("L, v, a", [(0.6, 0.5, 2.0), (1.0, 2.0, 4.0), (0.3, 0.2, 0.5)])
def test_trapezoid(helpers, L, v, a):
    assert v * v / a <= L
    plan = helpers.plan_points(line(L), helpers.make_config({"speed_mps": v, "accel_mps2": a}))
    assert plan.sub.n == 1
    assert_duration(float(plan.duration_s[0]), L / v + v / a, REL_NO_JERK)
    s, sd = plan.profile(0)
    assert sd.max() == pytest.approx(v, rel=1e-3) and sd.max() <= v * (1 + 1e-9)


@pytest.mark.parametrize("L, v, a", [(0.1, 2.0, 2.0), (0.02, 2.0, 4.0), (0.5, 2.0, 1.0)])
def test_triangle(helpers, L, v, a):
    assert v * v / a > L
    plan = helpers.plan_points(line(L), helpers.make_config({"speed_mps": v, "accel_mps2": a}))
    assert_duration(float(plan.duration_s[0]), math.sqrt(4 * L / a), REL_NO_JERK)
    # the apex: the sweeps step 1 ms at a time, so it is found to within a dt of speed
    peak = plan.profile(0)[1].max()
    assert math.sqrt(a * L) - a * 0.001 <= peak <= math.sqrt(a * L) * (1 + 1e-9), peak


def test_no_speed_limit_means_not_limited(helpers):
    """Without a speed limit the 1.2 m line peaks at sqrt(a L) = 2.19 m/s."""
    plan = helpers.plan_points(line(1.2), helpers.make_config({"accel_mps2": 4.0}))
    peak = plan.profile(0)[1].max()
    assert math.sqrt(4.0 * 1.2) - 4.0 * 0.001 <= peak <= math.sqrt(4.0 * 1.2) * (1 + 1e-9), peak
    assert_duration(float(plan.duration_s[0]), math.sqrt(4 * 1.2 / 4.0), REL_NO_JERK)


@pytest.mark.parametrize("L, v, a, j", [
    (0.6, 0.5, 2.0, 10.0),      # cruise, a reached
    (0.6, 0.5, 4.0, 10.0),      # cruise, a not reached
    (1.0, 2.0, 4.0, 50.0),      # the paper's limits, v not quite reached
    (0.3, 2.0, 4.0, 50.0),      # peak below v, a reached
    (0.05, 2.0, 4.0, 50.0),     # peak below v, a not reached
    (2.0, 2.0, 4.0, 50.0),      # cruise at the paper's limits
])
def test_jerk_limited_line_takes_the_s_curve_time(helpers, L, v, a, j):
    cfg = helpers.make_config({"speed_mps": v, "accel_mps2": a, "tangential_jerk_mps3": j})
    plan = helpers.plan_points(line(L, z=4.8), cfg)
    assert_duration(float(plan.duration_s[0]), scurve_min_time(L, v, a, j), REL_JERK)


# ------------------------------------------------------------------------- a circle

@pytest.mark.parametrize("r, limits", [
    (0.3, {"accel_mps2": 1.0}),
    (0.1, {"accel_mps2": 4.0}),
    (0.5, {"accel_mps2": 2.0, "tangential_jerk_mps3": 50.0}),
])
def test_long_arc_middle_speed_is_sqrt_a_r(helpers, r, limits):
    """300 degrees of a horizontal circle at z = 5 m (tensions 3..6 N/kg here, only the
    cables-pull-only limit 0 applies): v = sqrt(a r) from 45 degrees on, to within 1 %."""
    plan = helpers.plan_points(helpers.circle_arc((0.0, 0.0, 5.0), r, 300.0),
                               helpers.make_config(limits), exact=True)
    s, v = plan.profile(0)
    L = s[-1]
    mid = (s > 0.3 * L) & (s < 0.7 * L)
    want = math.sqrt(limits["accel_mps2"] * r)
    assert v[mid].min() >= want * (1 - 0.01)
    assert v[mid].max() <= want * (1 + 0.002)


# ------------------------------------------------------------------------- tension binding

def vertical_reference(helpers, p0, p1, cfg, n=100_001):
    """(T, peak v, max accel allowed, max braking allowed) of the bang-bang optimum."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    L = float(np.linalg.norm(p1 - p0))
    s = np.linspace(0.0, L, n)
    p = p0 + s[:, None] * (p1 - p0) / L
    f = np.linalg.solve(helpers.unit_vectors(p, cfg.anchors()),
                        np.tile([0.0, 0.0, helpers.G], (n, 1))[:, :, None])[:, :, 0]
    lo, hi = cfg.tension_bounds_npkg()
    down = p1[2] > p0[2]
    # accelerating along the motion and braking, as (1 - a_z/g) factors on f
    push, pull = (lo, hi) if down else (hi, lo)
    acc = np.minimum(helpers.G * np.abs(1.0 - push / (f.min(1) if down else f.max(1))), cfg.limits.accel_mps2)
    brk = np.minimum(helpers.G * np.abs(pull / (f.max(1) if down else f.min(1)) - 1.0), cfg.limits.accel_mps2)
    ds = np.diff(s)
    xf = np.concatenate([[0.0], np.cumsum(2.0 * 0.5 * (acc[1:] + acc[:-1]) * ds)])
    xb = np.concatenate([np.cumsum((2.0 * 0.5 * (brk[1:] + brk[:-1]) * ds)[::-1])[::-1], [0.0]])
    v = np.sqrt(np.minimum(np.minimum(xf, xb), cfg.limits.speed_mps ** 2))
    T = float(np.sum(2.0 * ds / (v[1:] + v[:-1])))
    return T, float(v.max()), float(acc.max()), float(brk.max())


@pytest.fixture(scope="module")
def vertical(helpers):
    cfg = helpers.make_config({k: LAVAL[k] for k in ("speed_mps", "accel_mps2",
                                                    "tension_min_npkg", "tension_max_npkg")})
    return cfg, helpers.plan_points([TOP, BOTTOM], cfg)


def test_tension_limited_vertical_line_takes_the_bang_bang_time(helpers, vertical):
    cfg, plan = vertical
    T, vpeak, amax, bmax = vertical_reference(helpers, TOP, BOTTOM, cfg)
    # the tension limits bind, not the others: 0.12..1.13 m/s^2 down, <= 3.77 braking
    assert amax < 0.3 * 4.0 and bmax < 0.95 * 4.0 and vpeak < 0.55 * 2.0
    assert_duration(float(plan.duration_s[0]), T, REL_NO_JERK)


def test_tension_limited_vertical_line_touches_the_tension_limits(helpers, vertical):
    """Sampled every 1 ms: accelerating down, the smallest tension sits on 2 N/kg; braking,
    the largest sits on 8 N/kg (median within 0.02, 90 % of the samples within 0.05 N/kg),
    never beyond them by more than the output tolerance 0.05 N/kg; speed and acceleration
    stay clear of their limits."""
    cfg, plan = vertical
    s, v = plan.profile(0)
    t = np.arange(0.0, float(plan.duration_s[0]) + Q / 2, Q)
    ss, sd, sdd, _ = timelaw.sample(timelaw.time_law(s, v), t)
    p0, p1 = np.array(TOP), np.array(BOTTOM)
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    tau = helpers.tensions(p0 + ss[:, None] * u, sdd[:, None] * u, cfg.anchors())
    assert tau.min() >= 2.0 - 0.05 and tau.max() <= 8.0 + 0.05
    acc, brk = sdd > 0.05, sdd < -0.05
    assert acc.sum() > 100 and brk.sum() > 100
    low = tau[acc].min(axis=1) - 2.0
    high = 8.0 - tau[brk].max(axis=1)
    assert abs(np.median(low)) < 0.02 and np.mean(np.abs(low) < 0.05) >= 0.9
    assert abs(np.median(high)) < 0.02 and np.mean(np.abs(high) < 0.05) >= 0.9
    assert sd.max() < 0.6 * 2.0 and np.abs(sdd).max() < 0.97 * 4.0


def test_reversed_path_takes_the_same_time(helpers, vertical):
    """Speed, acceleration and tension are unchanged by running a motion backwards in
    time, so the reversed path has the same minimum time."""
    cfg, plan = vertical
    up = helpers.plan_points([BOTTOM, TOP], cfg)
    T_up, *_ = vertical_reference(helpers, BOTTOM, TOP, cfg)
    T_down, *_ = vertical_reference(helpers, TOP, BOTTOM, cfg)
    assert T_up == pytest.approx(T_down, rel=1e-6)
    assert_duration(float(up.duration_s[0]), T_up, REL_NO_JERK)


# ------------------------------------------------------------------------- stage order

def stage_paths(helpers):
    c = np.array([0.0, -0.9, 5.0])
    paper = np.loadtxt(helpers.ROOT / "samples" / "paper_path.csv", delimiter=",", skiprows=1)
    return {
        "paper_path": (paper, False),
        "circle_near_edge": (helpers.circle_arc(c, 0.2, 300.0), True),
        "vertical": ([TOP, BOTTOM], False),
        "line": (line(0.6), False),
        "L_corner": ([(0.0, 0.0, 4.5), (0.1, 0.0, 4.5), (0.1, 0.1, 4.6)], False),
    }


@pytest.fixture(scope="module")
def staged(helpers):
    cfg = helpers.make_config(LAVAL)
    return {name: helpers.plan_points(pts, cfg, exact=exact)
            for name, (pts, exact) in stage_paths(helpers).items()}


# ACON's forward pass takes the largest u at each knot; where the bounds narrow with speed
# that greedy curve is not the highest feasible one, and AREST's gentler time-domain ramp
# can pass up to ~1 % above it (both within the bounds; AREST's ceiling is ACON's
# backward bound, and VCON bounds every stage). So ACON is not compared with later stages.
PAIRS = [(a, b) for i, a in enumerate(STAGES) for b in STAGES[i + 1:] if a != "acon"]


def _took_secondary(plan, j):
    """Whether subpath j's final profile is the secondary technique's S-curve rather than
    JCON's windows on AREST (windows that keep the subpath's bounds, as the driver's do);
    if so it must be faster than the windows, or they left an excess."""
    st = plan.stages[j]
    ms, mv = st["arest"]
    rows = (int(plan.sub.offsets[j]), int(plan.sub.offsets[j + 1]))
    js, jv, left = jcon(ms, mv, 1e-3, LAVAL["tangential_jerk_mps3"], bounds=plan.bounds,
                        s_grid=plan.geom.s_m, rows=rows)
    fs, fv = st["jcon"]     # stretched to whole output samples (1 ms)
    if len(fs) == len(js) and np.array_equal(fs, js):
        return False
    assert left > 0 or duration_s(fs, fv) <= math.ceil(duration_s(js, jv) / 1e-3 - 1e-9) * 1e-3 + 1e-9
    return True


def test_the_secondary_is_taken_where_faster(staged):
    """On the L corner's 5 mm legs the S-curve beats JCON's windows on AREST."""
    plan = staged["L_corner"]
    assert any(_took_secondary(plan, j) for j in range(plan.sub.n))


@pytest.mark.parametrize("upper, lower", PAIRS, ids=[f"{a}>={b}" for a, b in PAIRS])
@pytest.mark.parametrize("path", ["paper_path", "circle_near_edge", "vertical", "line", "L_corner"])
def test_stages_only_slow_down(staged, path, upper, lower):
    """Compared at the union of both curves' knots (x linear in s between knots, so a
    comparison there holds everywhere), to 1e-5 relative + 1 um/s; 1e-4 relative when a
    grid stage (VCON, ACON: the bounds at 1 mm knots) is compared with a time-domain one
    (AREST, JCON: the bounds along 1 ms steps), two discretisations of the same limit."""
    plan = staged[path]
    rel = SLOWER_REL if (upper in ("arest", "jcon")) == (lower in ("arest", "jcon")) else 1e-4
    worst = []
    for j, st in enumerate(plan.stages):
        if (upper, lower) == ("arest", "jcon") and _took_secondary(plan, j):
            continue        # a profile of its own, under VCON (the pairs with vcon check it)
        su, vu = st[upper]
        sl, vl = st[lower]
        q = np.union1d(su, sl)
        q = q[(q >= max(su[0], sl[0])) & (q <= min(su[-1], sl[-1]))]
        hi = np.sqrt(interp_x(su, vu, q))
        lo = np.sqrt(interp_x(sl, vl, q))
        excess = lo - hi * (1 + rel) - SLOWER_ABS
        k = int(np.argmax(excess))
        if excess[k] > 0:
            worst.append(f"subpath {j}: {lower} {lo[k]:.6f} > {upper} {hi[k]:.6f} m/s "
                         f"at s = {q[k]:.6g} m ({int((excess > 0).sum())} knots)")
    assert not worst, "; ".join(worst)


@pytest.mark.parametrize("path", ["paper_path", "circle_near_edge", "vertical", "line", "L_corner"])
def test_stage_curves_cover_the_subpath_and_the_last_is_the_plan(staged, path):
    plan = staged[path]
    # the planner follows the spline through the points: its arc length, a little above
    # the polyline's where the path curves
    lengths = plan.geom.s_m[plan.geom.offsets[1:] - 1]
    assert np.all(lengths >= plan.sub.lengths_m() - 1e-12)
    for j, st in enumerate(plan.stages):
        assert set(st) == set(STAGES)
        for name in STAGES:
            s, v = st[name]
            assert s[0] == 0.0 and abs(s[-1] - lengths[j]) < 1e-9, (name, s[-1] - lengths[j])
            if name != "vcon":          # the envelope is not a motion: it need not rest
                assert v[0] == 0.0 and v[-1] == 0.0, name
        # the last stage is the plan's law, as a polyline (its knots and samples of it)
        pt, ps, pv = plan.law(j)
        s_law, v_law, _, _ = timelaw.sample((pt, ps, pv), np.linspace(0.0, pt[-1], 2001))
        assert np.allclose(np.interp(s_law, *st["jcon"]) ** 2, v_law ** 2, rtol=0, atol=1e-4 * pv.max() ** 2)
        # every duration is a whole number of quanta, and it is the profile's
        n = plan.duration_s[j] / Q
        assert abs(n - round(n)) < 1e-9
        assert pt[-1] == pytest.approx(plan.duration_s[j], abs=1e-9)
        if not _took_secondary(plan, j):
            # a sweep's or JCON's profile: its times are its own (constant acceleration)
            assert np.allclose(pt, knot_times(ps, pv), rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------------- errors

def static_tensions(helpers, p, anchors):
    p = np.atleast_2d(p)
    return np.linalg.solve(helpers.unit_vectors(p, anchors),
                           np.tile([0.0, 0.0, helpers.G], (len(p), 1))[:, :, None])[:, :, 0]


def test_point_outside_the_workspace_raises_naming_it(helpers):
    cfg = helpers.make_config(LAVAL)
    a, b = np.array([0.0, -1.0, 5.0]), np.array([0.0, -1.5, 5.0])
    with pytest.raises(WorkspaceError) as ei:
        helpers.plan_points([a, b], cfg)
    msg = str(ei.value)
    assert ei.value.exit_code == 4
    m = re.search(r"at \((-?[\d.]+), (-?[\d.]+), (-?[\d.]+)\) m", msg)
    assert m, msg
    named = np.array([float(g) for g in m.groups()])
    # the first crossing of the 2 N/kg boundary along the segment, by bisection
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        f = static_tensions(helpers, a + mid * (b - a), cfg.anchors())
        lo, hi = (mid, hi) if f.min() > 2.0 else (lo, mid)
    crossing = a + hi * (b - a)
    # the named point is the first path point past it (1 mm points, 4 decimals printed)
    assert np.linalg.norm(np.cross(named - a, b - a)) < 1e-4          # on the segment
    d = (named - crossing) @ (b - a) / np.linalg.norm(b - a)
    assert -1e-4 <= d <= 1e-3 + 1e-4, d
    assert "cable 3" in msg and "below the minimum" in msg
    assert "(2..8 N/kg)" in msg


def test_point_above_the_tension_maximum_is_reported_as_such(helpers):
    cfg = helpers.make_config({"tension_min_npkg": 2.0, "tension_max_npkg": 5.0})
    # at (0, 0, 4.0) cables 1 and 2 need 5.56 and 5.69 N/kg at rest
    with pytest.raises(WorkspaceError, match=r"above the maximum") as ei:
        helpers.plan_points([(0.0, 0.0, 4.0), (0.05, 0.0, 4.0)], cfg)
    assert "at (0.0000, 0.0000, 4.0000) m" in str(ei.value)


def test_planner_plans_four_cables_in_both_drivers(helpers):
    four = [*map(tuple, helpers.LAVAL_ANCHORS), (0.0, 0.0, -0.1)]
    cfg = helpers.make_config(LAVAL, anchors=four)
    assert cfg.n_cables == 4
    sub = helpers.subpaths_of([(0.0, 0.0, 5.0), (0.1, 0.0, 5.0)], cfg)
    readable, compiled = (plan_subpaths(sub, cfg, keep_stages=keep) for keep in (True, False))
    assert np.all(compiled.duration_s > 0)
    assert readable.duration_s == pytest.approx(compiled.duration_s)
