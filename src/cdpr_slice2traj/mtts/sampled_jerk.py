"""The tangential jerk of a subpath's output samples, read as ``cdpr-plan check`` reads it.

JCON reads the jerk of the time law s(t) alone, and leaves the samples nearest each
resting end alone (jcon.END_GUARD). The output check reads the positions of the written
samples (check.py, rewritten here from the one definition both follow, not shared):
with the stencil stride h = max(1, round(0.002 / dt)) samples (H = h dt: 2 ms, so the
rounding noise of 9-decimal lengths stays well below the limit's last half percent),

    v_k = (P_k+h - P_k-h) / 2H,   a_k = (P_k+h - 2 P_k + P_k-h) / H^2,
    a_t,k = v_k . a_k / |v_k|,    jerk_k = |a_t,k+h - a_t,k-h| / 2H,

where |v_k-h| < 1 mm/s alone (its tangent undefined) |a_t,k+h - a_t,k| / H, where
|v_k+h| alone |a_t,k - a_t,k-h| / H, and where |v_k| < 1 mm/s, or both, the 5-point
|P_k+2h - 2 P_k+h + 2 P_k-h - P_k-2h| / 2H^3 instead. Near rest that magnitude includes
the path's curvature (3 kappa s' s'' + kappa' s'^3 ...), which on a curl of a tiny
G-code segment (kappa ~ 10^5 /m) is larger than the tangential jerk itself. So this
reads the subpath's own samples at k dt from its start (each subpath starts on a
sample), padded with rest at both ends (the neighbours meet it at rest), the same way,
and the planner falls back to a slower profile where it exceeds the limit
(safety_net.py).
"""
from __future__ import annotations

import numba as nb
import numpy as np

SLOW_MPS = 1e-3     # as check.SLOW_MPS
STENCIL_S = 0.002   # the stencil's stride in time (docs/model.md)
# the planner's own reading, of exact positions, allows the limit x (1 + this): the
# output's 9-decimal lengths add about 0.1 m/s^3 of noise to it, within the 0.5 % the
# written samples are allowed
SAMPLED_JERK_TOL = 0.0
# the planner holds the 1-sample reading (h = 1: the stencil of the check's reading at
# low rates, which sees a kink the 2 ms stencil spreads) to this much over the limit too
ONE_SAMPLE_TOL = 0.05


@nb.njit(cache=True)
def stride(dt):
    """Stencil stride h (samples) at sample period dt (s)."""
    return max(1, int(np.round(STENCIL_S / dt)))


@nb.njit(cache=True)
def pad_rows(dt):
    """Rest rows before and after a subpath's samples: the reading at the sample before
    its start needs 2h more."""
    return 2 * stride(dt) + 1


@nb.njit(cache=True)
def check_reading(P, dt):
    """The tangential jerk the planner holds at every row 2h .. m-2h-1 of P (m, 3), 0
    elsewhere: the larger of the stride-h reading and the 1-sample reading over
    (1 + ONE_SAMPLE_TOL)."""
    jt = stride_reading(P, dt, stride(dt))
    # np.int64: a literal 1 would compile stride_reading a second time
    j1 = stride_reading(P, dt, np.int64(1))
    for k in range(len(jt)):
        jt[k] = max(jt[k], j1[k] / (1.0 + ONE_SAMPLE_TOL))
    return jt


@nb.njit(cache=True)
def stride_reading(P, dt, h):
    """docs/model.md's reading at stride h (samples) at every row 2h .. m-2h-1 of P (m, 3)."""
    m = len(P)
    H = h * dt
    sig = np.zeros(m)
    at = np.zeros(m)
    d = np.empty(3)
    ac = np.empty(3)
    for k in range(h, m - h):
        nv = 0.0
        dot = 0.0
        for c in range(3):
            d[c] = P[k + h, c] - P[k - h, c]
            ac[c] = (P[k + h, c] - 2.0 * P[k, c] + P[k - h, c]) / (H * H)
            nv += d[c] * d[c]
            dot += d[c] * ac[c]
        sig[k] = np.sqrt(nv) * 0.5 / H
        at[k] = dot * 0.5 / H / max(sig[k], 1e-300)
    jt = np.zeros(m)
    for k in range(2 * h, m - 2 * h):
        lo = sig[k - h] < SLOW_MPS
        hi = sig[k + h] < SLOW_MPS
        if sig[k] < SLOW_MPS or (lo and hi):
            jj = 0.0
            for c in range(3):
                x = (P[k + 2 * h, c] - 2.0 * P[k + h, c] + 2.0 * P[k - h, c]
                     - P[k - 2 * h, c]) * 0.5 / H ** 3
                jj += x * x
            jt[k] = np.sqrt(jj)
        elif lo:
            jt[k] = abs(at[k + h] - at[k]) / H
        elif hi:
            jt[k] = abs(at[k] - at[k - h]) / H
        else:
            jt[k] = abs(at[k + h] - at[k - h]) * 0.5 / H
    return jt
