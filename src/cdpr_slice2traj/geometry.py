"""The geometric curve of each subpath: a C2 cubic spline through its points.

The knots are the resampled points at their chord-length parameter ``s``, so the curve
passes through every point (every kept G-code vertex) exactly and is straight wherever
the points are collinear. ``s`` is close to arc length; all planning uses the general
forms ``v = |p'| s'``, ``a = p' s'' + p'' s'^2``, so it need not be exact.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np


@dataclass(frozen=True)
class Geometry:
    """Spline data at the knots, ragged like the subpaths.

    s_m (M,) knot parameter from 0 at each subpath start; d1 (M, 3) dp/ds;
    d2 (M, 3) d2p/ds2 (the spline's knot second derivatives); points_m (M, 3).
    """

    points_m: np.ndarray
    offsets: np.ndarray
    s_m: np.ndarray
    d1: np.ndarray
    d2: np.ndarray

    def d3(self) -> np.ndarray:
        """(M, 3) third derivative on the interval starting at each knot (0 at ends)."""
        return _third(self.s_m, self.d2, self.offsets)


@nb.njit(cache=True)
def _natural_spline(points, offsets):
    n = len(points)
    s = np.zeros(n)
    d1 = np.zeros((n, 3))
    d2 = np.zeros((n, 3))
    for p in range(len(offsets) - 1):
        a, b = offsets[p], offsets[p + 1]
        m = b - a
        for i in range(a + 1, b):
            s[i] = s[i - 1] + np.sqrt(np.sum((points[i] - points[i - 1]) ** 2))
        if m < 2:
            continue
        if m == 2:
            h = s[a + 1] - s[a]
            for k in range(3):
                d1[a, k] = d1[a + 1, k] = (points[a + 1, k] - points[a, k]) / h
            continue
        # tridiagonal system for interior second derivatives (natural ends: M = 0)
        k_int = m - 2
        diag = np.empty(k_int)
        up = np.empty(k_int)
        rhs = np.empty((k_int, 3))
        for j in range(k_int):
            i = a + 1 + j
            h0 = s[i] - s[i - 1]
            h1 = s[i + 1] - s[i]
            diag[j] = 2.0 * (h0 + h1)
            up[j] = h1
            for k in range(3):
                rhs[j, k] = 6.0 * ((points[i + 1, k] - points[i, k]) / h1
                                   - (points[i, k] - points[i - 1, k]) / h0)
        for j in range(1, k_int):  # Thomas algorithm, sub-diagonal = h0 of row j
            i = a + 1 + j
            low = s[i] - s[i - 1]
            w = low / diag[j - 1]
            diag[j] -= w * up[j - 1]
            for k in range(3):
                rhs[j, k] -= w * rhs[j - 1, k]
        for j in range(k_int - 1, -1, -1):
            i = a + 1 + j
            for k in range(3):
                nxt = d2[i + 1, k] if j < k_int - 1 else 0.0
                d2[i, k] = (rhs[j, k] - up[j] * nxt) / diag[j]
        for i in range(a, b):
            if i < b - 1:
                h = s[i + 1] - s[i]
                for k in range(3):
                    d1[i, k] = ((points[i + 1, k] - points[i, k]) / h
                                - h * (2.0 * d2[i, k] + d2[i + 1, k]) / 6.0)
            else:
                h = s[i] - s[i - 1]
                for k in range(3):
                    d1[i, k] = ((points[i, k] - points[i - 1, k]) / h
                                + h * (d2[i - 1, k] + 2.0 * d2[i, k]) / 6.0)
    return s, d1, d2


@nb.njit(cache=True)
def _third(s, d2, offsets):
    d3 = np.zeros_like(d2)
    for p in range(len(offsets) - 1):
        a, b = offsets[p], offsets[p + 1]
        for i in range(a, b - 1):
            d3[i] = (d2[i + 1] - d2[i]) / (s[i + 1] - s[i])
    return d3


def fit_geometry(points_m: np.ndarray, offsets: np.ndarray) -> Geometry:
    """Natural cubic spline through each subpath's points; (M, 3) -> Geometry."""
    p = np.ascontiguousarray(points_m, dtype=float)
    off = np.ascontiguousarray(offsets, dtype=np.int64)
    s, d1, d2 = _natural_spline(p, off)
    return Geometry(p, off, s, d1, d2)


@nb.njit(cache=True)
def _eval(points, s, d2, a, b, sq, out_p, out_d1, out_d2):
    j = a
    for q in range(len(sq)):
        x = sq[q]
        while j < b - 2 and s[j + 1] < x:
            j += 1
        while j > a and s[j] > x:
            j -= 1
        h = s[j + 1] - s[j]
        t = x - s[j]
        for k in range(3):
            slope = (points[j + 1, k] - points[j, k]) / h
            c1 = slope - h * (2.0 * d2[j, k] + d2[j + 1, k]) / 6.0
            c3 = (d2[j + 1, k] - d2[j, k]) / (6.0 * h)
            out_p[q, k] = points[j, k] + t * (c1 + t * (0.5 * d2[j, k] + t * c3))
            out_d1[q, k] = c1 + t * (d2[j, k] + 3.0 * t * c3)
            out_d2[q, k] = d2[j, k] + 6.0 * t * c3


def evaluate(geom: Geometry, j: int, s_query_m: np.ndarray, with_derivatives: bool = False):
    """Points of subpath ``j`` at sorted parameters ``s_query_m`` (K,) -> (K, 3).

    With ``with_derivatives``, also dp/ds and d2p/ds2, each (K, 3).
    """
    a, b = int(geom.offsets[j]), int(geom.offsets[j + 1])
    sq = np.clip(np.ascontiguousarray(s_query_m, dtype=float), 0.0, geom.s_m[b - 1])
    out = np.empty((len(sq), 3))
    d1 = np.empty((len(sq), 3))
    d2 = np.empty((len(sq), 3))
    _eval(geom.points_m, geom.s_m, geom.d2, a, b, sq, out, d1, d2)
    return (out, d1, d2) if with_derivatives else out
