"""The safety net's candidates: the law slowed near the samples that read over
(safety_net._warp: a bump of slowness, analytic checks of its knots and times, and a
kink mid-cruise slowed there alone), and the law itself slowed uniformly in time until
its output samples read within the jerk limit (safety_net._stretched):

A law the planner made (within every limit) is played 6 % faster: every jerk grows by
1.06^3, so its samples read over the limit. Slowing it by the cube root of its worst
reading gives it back: a law of the same shape, no longer than the planner's own (to a
quantum), whose samples read within the limit, by the planner's reading and by
docs/model.md's reading written out on its own (test_sampled_jerk.team_reading) at the
positions the geometry gives. (The net stretches laws within every other limit; the law
played faster is over the acceleration limit too, so here the check holds the jerk
alone.)
"""
from __future__ import annotations

import numpy as np
import pytest

from cdpr_slice2traj.config import load_config
from cdpr_slice2traj.mtts import safety_net as sn
from cdpr_slice2traj.mtts.geometry import evaluate
from cdpr_slice2traj.mtts.jcon import JCON_TOL, jcon
from cdpr_slice2traj.mtts.kernel_args import Steps, Task, geom_of, physics_of, rows_of
from cdpr_slice2traj.mtts.planner import plan_subpaths
from cdpr_slice2traj.mtts.secondary import _use_secondary
from cdpr_slice2traj.mtts.shape import SWEEPS
from cdpr_slice2traj.mtts.timelaw import sample
from cdpr_slice2traj.mtts.vcon import vcon
from cdpr_slice2traj.mtts.verify import CHECK_TOL

from test_sampled_jerk import LAVAL, team_reading

Q = 0.001       # the quantum and the planner step (s)
FASTER = 1.06


@pytest.fixture(scope="module")
def arc_plan(helpers):
    """The paper's limits on a 90 degree arc of 20 mm radius: (cfg, plan)."""
    cfg = helpers.make_config(LAVAL)
    pts = helpers.circle_arc((0.0, 0.05, 5.0), 0.02, 90.0)
    return cfg, plan_subpaths(helpers.subpaths_of(pts, cfg), cfg, quantum_s=Q)


def _jerk_only(cfg):
    """The planner's Physics with the jerk limit alone."""
    inf = np.full(3, np.inf)
    return physics_of(cfg, CHECK_TOL)._replace(amax=np.inf, vmax=np.inf, tau_min=-inf,
                                               tau_max=inf)


def _read(geom, phys, task, law):
    """(samples over the jerk limit, worst reading) of law (s, v, t), the planner's way."""
    over, worst, _ = sn.jerk_reading(geom, task.a, task.b, law, Q, phys.jerk)
    return over, worst


def _positions(plan, law):
    """The law's samples every Q (padded with rest as the writers join subpaths), (K, 3)."""
    s, v, t = law
    tq = np.arange(int(round(t[-1] / Q)) + 1) * Q
    sq = sample((t, s, v), tq)[0]
    P = evaluate(plan.geom, 0, sq)
    pad = 10
    return np.vstack([np.repeat(P[:1], pad, 0), P, np.repeat(P[-1:], pad, 0)])


