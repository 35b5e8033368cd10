"""timelaw.law_on_grid: a time law read back at path points, against analytic laws.

The Hermite law through the knots of a constant-acceleration or constant-jerk motion is
that motion exactly, so at any distance s its x = s'^2 and u = s'' are known in closed
form: s = a t^2 / 2 gives x = 2 a s, u = a; s = j t^3 / 6 gives t = (6 s / j)^(1/3),
x = (j t^2 / 2)^2, u = j t.
"""
from __future__ import annotations

import numpy as np
import pytest

from cdpr_slice2traj.mtts.timelaw import law_on_grid


def _law(t, s, v):
    return np.asarray(t, float), np.asarray(s, float), np.asarray(v, float)


def _read(laws, grids):
    """law_on_grid over ragged laws and grids, one subpath each."""
    t, s, v = (np.concatenate([law[i] for law in laws]) for i in range(3))
    prof_off = np.cumsum([0] + [len(law[0]) for law in laws]).astype(np.int64)
    offsets = np.cumsum([0] + [len(g) for g in grids]).astype(np.int64)
    return law_on_grid(t, s, v, prof_off, np.concatenate(grids), offsets)


@pytest.mark.parametrize("acc, dt", [(4.0, 1e-3), (0.3, 2e-3), (25.0, 5e-4)])
def test_constant_acceleration_from_rest(acc, dt):
    t = np.arange(0, 400) * dt
    law = _law(t, 0.5 * acc * t * t, acc * t)
    rng = np.random.default_rng(7)
    grid = np.sort(rng.uniform(1e-6, law[1][-1], 1000))
    x, u = _read([law], [grid])
    np.testing.assert_allclose(x, 2.0 * acc * grid, rtol=1e-9)
    np.testing.assert_allclose(u, acc, rtol=1e-9)


@pytest.mark.parametrize("jerk, dt", [(50.0, 1e-3), (5.0, 2e-3)])
def test_constant_jerk_from_rest_and_two_subpaths(jerk, dt):
    """Two subpaths, each with its own knots and points; the second starts where the
    first ends (s from 0 at each start)."""
    t = np.arange(0, 300) * dt
    jl = _law(t, jerk * t ** 3 / 6.0, 0.5 * jerk * t * t)
    al = _law(t, t * t, 2.0 * t)                     # a = 2 m/s^2
    rng = np.random.default_rng(11)
    gj = np.sort(rng.uniform(1e-4, jl[1][-1], 700))
    ga = np.sort(rng.uniform(1e-6, al[1][-1], 500))
    x, u = _read([jl, al], [gj, ga])
    tq = np.cbrt(6.0 * gj / jerk)
    np.testing.assert_allclose(x[:700], (0.5 * jerk * tq * tq) ** 2, rtol=1e-8)
    np.testing.assert_allclose(u[:700], jerk * tq, rtol=1e-8)
    np.testing.assert_allclose(x[700:], 4.0 * ga, rtol=1e-9)
    np.testing.assert_allclose(u[700:], 2.0, rtol=1e-9)


def test_points_on_knots_read_the_knots_speeds():
    """Points on knots, at either end and where a constant-acceleration piece meets a
    cruise: each reads its knot's speed."""
    law = _law([0.0, 0.1, 0.2], [0.0, 0.01, 0.03], [0.0, 0.2, 0.2])
    x, u = _read([law], [np.array([0.0, 0.01, 0.02, 0.03])])
    np.testing.assert_allclose(x, [0.0, 0.04, 0.04, 0.04], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(u[2:], 0.0, atol=1e-9)
