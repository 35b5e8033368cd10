"""ACON (acon.py, paper 2.3): the fastest curve under the VCON envelope that meets every
acceleration-level limit in both directions of travel, on the knot grid (x = s'^2, constant
s'' = u on each segment, x[i+1] = x[i] + 2 h u[i]).

* straight line, |s''| <= a, v <= v_max: x(s) = min(2 a s, v_max^2, 2 a (L - s)) exactly
  (constant acceleration is exact on the grid), the backward bound min(v_max^2, 2 a (L - s));
* vertical line near the workspace edge, tensions only binding: a = (0, 0, a_z) gives
  tau = f (1 - a_z / g) for every cable, so moving down the acceleration is at most
  g (1 - tau_min / min_k f_k) and the braking at most g (tau_max / max_k f_k - 1): the curve
  is the bang-bang solution of those, integrated here on a 10 um grid;
* the problem is time-reversal symmetric (tension depends on position and acceleration
  only), so the curve of the reversed path is the mirror image;
* on a circle near the edge, every knot's (u, x) keeps the tensions and |a| within limits.
"""
from __future__ import annotations

import numpy as np
import pytest

from cdpr_slice2traj.mtts.acon import acon
from cdpr_slice2traj.mtts.vcon import vcon

LAVAL = {"speed_mps": 2.0, "accel_mps2": 4.0, "tension_min_npkg": 2.0, "tension_max_npkg": 8.0}
TOP, BOTTOM = (0.0, -1.2, 4.5), (0.0, -1.2, 5.5)      # cable 3: 2.26 -> 2.03 N/kg at rest
END = 20                                                # knots near the ends of a circle


def run_acon(helpers, points, limits, *, jerk=None, exact=True):
    cfg, sub, g, bd = helpers.bounds_of(points, limits, exact=exact)
    x_env, bad = vcon(bd, sub.offsets)
    assert not bad.any()
    x, x_back = acon(bd, x_env, g.s_m, sub.offsets, jerk)
    return sub.points_m, g.s_m, x_env, x, x_back, cfg