def test_a_law_played_faster_is_slowed_back_within_the_limit(arc_plan):
    cfg, plan = arc_plan
    geom, phys = geom_of(plan.geom), _jerk_only(cfg)
    steps = Steps(Q, Q, JCON_TOL, 3)
    a, b = int(plan.sub.offsets[0]), int(plan.sub.offsets[1])
    task = Task(a, b, np.zeros(0), np.zeros(0))
    t, s, v = plan.law(0)
    assert _read(geom, phys, task, (s, v, t))[0] == 0
    fv, ft, T = sn.to_quantum(v * FASTER, t / FASTER, Q)
    over, worst = _read(geom, phys, task, (s, fv, ft))
    assert over > 0 and worst > 1.1 * phys.jerk

    sv, st, d = sn._stretched(geom, phys, steps, task, (s, fv, ft), worst)
    # the cube root of the reading, rounded up to a quantum (and one more, should a
    # second try be needed): no more than the planner's own law
    assert T < d <= np.ceil(T * (worst / phys.jerk) ** (1 / 3) / Q) * Q + Q <= t[-1]
    assert abs(d / Q - round(d / Q)) < 1e-9
    # the same law, slowed uniformly: its times and speeds scaled by one factor
    k = st[-1] / ft[-1]
    np.testing.assert_allclose(st, ft * k, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(sv, fv / k, rtol=1e-12, atol=1e-15)
    assert _read(geom, phys, task, (s, sv, st))[0] == 0
    assert team_reading(_positions(plan, (s, sv, st)), Q).max() <= phys.jerk * (1 + 1e-9)
    # while the law played faster reads over by the same reading
    assert team_reading(_positions(plan, (s, fv, ft)), Q).max() > 1.1 * phys.jerk


def test_a_law_no_stretch_can_fix_gives_no_candidate(arc_plan):
    """A law cut off at full speed meets the rest after it with a jump in speed: its
    reading falls only as 1/k with the stretch k, so the tries (each by the cube root of
    what it reads) never bring it within the limit: duration inf."""
    cfg, plan = arc_plan
    geom, phys = geom_of(plan.geom), _jerk_only(cfg)
    a, b = int(plan.sub.offsets[0]), int(plan.sub.offsets[1])
    task = Task(a, b, np.zeros(0), np.zeros(0))
    t, s, v = plan.law(0)
    half = len(t) // 2
    cv, ct, _ = sn.to_quantum(v[:half], t[:half], Q)
    assert cv[-1] > 0.05
    over, worst = _read(geom, phys, task, (s[:half], cv, ct))
    assert over > 0
    _, _, d = sn._stretched(geom, phys, Steps(Q, Q, JCON_TOL, 3), task, (s[:half], cv, ct),
                            worst)
    assert d == np.inf


def _trapezoid(L, t_ramp, t_cruise):
    """A rest-to-rest law over L m: constant acceleration for t_ramp s, a cruise of
    t_cruise s, constant braking for t_ramp s (the acceleration steps at each phase end):
    knots (s, v, t) every Q and at the phase ends, so its cubic pieces are the law."""
    v1 = L / (t_ramp + t_cruise)
    a0 = v1 / t_ramp
    T = 2 * t_ramp + t_cruise
    t = np.unique(np.r_[np.arange(0.0, T, Q), t_ramp, t_ramp + t_cruise, T])
    up = np.minimum(t, t_ramp)
    down = np.clip(t - t_ramp - t_cruise, 0.0, t_ramp)
    v = a0 * (up - down)
    s = 0.5 * a0 * up ** 2 + v1 * np.clip(t - t_ramp, 0.0, t_cruise) + (
        v1 * down - 0.5 * a0 * down ** 2)
    return s, v, t


def test_a_reading_that_falls_as_k_squared_is_met_in_one_more_try(helpers):
    """Steps of acceleration read as their size over the 2 ms stencil: stretching by k
    divides the reading by k^2, not k^3. Three tries of the cube root leave it over the
    limit; the net's tries take the power the readings show after the first, and pass
    at the square root of the first reading's excess (to the aim below the limit and a
    quantum)."""
    cfg = helpers.make_config(LAVAL)
    p0 = np.array([-0.05, 0.05, 5.0])
    plan = plan_subpaths(helpers.subpaths_of([p0, p0 + [0.1, 0.0, 0.0]], cfg), cfg,
                         quantum_s=Q)
    geom, phys = geom_of(plan.geom), _jerk_only(cfg)
    a, b = int(plan.sub.offsets[0]), int(plan.sub.offsets[1])
    task = Task(a, b, np.zeros(0), np.zeros(0))
    law = _trapezoid(float(geom.s[b - 1] - geom.s[a]), 0.1, 0.9)
    s, v, t = law
    over, worst = _read(geom, phys, task, law)
    r = worst / phys.jerk
    assert over > 0 and r > 2.0
    k = 1.0
    for _ in range(3):
        k *= r ** (1 / 3)
        r = _read(geom, phys, task, (s, v / k, t * k))[1] / phys.jerk
    assert r > 1.0

    sv, st, d = sn._stretched(geom, phys, Steps(Q, Q, JCON_TOL, 3), task, law, worst)
    assert d < np.inf and _read(geom, phys, task, (s, sv, st))[0] == 0
    square_root = t[-1] * np.sqrt(worst / (phys.jerk * (1 - sn.STRETCH_AIM)))
    assert square_root * 0.99 < d <= square_root * 1.01 + Q


def test_the_s_curve_in_place_of_jcons_windows_gives_way_to_a_faster_re_plan(helpers):
    """On a 5 mm semicircle, JCON's windows on the sweeps leave an excess, and the S-curve
    is taken in their place: within every limit, and reading within the jerk limit. The
    net still re-plans it at lower jerks, and one of those is faster: the planner's law is
    that re-plan, and it reads within the limit too."""
    cfg = load_config(helpers.ROOT / "configs" / "laval-3dof.yaml")
    th = np.linspace(0.0, np.pi, 17)
    pts = np.c_[5e-3 * np.sin(th), 5e-3 * (1 - np.cos(th)), np.full(17, 4.5)]
    plan = plan_subpaths(helpers.subpaths_of(pts, cfg), cfg, quantum_s=Q, keep_stages=True)
    assert plan.sub.n == 1 and plan.unresolved_jerk == 0
    off = plan.sub.offsets
    a, b = int(off[0]), int(off[1])
    x_env, _ = vcon(plan.bounds, off)
    geom, phys, dt = geom_of(plan.geom), physics_of(cfg, CHECK_TOL), cfg.planner.time_step_s
    task = Task(a, b, x_env, x_env[a:b])
    # JCON's windows on the AREST curve, as shape makes them, and the S-curve for them
    ms, mv = plan.stages[0]["arest"]
    js, jv, left = jcon(ms, mv, dt, phys.jerk, bounds=plan.bounds, s_grid=plan.geom.s_m,
                        rows=(a, b))
    assert left > 0
    L = float(geom.s[b - 1] - geom.s[a])
    rs, rv, rt, _, scurve = _use_secondary(rows_of(plan.bounds), task, L, phys.jerk, dt, js, jv,
                                           left)
    assert scurve
    sv, st, dur = sn.to_quantum(rv, rt, Q)
    assert _read(geom, phys, task, (rs, sv, st))[0] == 0
    assert plan.fallbacks == 1
    assert plan.duration_s[0] < dur - 0.5 * Q
    t, s, v = plan.law(0)
    assert _read(geom, phys, task, (s, v, t))[0] == 0


LINE_P0 = np.array([-0.01, 0.05, 5.0])
LOWER_JERK_PATHS = {"line-3mm": lambda h: [LINE_P0, LINE_P0 + [0.003, 0.0, 0.0]],
                    "line-50mm": lambda h: [LINE_P0, LINE_P0 + [0.05, 0.0, 0.0]],
                    "arc-r5mm": lambda h: h.circle_arc((0.0, 0.05, 5.0), 0.005, 90.0),
                    "arc-r20mm": lambda h: h.circle_arc((0.0, 0.05, 5.0), 0.02, 180.0)}


@pytest.mark.parametrize("rate_hz", [1000.0, 250.0])
@pytest.mark.parametrize("f", (1.0,) + sn.RESHAPE_JERK)
@pytest.mark.parametrize("name", sorted(LOWER_JERK_PATHS))
def test_no_law_at_a_lower_jerk_beats_quickest(helpers, name, f, rate_hz):
    """The net re-plans a subpath at f x the jerk limit only where _quickest at that jerk is
    below its best so far: every subpath planned whole with that jerk limit (to whole
    output quanta) takes at least _quickest's duration, and a straight one exactly that."""
    cfg = helpers.make_config({**LAVAL, "tangential_jerk_mps3": f * LAVAL["tangential_jerk_mps3"]})
    quantum = 1.0 / rate_hz
    plan = plan_subpaths(helpers.subpaths_of(np.asarray(LOWER_JERK_PATHS[name](helpers)), cfg),
                         cfg, quantum_s=quantum)
    x_env, _ = vcon(plan.bounds, plan.sub.offsets)
    steps = Steps(cfg.planner.time_step_s, quantum, JCON_TOL, 3)
    for j in range(plan.sub.n):
        a, b = int(plan.sub.offsets[j]), int(plan.sub.offsets[j + 1])
        bound = sn._quickest(rows_of(plan.bounds), geom_of(plan.geom), steps,
                             Task(a, b, x_env, x_env[a:b]), cfg.limits.tangential_jerk_mps3)
        assert 0.0 < bound <= plan.duration_s[j] + 1e-12, (j, bound, plan.duration_s[j])
        assert abs(bound / quantum - round(bound / quantum)) < 1e-9
        if name.startswith("line"):
            # a straight move's law is that S-curve: the bound is attained
            assert plan.duration_s[j] == pytest.approx(bound, abs=1e-12)


def _smooth_law(V, t_up, t_cruise, kink_at, kink_mps, kink_s):
    """A rest-to-rest law on a line: the speed rises to V over t_up s (a quintic
    smoothstep: its jerk within the limit), cruises t_cruise s, and falls the same way;
    at kink_at s into the cruise it steps up by kink_mps over kink_s s (an acceleration
    that starts and ends at once: the only place its samples read over). Knots (s, v, t)
    every Q, s integrated exactly from v."""
    T = 2 * t_up + t_cruise
    def speed(t):
        x = np.clip(t / t_up, 0.0, 1.0)
        y = np.clip((T - t) / t_up, 0.0, 1.0)
        up = x ** 3 * (10 - 15 * x + 6 * x * x)
        down = y ** 3 * (10 - 15 * y + 6 * y * y)
        kink = kink_mps * np.clip((t - t_up - kink_at) / kink_s, 0.0, 1.0)
        return (V + kink) * np.minimum(up, down)
    fine = np.linspace(0.0, T, int(round(T / Q)) * 64 + 1)
    vf = speed(fine)
    sf = np.r_[0.0, np.cumsum(0.5 * (vf[1:] + vf[:-1]) * np.diff(fine))]
    return sf[::64].copy(), vf[::64].copy(), fine[::64].copy()


def _kinked(helpers, kink_mps):
    """(plan, geom, phys, task, law) of a law with one kink mid-cruise on a straight line."""
    cfg = helpers.make_config(LAVAL)
    law = _smooth_law(0.05, 0.5, 1.5, 0.75, kink_mps, 0.02)
    p0 = np.array([-0.05, 0.05, 5.0])
    plan = plan_subpaths(helpers.subpaths_of([p0, p0 + [law[0][-1], 0.0, 0.0]], cfg), cfg,
                         quantum_s=Q)
    geom, phys = geom_of(plan.geom), _jerk_only(cfg)
    a, b = int(plan.sub.offsets[0]), int(plan.sub.offsets[1])
    assert geom.s[b - 1] - geom.s[a] == pytest.approx(law[0][-1], rel=1e-12)
    x_env, _ = vcon(plan.bounds, plan.sub.offsets)
    return plan, geom, phys, Task(a, b, x_env, x_env[a:b]), law


@pytest.fixture(scope="module")
def kinked(helpers):
    """A kink that reads 1.14 x the limit."""
    return _kinked(helpers, 0.0024)


def test_the_bump_rises_and_falls_smoothly_and_integrates_to_its_area():
    """_bump's w is 0, then 1 on [t0, t1], then 0, with value, slope and curvature
    continuous at the ramps' ends; its area is the integral of w (scipy's quadrature),
    and the whole bump's (t1 - t0) + ramp."""
    from scipy.integrate import quad
    t0, t1, ramp = 0.3, 0.45, 0.2
    bump = sn._bump.py_func
    for t in (-1.0, 0.05, 0.2, 0.3, 0.4, 0.5, 0.62, 0.9):
        area = quad(lambda x: bump(x, t0, t1, ramp)[0], -1.0, t, points=[0.1, 0.3, 0.45, 0.65],
                    epsabs=1e-13)[0]
        assert bump(t, t0, t1, ramp)[1] == pytest.approx(area, abs=1e-12)
    assert bump(2.0, t0, t1, ramp)[1] == pytest.approx(t1 - t0 + ramp, abs=1e-15)
    # central differences across each edge (a cubic smoothstep's curvature would jump by
    # 6 / ramp^2 = 150 there)
    e = 1e-6
    for edge in (t0 - ramp, t0, t1, t1 + ramp):
        w = [bump(edge + d, t0, t1, ramp)[0] for d in (-e, 0.0, e)]
        assert abs(w[2] - w[0]) / (2 * e) < 1e-6
        assert abs(w[2] - 2 * w[1] + w[0]) / e ** 2 < 0.1


def test_the_warped_law_is_the_law_off_the_ramps_and_k_times_slower_between_them(kinked):
    """_warped keeps the law before the first ramp, slows it uniformly by K between the
    ramps, shifts it by the time it gained after them, and on the ramps keeps s(t) of the
    law at each knot's original time, its speed divided by k there: it lasts
    (K - 1) (t1 - t0 + ramp) longer, and its knots on the ramps are at most dt / 2
    apart."""
    law = kinked[-1]
    s, v, t = law
    t0, t1, K, ramp = 0.9, 1.4, 1.3, 0.2
    ws, wv, wt = sn._warped.py_func(law, t0, t1, K, ramp, Q)
    assert wt[-1] == pytest.approx(t[-1] + (K - 1) * (t1 - t0 + ramp), abs=1e-12)
    assert np.all(np.diff(wt) > 0) and np.all(np.diff(ws) >= 0)
    tk = sn._warp_knots.py_func(t, t0, t1, ramp, Q)
    assert np.isin(t, tk).all() and len(tk) == len(wt)
    on_ramps = ((tk > t0 - ramp) & (tk < t0)) | ((tk > t1) & (tk < t1 + ramp))
    assert np.diff(tk)[on_ramps[1:] & on_ramps[:-1]].max() <= 0.5 * Q + 1e-12
    before = tk <= t0 - ramp
    between = (tk >= t0) & (tk <= t1)
    after = tk >= t1 + ramp
    own = np.searchsorted(t, tk)
    law_s, law_v = sample((t, s, v), tk)[:2]
    np.testing.assert_array_equal(wt[before], tk[before])
    np.testing.assert_allclose(wv[before], law_v[before], rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.diff(wt[between]), K * np.diff(tk[between]), rtol=1e-9)
    np.testing.assert_allclose(wv[between], law_v[between] / K, rtol=1e-12)
    np.testing.assert_allclose(wt[after] - tk[after], (K - 1) * (t1 - t0 + ramp), rtol=1e-12)
    np.testing.assert_allclose(wv[after], law_v[after], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ws, law_s, rtol=0, atol=1e-15)
    assert np.array_equal(ws[np.isin(tk, t)], s[own[np.isin(tk, t)]])


def test_a_kink_mid_cruise_is_slowed_where_it_is_and_nowhere_else(kinked):
    """A law whose only excess is a kink in its cruise: the warp reads within the limit
    (the planner's reading and docs/model.md's written out), is shorter than the uniform
    stretch, and is the law itself up to a ramp before the kink."""
    plan, geom, phys, task, law = kinked
    s, v, t = law
    over, worst, span = sn.jerk_reading(geom, task.a, task.b, law, Q, phys.jerk)
    kink = 0.5 + 0.75
    assert over > 0 and worst > 1.1 * phys.jerk
    assert kink - 0.006 <= span[0] <= span[1] <= kink + 0.02 + 0.006
    steps = Steps(Q, Q, JCON_TOL, 3)
    dur = t[-1]
    ws, wv, wt, wd = sn._warp(geom, phys, steps, task, law, worst, span,
                              (1 + sn.STRETCH_TAKEN_UP_TO) * dur)
    assert dur < wd <= (1 + sn.STRETCH_TAKEN_UP_TO) * dur
    assert abs(wd / Q - round(wd / Q)) < 1e-9
    assert sn.jerk_reading(geom, task.a, task.b, (ws, wv, wt), Q, phys.jerk)[0] == 0
    assert team_reading(_positions(plan, (ws, wv, wt)), Q).max() <= phys.jerk * (1 + 1e-9)
    # slowed near the kink alone: up to the first ramp, the law's own knots, stretched
    # uniformly to whole quanta (by under a quantum)
    first = span[0] - sn.WARP_REACH_S - sn.WARP_RAMP_S[0]
    n = int(np.sum(t < first))
    assert n > 0.4 * len(t)
    r = wt[n - 1] / t[n - 1]
    assert 1.0 <= r <= 1.0 + Q / wt[-1]
    np.testing.assert_array_equal(ws[:n], s[:n])
    np.testing.assert_allclose(wt[:n], t[:n] * r, rtol=1e-12)
    np.testing.assert_allclose(wv[:n], v[:n] / r, rtol=1e-12, atol=1e-15)
    _, _, sd = sn._stretched(geom, phys, steps, task, law, worst)
    assert wd < sd


def test_the_net_takes_the_law_slowed_near_its_excess_where_it_beats_the_stretch(helpers):
    """For a kink mild enough that the uniform stretch costs under STRETCH_TAKEN_UP_TO,
    safety_net returns the warp, which is shorter still: tried first where JCON left no
    windows, and after the stretch (which it must beat) where it left some."""
    plan, geom, phys, task, law = _kinked(helpers, 0.0021)
    steps = Steps(Q, Q, JCON_TOL, 3)
    dur = law[2][-1]
    over, worst, span = sn.jerk_reading(geom, task.a, task.b, law, Q, phys.jerk)
    assert over > 0
    warp = sn._warp(geom, phys, steps, task, law, worst, span, (1 + sn.STRETCH_TAKEN_UP_TO) * dur)
    stretch = sn._stretched(geom, phys, steps, task, law, worst)
    assert warp[3] < stretch[2] <= (1 + sn.STRETCH_TAKEN_UP_TO) * dur
    for left in (0, 1):
        _, fv, ft, d, still, fell = sn.safety_net.py_func(
            rows_of(plan.bounds), geom, phys, steps, task, law, dur, (-1, 0.0, (np.inf, -np.inf)),
            SWEEPS, left)
        assert fell and still == 0 and d == warp[3]
        np.testing.assert_array_equal(fv, warp[1])
        np.testing.assert_array_equal(ft, warp[2])
