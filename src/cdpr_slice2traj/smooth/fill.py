"""Smoothing of fill paths (paper 2.1): boundary and travel paths are never changed.

Methods (``cfg.gcode.smoothing.method``): ``none`` (nothing changes), ``blend``
(:mod:`.blend`), ``moving_average`` (:mod:`.moving_average`), ``spline`` (:mod:`.spline`).

Whatever the method, the deviation from the G-code polyline is measured both ways
(:mod:`.deviation`) and must not exceed ``tolerance_mm``; a path over it is redone with half
the smoothing strength, up to 7 times, and then left as it was. The reported
``Toolpaths.smoothing_deviation_m`` (max over fill paths) is an upper bound of the Hausdorff
distance. Path end points stay exact; e_mm is interpolated along the original arc length;
line and speed cap come from the original segment(s) a new segment spans (the smallest cap
of them).
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numba as nb
import numpy as np

from ..config import Config
from ..types import FILL, FrontTally, Toolpaths
from .blend import blend, initial_tolerance
from .deviation import attributes, deviation
from .moving_average import initial_step, moving_average
from .polyline import arclength, compact, max_turn
from .spline import FLAT_FRACTION, initial_bandwidth, spline

MAX_ROUNDS = 8                       # first try + 7 halvings of the strength
# smoothed paths get their e, line and speed-cap columns about this many rows at a time,
# as they are copied into the output (a long print's smoothed points, held whole with
# them, would be its front end's peak)
PUT_BLOCK_ROWS = 1 << 16
METHODS = ("blend", "moving_average", "spline")


class Columns(NamedTuple):
    """The per-point columns of :class:`Toolpaths` that smoothing rewrites, N rows."""

    points_m: np.ndarray    # (N, 3) float
    e_mm: np.ndarray        # (N,) float
    line: np.ndarray        # (N,) int64
    speed_cap_mps: np.ndarray  # (N,) float
    exact: np.ndarray       # (N,) bool


def _run(method: str, pts, s, starts, ends, param, k, tol):
    """One smoothing round on paths starts:ends -> (points, source s, offsets, reach)."""
    if method == "blend":
        q, qs, q_off, reach = blend(pts, s, starts, ends, param)
        keep = np.ones(len(q), np.bool_)
    elif method == "moving_average":
        q, qs, q_off, keep, reach = moving_average(pts, s, starts, ends, param, k)
    else:
        q, qs, q_off, keep, reach = spline(pts, s, starts, ends, param, FLAT_FRACTION * tol)
    q, qs, q_off = compact(q, qs, q_off, keep)
    return q, qs, q_off, reach


def _initial_param(method: str, pts, starts, ends, tol: float, k: int) -> np.ndarray:
    """(P,) the smoothing strength of the first round, per path."""
    if method == "blend":
        return initial_tolerance(len(starts), tol)
    sin_half = np.maximum(np.sin(0.5 * max_turn(pts, starts, ends)), 1e-3)
    if method == "moving_average":
        return initial_step(sin_half, tol, k)
    return initial_bandwidth(sin_half, tol)


@nb.njit(cache=True)
def _copy_paths(dst_off, dst, paths, src_start, src):
    """Copy rows src_start[i]: of each path paths[i] of src (Columns) to its place
    dst_off[paths[i]]: in dst (Columns)."""
    for i in range(len(paths)):
        p = paths[i]
        w, n = dst_off[p], dst_off[p + 1] - dst_off[p]
        r = src_start[i]
        for j in range(n):
            dst.points_m[w + j] = src.points_m[r + j]
            dst.e_mm[w + j] = src.e_mm[r + j]
            dst.line[w + j] = src.line[r + j]
            dst.speed_cap_mps[w + j] = src.speed_cap_mps[r + j]
            dst.exact[w + j] = src.exact[r + j]


class _Part(NamedTuple):
    """Smoothed paths of one round: which paths (their rows start:end of the toolpaths),
    and their points and the source arc length at each, path after path (offsets off)."""

    paths: np.ndarray       # (K,) path indices
    start: np.ndarray       # (K,) first toolpath row of each path
    end: np.ndarray         # (K,) one past its last
    off: np.ndarray         # (K + 1,) rows of each path in points_m and s_m
    points_m: np.ndarray    # (n, 3)
    s_m: np.ndarray         # (n,)


def _rounds(method, pts, s_all, sel, starts, ends, tol, k):
    """Smooth paths sel (starts:ends) in up to MAX_ROUNDS rounds, halving the strength of
    those over the tolerance. Returns the smoothed paths as _Parts, the largest accepted
    deviation, and the paths that never fit."""
    param = _initial_param(method, pts, starts, ends, tol, k)
    parts: list[_Part] = []
    worst = 0.0
    todo = np.arange(len(sel))
    for _ in range(MAX_ROUNDS):
        a, b = starts[todo], ends[todo]
        q, qs, q_off, reach = _run(method, pts, s_all, a, b, param[todo], k, tol)
        dev = deviation(pts, s_all, a, b, q, qs, q_off, reach + 2.0 * tol)
        ok = dev <= tol
        if ok.any():
            n = np.diff(q_off)
            off = np.zeros(int(ok.sum()) + 1, np.int64)
            np.cumsum(n[ok], out=off[1:])
            # only the accepted paths' rows are kept (the others are smoothed again)
            rows = slice(None) if ok.all() else np.repeat(ok, n)
            parts.append(_Part(sel[todo[ok]], a[ok], b[ok], off, q[rows], qs[rows]))
            worst = max(worst, float(dev[ok].max()))
        todo = todo[~ok]
        if len(todo) == 0:
            break
        param[todo] *= 0.5
    return parts, worst, todo


def _put_part(part: _Part, tp: Toolpaths, s_all, new_off, out: Columns) -> None:
    """The part's paths into their rows of ``out``, with e, line and speed cap taken from
    the original paths (deviation.attributes) a block of rows at a time: those columns
    are made only as they are copied."""
    lo = 0
    while lo < len(part.paths):
        # the paths whose rows end within PUT_BLOCK_ROWS of this block's first (one at least)
        hi = max(lo + 1, int(np.searchsorted(part.off, part.off[lo] + PUT_BLOCK_ROWS,
                                             side="right")) - 1)
        r0, r1 = part.off[lo], part.off[hi]
        off = part.off[lo:hi + 1] - r0
        qs = part.s_m[r0:r1]
        e, ln, cp = attributes(s_all, tp.e_mm, tp.line, tp.speed_cap_mps, part.start[lo:hi],
                               part.end[lo:hi], qs, off)
        x = np.zeros(r1 - r0, bool)
        x[off[:-1]] = True
        x[off[1:] - 1] = True
        _copy_paths(new_off, out, part.paths[lo:hi], off[:-1],
                    Columns(part.points_m[r0:r1], e, ln, cp, x))
        lo = hi


def unsmoothed_warning(n: int, cfg: Config) -> str:
    """The warning of ``n`` fill paths smooth_fill left as in the G-code."""
    return (f"{n} fill paths could not be smoothed within {cfg.gcode.smoothing.tolerance_mm:g} "
            "mm and are followed as in the G-code")


def smooth_fill(tp: Toolpaths, cfg: Config, tally: FrontTally | None = None) -> Toolpaths:
    """Smooth the fill paths of ``tp`` (see the module docstring); others are unchanged.

    Returns a new :class:`Toolpaths` whose ``smoothing_deviation_m`` is the largest
    measured deviation of a smoothed fill path from its G-code polyline (<= tolerance).
    The fill paths it leaves as in the G-code are a warning of its own, or counted in
    ``tally`` (a file smoothed a piece at a time: unsmoothed_warning at its end).
    """
    sm = cfg.gcode.smoothing
    method = sm.method
    k = int(sm.window) // 2
    off = np.asarray(tp.offsets, np.int64)
    counts = np.diff(off)
    sel = np.flatnonzero((np.asarray(tp.kind) == FILL) & (counts >= 3))
    if method == "none" or len(sel) == 0 or (method == "moving_average" and k < 1):
        return dataclasses.replace(tp, smoothing_deviation_m=0.0)
    if method not in METHODS:
        raise ValueError(f"unknown smoothing method {method!r}")
    tol = sm.tolerance_mm * 1e-3

    pts = np.ascontiguousarray(tp.points_m, float)
    s_all = arclength(pts, off)
    parts, worst, todo = _rounds(method, pts, s_all, sel, off[:-1][sel], off[1:][sel], tol, k)
    warnings = tp.warnings
    if tally is not None:
        tally.unsmoothed += len(todo)
    elif len(todo):
        warnings += (unsmoothed_warning(len(todo), cfg),)
    if not parts:
        return dataclasses.replace(tp, smoothing_deviation_m=0.0, warnings=warnings)

    new_counts = counts.copy()
    same = np.ones(len(counts), bool)
    for part in parts:
        new_counts[part.paths] = np.diff(part.off)
        same[part.paths] = False
    new_off = np.zeros(len(off), np.int64)
    np.cumsum(new_counts, out=new_off[1:])
    n = int(new_off[-1])
    out = Columns(np.empty((n, 3)), np.empty(n), np.empty(n, np.int64), np.empty(n),
                  np.empty(n, bool))
    keep = np.flatnonzero(same)
    _copy_paths(new_off, out, keep, off[:-1][keep],
                Columns(pts, np.asarray(tp.e_mm, float), np.asarray(tp.line, np.int64),
                        np.asarray(tp.speed_cap_mps, float), np.asarray(tp.exact, bool)))
    for part in parts:
        _put_part(part, tp, s_all, new_off, out)
    return dataclasses.replace(tp, points_m=out.points_m, offsets=new_off, e_mm=out.e_mm,
                               line=out.line, speed_cap_mps=out.speed_cap_mps, exact=out.exact,
                               smoothing_deviation_m=worst, warnings=warnings)


__all__ = ["smooth_fill"]