def vertical_reference(helpers, p0, p1, cfg, s_query, n=100_001):
    """Bang-bang v(s) of a vertical line moving down under the tension limits (and the
    config's speed and acceleration limits), on a fine grid, at s_query."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    L = np.linalg.norm(p1 - p0)
    assert p1[2] > p0[2] and np.allclose(p0[:2], p1[:2])
    s = np.linspace(0.0, L, n)
    p = p0 + s[:, None] * (p1 - p0) / L
    f = np.linalg.solve(helpers.unit_vectors(p, cfg.anchors()),
                        np.tile([0.0, 0.0, helpers.G], (n, 1))[:, :, None])[:, :, 0]
    lo, hi = cfg.tension_bounds_npkg()
    amax = np.inf if cfg.limits.accel_mps2 is None else cfg.limits.accel_mps2
    vmax = np.inf if cfg.limits.speed_mps is None else cfg.limits.speed_mps
    acc = np.minimum(helpers.G * (1.0 - lo / f.min(axis=1)), amax)     # downward, tau = f(1-a/g)
    brk = np.minimum(helpers.G * (hi / f.max(axis=1) - 1.0), amax)     # upward, tau = f(1+a/g)
    ds = np.diff(s)
    xf = np.concatenate([[0.0], np.cumsum(2.0 * 0.5 * (acc[1:] + acc[:-1]) * ds)])
    xb = np.concatenate([np.cumsum((2.0 * 0.5 * (brk[1:] + brk[:-1]) * ds)[::-1])[::-1], [0.0]])
    x = np.minimum(np.minimum(xf, xb), vmax ** 2)
    return np.sqrt(np.interp(s_query, s, x)), acc, brk


@pytest.mark.parametrize("L, vmax, amax", [(0.6, 0.5, 2.0), (0.1, 2.0, 2.0), (1.0, 2.0, 4.0)])
def test_straight_line_is_the_trapezoid(helpers, L, vmax, amax):
    p0 = np.array([-0.3, 0.1, 5.0])
    p1 = p0 + L * np.array([0.6, 0.0, 0.8])
    _, s, x_env, x, x_back, _ = run_acon(helpers, [p0, p1], {"speed_mps": vmax, "accel_mps2": amax})
    assert s[-1] == pytest.approx(L, rel=1e-12)
    want = np.minimum(np.minimum(2 * amax * s, vmax ** 2), 2 * amax * (L - s))
    assert x == pytest.approx(want, rel=1e-9, abs=1e-12)
    assert x_back == pytest.approx(np.minimum(vmax ** 2, 2 * amax * (L - s)), rel=1e-9, abs=1e-12)
    assert x[0] == 0.0 and x[-1] == 0.0
    assert np.all(x <= x_env)


def test_vertical_line_is_the_tension_bang_bang(helpers):
    p, s, x_env, x, _, cfg = run_acon(helpers, [TOP, BOTTOM], LAVAL)
    want, acc, brk = vertical_reference(helpers, TOP, BOTTOM, cfg, s)
    # the tension limits, not the 4 m/s^2 nor the 2 m/s, are what bind
    assert acc.max() < 0.3 * 4.0 and brk.max() < 0.95 * 4.0 and want.max() < 0.55 * 2.0
    # 1 mm knots against a 10 um reference: 0.2 % of the peak speed
    assert np.sqrt(x) == pytest.approx(want, abs=2e-3 * want.max())


def test_reversed_path_gives_the_mirror_curve(helpers):
    _, s, _, x, _, _ = run_acon(helpers, [TOP, BOTTOM], LAVAL)
    _, s2, _, x2, _, _ = run_acon(helpers, [BOTTOM, TOP], LAVAL)
    assert s2 == pytest.approx(s, abs=1e-12)
    v, v2 = np.sqrt(x), np.sqrt(x2[::-1])
    assert v2 == pytest.approx(v, abs=2e-3 * v.max())
    # and the tensions are what makes it asymmetric in s: no mirror symmetry of one curve
    assert np.abs(v - v[::-1]).max() > 0.1 * v.max()


def test_circle_near_the_edge_keeps_every_limit_at_the_knots(helpers):
    """At knot i, with u_i = (x_{i+1} - x_i) / (2 h_i) and x_i (how ACON evaluates a
    segment), the tensions and |a| computed here from the exact circle are in range."""
    c, r = np.array([0.0, -0.9, 5.0]), 0.2
    p, s, x_env, x, _, cfg = run_acon(helpers, helpers.circle_arc(c, r, 300.0), LAVAL)
    u = np.diff(x) / (2.0 * np.diff(s))
    th = np.arctan2(p[:, 1] - c[1], p[:, 0] - c[0])
    t = np.c_[-np.sin(th), np.cos(th), np.zeros(len(p))]
    acc = t[:-1] * u[:, None] + ((c - p) / r ** 2)[:-1] * x[:-1, None]
    tau = helpers.tensions(p[:-1], acc, cfg.anchors())[END:-END]
    assert tau.min() >= 2.0 - 1e-4 and tau.max() <= 8.0 + 1e-4
    assert np.linalg.norm(acc, axis=1)[END:-END].max() <= 4.0 * (1 + 1e-4)
    # and it is not trivially slow: some tension limit is reached
    assert min(tau.min() - 2.0, 8.0 - tau.max()) < 1e-3
    assert np.all(x <= x_env * (1 + 1e-12))


def test_jerk_limited_acon_stays_under_the_envelope(helpers):
    """The grid-level jerk ramp (an ACON option the planner leaves to the time-domain
    sweeps) stays under the envelope and rests at both ends. It need not lie under the
    jerk-free ACON: where the bounds narrow with speed, the greedy largest-u forward pass
    is not the pointwise highest feasible curve, and a gentler ramp can arrive higher."""
    c, r = np.array([0.0, -0.9, 5.0]), 0.2
    pts = helpers.circle_arc(c, r, 300.0)
    _, _, x_env, x, _, _ = run_acon(helpers, pts, LAVAL)
    _, _, _, xj, _, _ = run_acon(helpers, pts, LAVAL, jerk=50.0)
    assert np.all(xj <= x_env * (1 + 1e-12))
    assert xj[0] == 0.0 and xj[-1] == 0.0
    assert xj.max() > 0.5 * x.max()
