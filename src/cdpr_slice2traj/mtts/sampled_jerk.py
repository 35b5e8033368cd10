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
    """The stride-h reading and the 1-sample reading (which the planner holds to
    (1 + ONE_SAMPLE_TOL) times the limit) at every row 2h .. m-2h-1 of P (m, 3), 0
    elsewhere: two (m,) arrays."""
    jt = stride_reading(P, dt, stride(dt))
    # np.int64: a literal 1 would compile stride_reading a second time
    return jt, stride_reading(P, dt, np.int64(1))


@nb.njit(cache=True)
def held(jt, j1, k, n, dt):
    """The readings jt (stride h) and j1 (1 sample) at sample k of a subpath whose samples
    are 0 .. n, as the planner holds them against the limit. At its own samples each is
    taken over the share of its stencil that lies on them (own_share): in the written
    file a reading near a junction adds the neighbour's first or last samples to the
    subpath's own, so the subpath holds its part to its share of the limit. Before its
    start and after its end (the neighbour's own samples) the reading is held as it is:
    over the few percent of the stencil the subpath holds there, the net would slow laws
    for readings the written files do not show."""
    h = stride(dt)
    H = h * dt
    # outside, and in the interior (both shares 1: no stencil reaches past an end)
    if k < 0 or k > n or (k * dt >= 2.0 * H and (n - k) * dt >= 2.0 * H):
        return max(jt, j1 / (1.0 + ONE_SAMPLE_TOL))
    share = own_share(k, n, dt, h)
    share1 = own_share(k, n, dt, np.int64(1))
    return max(jt / share, j1 / ((1.0 + ONE_SAMPLE_TOL) * share1))


@nb.njit(cache=True)
def own_share(k, n, dt, h):
    """The share of the stride-h reading at sample k that lies on the samples 0 .. n: the
    stencil averages the third derivative with a kernel of unit mass over k dt -+ 2H
    (H = h dt), so at a resting end (the neighbour's samples padded with rest) the
    subpath's own part of the reading is this share of the true average."""
    H = h * dt
    before = k * dt                 # the kernel's centre, after the subpath's start
    after = (n - k) * dt            # and before its end
    left = _beyond(before, H) if before >= 0.0 else 1.0 - _beyond(-before, H)
    right = _beyond(after, H) if after >= 0.0 else 1.0 - _beyond(-after, H)
    return max(1.0 - left - right, 0.0)


@nb.njit(cache=True)
def _beyond(x, H):
    """The kernel's mass more than x >= 0 (s) past its centre on one side: 1/2 at 0,
    1/12 at H, none from 2H on."""
    if x >= 2.0 * H:
        return 0.0
    if x >= H:
        return (2.0 * H - x) ** 3 / (12.0 * H ** 3)
    return (H ** 3 - H * H * x + x ** 3 / 6.0) / (2.0 * H ** 3)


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
