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


def band_excess4(p, acc, anchors, g_z, lo, hi):
    """Four cables: per sample (K,), the least delta (N/kg) such that some tension with
    lo_k - delta <= tau_k <= hi_k + delta (each cable its own band) gives M tau = G - acc
    (<= 0: feasible with room -delta). Closed form, independent of the planner: the
    solutions are tau_p + lam nu (tau_p the least-norm one, nu the unit null vector of M);
    cable k confines lam to [L_k, U_k], moving by delta / |nu_k| per unit of delta, so
    delta* = max over pairs of (L_i - U_j) / (1 / |nu_i| + 1 / |nu_j|), and a cable with
    nu_k = 0 holds tau_p,k itself.

    p, acc (K, 3); anchors (4, 3); lo, hi (4,) (hi may be inf)."""
    import numpy as np
    d = p[:, None, :] - np.asarray(anchors, float)[None]
    M = np.transpose(d / np.linalg.norm(d, axis=2, keepdims=True), (0, 2, 1))     # (K, 3, 4)
    w = np.array([0.0, 0.0, g_z]) - acc
    y = np.linalg.solve(M @ np.transpose(M, (0, 2, 1)), w[:, :, None])[:, :, 0]
    tp = np.einsum("kji,kj->ki", M, y)
    # the null vector by cofactors: nu_k = (-1)^k det(M without column k), (K, 4)
    col = [M[:, :, k] for k in range(4)]
    nu = np.column_stack([(-1.0) ** k * np.einsum("ki,ki->k", col[a], np.cross(col[b], col[e]))
                          for k, (a, b, e) in enumerate(((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2)))])
    nu /= np.linalg.norm(nu, axis=1, keepdims=True)
    lo, hi = np.broadcast_to(lo, (4,)), np.broadcast_to(hi, (4,))
    a = np.abs(nu)
    free = a > 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        # lam bounds of each cable, oriented so L <= U, in units where delta moves them by 1/|nu|
        b1, b2 = (lo - tp) / nu, (hi - tp) / nu
        L = np.where(free, np.minimum(b1, b2), -np.inf)
        U = np.where(free, np.maximum(b1, b2), np.inf)
        inv = np.where(free, 1.0 / a, np.inf)
        pair = (L[:, :, None] - U[:, None, :]) / (inv[:, :, None] + inv[:, None, :])
    pair = np.where(free[:, :, None] & free[:, None, :], pair, -np.inf)
    fixed = np.where(free, -np.inf, np.maximum(lo - tp, tp - hi))
    # within the band: the room is how far the widest feasible interval lets delta shrink
    return np.maximum(pair.reshape(len(p), -1).max(axis=1), fixed.max(axis=1))
