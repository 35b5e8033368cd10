"""The tangential jerk of the written samples (issues 5, 11), read as docs/model.md defines it.

Each case is a subpath that the planner used to write with a sampled tangential jerk
above the limit (cdpr-plan check: 55 m/s^3 allowed for 50), taken from the Cura print of
the shared G-code (cura_slicer.gcode, placed by test_e2e_shared_gcode.placed_config):

* a straight 0.56 mm move (Cura line 2496): where the forward AREST sweep meets the end
  curve it kinks (80 m/s^3 read by JCON, 78.6 in the samples); JCON's first window did
  not span the stencil that read it, was accepted with the kink outside it and counted
  as a fix, so nothing was reported;
* the start of a fill path (Cura line 9741): three 2 um steps turning 16 degrees, then
  0.27 mm steps. The C2 spline curls there (curvature 9e4 /m), and below 1 mm/s the
  check reads |p'''|, which holds curvature terms (3 kappa s' s'' ...): 84 m/s^3 at the
  sixth sample while d3s/dt3 is 47.5. JCON reads s(t) only (and leaves the first 8
  samples alone); the planner's safety net reads the samples as the check does.

The samples are made as the writers make them (assemble.subpath_samples, each subpath
from a whole sample, joined at rest); their tangential jerk is read here with docs/model.md's
stride-h stencil (within 0.5 % of the limit), every other quantity by check.check_arrays.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cdpr_slice2traj.output.assemble import subpath_samples
from cdpr_slice2traj.check.checker import check_arrays
from cdpr_slice2traj.mtts.kernel_args import geom_of
from cdpr_slice2traj.mtts.kinematics import cable_lengths
from cdpr_slice2traj.mtts.pathsplit import pathsplit
from cdpr_slice2traj.mtts.planner import plan_subpaths
from cdpr_slice2traj.mtts.safety_net import jerk_reading
from cdpr_slice2traj.mtts.sampled_jerk import own_share, stride, stride_reading
from cdpr_slice2traj.types import Toolpaths

LAVAL = {"speed_mps": 2.0, "accel_mps2": 4.0, "tangential_jerk_mps3": 50.0,
         "tension_min_npkg": 2.0, "tension_max_npkg": 8.0}
P0 = np.array([0.0, 0.05, 5.0])


def straight_move():
    return [P0, P0 + np.array([0.000559, 0.0, 0.0])]


def cura_curl():
    steps_um = [(-2.04, 0.39), (-2.07, 0.07), (-2.06, -0.25), (-258.41, -52.66),
                (-265.61, -50.58)] + [(-266.82, -43.75)] * 9
    pts = [P0]
    for dx, dy in steps_um:
        pts.append(pts[-1] + np.array([dx, dy, 0.0]) * 1e-6)
    return pts


CASES = {"straight 0.56 mm, 100 mm/s": (straight_move, 0.1),
         "curl of 2 um steps, 25 mm/s": (cura_curl, 0.025),
         "curl of 2 um steps, no feedrate": (cura_curl, None)}


def plan(helpers, points, cap):
    cfg = helpers.make_config(LAVAL)
    tp = Toolpaths.single(np.asarray(points, float))
    tp = dataclasses.replace(tp, exact=np.ones(len(tp.points_m), bool))
    if cap is not None:
        tp = dataclasses.replace(tp, speed_cap_mps=np.full(len(tp.points_m), cap))
    sub = pathsplit(tp, math.radians(cfg.planner.beta_max_deg), cfg.planner.segment_length_m)
    return cfg, plan_subpaths(sub, cfg, quantum_s=0.001)


def written(plan, cfg):
    """(t, cable lengths) of the plan's samples at 1 kHz, as the writers make them."""
    pos = [subpath_samples(plan, j, 1000.0)[1] for j in range(plan.sub.n)]
    pos.append(plan.sub.points_m[-1][None])
    P = np.concatenate(pos)
    return np.arange(len(P)) / 1000.0, cable_lengths(P, cfg.anchors())


def team_reading(P, dt, h=None):
    """docs/model.md's tangential jerk of positions P (K, 3), written out here on its own:
    stride h = max(1, round(0.002 / dt)) unless given, the 5-point third difference where
    |v| < 1 mm/s."""
    h = max(1, round(0.002 / dt)) if h is None else h
    H = h * dt
    k = np.arange(2 * h, len(P) - 2 * h)

    def v(i):
        return (P[i + h] - P[i - h]) / (2 * H)

    def at(i):
        a = (P[i + h] - 2 * P[i] + P[i - h]) / H ** 2
        return np.einsum("ij,ij->i", v(i), a) / np.maximum(np.linalg.norm(v(i), axis=1), 1e-300)

    jt = np.abs(at(k + h) - at(k - h)) / (2 * H)
    j5 = np.linalg.norm(P[k + 2 * h] - 2 * P[k + h] + 2 * P[k - h] - P[k - 2 * h], axis=1) / (2 * H ** 3)
    return np.where(np.linalg.norm(v(k), axis=1) < 1e-3, j5, jt)


def as_written(P, anchors):
    """Positions P (K, 3) as a reader of the written file sees them: their cable lengths
    to 9 decimals, turned back into positions (Newton from P: the rounding moves them by
    about 1 nm)."""
    an = np.asarray(anchors, float)
    L = np.round(np.linalg.norm(P[:, None, :] - an[None], axis=2), 9)
    Q = np.array(P, float)
    for _ in range(3):
        d = Q[:, None, :] - an[None]
        r = np.linalg.norm(d, axis=2)
        Q = Q - np.linalg.solve(d / r[:, :, None], (r - L)[:, :, None])[:, :, 0]
    return Q


