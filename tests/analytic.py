"""Closed forms the tests compare the planner with (imported by the test modules)."""
from __future__ import annotations

import math


def scurve_min_time(L, v, a, j):
    """Rest-to-rest minimum time over L under |s'| <= v, |s''| <= a, |s'''| <= j.

    Accelerating from rest to a peak speed vp takes T(vp) = vp / a + a / j if a is reached
    (vp j >= a^2), else 2 sqrt(vp / j), covering vp T(vp) / 2 (the phase is point-symmetric
    about vp / 2). If L >= vp T(v), cruise: T = L / v + T(v); else the peak vp < v solves
    vp T(vp) = L and T = 2 T(vp).
    """
    def phase(vp):
        T = vp / a + a / j if vp * j >= a * a else 2.0 * math.sqrt(vp / j)
        return T, 0.5 * vp * T
    T, d = phase(v)
    if 2.0 * d <= L:
        return L / v + T
    lo, hi = 0.0, v
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if 2.0 * phase(mid)[1] <= L else (lo, mid)
    return 2.0 * phase(lo)[0]
