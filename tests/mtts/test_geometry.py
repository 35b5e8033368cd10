"""geometry.eval_arcs (through geometry.evaluate) against an independent inversion of the
arc length.

The reference rebuilds each segment's cubic p(u) from the fitted spline (knot values and
second derivatives), integrates |p_u| with scipy's adaptive quadrature and inverts it by
bisection; on a straight line, circles of 5 and 50 mm radius at 1 mm knots, a flat
ellipse and a tightening spiral (where the quintic guess fails its test on some segments
and the Newton step is taken) the points must agree to 1e-12 m and dp/ds be a unit
vector to 1e-9. Queries in any order give the
same values as sorted ones.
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