def written_positions(plan, cfg):
    """The written samples' positions (1 kHz), as read back from their lengths."""
    pos = [subpath_samples(plan, j, 1000.0)[1] for j in range(plan.sub.n)]
    pos.append(plan.sub.points_m[-1][None])
    return as_written(np.concatenate(pos), cfg.anchors())


@pytest.mark.parametrize("name", sorted(CASES))
def test_written_samples_keep_the_tangential_jerk_limit(helpers, name):
    make, cap = CASES[name]
    cfg, p = plan(helpers, make(), cap)
    worst = team_reading(written_positions(p, cfg), 0.001).max()
    assert worst <= 1.005 * LAVAL["tangential_jerk_mps3"], (name, worst)
    # nothing else given up for it
    t, L = written(p, cfg)
    report = check_arrays(t, L, cfg)
    assert all(f.key == "tangential_jerk" for f in report.failures), \
        [f.key for f in report.failures]


def test_the_planners_reading_is_the_teams(helpers):
    """sampled_jerk reads a subpath's samples as docs/model.md defines the reading (within the
    written digits' noise), and holds the 1-sample reading to ONE_SAMPLE_TOL. (Called as the
    safety net calls it, through safety_net.jerk_reading: the suite compiles it once.)"""
    from cdpr_slice2traj.mtts.sampled_jerk import ONE_SAMPLE_TOL
    cfg, p = plan(helpers, cura_curl(), 0.025)
    P = written_positions(p, cfg)
    worst_check = max(team_reading(P, 0.001).max(),
                      team_reading(P, 0.001, h=1).max() / (1 + ONE_SAMPLE_TOL))
    a, b = int(p.sub.offsets[0]), int(p.sub.offsets[1])
    t_law, s, v = p.law(0)
    over, worst, _ = jerk_reading(geom_of(p.geom), a, b, (s, v, t_law), 0.001, 50.0)
    assert over == 0
    assert worst == pytest.approx(worst_check, abs=2.0)   # the 1-sample reading: 1 nm noise


def test_the_safety_net_costs_little_on_the_curl(helpers):
    """The curl is fixed by planning again at a lower jerk, not by the S-curve at the
    curl's speed cap over the whole subpath (0.64 s, five times the time)."""
    cfg, p = plan(helpers, cura_curl(), None)
    assert p.fallbacks == 1
    assert float(p.duration_s.sum()) <= 0.25


def test_chunk_samples_match_subpath_samples(helpers):
    """The compiled sampler of a whole plan (what the writers use) gives what the
    per-subpath reference gives, on a zigzag (several subpaths) and the curl."""
    from cdpr_slice2traj.output.assemble import chunk_samples
    zig = [P0 + np.array([0.01 * i, 0.004 * (i % 2), 0.0]) for i in range(6)]
    for points, cap in ((zig, 0.1), (cura_curl(), 0.025)):
        _, pl = plan(helpers, points, cap)
        start, pos, speed, acc, e, line = chunk_samples(pl, 1000.0)
        assert pl.sub.n >= (5 if points is zig else 1)
        for j in range(pl.sub.n):
            n, p, sp, ac, ee, ln = subpath_samples(pl, j, 1000.0)
            i0, i1 = start[j], start[j + 1]
            assert i1 - i0 == n
            np.testing.assert_allclose(pos[i0:i1], p, rtol=0, atol=1e-13)
            np.testing.assert_allclose(speed[i0:i1], sp, rtol=1e-12, atol=1e-13)
            np.testing.assert_allclose(acc[i0:i1], ac, rtol=1e-12, atol=1e-10)
            np.testing.assert_allclose(e[i0:i1], ee, rtol=0, atol=1e-12)
            np.testing.assert_array_equal(line[i0:i1], ln)


@pytest.mark.parametrize("rate", [200.0, 250.0, 1000.0])
def test_own_share_is_what_the_stencil_reads_of_a_start_at_full_jerk(rate):
    """A straight line that starts at rest at t0 with jerk J (p = J (t - t0)^3 / 6 after
    t0, rest before): the reading at a sample near t0 is J times the share of its stencil
    that lies after t0, which is own_share's for a subpath starting at t0."""
    dt, J = 1.0 / rate, 40.0
    h = stride(dt)
    n0 = 20                                        # the start's sample
    t = (np.arange(60) - n0) * dt
    u = np.array([0.6, 0.8, 0.0])
    P = np.array([0.0, 0.0, 5.0]) + (J * np.maximum(t, 0.0) ** 3 / 6)[:, None] * u
    jt = stride_reading(P, dt, h)
    for k in range(n0 - 2 * h, n0 + 2 * h + 1):
        # the 5-point |p'''| where slow, the tangential reading beyond: both J on the line
        expect = J * own_share(k - n0, 1000, dt, h)
        jj = np.linalg.norm(P[k + 2 * h] - 2 * P[k + h] + 2 * P[k - h] - P[k - 2 * h]) / (2 * (h * dt) ** 3)
        assert jj == pytest.approx(expect, rel=1e-9, abs=1e-9)
        if k < n0 + h:
            assert jt[k] == pytest.approx(expect, rel=1e-9, abs=1e-9)
    assert own_share(0, 1000, dt, h) == pytest.approx(0.5)
    assert own_share(h, 1000, dt, h) == pytest.approx(11 / 12)
    assert own_share(2 * h, 1000, dt, h) == 1.0 and own_share(-2 * h, 1000, dt, h) == 0.0
