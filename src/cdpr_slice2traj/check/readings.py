"""What ``cdpr-plan check`` reads from the samples: one definition of each quantity, used by
the checker and by the figures of ``cdpr-plan plot``.

Per sample k, dt the sample period, p_k the position rebuilt from the lengths of sample k
alone, l_k the cable lengths, h = max(1, round(0.002 rate)) the jerk stencil's stride and
H = h dt (2 ms at 1 kHz and above):

- speed            |p_{k+1} - p_{k-1}| / (2 dt)
- acceleration     a_k = (p_{k+1} - 2 p_k + p_{k-1}) / dt^2 (its magnitude; tensions use it)
- tangential jerk  with v_k = (p_{k+h} - p_{k-h}) / (2H), A_k = (p_{k+h} - 2 p_k + p_{k-h}) / H^2
                   and the tangential acceleration at_k = v_k . A_k / |v_k|:
                   |at_{k+h} - at_{k-h}| / (2H) where |v| >= SLOW_MPS at k-h, k and k+h; below
                   it the tangent is undefined: where it is below at k-h (k+h) alone,
                   |at_{k+h} - at_k| / H (|at_k - at_{k-h}| / H), and elsewhere the jerk
                   |p'''| (which bounds it)
- jerk             |p_{k+2h} - 2 p_{k+h} + 2 p_{k-h} - p_{k-2h}| / (2 H^3)
- cable speed, acceleration, jerk: the stencils of speed, acceleration and jerk on each length
- position step    |p_k - p_{k-1}|

The jerk is read at stride h because a third difference multiplies the rounding of the
written digits by 1/dt^3: at stride 2 ms the 1 nm rounding of 9-decimal lengths reads
about 0.1 m/s^3, eight times less than at one sample. The difference stencils of speed,
acceleration and jerk are weighted averages of the true derivative over the stencil's
span (positive kernels), so on exact samples they never read more than the true maximum.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

SLOW_MPS = 1e-3              # below this speed the tangent is undefined (tangential jerk)
JERK_SPAN_S = 0.002          # the jerk stencil's stride, in seconds


def jerk_stride(rate_hz: float) -> int:
    """h = max(1, round(0.002 rate)) samples."""
    return max(1, int(round(JERK_SPAN_S * rate_hz)))


def _dot(u, w):
    return u[0] * w[0] + u[1] * w[1] + u[2] * w[2]


class Motion(NamedTuple):
    """The readings of a window of positions at its centre samples 2h .. m-2h-1."""

    pos_m: np.ndarray            # (3, n)
    speed_mps: np.ndarray        # (n,)
    accel_mps2: np.ndarray       # (3, n) the acceleration vector
    accel_t_mps2: np.ndarray     # (n,) tangential acceleration at stride h, signed
    jerk_t_mps3: np.ndarray      # (n,) tangential jerk, signed (|p'''| where slow)
    jerk_t_one_sided: np.ndarray # (n,) bool: read by the one-sided difference
    jerk_mps3: np.ndarray        # (n,) |p'''| at stride h
    step_m: np.ndarray           # (n,) |p_k - p_{k-1}|


def motion(P: np.ndarray, dt: float, h: int) -> Motion:
    """Readings of positions P (3, m) at the centre samples 2h .. m-2h-1 (m > 4h)."""
    m = P.shape[1]
    c0, c1 = 2 * h, m - 2 * h
    p0, pp1, pm1 = P[:, c0:c1], P[:, c0 + 1:c1 + 1], P[:, c0 - 1:c1 - 1]
    d1 = pp1 - pm1
    speed = np.sqrt(_dot(d1, d1)) * (0.5 / dt)
    acc = (pp1 - 2.0 * p0 + pm1) * (1.0 / (dt * dt))
    H = h * dt
    # stride h, at samples h .. m-h-1
    dv = P[:, 2 * h:] - P[:, :-2 * h]
    sig = np.sqrt(_dot(dv, dv)) * (0.5 / H)
    A2 = (P[:, 2 * h:] - 2.0 * P[:, h:m - h] + P[:, :-2 * h]) * (1.0 / (H * H))
    with np.errstate(invalid="ignore", divide="ignore"):
        at = _dot(dv, A2) * (0.5 / H) / np.maximum(sig, 1e-300)
    am, a0, ap = at[:m - 4 * h], at[h:m - 3 * h], at[2 * h:m - 2 * h]
    jv = (P[:, 4 * h:] - 2.0 * P[:, 3 * h:m - h] + 2.0 * P[:, h:m - 3 * h] - P[:, :m - 4 * h]) \
        * (0.5 / H ** 3)
    jerk = np.sqrt(_dot(jv, jv))
    # the central difference needs the tangents at k-h and k+h: where one is undefined
    # (slow), the one-sided difference from k; where k's is, |p'''|
    lo, hi = sig[:m - 4 * h] < SLOW_MPS, sig[2 * h:m - 2 * h] < SLOW_MPS
    jt = np.where(lo, (ap - a0) / H, (ap - am) * (0.5 / H))
    jt = np.where(hi, (a0 - am) / H, jt)
    slow = (sig[h:m - 3 * h] < SLOW_MPS) | (lo & hi)
    jt = np.where(slow, jerk, jt)
    stepv = p0 - pm1
    return Motion(p0, speed, acc, at[h:m - 3 * h], jt, (lo | hi) & ~slow, jerk,
                  np.sqrt(_dot(stepv, stepv)))


def cable_rates(L: np.ndarray, dt: float, h: int):
    """|l'|, |l''| (stride 1) and |l'''| (stride h) of lengths L (N, m) at the centre
    samples 2h .. m-2h-1: three (N, n) arrays."""
    m = L.shape[1]
    c0, c1 = 2 * h, m - 2 * h
    l0, lp1, lm1 = L[:, c0:c1], L[:, c0 + 1:c1 + 1], L[:, c0 - 1:c1 - 1]
    H = h * dt
    speed = np.abs(lp1 - lm1) * (0.5 / dt)
    acc = np.abs(lp1 - 2.0 * l0 + lm1) * (1.0 / (dt * dt))
    jerk = np.abs(L[:, 4 * h:] - 2.0 * L[:, 3 * h:m - h] + 2.0 * L[:, h:m - 3 * h]
                  - L[:, :m - 4 * h]) * (0.5 / H ** 3)
    return speed, acc, jerk
