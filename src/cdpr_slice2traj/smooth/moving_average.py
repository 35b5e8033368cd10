"""Moving average: the path is resampled at a spacing ``h`` near its corners (straight
stretches keep no interior points), then every point is replaced by the mean of the
``2k+1`` points around it (``k = window // 2``, so an even window is rounded up to the next
odd size; the window shrinks symmetrically near the ends, which stay fixed). ``h`` is chosen
per path from its sharpest corner so the corner deviation is within the tolerance.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .polyline import resample, resampled_outputs

ZONE_MA = 2                          # resampled zone = (2k + ZONE_MA) points


def initial_step(sin_half: np.ndarray, tol: float, k: int) -> np.ndarray:
    """(P,) m: the resampling step h of the first round, from sin(sharpest turn / 2) (P,)."""
    h = 0.95 * tol * (2 * k + 1) / (k * (k + 1) * sin_half)
    return np.minimum(h, 25.0 * tol)


@nb.njit(cache=True)
def moving_average(pts, s, starts, ends, h, k):
    """Average paths starts:ends over 2k+1 points resampled at step h[p] (P,) m.

    Returns the points (M, 3), the original arc length at each, their offsets (P + 1,),
    which points to keep (those within k + 1 of a corner) and per path the reach."""
    zone = 2 * k + ZONE_MA
    r_off, q, qs, keep, reach = resampled_outputs(s, starts, ends, h, zone, False)
    for p in range(len(starts)):
        a, b = starts[p], ends[p]
        c, d = r_off[p], r_off[p + 1]
        m = d - c
        raw, raw_s, vert_at = resample(pts, s, a, b, h[p], zone, m)
        for i in range(m):
            kk = min(k, i, m - 1 - i)
            sx = 0.0
            sy = 0.0
            sz = 0.0
            ss = 0.0
            for j in range(i - kk, i + kk + 1):
                sx += raw[j, 0]
                sy += raw[j, 1]
                sz += raw[j, 2]
                ss += raw_s[j]
            cnt = 2 * kk + 1
            q[c + i, 0] = sx / cnt
            q[c + i, 1] = sy / cnt
            q[c + i, 2] = sz / cnt
            qs[c + i] = ss / cnt
        q[c] = pts[a]
        qs[c] = 0.0
        q[d - 1] = pts[b - 1]
        qs[d - 1] = s[b - 1] - s[a]
        # points farther than k + 1 from every interior vertex stay on their segment
        for v in range(1, b - a - 1):
            r = vert_at[v]
            for j in range(max(0, r - k - 1), min(m, r + k + 2)):
                keep[c + j] = True
        reach[p] = (k + 1) * h[p]
    return q, qs, r_off, keep, reach
