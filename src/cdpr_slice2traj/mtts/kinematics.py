"""Point-mass CDPR kinematics and statics (docs/model.md, "The mover and its cables").

Robot frame: z down, gravity g = (0, 0, +g). e_k = (p - a_k) / |p - a_k| points from
spool k to the end-effector; M = [e_1 ... e_N] (3, N); Newton: M tau = g - p''.
The tensions here are three cables' unique ones; with more, the tensions are not unique
and wrench.py holds their feasible set and the distribution the output commands.
"""
from __future__ import annotations

import numba as nb
import numpy as np


def cable_vectors(points_m: np.ndarray, anchors_m: np.ndarray) -> np.ndarray:
    """p - a_k for every point and cable: (K, 3) x (N, 3) -> (K, N, 3)."""
    return np.asarray(points_m, float)[:, None, :] - np.asarray(anchors_m, float)[None, :, :]


def cable_lengths(points_m: np.ndarray, anchors_m: np.ndarray) -> np.ndarray:
    """Straight-line cable lengths, (K, 3) -> (K, N) metres (inverse kinematics)."""
    return _lengths(np.ascontiguousarray(points_m, float).reshape(-1, 3),
                    np.ascontiguousarray(anchors_m, float).reshape(-1, 3))


@nb.njit(cache=True)
def _lengths(p, an):
    out = np.empty((len(p), len(an)))
    for k in range(len(p)):
        for c in range(len(an)):
            dx = p[k, 0] - an[c, 0]
            dy = p[k, 1] - an[c, 1]
            dz = p[k, 2] - an[c, 2]
            out[k, c] = np.sqrt(dx * dx + dy * dy + dz * dz)
    return out


def structure_matrices(points_m: np.ndarray, anchors_m: np.ndarray) -> np.ndarray:
    """M at every point, (K, 3, N), columns the unit vectors e_k."""
    d = cable_vectors(points_m, anchors_m)
    e = d / np.linalg.norm(d, axis=2, keepdims=True)
    return np.transpose(e, (0, 2, 1))


def inverse_structure(points_m: np.ndarray, anchors_m: np.ndarray) -> np.ndarray:
    """W = M^-1 at every point, (K, 3, 3); three cables only (a point-mass needs exactly 3)."""
    m = structure_matrices(points_m, anchors_m)
    if m.shape[2] != 3:
        raise ValueError("inverse_structure needs exactly 3 cables")
    return np.linalg.inv(m)


def tensions_npkg(points_m: np.ndarray, accel_mps2: np.ndarray, anchors_m: np.ndarray,
                  gravity_mps2: float = 9.81) -> np.ndarray:
    """Cable tensions per unit mass, tau = W (g - a), (K, 3) -> (K, 3) N/kg (3 cables)."""
    an = np.ascontiguousarray(anchors_m, float)
    if an.shape[0] != 3:
        raise ValueError("tensions_npkg needs exactly 3 cables")
    return _tensions3(np.ascontiguousarray(points_m, float), np.ascontiguousarray(accel_mps2, float),
                      an, float(gravity_mps2))


@nb.njit(cache=True)
def _tensions3(p, acc, an, g):
    """W tau = g - a, W's columns the unit vectors e_c = d_c / |d_c| from the anchors, by
    cross products of the d_c themselves: tau_c = |d_c| (d_c+1 x d_c+2) . (g - a) / det,
    det = d_0 . (d_1 x d_2)."""
    out = np.empty((len(p), 3))
    d = np.empty((3, 3))
    for k in range(len(p)):
        for c in range(3):
            for i in range(3):
                d[c, i] = p[k, i] - an[c, i]
        rx = -acc[k, 0]
        ry = -acc[k, 1]
        rz = g - acc[k, 2]
        det = 0.0
        for c in range(3):
            u = d[(c + 1) % 3]
            w = d[(c + 2) % 3]
            cx = u[1] * w[2] - u[2] * w[1]
            cy = u[2] * w[0] - u[0] * w[2]
            cz = u[0] * w[1] - u[1] * w[0]
            if c == 0:
                det = d[0, 0] * cx + d[0, 1] * cy + d[0, 2] * cz
            n = np.sqrt(d[c, 0] * d[c, 0] + d[c, 1] * d[c, 1] + d[c, 2] * d[c, 2])
            out[k, c] = n * (rx * cx + ry * cy + rz * cz) / det
    return out


def static_tensions_npkg(points_m: np.ndarray, anchors_m: np.ndarray,
                         gravity_mps2: float = 9.81) -> np.ndarray:
    """Tensions holding each point at rest, f = W g, (K, 3) -> (K, 3) N/kg."""
    p = np.asarray(points_m, float)
    return tensions_npkg(p, np.zeros_like(p), anchors_m, gravity_mps2)
