"""G2/G3 arcs, compiled: the centre and sweep of an arc, then its points."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .records import (E_ARC_BOTH, E_ARC_NO_CENTRE, E_ARC_R_FULL, E_ARC_TOO_LONG, E_ARC_ZERO_R,
                      E_IJ_RADIUS, E_R_SMALL, FLAG_ARC, FLAG_VERTEX, MAX_ARC_SEGMENTS, MOTION, put)
from .lexer import SI, SJ, SR

TWO_PI = 2.0 * math.pi


@njit(cache=True)
def arc_plan(pos, tgt, vals, have, units, ccw, seg_mm, max_ang_rad, geo, err, errf, line):
    """Centre, radii and sweep of a G2/G3 from ``pos`` to ``tgt``. Writes
    geo = (cx, cy, r_start, r_end, start angle, signed sweep); returns the number of
    segments, or 0 with ``err`` set."""
    has_r = (have & (1 << SR)) != 0
    has_ij = (have & ((1 << SI) | (1 << SJ))) != 0
    err[1] = line
    if has_r and has_ij:
        err[0] = E_ARC_BOTH
        return 0
    if not has_r and not has_ij:
        err[0] = E_ARC_NO_CENTRE
        return 0
    sx = pos[0]
    sy = pos[1]
    ex = tgt[0]
    ey = tgt[1]
    same = math.hypot(ex - sx, ey - sy) <= 1e-7
    if has_r:
        r = vals[SR] * units
        if r == 0:
            err[0] = E_ARC_ZERO_R
            return 0
        if same:
            err[0] = E_ARC_R_FULL
            return 0
        ra = abs(r)
        dx = ex - sx
        dy = ey - sy
        d = math.hypot(dx, dy)
        half = 0.5 * d
        hsq = ra * ra - half * half
        if hsq < 0:
            if half - ra > max(0.05, 0.005 * ra):
                err[0] = E_R_SMALL
                errf[0] = ra
                errf[1] = half
                return 0
            hsq = 0.0
        h = math.sqrt(hsq)
        # centre left of the chord for a short counter-clockwise arc (as Marlin)
        sgn = 1.0 if (ccw == (r > 0)) else -1.0
        cx = 0.5 * (sx + ex) - sgn * h * dy / d
        cy = 0.5 * (sy + ey) + sgn * h * dx / d
    else:
        cx = sx + (vals[SI] * units if have & (1 << SI) else 0.0)
        cy = sy + (vals[SJ] * units if have & (1 << SJ) else 0.0)
    ux = sx - cx
    uy = sy - cy
    vx = ex - cx
    vy = ey - cy
    rs = math.hypot(ux, uy)
    re_ = math.hypot(vx, vy)
    if rs == 0.0 or re_ == 0.0:
        err[0] = E_ARC_ZERO_R
        return 0
    if abs(rs - re_) > max(0.05, 0.005 * max(rs, re_)):
        err[0] = E_IJ_RADIUS
        errf[0] = rs
        errf[1] = re_
        return 0
    ang = math.atan2(ux * vy - uy * vx, ux * vx + uy * vy)  # counter-clockwise positive
    if not ccw:
        ang = -ang
    if ang < 0:
        ang += TWO_PI
    if same:
        ang = TWO_PI
    dz = tgt[2] - pos[2]
    length = math.sqrt((max(rs, re_) * ang) ** 2 + dz * dz)
    # (the 1e-9 keeps rounding in the sweep from adding a segment: 300 deg / 5 deg = 60)
    nseg_f = max(1.0, np.ceil(ang / max_ang_rad - 1e-9), np.ceil(length / seg_mm - 1e-9))
    if nseg_f > MAX_ARC_SEGMENTS:
        err[0] = E_ARC_TOO_LONG
        errf[0] = nseg_f
        return 0
    geo[0] = cx
    geo[1] = cy
    geo[2] = rs
    geo[3] = re_
    geo[4] = math.atan2(uy, ux)
    geo[5] = ang if ccw else -ang
    err[1] = 0
    return np.int64(nseg_f)


@njit(cache=True)
def arc_emit(P, S, L, K, nrec, geo, nseg, pos, tgt, e0, e1, feed, line):
    """Write the ``nseg`` points of a planned arc; the last is exactly ``tgt``."""
    cx = geo[0]
    cy = geo[1]
    rs = geo[2]
    dr = geo[3] - rs
    a0 = geo[4]
    sweep = geo[5]
    z0 = pos[2]
    dz = tgt[2] - z0
    de = e1 - e0
    inv = 1.0 / nseg
    for q in range(1, nseg):
        tq = q * inv
        th = a0 + sweep * tq
        rq = rs + dr * tq
        put(P, S, L, K, nrec, cx + rq * math.cos(th), cy + rq * math.sin(th), z0 + dz * tq,
             e0 + de * tq, feed, 0.0, line, MOTION, FLAG_ARC)
        nrec += 1
    put(P, S, L, K, nrec, tgt[0], tgt[1], tgt[2], e1, feed, 0.0, line, MOTION,
         FLAG_ARC | FLAG_VERTEX)
    return nrec + 1
