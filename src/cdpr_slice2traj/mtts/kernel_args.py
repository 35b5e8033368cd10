"""The named containers the compiled driver's kernels take (numba reads NamedTuples of
arrays and scalars as arguments), and their builders from the planner's Python objects.

    Rows     the per-point bounds a·s̈ + b·ṡ² ≤ c and the acceleration-norm ellipse
    Geom     the fitted path the planner's check samples
    Physics  the robot and the limits the check reads
    Steps    time steps, the quantum of every duration and the loop's iteration counts
    Task     one subpath being planned: its rows and the envelope and ceiling it keeps under
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..config import Config


class Rows(NamedTuple):
    """Bounds at every point of the chunk (M points, L linear rows): A, B, C (M, L) for
    A u + B x <= C (u = s'', x = s'^2); Q (M, 3), R (M,) for Q0 u^2 + Q1 u x + Q2 x^2 <= R."""
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Q: np.ndarray
    R: np.ndarray


class Geom(NamedTuple):
    """The spline through the chunk's points: points (M, 3) m, arc length s (M,) m, spline
    parameter u (M,) m, its second derivatives d2u (M, 3)."""
    points: np.ndarray
    s: np.ndarray
    u: np.ndarray
    d2u: np.ndarray


class Physics(NamedTuple):
    """anchors (N, 3) m, gravity (its z component, Config.gravity_z_mps2) m/s^2, each
    cable's tension limits tau_min, tau_max (N,) N/kg (the rows' own, so the check holds
    every cable to its band), amax m/s^2, vmax m/s, jerk (tangential jerk limit) m/s^3
    (inf: none), check_tol (relative slack of the check)."""
    anchors: np.ndarray
    gravity: float
    tau_min: np.ndarray
    tau_max: np.ndarray
    amax: float
    vmax: float
    jerk: float
    check_tol: float


class Steps(NamedTuple):
    """dt: the planner step s; quantum: every duration a whole number of it, s; jcon_tol:
    JCON's relative jerk slack; repair_rounds: re-plans after the planner's check."""
    dt: float
    quantum: float
    jcon_tol: float
    repair_rounds: int


class Task(NamedTuple):
    """Subpath rows a:b of the chunk, the envelope x = s'^2 (M,) it keeps under (the
    secondary technique reads it) and the sweeps' ceiling x (b - a,)."""
    a: int
    b: int
    env: np.ndarray
    ceiling: np.ndarray


def rows_of(bounds) -> Rows:
    return Rows(bounds.A, bounds.B, bounds.C, bounds.Q, bounds.R)


def geom_of(geometry) -> Geom:
    return Geom(geometry.points_m, geometry.s_m, geometry.u_m, geometry.d2u)


def physics_of(cfg: Config, check_tol: float) -> Physics:
    lo, hi = cfg.cable_tension_bounds_npkg()
    lim = cfg.limits
    inf = float(np.inf)
    return Physics(np.ascontiguousarray(cfg.anchors(), float), float(cfg.gravity_z_mps2),
                   np.ascontiguousarray(lo, float), np.ascontiguousarray(hi, float),
                   inf if lim.accel_mps2 is None else float(lim.accel_mps2),
                   inf if lim.speed_mps is None else float(lim.speed_mps),
                   inf if lim.tangential_jerk_mps3 is None else float(lim.tangential_jerk_mps3),
                   float(check_tol))
