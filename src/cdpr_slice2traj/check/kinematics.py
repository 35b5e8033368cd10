"""Forward kinematics and tensions of ``cdpr-plan check``, written from the model alone
(shares no code with the planner's kinematics).

Vectors are stored as (3, n) arrays (x, y, z rows): every operation runs on contiguous rows
of n samples. z points down; gravity is (0, 0, +g).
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


def _trilaterate(L, A):
    """Intersect the spheres |p - a_i| = l_i of three anchors: L (3, n) -> p (3, n).

    Of the two intersections (mirror images through the anchors' plane) the one below the
    anchors, larger z (z down), is taken. Where the spheres do not meet (z^2 < 0) the point
    in the anchors' plane is returned; the FK residual then tells.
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
    if ez[2] < 0:
        ez = -ez
    l1s = L[0] * L[0]
    x = (l1s - L[1] * L[1] + d * d) / (2.0 * d)
    y = (l1s - L[2] * L[2] + i * i + j * j - 2.0 * i * x) / (2.0 * j)
    z = np.sqrt(np.maximum(l1s - x * x - y * y, 0.0))
    return np.stack([a1[c] + x * ex[c] + y * ey[c] + z * ez[c] for c in range(3)])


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


def fk_columns(L, A):
    """Forward kinematics, L (N, n) -> positions (3, n), residual (n,)."""
    if len(A) == 3:
        P = _trilaterate(L, A)
    else:
        tri = _best_triple(A)
        P = _trilaterate(L[tri], A[tri])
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
    resid = np.zeros(P.shape[1])
    for a, lk in zip(A, L):
        d = P - a[:, None]
        np.maximum(resid, np.abs(np.sqrt(_dot(d, d)) - lk), out=resid)
    return P, resid


def forward_kinematics(lengths, anchors) -> tuple[np.ndarray, np.ndarray]:
    """End-effector positions from cable lengths: (K, N) -> ((K, 3) m, (K,) residual m).

    Three cables: trilateration, the solution below the anchors (larger z, z down). More:
    trilateration from the three anchors spanning the largest triangle, then Gauss-Newton
    on all N lengths (least squares). The residual is ``max_i | |p - a_i| - l_i |``.
    """
    L = np.asarray(lengths, dtype=float)
    A = np.asarray(anchors, dtype=float)
    if L.ndim != 2 or L.shape[1] != len(A):
        raise ValueError(f"lengths must be (K, {len(A)}), got {L.shape}")
    P, resid = fk_columns(np.ascontiguousarray(L.T), A)
    return P.T.copy(), resid


def tensions_from_motion(P, acc, A, gravity):
    """Tensions per kg, tau = M^-1 (g - a) (minimum-norm for N > 3), and the static ones
    M^-1 g: positions and accelerations (3, n) -> two (N, n) arrays."""
    es, _ = _unit_vectors(P, A)
    b = -acc
    b[2] += gravity
    gz = np.zeros_like(P)
    gz[2] = gravity
    if len(A) == 3:                                # Cramer's rule, shared by both
        k12, k20, k01 = _cross(es[1], es[2]), _cross(es[2], es[0]), _cross(es[0], es[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_det = 1.0 / _dot(es[0], k12)
            tau = np.stack((_dot(b, k12) * inv_det, _dot(b, k20) * inv_det, _dot(b, k01) * inv_det))
            gi = gravity * inv_det
            tau_s = np.stack((k12[2] * gi, k20[2] * gi, k01[2] * gi))
        return tau, tau_s
    cols = [sum(e * e[c] for e in es) for c in range(3)]
    y, ys = _solve3(cols[0], cols[1], cols[2], b), _solve3(cols[0], cols[1], cols[2], gz)
    return np.stack([_dot(e, y) for e in es]), np.stack([_dot(e, ys) for e in es])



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
