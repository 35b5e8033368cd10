"""The tangential jerk of a subpath's output samples, read as ``cdpr-plan check`` reads it.

JCON reads the jerk of the time law s(t) alone, on two sample grids, and leaves the samples
nearest each resting end alone (jcon.END_GUARD). The output check reads the positions of
the written samples (check.py, rewritten here from its definition, not shared): with v_k
and a_k the central first and second differences of the positions,

    a_t,k = v_k . a_k / |v_k|,   jerk_k = |a_t,k+1 - a_t,k-1| / (2 dt),

and, where |v_k| < 1 mm/s (the tangent undefined), the 5-point |p'''| instead. Near rest
that magnitude includes the path's curvature (3 kappa s' s'' + kappa' s'^3 ...), which on
a curl of a tiny G-code segment (kappa ~ 10^5 /m) is larger than the tangential jerk
itself. So this reads the subpath's own samples at k dt from its start (each subpath
starts on a sample), padded with rest at both ends (the neighbours meet it at rest), the
same way, and the planner falls back to a slower profile where it still exceeds the limit
(_plan_kernel._safety_net).
"""
from __future__ import annotations

import numba as nb
import numpy as np

SLOW_MPS = 1e-3     # as check.SLOW_MPS
PAD = 3             # rest samples before and after the subpath


@nb.njit(cache=True)
def check_reading(P, dt):
    """The check's tangential jerk at every row 2 .. m-3 of P (m, 3); 0 elsewhere."""
    m = len(P)
    sig = np.zeros(m)
    at = np.zeros(m)
    d = np.empty(3)
    ac = np.empty(3)
    for k in range(1, m - 1):
        nv = 0.0
        dot = 0.0
        for c in range(3):
            d[c] = P[k + 1, c] - P[k - 1, c]
            ac[c] = (P[k + 1, c] - 2.0 * P[k, c] + P[k - 1, c]) / (dt * dt)
            nv += d[c] * d[c]
            dot += d[c] * ac[c]
        sig[k] = np.sqrt(nv) * 0.5 / dt
        at[k] = dot * 0.5 / dt / max(sig[k], 1e-300)
    jt = np.zeros(m)
    for k in range(2, m - 2):
        if sig[k] < SLOW_MPS:
            jj = 0.0
            for c in range(3):
                x = (P[k + 2, c] - 2.0 * P[k + 1, c] + 2.0 * P[k - 1, c] - P[k - 2, c]) * 0.5 / dt ** 3
                jj += x * x
            jt[k] = np.sqrt(jj)
        else:
            jt[k] = abs(at[k + 1] - at[k - 1]) * 0.5 / dt
    return jt
