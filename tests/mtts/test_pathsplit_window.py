"""PATHSPLIT's turn window (pathsplit._split_marks): besides vertices turning by more than
beta_max, a path is split at every vertex that starts a turn by more than beta_max within
``window_m`` made of smaller steps, e.g. a G-code arc of tiny radius. pathsplit() sets the
window as a fraction of the segment length (0.25 x, then 0.1 x in the source: 0.25 or 0.1 mm
at the 1 mm segments here); every case below is chosen to hold for any window from 0.05 mm
to 0.25 mm.

Expected values, analytically:

* tiny U-turn: a 5 mm line along +x, then a semicircle of radius 0.02 mm in 10 steps of
  18 deg (each vertex turns by 9 deg where the arc meets a line, 18 deg inside: all below
  30 deg), then a 5 mm line back along -x. Arc vertex A_k (k = 0..10, A_0 the end of the
  first line) is reached heading (k - 1/2) 18 deg (A_0: 0 deg), and all the turn that is
  left, 180 deg - that heading, happens within 2 r = 0.04 mm < 0.05 mm. Remaining turn:
  180 deg at A_0, 180 - 9 - 18 (k - 1) deg at A_k, i.e. 45 deg at A_8 (> 30: split) and 27
  deg at A_9 (< 30: not split), 9 deg at A_10. Hence splits at A_0 .. A_8: 10 subpaths,
  the boundaries exactly at A_0 .. A_8 (up to the line's direction, ~atan(0.04 / 5) =
  0.5 deg, or with 1 mm line steps ~2.3 deg, far from the 3 deg margins).
* an arc of radius 5 mm in 1 mm steps (11.5 deg a step, 2.9 deg turned within 0.25 mm)
  or in 0.1 mm steps: never more than 30 deg within the window (plus a step), not split.
* a single corner of 30.5 deg is split, of 29.5 deg is not (as before).
* the same corners made of two steps 0.02 or 0.05 mm apart (15.25 / 14.75 deg each): the
  whole turn happens within the window, so 30.5 deg is split (at the first of the two
  vertices, the one that starts the turn) and 29.5 deg is not; with the legs in one
  segment or in 1 mm steps (G-code-like vertices after the turn).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cdpr_slice2traj.mtts.pathsplit import _split_marks, pathsplit
from cdpr_slice2traj.types import Toolpaths

H = 0.001
BETA = math.radians(30.0)
C = np.array([0.0, 0.0, 4.5])


def split(points):
    return pathsplit(Toolpaths.single(np.asarray(points, float)), BETA, H)


def ends(sub):
    """(first point, last point) of every subpath."""
    return [(sub.points_m[sub.offsets[j]], sub.points_m[sub.offsets[j + 1] - 1]) for j in range(sub.n)]


def line_points(p0, p1, step):
    """p0 .. p1 with vertices every ``step`` (None: one segment)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    if step is None:
        return np.array([p0, p1])
    n = max(1, int(round(np.linalg.norm(p1 - p0) / step)))
    return p0 + np.linspace(0.0, 1.0, n + 1)[:, None] * (p1 - p0)


def tiny_u_turn(r=2e-5, steps=10, leg=5e-3, line_step=None):
    """(points, arc vertices A_0..A_steps): line along +x, semicircle, line back."""
    th = np.linspace(0.0, math.pi, steps + 1)
    arc = C + np.c_[r * np.sin(th), -r * np.cos(th), np.zeros(steps + 1)]
    first = line_points(C + [-leg, -r, 0.0], arc[0], line_step)
    last = line_points(arc[-1], C + [-leg, r, 0.0], line_step)
    return np.vstack([first[:-1], arc, last[1:]]), arc


def remaining_turn_deg(k, steps=10):
    """Heading change still to come at arc vertex A_k of the U-turn (180 deg in total)."""
    step = 180.0 / steps
    heading = 0.0 if k == 0 else (k - 0.5) * step
    return 180.0 - heading


def test_expected_turns_by_hand():
    assert remaining_turn_deg(0) == 180.0
    assert remaining_turn_deg(8) == 45.0 and remaining_turn_deg(9) == 27.0
    assert remaining_turn_deg(10) == 9.0
    # every single vertex of the U-turn turns by less than 30 deg
    pts, _ = tiny_u_turn()
    d = np.diff(pts, axis=0)
    cosang = np.einsum("ij,ij->i", d[:-1], d[1:]) / np.linalg.norm(d[:-1], axis=1) / np.linalg.norm(d[1:], axis=1)
    assert np.degrees(np.arccos(np.clip(cosang, -1, 1))).max() < 18.0 + 1e-6


