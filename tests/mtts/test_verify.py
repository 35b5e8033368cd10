"""The planner's own check (verify.py) reads a sparse subset of a slow cruise's samples;
it must find what reading every sample finds.

A slow (1.5 and 6 mm/s) subpath of 12 mm with a bend of 2 mm radius in the middle is
planned; its output law is then read by the check (verify._read_samples, sparse on the
cruise, with the excess of every sample it reads kept) and by an evaluation of every sample (verify._excess and sampled_jerk.check_reading on all
positions). On the cruise (3 mm from either end on), with the acceleration limit set so
that the bend exceeds it, both find the excess, at the same worst value (to 1e-3 of the
limit), and within the limits neither does; the worst jerk reading agrees to 1 m/s^3;
and the sparse check evaluated less than 90 % of the samples.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cdpr_slice2traj.mtts import verify
from cdpr_slice2traj.mtts.pathsplit import pathsplit
from cdpr_slice2traj.mtts.planner import plan_subpaths
from cdpr_slice2traj.mtts.sampled_jerk import check_reading, held, pad_rows, stride
from cdpr_slice2traj.types import Toolpaths

LAVAL = {"speed_mps": 2.0, "accel_mps2": 4.0, "tangential_jerk_mps3": 50.0,
         "tension_min_npkg": 2.0, "tension_max_npkg": 8.0}
DT = 0.001


def bent_line():
    """6 mm along x, a quarter circle of 2 mm radius, 6 mm along y (z = 5 m)."""
    th = np.linspace(0.0, math.pi / 2, 9)
    arc = np.c_[6e-3 + 2e-3 * np.sin(th), 2e-3 * (1 - np.cos(th))]
    xy = np.vstack([[0.0, 0.0], arc, [8e-3, 8e-3]])
    return np.c_[xy - [0.0, 0.05], np.full(len(xy), 5.0)]


@pytest.fixture(scope="module", params=[0.0015, 0.006], ids=["1.5mm/s", "6mm/s"])
def slow(request, helpers):
    cfg = helpers.make_config(LAVAL)
    pts = bent_line()
    tp = dataclasses.replace(Toolpaths.single(pts), exact=np.ones(len(pts), bool),
                             speed_cap_mps=np.full(len(pts), request.param))
    sub = pathsplit(tp, math.radians(cfg.planner.beta_max_deg), cfg.planner.segment_length_m)
    plan = plan_subpaths(sub, cfg, quantum_s=DT)
    assert plan.sub.n == 1
    return cfg, plan, request.param


def _both(cfg, plan, amax):
    g = plan.geom
    t_law, s_law, v_law = plan.law(0)
    a, b = int(plan.sub.offsets[0]), int(plan.sub.offsets[1])
    lo, hi = cfg.cable_tension_bounds_npkg()
    args = (cfg.anchors(), cfg.robot.gravity_mps2, lo, hi, amax, 2.0, 0.0)
    # every sample the check evaluates, its excess kept
    ss, ex, worst, _, _ = verify._read_samples(g.points_m, g.u_m, g.s_m, g.d2u, a, b, t_law, s_law,
                                            v_law, DT, *args, np.inf, True)
    K = int(round(t_law[-1] / DT)) + 1
    pad, h = pad_rows(DT), stride(DT)
    P = np.empty((K + 2 * pad, 3))
    ss_all, ex_all = verify._excess(g.points_m, g.u_m, g.s_m, g.d2u, a, b, t_law, s_law, v_law, DT,
                                    K, *args, P, pad)
    P[:pad] = P[pad]
    P[pad + K:] = P[pad + K - 1]
    jt, j1 = check_reading(P, DT)
    worst_all = max(held(jt[r], j1[r], r - pad, K - 1, DT) for r in range(pad - 2 * h, pad + K + 2 * h))
    # the cruise: away from the ends, where the S-curve accelerates (every sample is read)
    L = s_law[-1]
    mid, mid_all = (ss > 3e-3) & (ss < L - 3e-3), (ss_all > 3e-3) & (ss_all < L - 3e-3)
    return ex[mid], ex_all[mid_all], worst, worst_all, len(ss), K


def test_the_sparse_check_finds_the_bend(slow):
    cfg, plan, v = slow
    # the bend's centripetal acceleration is v^2 / r: a limit at 90 % of it
    amax = 0.9 * v * v / 2e-3
    ex, ex_all, worst, worst_all, n_read, K = _both(cfg, plan, amax)
    assert ex_all.max() > 0.05
    assert ex.max() == pytest.approx(ex_all.max(), abs=1e-3)
    assert worst == pytest.approx(worst_all, abs=1.0)
    assert n_read < 0.9 * K, (n_read, K)


def test_within_the_limits_both_read_no_excess(slow):
    cfg, plan, v = slow
    ex, ex_all, *_ = _both(cfg, plan, 4.0)
    assert ex.max() <= 0.0 and ex_all.max() <= 0.0
    assert ex.max() == pytest.approx(ex_all.max(), abs=1e-3)


@pytest.mark.parametrize("window", [64, 1000])
def test_windows_read_what_one_window_reads(slow, monkeypatch, window):
    """The check reads READ_WINDOW rows at a time, each window's sample indices found as
    it goes: read in windows of 64 and 1000 rows (the Python source, with the compiled
    helpers), the slow subpath gives bit for bit what the compiled check gives in one,
    with every sample's excess kept and with only the excesses (the bend's, over 90 % of
    its centripetal acceleration), and the same jerk readings (over 1 m/s^3)."""
    cfg, plan, v = slow
    g = plan.geom
    t_law, s_law, v_law = plan.law(0)
    a, b = int(plan.sub.offsets[0]), int(plan.sub.offsets[1])
    lo, hi = cfg.cable_tension_bounds_npkg()
    args = (g.points_m, g.u_m, g.s_m, g.d2u, a, b, t_law, s_law, v_law, DT, cfg.anchors(),
            cfg.robot.gravity_mps2, lo, hi, 0.9 * v * v / 2e-3, 2.0, 0.0, 1.0)
    for every in (True, False):
        one = verify._read_samples(*args, every)
        if every:
            assert len(one[0]) + 2 * pad_rows(DT) < verify.READ_WINDOW
        monkeypatch.setattr(verify, "READ_WINDOW", window)
        many = verify._read_samples.py_func(*args, every)
        monkeypatch.undo()
        assert np.array_equal(one[0], many[0]) and np.array_equal(one[1], many[1])
        assert (one[2], one[3], one[4]) == (many[2], many[3], many[4])
        assert len(one[0]) > 0 and one[3] > 0
