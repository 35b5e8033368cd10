"""PATHSPLIT (pathsplit.py, paper 2.1): split at sharp turns, resample into equal segments.

* A path is split at a vertex where the segment-to-segment angle beta_i exceeds beta_max
  (the paper's eq. 3 prints "<", which would split every gentle turn); the split vertex ends one subpath
  and starts the next.
* Each subpath is resampled by linear interpolation: between consecutive kept vertices
  (subpath ends and vertices flagged ``exact``) into ceil(L / h) equal pieces, so no piece
  is longer than h ("the number of points is always rounded up") and kept vertices stay
  bit-for-bit.
* Consecutive duplicate points are dropped first.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cdpr_slice2traj.mtts.pathsplit import pathsplit
from cdpr_slice2traj.types import Toolpaths

H = 0.001                       # segment length, m
BETA = math.radians(30.0)       # the paper's beta_max = pi / 6
Z = 5.0


def turning_polyline(turns_deg, seg=0.0103, start=(-0.05, 0.02)):
    """A horizontal polyline whose interior vertices turn by ``turns_deg`` (left)."""
    pts = [np.array([start[0], start[1], Z])]
    heading = 0.0
    for k in range(len(turns_deg) + 1):
        if k:
            heading += math.radians(turns_deg[k - 1])
        pts.append(pts[-1] + seg * np.array([math.cos(heading), math.sin(heading), 0.0]))
    return np.array(pts)


def split(points, exact=None, *, e=None, beta=BETA, h=H):
    tp = Toolpaths.single(np.asarray(points, float))
    if exact is not None:
        tp = dataclasses.replace(tp, exact=np.asarray(exact, bool))
    if e is not None:
        tp = dataclasses.replace(tp, e_mm=np.asarray(e, float))
    return pathsplit(tp, beta, h)


def subpath(sub, j):
    a, b = int(sub.offsets[j]), int(sub.offsets[j + 1])
    return sub.points_m[a:b]


def seg_lengths(p):
    return np.linalg.norm(np.diff(p, axis=0), axis=1)


def distance_to_polyline(q, poly):
    """Distance of each point of q to the polyline poly."""
    best = np.full(len(q), np.inf)
    for a, b in zip(poly[:-1], poly[1:]):
        d = b - a
        t = np.clip((q - a) @ d / (d @ d), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(q - (a + t[:, None] * d), axis=1))
    return best


# ------------------------------------------------------------------------- splitting

def test_splits_only_where_the_turn_exceeds_beta_max():
    turns = [20.0, 45.0, 29.0, 31.0, 10.0, 90.0]
    pts = turning_polyline(turns)
    sub = split(pts)
    sharp = [i + 1 for i, t in enumerate(turns) if t > 30.0]          # vertices 2, 4, 6
    assert sub.n == len(sharp) + 1
    ends = [pts[0]] + [pts[i] for i in sharp] + [pts[-1]]
    for j in range(sub.n):
        p = subpath(sub, j)
        # each subpath runs from one split vertex to the next, exactly
        assert np.array_equal(p[0], ends[j]) and np.array_equal(p[-1], ends[j + 1])
    # consecutive subpaths share their split vertex
    for j in range(sub.n - 1):
        assert np.array_equal(subpath(sub, j)[-1], subpath(sub, j + 1)[0])
    # inside a subpath no turn is sharper than beta_max
    for j in range(sub.n):
        d = np.diff(subpath(sub, j), axis=0)
        c = np.einsum("ij,ij->i", d[:-1], d[1:]) / (
            np.linalg.norm(d[:-1], axis=1) * np.linalg.norm(d[1:], axis=1))
        assert np.all(c >= math.cos(BETA))


@pytest.mark.parametrize("turn, n_sub", [(29.5, 1), (30.5, 2), (179.0, 2), (5.0, 1)])
def test_threshold_is_the_segment_to_segment_angle(turn, n_sub):
    assert split(turning_polyline([turn])).n == n_sub


def test_beta_max_is_a_parameter():
    pts = turning_polyline([20.0, 40.0])
    assert split(pts, beta=math.radians(30.0)).n == 2
    assert split(pts, beta=math.radians(15.0)).n == 3
    assert split(pts, beta=math.radians(45.0)).n == 1


def test_a_reversal_splits_and_both_halves_are_kept():
    pts = np.array([[0.0, 0.0, Z], [0.01, 0.0, Z], [0.004, 0.0, Z]])
    sub = split(pts)
    assert sub.n == 2
    assert sub.lengths_m() == pytest.approx([0.01, 0.006], abs=1e-15)


def test_separate_paths_are_never_joined():
    pts = np.array([[0, 0, Z], [0.005, 0, Z], [0.005, 0.0, Z + 0.01], [0.005, 0.004, Z + 0.01]])
    tp = Toolpaths(pts, np.array([0, 2, 4]), np.array([0, 1], np.int8), np.zeros(4),
                   np.arange(1, 5), np.full(4, np.inf), np.zeros(4, bool))
    sub = pathsplit(tp, BETA, H)
    assert sub.n == 2
    assert list(sub.path_index) == [0, 1] and list(sub.kind) == [0, 1]
    assert sub.lengths_m() == pytest.approx([0.005, 0.004], abs=1e-15)


# ------------------------------------------------------------------------- resampling

@pytest.mark.parametrize("length, pieces", [(0.0105, 11), (0.010, 10), (0.0001, 1), (0.0019, 2)])
def test_line_is_cut_into_ceil_l_over_h_equal_pieces(length, pieces):
    p0 = np.array([0.1, -0.2, 4.8])
    d = np.array([2.0, -1.0, 2.0]) / 3.0                    # a unit vector
    p1 = p0 + length * d
    sub = split([p0, p1])
    p = subpath(sub, 0)
    assert len(p) == pieces + 1
    # equal pieces, never longer than h: the number of points is rounded up
    assert seg_lengths(p) == pytest.approx(np.full(pieces, length / pieces), rel=1e-9)
    assert seg_lengths(p).max() <= H * (1 + 1e-12)
    # linear interpolation between the ends, which stay exact
    k = np.arange(pieces + 1)[:, None] / pieces
    assert np.allclose(p, p0 + k * (p1 - p0), rtol=0, atol=1e-15)
    assert np.array_equal(p[0], p0) and np.array_equal(p[-1], p1)
    assert sub.exact[sub.offsets[0]] and sub.exact[sub.offsets[1] - 1]


def test_kept_vertices_stay_exact_and_pieces_between_them_are_equal():
    pts = turning_polyline([8.0, -12.0, 5.0, 20.0], seg=0.00437)     # no split
    sub = split(pts, exact=np.ones(len(pts), bool))
    assert sub.n == 1
    p = subpath(sub, 0)
    # every input vertex appears bit for bit, flagged exact, in order
    idx = [int(np.flatnonzero(np.all(p == v, axis=1))[0]) for v in pts]
    assert idx == sorted(idx) and idx[0] == 0 and idx[-1] == len(p) - 1
    assert np.all(sub.exact[idx]) and sub.exact.sum() == len(pts)
    for a, b, va, vb in zip(idx[:-1], idx[1:], pts[:-1], pts[1:]):
        piece = np.linalg.norm(vb - va)
        m = math.ceil(piece / H - 1e-9)
        assert b - a == m                                        # 0.00437 m -> 5 pieces
        seg = p[a:b + 1]
        assert seg_lengths(seg) == pytest.approx(np.full(m, piece / m), rel=1e-9)
        # on the straight piece between the two kept vertices
        assert distance_to_polyline(seg, np.array([va, vb])).max() < 1e-15


def test_free_vertices_are_resampled_along_the_polyline():
    """Vertices not flagged exact are not kept: points go every L/ceil(L/h) of polyline
    length, on the polyline (linear interpolation), the free vertex itself dropped."""
    pts = turning_polyline([10.0, -10.0], seg=0.00437)
    sub = split(pts)                                   # exact = False inside
    p = subpath(sub, 0)
    total = seg_lengths(pts).sum()
    m = math.ceil(total / H - 1e-9)
    assert len(p) == m + 1
    assert distance_to_polyline(p, pts).max() < 1e-15
    # equal steps of polyline length (chord lengths are shorter only across a vertex)
    cum = np.concatenate([[0.0], np.cumsum(seg_lengths(pts))])
    arc = np.empty(len(p))
    for i, q in enumerate(p):
        # polyline parameter of q: cumulative length to the first segment it lies on
        k = next(k for k in range(len(pts) - 1)
                 if distance_to_polyline(q[None], pts[k:k + 2])[0] < 1e-15)
        arc[i] = cum[k] + np.linalg.norm(q - pts[k])
    assert np.diff(arc) == pytest.approx(np.full(m, total / m), rel=1e-9)
    assert not np.any(np.all(p[1:-1, None, :] == pts[None, 1:-1, :], axis=2))
    assert list(np.flatnonzero(sub.exact)) == [0, len(p) - 1]


def test_extruder_position_is_interpolated_linearly():
    p0, p1 = np.array([0.0, 0.0, Z]), np.array([0.0105, 0.0, Z])
    sub = split([p0, p1], e=[1.0, 2.05])
    p = subpath(sub, 0)
    frac = (p[:, 0] - p0[0]) / 0.0105
    assert sub.e_mm == pytest.approx(1.0 + 1.05 * frac, abs=1e-12)


# ------------------------------------------------------------------------- duplicates

def test_duplicate_consecutive_points_are_dropped():
    pts = turning_polyline([20.0, 45.0, 10.0], seg=0.0031)
    dup = np.concatenate([pts[:1], pts[:2], pts[1:2], pts[1:2] + 1e-12, pts[2:], pts[-1:]])
    assert len(dup) == len(pts) + 4
    ref, got = split(pts), split(dup)
    assert got.n == ref.n == 2                   # no false split at a duplicate
    assert np.array_equal(got.offsets, ref.offsets)
    assert np.allclose(got.points_m, ref.points_m, rtol=0, atol=1e-11)
    for j in range(got.n):
        assert seg_lengths(subpath(got, j)).min() > 0.5 * H
    assert np.all(np.isfinite(got.points_m))


def test_a_path_of_one_repeated_point_gives_no_subpath():
    p = np.array([[0.0, 0.0, Z]] * 3)
    sub = split(p)
    assert sub.n == 0 and len(sub.points_m) == 0


def test_lengths_add_up_to_the_path_length():
    pts = turning_polyline([20.0, 45.0, 29.0, 31.0, 10.0, 90.0])
    sub = split(pts, exact=np.ones(len(pts), bool))
    assert sub.lengths_m().sum() == pytest.approx(seg_lengths(pts).sum(), rel=1e-12)
    # free vertices are cut across by the resampling: never longer than the polyline
    assert split(pts).lengths_m().sum() < seg_lengths(pts).sum()


def test_a_subpaths_length_is_the_same_in_any_chunk():
    """lengths_m sums each subpath's own steps: taken from a chunk of many subpaths or alone,
    a subpath's length is the same, bit for bit (the report's lengths at any -j)."""
    rng = np.random.default_rng(3)
    pts = np.cumsum(rng.normal(scale=1e-3, size=(4000, 3)), axis=0)
    sub = split(pts)
    assert sub.n > 50
    whole = sub.lengths_m()
    for j0, j1 in ((0, 1), (7, 30), (sub.n - 3, sub.n)):
        assert np.array_equal(sub.take(j0, j1).lengths_m(), whole[j0:j1])
    steps = np.linalg.norm(np.diff(sub.points_m, axis=0), axis=1)
    a, b = int(sub.offsets[5]), int(sub.offsets[6])
    assert whole[5] == pytest.approx(steps[a:b - 1].sum(), rel=1e-14)

