"""PATHSPLIT (paper 2.1): split paths at sharp corners, resample into short equal segments.

A path is split where the segment-to-segment angle exceeds ``beta_max`` (the paper's
eq. 3 prints ``<``; the split is where it is greater). Each subpath is then resampled by
linear interpolation: between consecutive *kept* vertices (subpath ends, and vertices
flagged ``exact``, e.g. every G-code vertex of a boundary path) the polyline is cut into
``ceil(L / h)`` equal pieces, so the number of points is always rounded up and kept
vertices stay exact. What later stages need (extruder position, G-code line, speed cap,
feature) is carried along with the points.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from ..types import Toolpaths, path_lengths_m


@dataclass(frozen=True)
class Subpaths:
    """Subpaths, each planned from rest to rest. Ragged: points plus offsets.

    points_m (M, 3); offsets (S+1,); kind (S,) int8; path_index (S,) source path;
    e_mm (M,) extruder position; line (M,) G-code line; speed_cap_mps (M,) cap at the
    point (inf = none); exact (M,) the point is a kept vertex of the input.
    """

    points_m: np.ndarray
    offsets: np.ndarray
    kind: np.ndarray
    path_index: np.ndarray
    e_mm: np.ndarray
    line: np.ndarray
    speed_cap_mps: np.ndarray
    exact: np.ndarray

    @property
    def n(self) -> int:
        return len(self.offsets) - 1

    def take(self, j0: int, j1: int) -> "Subpaths":
        """Subpaths j0:j1 as their own Subpaths (offsets rebased)."""
        a, b = int(self.offsets[j0]), int(self.offsets[j1])
        return Subpaths(self.points_m[a:b], self.offsets[j0:j1 + 1] - a, self.kind[j0:j1],
                        self.path_index[j0:j1], self.e_mm[a:b], self.line[a:b],
                        self.speed_cap_mps[a:b], self.exact[a:b])

    @staticmethod
    def joined(parts: list["Subpaths"]) -> "Subpaths":
        """The subpaths of ``parts``, in order, as one Subpaths."""
        base = np.cumsum([0] + [len(p.points_m) for p in parts])
        offsets = np.concatenate([[0]] + [p.offsets[1:] + b for p, b in zip(parts, base)])

        def cat(name, empty):
            return np.concatenate([empty] + [getattr(p, name) for p in parts])

        return Subpaths(cat("points_m", np.zeros((0, 3))), offsets.astype(np.int64),
                        cat("kind", np.zeros(0, np.int8)), cat("path_index", np.zeros(0, np.int64)),
                        cat("e_mm", np.zeros(0)), cat("line", np.zeros(0, np.int64)),
                        cat("speed_cap_mps", np.zeros(0)), cat("exact", np.zeros(0, bool)))

    def lengths_m(self) -> np.ndarray:
        """(S,) each subpath's length (types.path_lengths_m: the same in whatever chunk of
        subpaths it is, so the summary adds them up the same way at any -j)."""
        return path_lengths_m(self.points_m, self.offsets)


@nb.njit(cache=True)
def _dedup(points, offsets, tol):
    """Mask of points to keep: drop points closer than tol to the previous kept one."""
    keep = np.ones(len(points), np.bool_)
    for p in range(len(offsets) - 1):
        a, b = offsets[p], offsets[p + 1]
        last = a
        for i in range(a + 1, b):
            d = 0.0
            for k in range(3):
                d += (points[i, k] - points[last, k]) ** 2
            if d <= tol * tol:
                keep[i] = False
            else:
                last = i
        # a path whose last point was dropped ends on its last kept point
    return keep


@nb.njit(cache=True, inline="always")
def _dot(points, i0, i1, j0, j1):
    """(p_i1 - p_i0) . (p_j1 - p_j0), one coordinate at a time: the sums of np.sum over
    the difference arrays, without allocating them at every vertex."""
    acc = 0.0
    for k in range(3):
        acc += (points[i1, k] - points[i0, k]) * (points[j1, k] - points[j0, k])
    return acc


@nb.njit(cache=True, inline="always")
def _dist(points, i, j):
    """|p_j - p_i|."""
    return np.sqrt(_dot(points, i, j, i, j))


@nb.njit(cache=True)
def _split_marks(points, offsets, cos_beta, window_m):
    """Per point: True where a path must split: an interior vertex turning more than beta,
    or a vertex that starts a turn by more than beta within ``window_m`` made of smaller
    steps (a G-code arc of tiny radius, a run of short segments folding back): such a
    turn is as abrupt as a corner at the planner's resolution."""
    split = np.zeros(len(points), np.bool_)
    for p in range(len(offsets) - 1):
        a, b = offsets[p], offsets[p + 1]
        i = a + 1
        while i < b - 1:
            n0 = _dist(points, i - 1, i)
            n1 = _dist(points, i, i + 1)
            if _dot(points, i - 1, i, i, i + 1) < cos_beta * n0 * n1:
                split[i] = True
                i += 1
                continue
            # the direction leaving the run of vertices within window_m ahead
            j = i + 1
            while j < b - 1 and _dist(points, i, j) < window_m:
                j += 1
            n2 = _dist(points, j - 1, j)
            if j > i + 1 and _dot(points, i - 1, i, j - 1, j) < cos_beta * n0 * n2:
                split[i] = True     # every vertex of such a turn: it is passed at rest
            i += 1
    return split