@pytest.mark.parametrize("line_step", [None, 1e-3], ids=["single-segment-legs", "1mm-legs"])
def test_tiny_radius_arc_is_split_at_its_vertices(line_step):
    pts, arc = tiny_u_turn(line_step=line_step)
    want = [k for k in range(len(arc)) if remaining_turn_deg(k) > 30.0]
    assert want == list(range(9))
    sub = split(pts)
    assert sub.n == len(want) + 1, f"{sub.n} subpaths, want {len(want) + 1}"
    bounds = [e for _, e in ends(sub)[:-1]]
    for k, p in zip(want, bounds):
        assert np.array_equal(p, arc[k]), f"subpath ends at {p}, want A_{k} = {arc[k]}"
    # consecutive subpaths share their split vertex
    e = ends(sub)
    for j in range(sub.n - 1):
        assert np.array_equal(e[j][1], e[j + 1][0])
    assert np.array_equal(e[0][0], pts[0]) and np.array_equal(e[-1][1], pts[-1])


def test_tiny_radius_arc_without_the_window_is_one_subpath():
    """The same marks with no window (window_m = 0): no single vertex turns by > 30 deg."""
    pts, _ = tiny_u_turn()
    off = np.array([0, len(pts)], np.int64)
    assert not _split_marks(pts, off, math.cos(BETA), 0.0).any()
    for window in (0.05e-3, 0.1e-3, 0.25e-3):
        marks = _split_marks(pts, off, math.cos(BETA), window)
        assert marks.sum() == 9, (window, np.flatnonzero(marks))


@pytest.mark.parametrize("step", [1e-3, 1e-4], ids=["1mm-steps", "0.1mm-steps"])
def test_large_radius_arc_is_not_split(step):
    r = 5e-3
    n = int(math.ceil(r * math.pi / step))            # a semicircle
    th = np.linspace(0.0, math.pi, n + 1)
    arc = C + np.c_[r * np.sin(th), -r * np.cos(th), np.zeros(n + 1)]
    pts = np.vstack([C + [-5e-3, -r, 0.0], arc, C + [-5e-3, r, 0.0]])
    # the turn within the window: 0.25 mm of a 5 mm radius is 2.9 deg, plus one step
    assert math.degrees(0.25e-3 / r + step / r) < 30.0
    sub = split(pts)
    assert sub.n == 1


def corner(deg, leg=0.01):
    th = math.radians(deg)
    return np.array([C + [-leg, 0, 0], C, C + leg * np.array([math.cos(th), math.sin(th), 0.0])])


@pytest.mark.parametrize("deg, n_sub", [(30.5, 2), (29.5, 1)])
def test_single_corner_around_beta(deg, n_sub):
    pts = corner(deg)
    sub = split(pts)
    assert sub.n == n_sub
    if n_sub == 2:
        assert np.array_equal(ends(sub)[0][1], pts[1])


def two_step_corner(deg, gap, leg=0.01, line_step=None):
    """A corner of ``deg`` made of two vertices ``gap`` apart, each turning deg / 2."""
    h1 = math.radians(deg / 2)
    h2 = math.radians(deg)
    v1 = C
    v2 = v1 + gap * np.array([math.cos(h1), math.sin(h1), 0.0])
    end = v2 + leg * np.array([math.cos(h2), math.sin(h2), 0.0])
    first = line_points(C + [-leg, 0, 0], v1, line_step)
    last = line_points(v2, end, line_step)
    return np.vstack([first, last]), v1


@pytest.mark.parametrize("gap", [2e-5, 5e-5], ids=["gap-0.02mm", "gap-0.05mm"])
@pytest.mark.parametrize("line_step", [None, 1e-3], ids=["single-segment-legs", "1mm-legs"])
@pytest.mark.parametrize("deg, n_sub", [(30.5, 2), (29.5, 1)])
def test_two_step_corner_around_beta(deg, n_sub, line_step, gap):
    pts, v1 = two_step_corner(deg, gap, line_step=line_step)
    sub = split(pts)
    assert sub.n == n_sub, (f"{deg} deg in two steps {gap * 1e3:g} mm apart: {sub.n} subpaths, "
                            f"want {n_sub}")
    if n_sub == 2:
        assert np.array_equal(ends(sub)[0][1], v1)
