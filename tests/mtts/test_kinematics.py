"""Point-mass kinematics and statics (kinematics.py) against hand-computed values.

A symmetric robot: three spools on a circle of radius 3 m in the plane z = 0 (robot frame,
z down), at 90, 210 and 330 degrees; the point (0, 0, 4) is 5 m from each (3-4-5
triangles). Every cable carries a third of the weight along its slope 4/5, so
tau = g * 5 / (3 * 4) = 5 g / 12 per kg.

With an acceleration a_y towards spool 1, the y and z rows of M tau = g - a read
-3 tau_1 + 3 tau' = -5 a_y and tau_1 + 2 tau' = 5 g / 4 (tau' = tau_2 = tau_3 by symmetry),
so tau_1 = 5 g / 12 + 10 a_y / 9 and tau' = 5 g / 12 - 5 a_y / 9.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cdpr_slice2traj.mtts.kinematics import (cable_lengths, cable_vectors, inverse_structure,
                                        static_tensions_npkg, structure_matrices, tensions_npkg)

G = 9.81
SYM = np.array([[3.0 * math.cos(math.radians(d)), 3.0 * math.sin(math.radians(d)), 0.0]
                for d in (90.0, 210.0, 330.0)])
P0 = np.array([[0.0, 0.0, 4.0]])


def test_symmetric_cable_lengths():
    assert cable_lengths(P0, SYM) == pytest.approx(np.full((1, 3), 5.0), abs=1e-12)
    # one point per row, one cable per column; 3-4-5 again from a spool's foot
    p = np.array([[0.0, 3.0, 4.0], [0.0, 0.0, 0.0]])
    l = cable_lengths(p, SYM)
    assert l.shape == (2, 3)
    assert l[0, 0] == pytest.approx(4.0, abs=1e-12)
    # spools 2 and 3 are 3*sqrt(3) from (0, 3): sqrt(27 + 16)
    assert l[0, 1:] == pytest.approx([math.sqrt(43.0)] * 2, abs=1e-12)
    assert l[1] == pytest.approx([3.0, 3.0, 3.0], abs=1e-12)


def test_laval_cable_lengths_by_hand(helpers):
    a = helpers.LAVAL_ANCHORS
    p = (0.2, -0.1, 5.0)
    want = [math.sqrt((p[0] - ak[0]) ** 2 + (p[1] - ak[1]) ** 2 + (p[2] - ak[2]) ** 2) for ak in a]
    assert cable_lengths(np.array([p]), a)[0] == pytest.approx(want, abs=1e-12)
    # spool 1 at (5.0655, -1.9978, -0.0652), the point (0, 0, 5):
    # sqrt(25.65929 + 3.99120 + 25.65625) = sqrt(55.30674)
    assert cable_lengths(np.array([[0.0, 0.0, 5.0]]), a)[0, 0] == pytest.approx(7.4368506, abs=1e-7)


def test_cable_vectors_and_unit_columns():
    d = cable_vectors(P0, SYM)
    assert d.shape == (1, 3, 3)
    assert np.allclose(d[0, 0], [0.0, -3.0, 4.0], atol=1e-12)      # p - a_1
    m = structure_matrices(P0, SYM)[0]
    assert np.allclose(m[:, 0], [0.0, -0.6, 0.8], atol=1e-12)     # column 1 = e_1
    assert np.allclose(np.linalg.norm(m, axis=0), 1.0, atol=1e-12)
    assert np.allclose(inverse_structure(P0, SYM)[0] @ m, np.eye(3), atol=1e-12)


def test_symmetric_static_tensions():
    f = static_tensions_npkg(P0, SYM)
    assert f == pytest.approx(np.full((1, 3), 5.0 * G / 12.0), abs=1e-12)    # 4.0875 N/kg
    assert f[0, 0] == pytest.approx(4.0875, abs=1e-12)
    # other gravity
    assert static_tensions_npkg(P0, SYM, 12.0) == pytest.approx(np.full((1, 3), 5.0), abs=1e-12)


def test_symmetric_tensions_under_acceleration():
    # downward (+z) acceleration unloads every cable: (g - a) 5/12; free fall = slack
    for az in (0.0, 2.0, G):
        tau = tensions_npkg(P0, np.array([[0.0, 0.0, az]]), SYM)
        assert tau == pytest.approx(np.full((1, 3), (G - az) * 5.0 / 12.0), abs=1e-12)
    # towards spool 1 (+y): tau_1 = 5g/12 + 10 a/9, tau_2 = tau_3 = 5g/12 - 5 a/9
    tau = tensions_npkg(P0, np.array([[0.0, 0.9, 0.0]]), SYM)[0]
    assert tau == pytest.approx([4.0875 + 1.0, 4.0875 - 0.5, 4.0875 - 0.5], abs=1e-12)


def test_a_point_above_the_spools_needs_negative_tension():
    # z points down: above the spool plane every cable would have to push
    f = static_tensions_npkg(np.array([[0.0, 0.0, -4.0]]), SYM)
    assert f == pytest.approx(np.full((1, 3), -5.0 * G / 12.0), abs=1e-12)


def test_newton_holds_at_random_points(helpers):
    rng = np.random.default_rng(7)
    a = helpers.LAVAL_ANCHORS
    p = np.c_[rng.uniform(-1, 1, 50), rng.uniform(-1, 1, 50), rng.uniform(4.0, 5.5, 50)]
    acc = rng.normal(0.0, 3.0, (50, 3))
    tau = tensions_npkg(p, acc, a)
    for pk, ak, tk in zip(p, acc, tau):
        e = [(pk - an) / math.dist(pk, an) for an in a]
        resid = sum(t * ek for t, ek in zip(tk, e)) - (np.array([0.0, 0.0, G]) - ak)
        assert np.abs(resid).max() < 1e-12


def test_inverse_structure_needs_three_cables():
    four = np.vstack([SYM, [[0.0, 0.0, -1.0]]])
    with pytest.raises(ValueError, match="exactly 3 cables"):
        inverse_structure(P0, four)
    assert cable_lengths(P0, four).shape == (1, 4)