@nb.njit(cache=True)
def _resample(points, offsets, kept, e, line, cap, h):
    """Resample every path; kept vertices stay; pieces between them cut ceil(L/h) ways.

    Returns the new columns and the new offsets. Paths here are already subpaths.
    """
    n_out = 0
    n_paths = len(offsets) - 1
    # pass 1: count
    for p in range(n_paths):
        a, b = offsets[p], offsets[p + 1]
        n_out += 1
        acc = 0.0
        for i in range(a + 1, b):
            acc += _dist(points, i - 1, i)
            if kept[i] or i == b - 1:
                n_out += max(1, int(np.ceil(acc / h - 1e-9)))
                acc = 0.0
    out_p = np.empty((n_out, 3))
    out_e = np.empty(n_out)
    out_line = np.empty(n_out, np.int64)
    out_cap = np.empty(n_out)
    out_exact = np.zeros(n_out, np.bool_)
    out_off = np.empty(n_paths + 1, np.int64)
    w = 0
    for p in range(n_paths):
        a, b = offsets[p], offsets[p + 1]
        out_off[p] = w
        out_p[w] = points[a]
        out_e[w] = e[a]
        out_line[w] = line[a]
        out_cap[w] = cap[a + 1] if b > a + 1 else cap[a]
        out_exact[w] = True
        w += 1
        start = a
        for i in range(a + 1, b):
            if not (kept[i] or i == b - 1):
                continue
            # piece from vertex `start` to vertex `i` (with free vertices between)
            total = 0.0
            for j in range(start + 1, i + 1):
                total += _dist(points, j - 1, j)
            m = max(1, int(np.ceil(total / h - 1e-9)))
            step = total / m
            j = start + 1
            seg_start = 0.0
            seg_len = _dist(points, j - 1, j)
            for q in range(1, m):
                target = q * step
                while seg_start + seg_len < target and j < i:
                    seg_start += seg_len
                    j += 1
                    seg_len = _dist(points, j - 1, j)
                f = (target - seg_start) / seg_len if seg_len > 0 else 0.0
                f = min(max(f, 0.0), 1.0)
                for k in range(3):
                    out_p[w, k] = points[j - 1, k] + f * (points[j, k] - points[j - 1, k])
                out_e[w] = e[j - 1] + f * (e[j] - e[j - 1])
                out_line[w] = line[j]
                out_cap[w] = cap[j]
                w += 1
            out_p[w] = points[i]
            out_e[w] = e[i]
            out_line[w] = line[i]
            out_cap[w] = min(cap[i], cap[i + 1]) if i + 1 < b else cap[i]
            out_exact[w] = True
            w += 1
            start = i
    out_off[n_paths] = w
    return out_p, out_e, out_line, out_cap, out_exact, out_off


def pathsplit(tp: Toolpaths, beta_max_rad: float, segment_length_m: float,
              dedup_tol_m: float = 1e-9) -> Subpaths:
    """Split ``tp`` at turns sharper than ``beta_max_rad``; resample at ``segment_length_m``."""
    keep = _dedup(tp.points_m, tp.offsets, dedup_tol_m)
    counts = np.add.reduceat(keep.astype(np.int64), tp.offsets[:-1]) if len(keep) else np.zeros(0, np.int64)
    pts, e, line = tp.points_m[keep], tp.e_mm[keep], tp.line[keep]
    cap, exact = tp.speed_cap_mps[keep], tp.exact[keep]
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    good = counts >= 2
    # a turn by more than beta within a tenth of a segment (a radius under about 0.2 mm
    # at 1 mm segments; fill blends are larger) is a corner at this resolution
    split = _split_marks(pts, offsets, np.cos(beta_max_rad), 0.1 * float(segment_length_m))
    # subpath boundaries: path starts, and split vertices (shared by both sides)
    path_of_point = np.repeat(np.arange(len(counts)), counts)
    in_good = good[path_of_point]
    starts = offsets[:-1][good]
    split_idx = np.flatnonzero(split & in_good)
    # build subpath index lists: each split vertex ends one subpath and starts the next
    sub_start = np.sort(np.concatenate([starts, split_idx]))
    ends = np.sort(np.concatenate([split_idx, offsets[1:][good] - 1]))
    stops = ends[np.searchsorted(ends, sub_start, side="right")]
    n_pts = stops - sub_start + 1
    sub_off = np.concatenate([[0], np.cumsum(n_pts)]).astype(np.int64)
    # the points of every subpath, sub_start[q] .. stops[q] at rows sub_off[q] .. on
    idx = np.arange(sub_off[-1]) - np.repeat(sub_off[:-1] - sub_start, n_pts)
    sub_kept = exact[idx].copy()
    p2, e2, l2, c2, x2, off2 = _resample(pts[idx], sub_off, sub_kept, e[idx], line[idx], cap[idx],
                                         float(segment_length_m))
    src = path_of_point[sub_start]
    return Subpaths(p2, off2, tp.kind[src].astype(np.int8), src.astype(np.int64), e2, l2, c2, x2)
