"""VCON (vcon.py, paper 2.2): the maximum-speed envelope, every limit at zero tangential
acceleration, against closed forms.

* straight line, speed limit:        v_env = v_max
* straight line, cable speed limit:  v_env = rho'_max / max_k |e_k . t|
* circle of radius r, |a| <= a_max:  v_env = sqrt(a_max r)        (a = v^2 / r, normal)
* circle, geometric jerk |p'''| <= j: v_env = (j r^2)^(1/3)         (|p'''| = v^3 / r^2)
* circle, tensions only:             tau = f - v^2 W c, c the curvature vector (c - p)/r^2,
                                     so v^2 <= (f_k - tau_min)/(W c)_k where (W c)_k > 0
                                     and v^2 <= (tau_max - f_k)/(-(W c)_k) where < 0
* a point whose static tension is outside [tau_min, tau_max] is flagged (no speed works).

The largest x with some u (``_with_acceleration``) is the plain bisection's answer bit for
bit: its bracket only saves the bound reads whose outcome it already knows.

The envelope is evaluated on the geometry the planner fits (a natural cubic spline through
the resampled points), whose curvature is forced to 0 at the two ends: the circle tests
compare the interior, 20 knots (2 cm) away from each end. The chords are 1 mm, exact.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cdpr_slice2traj.mtts import vcon as vcon_mod
from cdpr_slice2traj.mtts.intervals import u_interval
from cdpr_slice2traj.mtts.vcon import vcon

END = 20          # knots left out at each end of a circle (natural spline end effect)


def envelope(helpers, points, limits, *, exact=True):
    cfg, sub, geom, bd = helpers.bounds_of(points, limits, exact=exact)
    x, bad = vcon(bd, sub.offsets)
    return sub.points_m, np.sqrt(x), bad, cfg


def line(p0, p1):
    return np.array([p0, p1], float)


def test_straight_line_speed_limit(helpers):
    p, v, bad, _ = envelope(helpers, line((-0.2, 0.1, 4.8), (0.3, -0.2, 5.1)), {"speed_mps": 0.7})
    assert not bad.any()
    assert v == pytest.approx(np.full(len(p), 0.7), rel=1e-12)


def test_straight_line_has_no_envelope_from_acceleration_or_tension(helpers):
    """At zero tangential acceleration a straight line asks nothing of the acceleration
    and tension limits: without a speed limit the envelope is unbounded (or, from the
    round-off curvature ~1e-13 /m of the fitted spline, beyond any physical speed)."""
    _, v, bad, _ = envelope(helpers, line((-0.2, 0.1, 4.8), (0.3, -0.2, 5.1)),
                            {"accel_mps2": 4.0, "tension_min_npkg": 2.0, "tension_max_npkg": 8.0})
    assert not bad.any()
    assert v.min() > 1e3


def test_straight_line_cable_speed_limit(helpers):
    p0, p1 = np.array([-0.4, 0.3, 4.6]), np.array([0.5, -0.2, 5.2])
    p, v, _, cfg = envelope(helpers, line(p0, p1), {"cable_speed_mps": 0.5})
    t = (p1 - p0) / np.linalg.norm(p1 - p0)
    e = np.transpose(helpers.unit_vectors(p, cfg.anchors()), (0, 2, 1))        # (K, cable, 3)
    want = 0.5 / np.abs(e @ t).max(axis=1)
    # each knot is also capped by its neighbours' value (vcon docstring)
    want = np.minimum(want, np.minimum(np.r_[want[1:], np.inf], np.r_[np.inf, want[:-1]]))
    assert v == pytest.approx(want, rel=1e-9)


@pytest.mark.parametrize("r, a_max", [(0.3, 1.0), (0.1, 4.0), (0.5, 0.5)])
def test_circle_total_acceleration(helpers, r, a_max):
    pts = helpers.circle_arc((0.0, 0.0, 5.0), r, 300.0)
    _, v, bad, _ = envelope(helpers, pts, {"accel_mps2": a_max})
    assert not bad.any()
    mid = v[END:-END]
    assert mid == pytest.approx(np.full(len(mid), math.sqrt(a_max * r)), rel=1e-3)


def test_circle_geometric_jerk(helpers):
    r, j = 0.3, 5.0                     # v = 0.766 m/s, v^2/r = 1.96 m/s^2: tensions stay > 0
    pts = helpers.circle_arc((0.0, 0.0, 5.0), r, 300.0)
    _, v, _, _ = envelope(helpers, pts, {"total_jerk_mps3": j})
    mid = v[END:-END]
    assert mid == pytest.approx(np.full(len(mid), (j * r * r) ** (1.0 / 3.0)), rel=1e-3)


def test_envelope_is_the_lowest_of_the_limits(helpers):
    pts = helpers.circle_arc((0.0, 0.0, 5.0), 0.3, 300.0)
    for vmax, amax in ((0.4, 1.0), (0.7, 1.0)):
        _, v, _, _ = envelope(helpers, pts, {"speed_mps": vmax, "accel_mps2": amax})
        mid = v[END:-END]
        assert mid == pytest.approx(np.full(len(mid), min(vmax, math.sqrt(amax * 0.3))), rel=1e-3)


def test_circle_near_the_edge_tension_envelope(helpers):
    """A circle near the workspace edge (cable 3 at 2.3..2.9 N/kg at rest), tensions only.

    The envelope is the largest x = s'^2 at which SOME tangential acceleration u keeps
    every tension in [2, 8] (tau = f - W (t u + n x), n = (c - p) / r^2): a linear
    program in (u, x) per point, solved here with scipy's linprog. It is at least the
    u = 0 value (the paper's VCON), which is checked too."""
    from scipy.optimize import linprog

    c, r = np.array([0.0, -0.9, 5.0]), 0.2
    p, v, bad, cfg = envelope(helpers, helpers.circle_arc(c, r, 300.0),
                              {"tension_min_npkg": 2.0, "tension_max_npkg": 8.0})
    assert not bad.any()
    W = np.linalg.inv(helpers.unit_vectors(p, cfg.anchors()))
    f = W[:, :, 2] * helpers.G
    wc = np.einsum("kij,kj->ki", W, (c - p) / r ** 2)
    t = np.gradient(p, axis=0)
    t /= np.linalg.norm(t, axis=1)[:, None]
    wt = np.einsum("kij,kj->ki", W, t)
    x = np.empty(len(p))
    for k in range(len(p)):
        # tau = f - wt u - wc x in [2, 8]  <=>  wt u + wc x <= f - 2,  -wt u - wc x <= 8 - f
        A = np.vstack([np.c_[wt[k], wc[k]], -np.c_[wt[k], wc[k]]])
        b = np.r_[f[k] - 2.0, 8.0 - f[k]]
        res = linprog([0.0, -1.0], A_ub=A, b_ub=b, bounds=[(None, None), (0.0, None)])
        x[k] = res.x[1]
    x = np.minimum(x, np.minimum(np.r_[x[1:], np.inf], np.r_[np.inf, x[:-1]]))
    want = np.sqrt(x)[END:-END]
    assert v[END:-END] == pytest.approx(want, rel=2e-3)
    with np.errstate(divide="ignore"):
        lo = np.where(wc > 0, (f - 2.0) / wc, np.inf)
        hi = np.where(wc < 0, (8.0 - f) / -wc, np.inf)
    x0 = np.minimum(lo, hi).min(axis=1)
    assert np.all(v[END:-END] >= np.sqrt(x0)[END:-END] * (1 - 1e-3))   # never below u = 0
    assert 0.4 < want.min() < want.max() < 1.5           # the tension limit does vary here


def test_statically_infeasible_points_are_flagged(helpers):
    """A line from inside the workspace to beyond its y < 0 edge: flagged exactly where the
    static tension (computed here) leaves [2, 8] N/kg."""
    pts = line((0.0, -1.0, 5.0), (0.0, -1.5, 5.0))
    p, _, bad, cfg = envelope(helpers, pts, {"tension_min_npkg": 2.0, "tension_max_npkg": 8.0})
    f = np.linalg.solve(helpers.unit_vectors(p, cfg.anchors()),
                        np.tile([0.0, 0.0, helpers.G], (len(p), 1))[:, :, None])[:, :, 0]
    outside = (f <= 2.0).any(axis=1) | (f >= 8.0).any(axis=1)
    assert outside[-1] and not outside[0]
    clear = np.minimum(np.abs(f - 2.0), np.abs(f - 8.0)).min(axis=1) > 1e-9
    assert np.array_equal(bad[clear], outside[clear])


def _plain_bisection(bd, x0):
    """_with_acceleration as a plain bisection that reads the bounds at every midpoint."""
    A, B, C, Q, R, xcap = bd.A, bd.B, bd.C, bd.Q, bd.R, bd.xcap
    x = x0.copy()
    for i in range(len(x0)):
        lo_x, hi_x = x0[i], xcap[i]
        if not hi_x > lo_x * (1.0 + 1e-9):
            continue
        if not np.isfinite(hi_x):
            hi_x = 4.0 * lo_x + 1.0
        if not np.less_equal(*u_interval(A, B, C, Q, R, i, lo_x)):
            continue
        if np.less_equal(*u_interval(A, B, C, Q, R, i, hi_x)):
            x[i] = hi_x if np.isfinite(xcap[i]) else lo_x
            continue
        for _ in range(vcon_mod.BISECTION_STEPS):
            mid = 0.5 * (lo_x + hi_x)
            if np.less_equal(*u_interval(A, B, C, Q, R, i, mid)):
                lo_x = mid
            else:
                hi_x = mid
        x[i] = lo_x
    return x


@pytest.mark.parametrize("limits", [
    {"tension_min_npkg": 2.0, "tension_max_npkg": 8.0},
    {"tension_min_npkg": 2.0, "tension_max_npkg": 8.0, "accel_mps2": 4.0},
    {"tension_min_npkg": 2.0, "tension_max_npkg": 8.0, "accel_mps2": 1.5,
     "cable_accel_mps2": 2.0, "speed_mps": 2.0}])
def test_acceleration_envelope_is_the_plain_bisections(helpers, limits):
    """On circles near the workspace edge, inside it and of 1 cm, and a wave, where the
    tension rows, the acceleration norm and the cable accelerations each bind:
    bit for bit the bisection that reads every midpoint, and its bracket holds x*."""
    th = np.linspace(0.0, 2.0 * math.pi, 200)
    paths = [helpers.circle_arc((0.0, -0.9, 5.0), 0.2, 300.0),
             helpers.circle_arc((0.1, 0.2, 5.0), 0.05, 340.0),
             np.c_[0.3 * np.cos(th), 0.1 * np.sin(3 * th), 5.0 + 0.02 * np.sin(th)],
             helpers.circle_arc((-0.1, 0.0, 5.0), 0.01, 300.0)]
    bisected = 0
    for pts in paths:
        _, _, _, bd = helpers.bounds_of(pts, limits, exact=False)
        x0, _ = vcon_mod._envelope(bd.B, bd.C, bd.Q, bd.R, bd.xcap)
        got = vcon_mod._with_acceleration(bd.A, bd.B, bd.C, bd.Q, bd.R, bd.xcap, x0)
        want = _plain_bisection(bd, x0)
        assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
        for i in np.flatnonzero(got > x0 * (1.0 + 1e-9)):
            hi_x = bd.xcap[i] if np.isfinite(bd.xcap[i]) else 4.0 * x0[i] + 1.0
            p, q = vcon_mod._bracket(bd.A, bd.B, bd.C, bd.Q, bd.R, i, x0[i], hi_x)
            if (p, q) != (x0[i], hi_x):
                assert np.less_equal(*u_interval(bd.A, bd.B, bd.C, bd.Q, bd.R, i, p))
                assert not np.less_equal(*u_interval(bd.A, bd.B, bd.C, bd.Q, bd.R, i, q))
                assert got[i] < q and q - p <= 4e-14 * q
                bisected += 1
    assert bisected > 50      # the bracket is found, not only the fallback
