"""build_bounds makes its rows BLOCK_POINTS points at a time (bounds.py). The rows are
per point, but two caps read a neighbour: the geometric jerk reads the interval before a
point (none before the first), the cable jerk the next point's rho''.
Made in blocks of 7 points, so that block edges fall inside subpaths, at their ends and
next to sharp corners, every array is bit for bit the one made in a single block, for
three cables and for four (the wrench polygon), with every limit set. The three-cable
tension rows and the cable derivatives against independent references: Newton's law
solved by numpy, and central differences of the cable lengths along the path.
"""
from __future__ import annotations

import math
import types

import numpy as np
import pytest

from cdpr_slice2traj.mtts import bounds
from cdpr_slice2traj.mtts.geometry import evaluate, fit_geometry

LIMITS = {"speed_mps": 2.0, "accel_mps2": 4.0, "tangential_jerk_mps3": 50.0,
          "tension_min_npkg": 2.0, "tension_max_npkg": 8.0, "total_jerk_mps3": 80.0,
          "cable_speed_mps": 1.5, "cable_accel_mps2": 5.0, "cable_jerk_mps3": 60.0}
ARRAYS = ("A", "B", "C", "xcap", "Q", "R", "cap_source")


def _path():
    """A helix of 0.1 m radius, then a zigzag of sharp corners (several subpaths), z ~ 5 m."""
    th = np.linspace(0.0, 3.0 * math.pi, 120)
    helix = np.c_[0.1 * np.cos(th), 0.1 * np.sin(th), 5.0 - 0.01 * th]
    zig = [(-0.1 + 0.02 * k, 0.05 * (k % 2), helix[-1, 2]) for k in range(1, 9)]
    return np.vstack([helix, zig])


@pytest.mark.parametrize("n_cables", [3, 4])
def test_blocks_make_the_same_rows(helpers, monkeypatch, n_cables):
    anchors = [*map(tuple, helpers.LAVAL_ANCHORS)] + ([(0.0, 0.0, -0.1)] if n_cables == 4 else [])
    cfg = helpers.make_config(LIMITS, anchors=anchors)
    sub = helpers.subpaths_of(_path(), cfg)
    assert sub.n > 3
    g = fit_geometry(sub.points_m, sub.offsets)
    cap = np.where(np.arange(len(g.s_m)) % 5 == 0, 0.05, np.inf)
    whole = bounds.build_bounds(g, cap, cfg)
    assert len(g.s_m) < bounds.BLOCK_POINTS
    monkeypatch.setattr(bounds, "BLOCK_POINTS", 7)
    blocked = bounds.build_bounds(g, cap, cfg)
    for name in ARRAYS:
        a, b = getattr(whole, name), getattr(blocked, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert np.array_equal(a, b, equal_nan=True), name
    assert whole.labels == blocked.labels
    # the caps that read a neighbour bind somewhere (the total jerk, the cable jerk)
    assert {4, 5} <= set(np.unique(whole.cap_source).tolist())


def test_no_points_give_empty_rows(helpers):
    cfg = helpers.make_config(LIMITS)
    g = fit_geometry(np.zeros((0, 3)), np.array([0], np.int64))
    bd = bounds.build_bounds(g, np.zeros(0), cfg)
    assert bd.A.shape == (0, 12) and bd.xcap.shape == (0,) and len(bd.labels) == 12


def test_tension_rows_are_newtons_law(helpers):
    """At random (u, x) per point, the rows' tensions f - (A u + B x) are numpy's solution
    of M tau = g - a, a = d1 u + d2 x, M's columns the unit cable vectors."""
    cfg = helpers.make_config(LIMITS)
    g = fit_geometry(*(lambda s: (s.points_m, s.offsets))(helpers.subpaths_of(_path(), cfg)))
    bd = bounds.build_bounds(g, np.full(len(g.s_m), np.inf), cfg)
    tau_min, tau_max = cfg.cable_tension_bounds_npkg()
    rng = np.random.default_rng(7)
    u = rng.uniform(-4.0, 4.0, len(g.s_m))
    x = rng.uniform(0.0, 1.0, len(g.s_m))
    d = g.points_m[:, None, :] - cfg.anchors()[None, :, :]
    M = np.transpose(d / np.linalg.norm(d, axis=2, keepdims=True), (0, 2, 1))
    d1, d2 = g.knot_derivatives(0, len(g.s_m))
    acc = d1 * u[:, None] + d2 * x[:, None]
    want = np.linalg.solve(M, (np.array([0.0, 0.0, cfg.gravity_z_mps2]) - acc)[..., None])[..., 0]
    f = bd.C[:, :3] + tau_min
    got = f - (bd.A[:, :3] * u[:, None] + bd.B[:, :3] * x[:, None])
    assert np.allclose(got, want, rtol=0, atol=1e-9)
    assert np.allclose(tau_max - bd.C[:, 3:6], f, rtol=0, atol=1e-12)
    assert np.array_equal(bd.A[:, 3:6], -bd.A[:, :3]) and np.array_equal(bd.B[:, 3:6], -bd.B[:, :3])
    at_rest = want - np.linalg.solve(M, -acc[..., None])[..., 0]
    assert np.allclose(bounds.static_tensions_npkg(g.points_m, cfg), at_rest, rtol=0, atol=1e-9)


def test_cable_derivatives_are_the_lengths_derivatives(helpers):
    """rho against the cable lengths, rho' (w.r.t. arc length) against their central
    differences along the helix, and rho'' against (|p'|^2 + (p - a) . p'' - rho'^2) / rho,
    the second derivative of |p - a|."""
    cfg = helpers.make_config(LIMITS)
    sub = helpers.subpaths_of(_path()[:120], cfg)
    g = fit_geometry(sub.points_m, sub.offsets)
    assert len(g.offsets) == 2       # one subpath
    an = cfg.anchors()
    d1, d2 = g.knot_derivatives(0, len(g.s_m))
    rho, r1, r2 = bounds.cable_derivatives(types.SimpleNamespace(points_m=g.points_m, d1=d1,
                                                                 d2=d2), an)
    inner = slice(5, len(g.s_m) - 5)
    s = g.s_m[inner]
    h = 1e-6
    length = [np.linalg.norm(evaluate(g, 0, s + k * h)[:, None, :] - an[None], axis=2)
              for k in (-1, 0, 1)]
    assert np.allclose(rho[inner], length[1], rtol=0, atol=1e-12)
    assert np.allclose(r1[inner], (length[2] - length[0]) / (2 * h), rtol=0, atol=1e-6)
    d = g.points_m[:, None, :] - an[None]
    want = (np.sum(d1 ** 2, axis=1)[:, None] + np.einsum("mnk,mk->mn", d, d2)
            - r1 ** 2) / rho
    assert np.allclose(r2, want, rtol=0, atol=1e-9)
