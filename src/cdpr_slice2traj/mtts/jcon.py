"""JCON (paper 2.5): spread tangential jerk where it exceeds the limit.

The profile is sampled at the planner's time step; where the third difference of s
exceeds the jerk limit, a window of samples around it is replaced by the paper's cubic
in time, v = A + B l + C l^2 + D l^3 (eq. 40), matching speed and tangential acceleration
at both window ends. Unlike a time-domain splice, the window's duration T is the one that
covers exactly the window's distance (T (v_a + v_b)/2 + T^2 (a_a - a_b)/12 = s_b - s_a), so
the rest of the profile is untouched. The window grows, one sample a side at a time,
until the cubic's end jerks are within the limit and of one sign (no inflection, as the
paper requires); it is accepted only if it lies at or below the old speed everywhere,
so JCON can only slow the trajectory down. Violations it cannot fix are counted and
reported (the output check sees them too).
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .intervals import reader, u_interval
from .arest import TIME_LAW_TOL
from .profile import x_at
from .profile import knot_times
from .timelaw import eval_hermite


@nb.njit(cache=True)
def _cubic_window(sa, va, aa, sb, vb, ab):
    """Duration and coefficients of the eq. 40 cubic covering sb - sa; T <= 0: none."""
    dist = sb - sa
    qa = (aa - ab) / 12.0
    qb = 0.5 * (va + vb)
    if abs(qa) < 1e-15:
        T = dist / qb if qb > 0 else -1.0
    else:
        disc = qb * qb + 4.0 * qa * dist
        if disc < 0.0:
            return -1.0, 0.0, 0.0, 0.0, 0.0
        r = np.sqrt(disc)
        T1 = (-qb + r) / (2.0 * qa)
        T2 = (-qb - r) / (2.0 * qa)
        T = -1.0
        for cand in (T1, T2):
            if cand > 0.0 and (T < 0.0 or cand < T):
                T = cand
    if T <= 0.0:
        return -1.0, 0.0, 0.0, 0.0, 0.0
    A = va
    B = aa * T
    C = 3.0 * vb - ab * T - 3.0 * A - 2.0 * B
    D = vb - A - B - C
    return T, A, B, C, D


@reader
def _within_bounds(A, B, C, Q, R, s_grid, a, b, sg, x, u):
    """Whether (u, x) at distance sg from the start of rows a:b (a == b: no bounds) keeps
    the bounds of the knots on both sides of it (the path's shape between knots is
    theirs)."""
    if b - a < 2:
        return True
    q = a + np.searchsorted(s_grid[a:b], s_grid[a] + sg, side="right") - 1
    q = min(max(q, a), b - 2)
    for i in (q, q + 1):
        lo, hi = u_interval(A, B, C, Q, R, i, x)
        if lo > hi:
            return False
        tol = 1e-9 * (1.0 + abs(u))
        if u > hi + tol or u < lo - tol:
            return False
    return True


@reader
def _try_window(s, v, ss, vv, acc, ka, kb, jmax, n_check, allow_sign, bnd):
    """Whether the eq. 40 cubic from sample ka to kb is a window JCON takes, and the
    cubic (T, A, B, C, D): its jerk within the limit at both ends (and of one sign unless
    ``allow_sign``), and at n_check points evenly spread in its time at or under the old
    speed (s, v) and within the bounds. A reader, with no arrays of its own: it is tried
    for every width of every window."""
    sa, sb = ss[ka], ss[kb]
    T, A, B, C, D = _cubic_window(sa, vv[ka], acc[ka], sb, vv[kb], acc[kb])
    if T <= 0.0:
        return False, T, A, B, C, D
    j0 = 2.0 * C / (T * T)
    j1 = (2.0 * C + 6.0 * D) / (T * T)
    # the jerk is linear in time on the window, so end values within the limit bound
    # it everywhere; a sign change (a valley in the acceleration) is the fallback when
    # no window of one sign exists (the window staying under the old speed keeps the
    # paper's "no unwanted speed variation")
    if abs(j0) > jmax * (1 + 1e-6) or abs(j1) > jmax * (1 + 1e-6):
        return False, T, A, B, C, D
    if not allow_sign and j0 * j1 < -1e-12 * jmax * jmax:
        return False, T, A, B, C, D
    bA, bB, bC, bQ, bR, s_grid, a, b = bnd
    step = 1.0 / (n_check - 1)
    k = -1
    for q in range(n_check):
        lam = q * step if q < n_check - 1 else 1.0       # np.linspace(0, 1, n_check)
        sc = sa + T * (A * lam + B * lam ** 2 / 2 + C * lam ** 3 / 3 + D * lam ** 4 / 4)
        vc = A + B * lam + C * lam ** 2 + D * lam ** 3
        if vc < -1e-12:
            return False, T, A, B, C, D
        xo, k = x_at(s, v, np.minimum(np.maximum(sc, s[0]), s[-1]), k)
        if vc > np.sqrt(max(xo, 0.0)) * (1.0 + 1e-5) + 1e-6:
            return False, T, A, B, C, D
        # under the old speed is not within the bounds: a tension row limits s'' as well
        u = (B + 2.0 * C * lam + 3.0 * D * lam ** 2) / T
        if not _within_bounds(bA, bB, bC, bQ, bR, s_grid, a, b, sc, vc * vc, u):
            return False, T, A, B, C, D
    return True, T, A, B, C, D


# JCON spreads the kinks whose time-law reading exceeds the limit x (1 + this)
JCON_TOL = 0.05

# JCON's passes over the profile and its widest window (samples)
JCON_ITERATIONS = 12
JCON_MAX_WINDOW = 4000

# samples at each end JCON leaves alone: the sweeps start and stop there at the jerk
# limit from rest, and a window reaching a resting end cannot be sampled faithfully
END_GUARD = 8


@nb.njit(cache=True)
def _window_knots(T, A, B, C, D, dt, jmax):
    """Knots for a window: one per planner step, more where it is slow, so that the
    time law's constant-acceleration reading of each interval (off by about
    jerk h^2 / (12 v) of its time h) stays within arest.TIME_LAW_TOL."""
    vmin = np.inf
    for q in range(9):
        lam = q / 8.0
        vq = A + B * lam + C * lam ** 2 + D * lam ** 3
        vmin = min(vmin, max(vq, 1e-6))
    n = max(8, int(np.ceil(T / dt)))
    need = T * np.sqrt(jmax / (12.0 * vmin * TIME_LAW_TOL))
    if need > n:
        n = min(int(need) + 1, 8 * n)
    return n


@nb.njit(cache=True)
def _sign(a, eps):
    return 0 if abs(a) <= eps else (1 if a > 0 else -1)


@nb.njit(cache=True)
def _same_side(sgn0, a, eps):
    sg = _sign(a, eps)
    return sg == 0 or sgn0 == 0 or sg == sgn0


@nb.njit(cache=True)
def _find_window(s, v, ss, vv, acc, k, K, jmax, eps, allow_sign, bnd):
    """Smallest acceptable window around sample k: (ka, kb, T, A, B, C, D) or ka < 0."""
    # the smallest window spans the whole stencil that read the excess at k: the third
    # difference of grid 0 reads samples k-1 .. k+2 and that of the half-step grid the
    # times k-1.5 .. k+1.5 dt, so a kink anywhere in k-2 .. k+2 may be the one read (a
    # window k-1 .. k+1 can be accepted, and counted as a fix, with the kink outside it)
    ka = max(k - 2, END_GUARD)
    kb = min(k + 2, K - END_GUARD)
    # each side's sign is read a few samples outside the kink, so a window may
    # straddle the sign change the kink itself makes (a peak or a valley)
    sg_a = _sign(acc[max(k - 4, 0)], eps)
    sg_b = _sign(acc[min(k + 4, K)], eps)
    left_open = True
    right_open = True
    while kb - ka <= JCON_MAX_WINDOW:
        ok, T, A, B, C, D = _try_window(s, v, ss, vv, acc, ka, kb, jmax, 24, allow_sign, bnd)
        if ok:
            return ka, kb, T, A, B, C, D
        step = max(1, (kb - ka) // 8)
        grow_left = left_open and (not right_open or k - ka <= kb - k)
        if grow_left:
            nk = max(ka - step, END_GUARD)
            if k - nk >= 4 and not _same_side(sg_a, acc[nk], eps):
                left_open = False
            else:
                left_open = nk > END_GUARD
                ka = nk
                continue
        if right_open:
            nk = min(kb + step, K - END_GUARD)
            if nk - k >= 4 and not _same_side(sg_b, acc[nk], eps):
                right_open = False
            else:
                right_open = nk < K - END_GUARD
                kb = nk
                continue
        if not left_open and not right_open:
            break
    return -1, -1, 0.0, 0.0, 0.0, 0.0, 0.0


@nb.njit(cache=True)
def _jcon(s, v, dt, jmax, tol, bnd):
    """JCON on (s, v); bnd = (A, B, C, Q, R, s_grid, a, b): the bounds of rows a:b, which
    every window keeps (a == b: none)."""
    unresolved = 0
    eps = 1e-6
    for _ in range(JCON_ITERATIONS):
        tk = knot_times(s, v)
        total = tk[-1]
        if not np.isfinite(total):
            return s, v, 0      # the planner reports a subpath without a finite duration
        K = int(np.ceil(total / dt))
        if K < 4:
            return s, v, 0
        tq = np.minimum(np.arange(K + 1) * dt, total)
        ss, vv, acc, _ = eval_hermite(tk, s, v, tq)
        # jerk as the output check sees it: third differences of the sampled path, on
        # two grids half a step apart (the output's sample phase is not the planner's:
        # a kink between two samples reads up to twice as large on one grid as the other)
        tq2 = np.minimum(np.arange(K + 1) * dt + 0.5 * dt, total)
        ss2, _, _, _ = eval_hermite(tk, s, v, tq2)
        jerk = np.zeros(K + 1)
        for q in range(1, K - 1):
            j1 = (ss[q + 2] - 3.0 * ss[q + 1] + 3.0 * ss[q] - ss[q - 1]) / dt ** 3
            j2 = (ss2[q + 1] - 3.0 * ss2[q] + 3.0 * ss2[q - 1] - ss2[q - 2]) / dt ** 3 if q >= 2 else 0.0
            jerk[q] = j1 if abs(j1) >= abs(j2) else j2
        limit = jmax * (1.0 + tol)
        new_s = [s[0]]
        new_v = [v[0]]
        ptr = 1
        taken_until = -1   # last sample index covered by an accepted window
        fixed = 0
        unresolved = 0
        k = END_GUARD + 1
        while k < K - 1 - END_GUARD:
            if abs(jerk[k]) <= limit or k <= taken_until:
                k += 1
                continue
            # one sign first, then a sign change allowed (looped: a literal flag would
            # compile _find_window once for each)
            for allow_sign in (False, True):
                ka, kb, T, A, B, C, D = _find_window(s, v, ss, vv, acc, k, K, jmax, eps,
                                                     allow_sign, bnd)
                if ka >= 0:
                    break
            if ka < 0:
                unresolved += 1
                k += 1
                continue
            if ka <= taken_until:
                # overlaps the previous window: leave it to the next pass
                unresolved += 1
                k = kb + 1
                continue
            sa, sb = ss[ka], ss[kb]
            while ptr < len(s) and s[ptr] < sa:
                new_s.append(s[ptr])
                new_v.append(v[ptr])
                ptr += 1
            n_pts = _window_knots(T, A, B, C, D, dt, jmax)
            for q in range(n_pts + 1):
                lam = q / n_pts
                new_s.append(sa + T * (A * lam + B * lam ** 2 / 2 + C * lam ** 3 / 3 + D * lam ** 4 / 4))
                new_v.append(max(A + B * lam + C * lam ** 2 + D * lam ** 3, 0.0))
            while ptr < len(s) and s[ptr] <= sb:
                ptr += 1
            taken_until = kb
            fixed += 1
            k = kb + 1
        if fixed == 0:
            return s, v, unresolved
        while ptr < len(s):
            new_s.append(s[ptr])
            new_v.append(v[ptr])
            ptr += 1
        s2 = np.array(new_s)
        v2 = np.array(new_v)
        keep = np.ones(len(s2), np.bool_)
        last = s2[0]
        for i in range(1, len(s2)):
            if s2[i] <= last + 1e-13:
                keep[i] = False
            else:
                last = s2[i]
        s, v = s2[keep], v2[keep]
        v[0] = 0.0
        v[-1] = 0.0
    return s, v, unresolved


def no_bounds():
    """The ``bnd`` argument of _jcon that checks no bounds."""
    z = np.zeros((0, 1))
    return (z, z, z, np.zeros((0, 3)), np.zeros(0), np.zeros(0), 0, 0)


def jcon(s_m: np.ndarray, v_mps: np.ndarray, dt_s: float, tangential_jerk_mps3: float | None,
         tol: float = JCON_TOL, *, bounds=None, s_grid=None, rows=(0, 0)):
    """Jerk-spread profile (s, v) and the number of violations left unresolved; with
    ``bounds`` (bounds.Bounds), ``s_grid`` (M,) and ``rows`` (a, b) of the subpath, every
    window keeps them."""
    if tangential_jerk_mps3 is None:
        return s_m, v_mps, 0
    bnd = no_bounds() if bounds is None else (
        bounds.A, bounds.B, bounds.C, bounds.Q, bounds.R, np.ascontiguousarray(s_grid, float),
        int(rows[0]), int(rows[1]))
    return _jcon(np.ascontiguousarray(s_m, float), np.ascontiguousarray(v_mps, float), float(dt_s),
                 float(tangential_jerk_mps3), float(tol), bnd)


# --- the secondary technique -----------------------------------------------------------
# taken when it costs at most this factor of the subpath's time, or at most this many
# seconds (short moves: on a 53 min Cura print the second rule costs 0.2 % of its time and
# removes 60 % of its jerk excesses): beyond, the excess is reported (a long subpath slowed
# to its slowest point would cost more than it fixes)
SECONDARY_MAX_SLOWDOWN = 1.25
SECONDARY_MAX_EXTRA_S = 1.0

# Where cubic windows cannot remove a jerk excess (the acceleration already ramps at the
# limit on both sides, typical of very short moves), the subpath is given a symmetric
# jerk-limited rest-to-rest profile under limits that hold everywhere on it: it is slower
# than the primary result but meets the jerk limit exactly (constant-jerk pieces).

@nb.njit(cache=True)
def _scurve_distance(vp, amax, jmax):
    """Distance and time of a jerk-limited ramp from rest to speed vp (and, mirrored, back)."""
    if vp * jmax >= amax * amax:
        tj = amax / jmax
        ta = vp / amax - tj
        t = 2.0 * tj + ta
    else:
        tj = np.sqrt(vp / jmax)
        ta = 0.0
        t = 2.0 * tj
    return 0.5 * vp * t, tj, ta


@nb.njit(cache=True)
def _peak_speed(L, vmax, amax, jmax):
    """The peak speed of the fastest rest-to-rest S-curve over L: vmax if it cruises, else
    the vp whose ramp up and down covers L (closed form in either regime)."""
    d, _, _ = _scurve_distance(vmax, amax, jmax)
    if 2.0 * d <= L:
        return vmax
    # amax not reached: 2 vp sqrt(vp / j) = L
    vp = (0.5 * L * np.sqrt(jmax)) ** (2.0 / 3.0)
    if vp * jmax >= amax * amax:
        # reached: vp (vp / a + a / j) = L
        q = amax / jmax
        vp = 0.5 * amax * (np.sqrt(q * q + 4.0 * L / amax) - q)
    return min(vp, vmax)


@nb.njit(cache=True)
def scurve_time(L, vmax, amax, jmax):
    """Duration of ``scurve`` (closed form)."""
    vp = _peak_speed(L, vmax, amax, jmax)
    if vp <= 0.0:
        return np.inf
    d, tj, ta = _scurve_distance(vp, amax, jmax)
    return 2.0 * (2.0 * tj + ta) + max(L - 2.0 * d, 0.0) / vp


# pieces shorter than this (s) are merged into a neighbour (whose jerk then differs from
# the true one for less than this)
SCURVE_MIN_PIECE_S = 1e-9


@nb.njit(cache=True)
def scurve(L, vmax, amax, jmax):
    """(s, v, t) knots of the fastest rest-to-rest move over L with |v| <= vmax,
    |a| <= amax, |jerk| <= jmax: its phase ends (at most 8 knots), constant jerk between
    them. Its time law needs the knot times t: the Hermite cubic through (t, s, v) at
    both ends of a constant-jerk piece is that piece exactly (profile.py)."""
    vp = _peak_speed(L, vmax, amax, jmax)
    d, tj, ta = _scurve_distance(vp, amax, jmax)
    tc = (L - 2.0 * d) / vp if vp > 0.0 else 0.0
    tc = max(tc, 0.0)
    dur = np.array([tj, ta, tj, tc, tj, ta, tj])
    jk = np.array([jmax, 0.0, -jmax, 0.0, -jmax, 0.0, jmax])
    rs = np.zeros(8)
    rv = np.zeros(8)
    rt = np.zeros(8)
    s = 0.0
    v = 0.0
    a = 0.0
    t = 0.0
    n = 1
    for ph in range(7):
        h = dur[ph]
        if not h > 0.0:
            continue
        j = jk[ph]
        s += v * h + 0.5 * a * h * h + j * h ** 3 / 6.0
        v += a * h + 0.5 * j * h * h
        a += j * h
        t += h
        rs[n] = s
        rv[n] = max(v, 0.0)
        rt[n] = t
        n += 1
    # a sliver of a phase is merged into a neighbouring piece (the ends stay)
    keep = np.ones(n, np.bool_)
    last = 0
    for q in range(1, n):
        if rt[q] - rt[last] >= SCURVE_MIN_PIECE_S:
            last = q
        elif q < n - 1:
            keep[q] = False
        elif last > 0:
            keep[last] = False
    rs = rs[:n][keep]
    rv = rv[:n][keep]
    rt = rt[:n][keep]
    n = len(rs)
    if n < 2 or not rs[n - 1] > 0.0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    # round-off: end exactly at L, at rest
    rs *= L / rs[n - 1]
    rs[n - 1] = L
    rv[n - 1] = 0.0
    return rs, rv, rt


@reader
def safe_limits(A, B, C, Q, R, a, b, x_lim):
    """The largest |u| allowed at every point a..b-1 for every x in [0, x_lim] (the
    feasible set is convex in (u, x), so the corners of the rectangle decide)."""
    amax = np.inf
    for i in range(a, b):
        lo, hi = u_interval(A, B, C, Q, R, i, 0.0)
        amax = min(amax, hi, -lo)
        lo, hi = u_interval(A, B, C, Q, R, i, x_lim)
        amax = min(amax, hi, -lo)
    return amax


# the secondary technique's speed caps, as fractions of the envelope's lowest x: where the
# envelope is a speed cap the whole u-interval is left at it, but where it is a tension
# limit only one u may be: below it, speed is traded for acceleration room
SECONDARY_SPEED_FRACTIONS = (1.0, 0.98, 0.9, 0.7, 0.5, 0.3, 0.15)
# the S-curve keeps this fraction of its acceleration and jerk limits: its time law is
# exact (phase ends at their times), so only round-off needs room
SCURVE_MARGIN = 1.0 - 1e-6


@nb.njit(cache=True)
def secondary_choice(A, B, C, Q, R, a, b, L, x_env, jmax, t_max):
    """(time, x = v^2 cap, acceleration cap) of the secondary technique's fastest S-curve
    for rows a:b; time inf if none fits, or if even cruising at the envelope's lowest
    speed takes longer than ``t_max``. Costs one pass over the rows per speed cap, not
    the profile."""
    x_top = np.inf
    for i in range(a, b):
        x_top = min(x_top, x_env[i])
    best_t = np.inf
    best_x = 0.0
    best_a = 0.0
    if not (x_top > 0.0) or not np.isfinite(x_top) or not L <= t_max * np.sqrt(x_top):
        return best_t, best_x, best_a
    for f in SECONDARY_SPEED_FRACTIONS:
        x_lim = f * x_top
        amax = safe_limits(A, B, C, Q, R, a, b, x_lim)
        if not (amax > 1e-3) or not np.isfinite(amax):
            continue
        t = scurve_time(L, np.sqrt(x_lim), SCURVE_MARGIN * amax, SCURVE_MARGIN * jmax)
        if t < best_t:
            best_t, best_x, best_a = t, x_lim, amax
    return best_t, best_x, best_a


@nb.njit(cache=True)
def secondary(A, B, C, Q, R, a, b, L, x_env, jmax):
    """The secondary technique's profile (s, v, t) for rows a:b, or an empty one if none
    fits."""
    best_t, best_x, best_a = secondary_choice(A, B, C, Q, R, a, b, L, x_env, jmax, np.inf)
    return chosen_scurve(L, best_t, best_x, best_a, jmax)


@nb.njit(cache=True)
def chosen_scurve(L, t, x_lim, a_lim, jmax):
    """The S-curve (s, v, t) of a secondary_choice (t, x_lim, a_lim), or an empty one if
    t is inf."""
    if not np.isfinite(t):
        return np.zeros(0), np.zeros(0), np.zeros(0)
    return scurve(L, np.sqrt(x_lim), SCURVE_MARGIN * a_lim, SCURVE_MARGIN * jmax)
