"""Forward kinematics and tensions of ``cdpr-plan check``, written from the model alone
(shares no code with the planner's kinematics).

Vectors are stored as (3, n) arrays (x, y, z rows): every operation runs on contiguous rows
of n samples. Gravity is (0, 0, g_z): g_z = +g in a z-down frame (the paper), -g in a
z-up one (Hangprinter, RRF).
"""
from __future__ import annotations

import numpy as np


def _cross(u, w):
    return np.stack((u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                     u[0] * w[1] - u[1] * w[0]))


def _dot(u, w):
    return u[0] * w[0] + u[1] * w[1] + u[2] * w[2]


def _solve3(c0, c1, c2, b):
    """Solve [c0 c1 c2] x = b for n 3x3 systems at once (columns and b (3, n)), Cramer's
    rule. A singular system gives inf / nan, never an exception."""
    k12, k20, k01 = _cross(c1, c2), _cross(c2, c0), _cross(c0, c1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_det = 1.0 / _dot(c0, k12)
        return np.stack((_dot(b, k12) * inv_det, _dot(b, k20) * inv_det, _dot(b, k01) * inv_det))


def _trilaterate(L, A, down: float):
    """Intersect the spheres |p - a_i| = l_i of three anchors: L (3, n) -> both
    intersections (3, n), the one along gravity first (``down`` = the sign of gravity's z:
    +1 z down, -1 z up), its mirror image through the anchors' plane second.

    Where the spheres do not meet (z^2 < 0) both are the point in the anchors' plane; the
    FK residual then tells.
    """
    a1, a2, a3 = A
    d = float(np.linalg.norm(a2 - a1))
    ex = (a2 - a1) / d
    w = a3 - a1
    i = float(ex @ w)
    ey = w - i * ex
    j = float(np.linalg.norm(ey))
    ey = ey / j
    ez = np.cross(ex, ey)
    if ez[2] * down < 0:
        ez = -ez
    l1s = L[0] * L[0]
    x = (l1s - L[1] * L[1] + d * d) / (2.0 * d)
    y = (l1s - L[2] * L[2] + i * i + j * j - 2.0 * i * x) / (2.0 * j)
    z = np.sqrt(np.maximum(l1s - x * x - y * y, 0.0))
    base = np.stack([a1[c] + x * ex[c] + y * ey[c] for c in range(3)])
    dz = np.stack([z * ez[c] for c in range(3)])
    return base + dz, base - dz


def _best_triple(A) -> list[int]:
    best, area = [0, 1, 2], -1.0
    n = len(A)
    for i in range(n):
        for j in range(i + 1, n):
            for k in range(j + 1, n):
                ar = float(np.linalg.norm(np.cross(A[j] - A[i], A[k] - A[i])))
                if ar > area:
                    best, area = [i, j, k], ar
    return best


def _unit_vectors(P, A):
    """e_i = (p - a_i)/|p - a_i| for each cable: list of N (3, n) arrays, and the |p - a_i|."""
    es, rs = [], []
    with np.errstate(divide="ignore", invalid="ignore"):
        for a in A:
            d = P - a[:, None]
            r = np.sqrt(_dot(d, d))
            es.append(d / r)
            rs.append(r)
    return es, rs


def _max_residual(P, L, A):
    resid = np.zeros(P.shape[1])
    for a, lk in zip(A, L):
        d = P - a[:, None]
        np.maximum(resid, np.abs(np.sqrt(_dot(d, d)) - lk), out=resid)
    return resid


def fk_columns(L, A, down: float = 1.0):
    """Forward kinematics, L (N, n) -> positions (3, n), residual (n,); ``down`` the sign
    of gravity's z (+1 z down, -1 z up)."""
    if len(A) == 3:
        P = _trilaterate(L, A, down)[0]
        return P, _max_residual(P, L, A)
    tri = _best_triple(A)
    P, Q = _trilaterate(L[tri], A[tri], down)
    P = np.where(_max_residual(Q, L, A) < _max_residual(P, L, A), Q, P)
    for _ in range(50):                       # Gauss-Newton on all N lengths
        es, rs = _unit_vectors(P, A)
        cols = [np.zeros_like(P) for _ in range(3)]
        rhs = np.zeros_like(P)
        for e, r, lk in zip(es, rs, L):
            for c in range(3):
                cols[c] += e * e[c]
            rhs += e * (r - lk)
        step = _solve3(cols[0], cols[1], cols[2], rhs)
        step[~np.isfinite(step)] = 0.0
        P = P - step
        if not P.shape[1] or np.max(np.abs(step)) < 1e-13:
            break
    return P, _max_residual(P, L, A)


def forward_kinematics(lengths, anchors, down: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """End-effector positions from cable lengths: (K, N) -> ((K, 3) m, (K,) residual m).

    Three cables: trilateration, the solution along gravity (``down`` = +1: larger z, the
    z-down frame; -1: smaller z, z up). More: trilateration from the three anchors
    spanning the largest triangle, of its two mirror images the one the other lengths fit
    better, then Gauss-Newton on all N lengths (least squares). The residual is
    ``max_i | |p - a_i| - l_i |``: lengths that no point fits (a slack or stretched
    cable, a corrupted sample) show in it.
    """
    L = np.asarray(lengths, dtype=float)
    A = np.asarray(anchors, dtype=float)
    if L.ndim != 2 or L.shape[1] != len(A):
        raise ValueError(f"lengths must be (K, {len(A)}), got {L.shape}")
    P, resid = fk_columns(np.ascontiguousarray(L.T), A, down)
    return P.T.copy(), resid


def geometric_lengths(L, tau_n, stiffness_n, strands):
    """Undo flex compensation: written free lengths L (N, n) m under tensions tau_n (N, n)
    N -> the anchor-to-mover lengths L (1 + tau / (U EA)): each of the U strands of a cable
    carries tau / U and stretches by that over its stiffness EA (N, Hooke's law on the free
    length). ``stiffness_n``, ``strands``: scalars or (N,)."""
    ea = np.broadcast_to(np.asarray(stiffness_n, float), (len(L),))[:, None]
    u = np.broadcast_to(np.asarray(strands, float), (len(L),))[:, None]
    return L * (1.0 + tau_n / (u * ea))


def tensions_from_motion(P, acc, A, gravity):
    """Three cables: the unique tensions per kg tau = M^-1 (g - a) and the static ones
    M^-1 g (M = [e_1 e_2 e_3]): positions and accelerations (3, n) -> two (3, n) arrays."""
    es, _ = _unit_vectors(P, A)
    b = -acc
    b[2] += gravity
    k12, k20, k01 = _cross(es[1], es[2]), _cross(es[2], es[0]), _cross(es[0], es[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_det = 1.0 / _dot(es[0], k12)
        tau = np.stack((_dot(b, k12) * inv_det, _dot(b, k20) * inv_det, _dot(b, k01) * inv_det))
        gi = gravity * inv_det
        tau_s = np.stack((k12[2] * gi, k20[2] * gi, k01[2] * gi))
    return tau, tau_s


def implied_accel(P, A, gravity, tau):
    """The acceleration tensions per kg tau (N, n) give at positions P (3, n): g - M tau."""
    es, _ = _unit_vectors(P, A)
    a = -sum(e * t for e, t in zip(es, tau))
    a[2] += gravity
    return a


# A margin above this (N/kg) reads as this: a cable without an upper limit and a null
# space that raises every tension at once (a fully constrained robot) have no finite one.
MARGIN_CAP_NPKG = 1.0e3


def _bands(lo, hi, N):
    lo = np.broadcast_to(np.asarray(lo, float), (N,))
    hi = np.broadcast_to(np.asarray(hi, float), (N,))
    return lo, np.where(np.isfinite(hi), hi, lo + 2.0 * MARGIN_CAP_NPKG)


def tension_margins(P, acc, A, gravity, lo, hi):
    """The best tension margin per sample, per kg, and the cables' margins at it.

    t = max over tau of min_k min(tau_k - lo_k, hi_k - tau_k) s.t. M tau = g - a: the
    distance of the most central feasible tension from the bands' edges (t >= 0 iff some
    tension within the bands holds the motion; t < 0 is how far they must widen). Positions
    and accelerations (3, n), bands lo, hi (N,) or scalars (hi may be inf) -> (t (n,),
    per-cable margins min(tau_k - lo_k, hi_k - tau_k) at the best tau (N, n), or None for
    more than four cables, where the best tau is not unique). nan where M is singular.
    Three cables: the unique solve; four: the closed form over the one-dimensional null
    space; more: the exact support-function bound (:func:`_margin_support`).
    """
    N = len(A)
    lo, hi = _bands(lo, hi, N)
    es, _ = _unit_vectors(P, A)
    b = -acc
    b[2] += gravity
    if N == 3:
        tau, _ = tensions_from_motion(P, acc, A, gravity)
    elif N == 4:
        tau = _best_tau4(es, b, lo, hi)
    else:
        return _margin_support(es, b, lo, hi), None
    per = np.minimum(tau - lo[:, None], hi[:, None] - tau)
    return per.min(axis=0), per


def _best_tau4(es, b, lo, hi):
    """Four cables: tau = tau0 + lam n (tau0 the minimum-norm solution, n spanning the null
    space of M, n_k the signed 3x3 minors). Each cable's two margins are lines in lam,
    tau0_k - lo_k + n_k lam and hi_k - tau0_k - n_k lam; the best margin, the top of their
    lower envelope (concave), is the lowest crossing of a rising and a falling line (any
    line under that crossing would cross one of the two lower), or a flat line's value if
    lower. (N, n) best tau, at the lowest crossing."""
    cols = [sum(e * e[c] for e in es) for c in range(3)]
    y = _solve3(cols[0], cols[1], cols[2], b)
    tau0 = np.stack([_dot(e, y) for e in es])
    e0, e1, e2, e3 = es
    nv = np.stack((_dot(e1, _cross(e2, e3)), -_dot(e0, _cross(e2, e3)),
                   _dot(e0, _cross(e1, e3)), -_dot(e0, _cross(e1, e2))))
    with np.errstate(divide="ignore", invalid="ignore"):
        nv = nv / np.sqrt(np.sum(nv * nv, axis=0))
    c = np.concatenate((tau0 - lo[:, None], hi[:, None] - tau0))     # (8, n) intercepts
    s = np.concatenate((nv, -nv))                                    # (8, n) slopes
    i, j = np.triu_indices(8, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (c[j] - c[i]) / (s[i] - s[j])                          # (28, n) crossings
        y = np.where((s[i] * s[j] < 0) & np.isfinite(lam), c[i] + s[i] * lam, np.inf)
    k = np.argmin(y, axis=0)
    best = lam[k, np.arange(lam.shape[1])]
    return tau0 + np.where(np.isfinite(best), best, 0.0)[None] * nv



def _margin_support(es, b, lo, hi):
    """Five cables or more: with centre c = (lo + hi) / 2 and half-widths r, the tensions
    in the bands shrunk by t hold w = g - a iff w lies in the zonotope
    M c + sum_k (r_k - t) [-1, 1] e_k (t <= min r). A zonotope in R^3 is the intersection
    of the slabs |u . (w - M c)| <= sum_k (r_k - t) |u . e_k| over the normals
    u = e_i x e_j of its generator pairs (every facet is spanned by two generators), so

        t = min(min_k r_k, min_(i<j) (sum_k r_k |u . e_k| - |u . (w - M c)|) / sum_k |u . e_k|).

    Pairs of parallel cables span no facet and are skipped; where every u . e_k vanishes
    (all cables in one plane) the margin is -inf. (n,) margins."""
    c, r = 0.5 * (lo + hi), 0.5 * (hi - lo)
    d = b - sum(e * ck for e, ck in zip(es, c))
    t = np.full(b.shape[1], float(r.min()))
    for i in range(len(es)):
        for j in range(i + 1, len(es)):
            u = _cross(es[i], es[j])
            w = [np.abs(_dot(u, e)) for e in es]
            den = sum(w)
            num = sum(wk * rk for wk, rk in zip(w, r)) - np.abs(_dot(u, d))
            nz = np.sqrt(_dot(u, u)) > 1e-9
            with np.errstate(divide="ignore", invalid="ignore"):
                q = np.where(den > 1e-12, num / den, np.where(num >= 0, np.inf, -np.inf))
            np.minimum(t, np.where(nz, q, np.inf), out=t)
    return t


def position_noise_gain(P, A):
    """How cable-length errors become position errors, per sample: P (3, n) -> (n,).

    Lengths l_i = |p - a_i| move by dl = M^T dp (M = [e_1 .. e_N], e_i the unit cable
    vectors), so independent length errors of standard deviation s give the least-squares
    position error covariance s^2 (M M^T)^-1. The gain is sqrt(trace((M M^T)^-1)): the rms
    magnitude of the position error per unit length error, which bounds its component along
    any direction. Singular geometry gives inf.
    """
    es, _ = _unit_vectors(P, A)
    s = [[sum(e[r] * e[c] for e in es) for c in range(3)] for r in range(3)]
    minors = (s[1][1] * s[2][2] - s[1][2] * s[2][1]) + (s[0][0] * s[2][2] - s[0][2] * s[2][0]) \
        + (s[0][0] * s[1][1] - s[0][1] * s[1][0])
    det = s[0][0] * (s[1][1] * s[2][2] - s[1][2] * s[2][1]) \
        - s[0][1] * (s[1][0] * s[2][2] - s[1][2] * s[2][0]) \
        + s[0][2] * (s[1][0] * s[2][1] - s[1][1] * s[2][0])
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.sqrt(minors / det)
    return np.where(np.isfinite(g) & (det > 0), g, np.inf)
