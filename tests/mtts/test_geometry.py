"""geometry.eval_arcs (through geometry.evaluate) against an independent inversion of the
arc length.

The reference rebuilds each segment's cubic p(u) from the fitted spline (knot values and
second derivatives), integrates |p_u| with scipy's adaptive quadrature and inverts it by
bisection; on a straight line, circles of 5 and 50 mm radius at 1 mm knots, a flat
ellipse and a tightening spiral (where the quintic guess fails its test on some segments
and the Newton step is taken) the points must agree to 1e-12 m and dp/ds be a unit
vector to 1e-9. Queries in any order give the
same values as sorted ones. The knot derivatives and the third derivative made for a
range of knots (a block of the bounds) are the rows of the whole's, and the curve's own.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from cdpr_slice2traj.mtts.geometry import evaluate, fit_geometry


def _cases():
    k = np.arange(400)
    th = np.linspace(0.0, 2 * np.pi, 400)
    r = 0.02 * np.exp(-1.2 * th)           # a spiral, radius 20 -> 0.5 mm
    return {
        "line": np.c_[np.linspace(0.0, 0.4, 400), np.zeros(400), np.full(400, 5.0)],
        "circle-5mm": np.c_[5e-3 * np.cos(0.2 * k), 5e-3 * np.sin(0.2 * k), np.full(400, 5.0)],
        "circle-50mm": np.c_[5e-2 * np.cos(0.02 * k), 5e-2 * np.sin(0.02 * k), 5.0 + 1e-4 * k],
        "ellipse-40x4mm": np.c_[0.04 * np.cos(th), 0.004 * np.sin(th), np.full(400, 5.0)],
        "spiral": np.c_[r * np.cos(4 * th), r * np.sin(4 * th), np.full(400, 5.0)],
    }


def _reference(g, s_query):
    """Points at arc lengths s_query by quadrature and bisection on the spline in u."""
    p, u, d2u, s = g.points_m, g.u_m, g.d2u, g.s_m
    out = np.empty((len(s_query), 3))
    for q, sq in enumerate(s_query):
        j = min(max(np.searchsorted(s, sq, side="left") - 1, 0), len(s) - 2)
        h = u[j + 1] - u[j]
        c1 = (p[j + 1] - p[j]) / h - h * (2 * d2u[j] + d2u[j + 1]) / 6
        c3 = (d2u[j + 1] - d2u[j]) / (6 * h)
        speed = lambda t: np.linalg.norm(c1 + t * (d2u[j] + 3 * t * c3))    # noqa: E731
        length = lambda t: quad(speed, 0.0, t, epsabs=1e-16, epsrel=1e-14)[0]  # noqa: E731
        target = sq - s[j]
        t = 0.0 if target <= 0 else brentq(lambda t: length(t) - target, 0.0, h, xtol=1e-16, rtol=1e-15)
        out[q] = p[j] + t * (c1 + t * (0.5 * d2u[j] + t * c3))
    return out


@pytest.mark.parametrize("name", sorted(_cases()))
def test_points_at_arc_lengths_match_the_quadrature(name):
    pts = _cases()[name]
    g = fit_geometry(pts, np.array([0, len(pts)]))
    L = g.s_m[-1]
    sq = np.sort(np.random.default_rng(3).uniform(0.0, L, 300))
    pos, d1, _ = evaluate(g, 0, sq, with_derivatives=True)
    ref = _reference(g, sq)
    err = np.abs(pos - ref).max()
    assert err <= 1e-12, f"{name}: {err:.3g} m"
    assert np.abs(np.linalg.norm(d1, axis=1) - 1.0).max() <= 1e-9
    # the knots themselves
    assert np.abs(evaluate(g, 0, g.s_m) - pts).max() <= 1e-12


@pytest.mark.parametrize("name", sorted(_cases()))
def test_query_order_does_not_matter(name):
    pts = _cases()[name]
    g = fit_geometry(pts, np.array([0, len(pts)]))
    sq = np.random.default_rng(5).uniform(0.0, g.s_m[-1], 500)
    order = np.argsort(sq)
    shuffled = evaluate(g, 0, sq)
    assert np.array_equal(shuffled[order], evaluate(g, 0, sq[order]))


def test_knot_derivatives_and_d3_of_a_range_are_the_rows_of_the_whole():
    """The bounds read the knot derivatives a block of knots at a time: any range, across
    subpath edges (a one-point subpath among them) and past the ends, gives the rows of
    the whole (zero outside 0:M), and they are the curve's own dp/ds, d2p/ds2 there."""
    cases = _cases()
    parts = [cases[k] for k in sorted(cases)[:3]]
    pts = np.vstack([parts[0], parts[1][:1], parts[1], parts[2]])
    sizes = [len(parts[0]), 1, len(parts[1]), len(parts[2])]
    off = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    g = fit_geometry(pts, off)
    M = len(pts)
    d1, d2 = g.knot_derivatives(0, M)
    d3 = g.d3(0, M)
    rng = np.random.default_rng(11)
    for lo, hi in [(0, 0), (0, 1), (M - 1, M), *np.sort(rng.integers(0, M + 1, (40, 2)))]:
        b1, b2 = g.knot_derivatives(int(lo), int(hi))
        assert np.array_equal(b1, d1[lo:hi]) and np.array_equal(b2, d2[lo:hi])
        assert np.array_equal(g.d3(int(lo), int(hi)), d3[lo:hi])
    assert np.array_equal(g.d3(-1, 2)[0], np.zeros(3)) and np.array_equal(g.d3(M - 1, M + 1)[1],
                                                                            np.zeros(3))
    for j in (0, 2, 3):
        a, b = off[j], off[j + 1]
        _, e1, e2 = evaluate(g, j, g.s_m[a:b], with_derivatives=True)
        assert np.abs(e1 - d1[a:b]).max() <= 1e-9
        assert np.abs(e2 - d2[a:b]).max() <= 1e-6 * (1.0 + np.abs(d2[a:b]).max())
    assert not d1[off[1]].any() and not d2[off[1]].any()     # the one-point subpath
    assert not d3[off[1:] - 1].any()                          # each subpath's last knot
