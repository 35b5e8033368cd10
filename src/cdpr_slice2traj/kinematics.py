"""Point-mass CDPR kinematics and statics (design.md section 2-3).

Robot frame: z down, gravity g = (0, 0, +g). e_k = (p - a_k) / |p - a_k| points from
spool k to the end-effector; M = [e_1 ... e_N] (3, N); Newton: M tau = g - p''.
"""
from __future__ import annotations

import numpy as np


def cable_vectors(points_m: np.ndarray, anchors_m: np.ndarray) -> np.ndarray:
    """p - a_k for every point and cable: (K, 3) x (N, 3) -> (K, N, 3)."""
    return np.asarray(points_m, float)[:, None, :] - np.asarray(anchors_m, float)[None, :, :]


def cable_lengths(points_m: np.ndarray, anchors_m: np.ndarray) -> np.ndarray:
    """Straight-line cable lengths, (K, 3) -> (K, N) metres (inverse kinematics)."""
    return np.linalg.norm(cable_vectors(points_m, anchors_m), axis=2)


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
    """Cable tensions per unit mass, tau = W (g - a), (K, 3) -> (K, 3) N/kg."""
    w = inverse_structure(points_m, anchors_m)
    rhs = -np.asarray(accel_mps2, float)
    rhs = rhs + np.array([0.0, 0.0, gravity_mps2])
    return np.einsum("kij,kj->ki", w, rhs)


def static_tensions_npkg(points_m: np.ndarray, anchors_m: np.ndarray,
                         gravity_mps2: float = 9.81) -> np.ndarray:
    """Tensions holding each point at rest, f = W g, (K, 3) -> (K, 3) N/kg."""
    p = np.asarray(points_m, float)
    return tensions_npkg(p, np.zeros_like(p), anchors_m, gravity_mps2)
