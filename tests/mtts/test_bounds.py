"""build_bounds makes its rows BLOCK_POINTS points at a time (bounds.py). The rows are
per point, but two caps read a neighbour: the geometric jerk reads the interval before a
point (before the first point, the last one's), the cable jerk the next point's rho''.
Made in blocks of 7 points, so that block edges fall inside subpaths, at their ends and
next to sharp corners, every array is bit for bit the one made in a single block, for
three cables and for four (the wrench polygon), with every limit set.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cdpr_slice2traj.mtts import bounds
from cdpr_slice2traj.mtts.geometry import fit_geometry

LIMITS = {"speed_mps": 2.0, "accel_mps2": 4.0, "tangential_jerk_mps3": 50.0,
          "tension_min_npkg": 2.0, "tension_max_npkg": 8.0, "total_jerk_mps3": 80.0,
          "cable_speed_mps": 1.5, "cable_accel_mps2": 5.0, "cable_jerk_mps3": 60.0}
ARRAYS = ("A", "B", "C", "xcap", "Q", "R", "static_npkg", "cap_source")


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
