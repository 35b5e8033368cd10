"""AREST (paper 2.4): acceleration from and to rest on an equal-time grid.

The equal-length grid has no time resolution where the speed is low (a 1 mm segment
takes 20 ms at 5 cm/s), so the trajectory is integrated in time with the planner's step,
twice:

1. From rest at the END, backwards in time, under the ACON backward bound (the tension
   rows see the reversed direction of acceleration);
2. from rest at the START, forwards in time, under the curve of step 1.

Each sweep ramps the tangential acceleration at the jerk limit towards the largest value
the bounds allow, and looks ahead: when ramping the acceleration down at the jerk limit
to the ceiling's own slope would overshoot the ceiling, it starts ramping down now. So
the sweeps meet their ceilings tangentially (no jerk spike where an acceleration ends
at a speed limit, or where braking begins) and follow them where they must. Kinks that
remain are JCON's work.

Where a limit binds over a stretch the sweep follows it instead of switching between
full jerk up and down:

* its own bounds are read linear between the grid's knots along the stretch a step
  covers (_step_interval: no stairs at the grid spacing), at the speed the step itself
  reaches (_held_at_end), so the acceleration rides the limit's own curve and its jerk
  is that curve's rate of change; a bound falling faster than the jerk limit allows
  within the next AHEAD_STEPS steps is met on a jerk-limited ramp (_bound_ahead);
* under the ceiling (the reverse sweep's curve, or ACON's: themselves riding a limit), a
  step the look-ahead refuses at full jerk takes the ceiling's own acceleration with
  the gap below it closed over TRACK_TAU_S (_track), where the look-ahead accepts that,
  and ramps down at full jerk only where it does not; where that acceleration lies below
  the sweep's own ramp (a ceiling falling ahead of it) it is caught up with at up to
  CATCH_UP_JERK of the limit.

A sweep that follows a falling ceiling down to where it stops falling arrives there still
braking; where ending that braking at the jerk limit takes more speed than it has
(a^2 / 2j > v), it comes to rest mid-path, and the other sweep with it. The look-ahead
only sees the ceiling being crossed, so such a sweep runs again under its ceiling lowered
there by a braking that ends at that point (_released): it then leaves the ceiling
early enough to arrive without stopping.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .intervals import reader, span_interval, u_interval

INF = np.inf
# the sweeps ramp at this fraction of the jerk limit: the room left lets JCON absorb the
# small kinks where a sweep meets its ceiling with short windows (with ramps at the full
# limit on both sides of a kink, only a long and slow window could)
SWEEP_JERK_MARGIN = 0.95
# a sweep catches up with a ceiling that falls ahead of its ramp at this fraction of the
# jerk limit (the rest keeps the output's jerk reading within the limit)
CATCH_UP_JERK = 0.98
# a sweep's step budget: far above any subpath's (1 ms steps: 5.5 h of motion)
MAX_SWEEP_STEPS = 20_000_000


@nb.njit(cache=True, inline="always")
def _grid_index(s_grid, a, b, i, sg):
    while i < b - 2 and s_grid[i + 1] <= sg:
        i += 1
    while i > a and s_grid[i] > sg:
        i -= 1
    return i


@reader
def _ceil(cs, cx, k, sq):
    """Ceiling x and its slope dx/ds at sq; k is a search hint (returned updated)."""
    n = len(cs)
    sq = min(max(sq, cs[0]), cs[n - 1])
    while k < n - 2 and cs[k + 1] <= sq:
        k += 1
    while k > 0 and cs[k] > sq:
        k -= 1
    h = cs[k + 1] - cs[k]
    slope = (cx[k + 1] - cx[k]) / h if h > 0 else 0.0
    f = (sq - cs[k]) / h if h > 0 else 0.0
    f = min(max(f, 0.0), 1.0)
    return cx[k] + f * (cx[k + 1] - cx[k]), slope, k


@nb.njit(cache=True, inline="always")
def _overshoots(A, B, C, Q, R, s_grid, a, b, i, cs, cx, kc, v, acc, a_new, r, dt, jmax, L,
                reverse, floor_max, x_top):
    """Would a step at a_new, then the hardest jerk-limited braking, cross the ceiling?
    (``floor_max``, rows a:b, bounds the floor at any x up to ``x_top``: _edge_bounds.)

    The braking ramps the acceleration down at jmax until it reaches the hardest braking
    the bounds allow where it is (which can lie well below today's: the ceiling may be a
    jerk-limited stop falling at the jerk limit itself). No continuation of the motion
    stays lower, so if this one crosses the ceiling every one does.
    """
    v1 = v + 0.5 * (acc + a_new) * dt
    r1 = r + v * dt + (2.0 * acc + a_new) * dt * dt / 6.0
    h = 4.0 * dt
    held = 0
    aq = a_new
    vq = v1
    rq = r1
    for _q in range(400):
        sg = s_grid[a] + (L - rq if reverse else rq)
        i = _grid_index(s_grid, a, b, i, min(max(sg, s_grid[a]), s_grid[b - 1]))
        a2 = aq - jmax * h
        if not (a2 > floor_max[i - a] and vq * vq <= x_top):
            # the floor may bind on this step: evaluate it (else it lies below a2)
            lo, hi = u_interval(A, B, C, Q, R, i, vq * vq)
            floor = -hi if reverse else lo
            if not (floor <= 20.0 and floor >= -20.0):
                floor = -20.0 if floor < -20.0 else 0.0
            if a2 <= floor and held * h > 0.02:
                # braking as hard as allowed for a while and still under: safe (the floor
                # may fall along the path: the ramp is held at it, not above it)
                return False
            if a2 <= floor:
                held += 1
            a2 = max(a2, floor)
        v2 = vq + 0.5 * (aq + a2) * h
        if v2 <= 0.0:
            return False
        rq = rq + vq * h + (2.0 * aq + a2) * h * h / 6.0
        vq = v2
        aq = a2
        if rq >= L:
            # past the far end: the forward sweep must be at rest there; the reverse
            # sweep only runs out of path (the start need not be reached at rest)
            return not reverse
        xc, _, kc = _ceil(cs, cx, kc, (L - rq) if reverse else rq)
        if vq * vq > xc:
            return True
    return False


@nb.njit(cache=True)
def _edge_bounds(A, B, C, Q, R, a, b, x_top, reverse):
    """Per row a:b, from its u-intervals at x = 0 and x_top, bounds of its u edges at any
    x in [0, x_top] (the feasible (u, x) set of a row is convex, so its lower u edge is
    convex in x and its upper one concave: each is at most, or at least, its value at an
    end of the interval). In the sweep's direction: (an upper bound of the look-ahead's
    clipped floor (20 where an end lies outside the set), a lower bound of the upper edge
    (-inf unless the row is finite at both ends with UP_BOUND_ROOM between its edges:
    then it is so between, and read there within rounding))."""
    floor_max = np.empty(b - a)
    up_min = np.empty(b - a)
    for i in range(a, b):
        floor_max[i - a], up_min[i - a] = _edges_of(A, B, C, Q, R, i, x_top, reverse)
    return floor_max, up_min


@reader
def _edges_of(A, B, C, Q, R, i, x_top, reverse):
    """_edge_bounds' two bounds at row i: a reader, so that the rows are not counted in
    and out of each u_interval (numba's reference counts) at every row."""
    lo0, hi0 = u_interval(A, B, C, Q, R, i, 0.0)
    lo1, hi1 = u_interval(A, B, C, Q, R, i, x_top)
    m = max(-hi0, -hi1) if reverse else max(lo0, lo1)
    floor = 20.0 if lo0 > hi0 or lo1 > hi1 or not m <= 20.0 else max(m, -20.0)
    room = (np.isfinite(lo0) and np.isfinite(hi0) and np.isfinite(lo1)
            and np.isfinite(hi1) and hi0 - lo0 > UP_BOUND_ROOM
            and hi1 - lo1 > UP_BOUND_ROOM)
    if room:
        return floor, (min(-lo0, -lo1) if reverse else min(hi0, hi1))
    return floor, -INF


# the room (m/s^2) _edge_bounds wants between a row's u edges at both ends for a bound of
# its upper edge, and the margin by which that bound must clear an acceleration for
# _ahead_clear to take it without reading the row: far above the rounding of the edges
UP_BOUND_ROOM = 1e-6
UP_BOUND_MARGIN = 1e-8


# relative error allowed in a knot interval's time (see _sub_steps)
TIME_LAW_TOL = 2e-5


@nb.njit(cache=True, inline="always")
def _sub_steps(a0, a1, v0, v1, dt):
    """Knot intervals a step of linear acceleration a0 -> a1 needs so that the time law's
    constant-acceleration reading of each is off by at most TIME_LAW_TOL (relative):
    the error of one interval is |a1 - a0| dt / (6 (v0 + v1)), and a jump in it shows as
    a jerk spike (v dt_error / dt^2) in the sampled output."""
    da = abs(a1 - a0)
    vs = v0 + v1
    if da == 0.0:
        return 1
    if vs <= 0.0:
        return 8
    m2 = da * dt / (6.0 * vs * TIME_LAW_TOL)
    if m2 <= 1.0:
        return 1
    m = int(np.sqrt(m2)) + 1
    return 8 if m > 8 else m


@nb.njit(cache=True, inline="always")
def _next_knot(cs, r, L, reverse):
    """Index of the ceiling's first knot beyond distance r in the sweep's direction, or -1."""
    if reverse:
        q = np.searchsorted(cs, L - r - 1e-12, side="left") - 1
        return q if q >= 0 else -1
    q = np.searchsorted(cs, r + 1e-12, side="right")
    return q if q < len(cs) else -1


# following the ceiling: the gap below it closes with this time constant, and the step is
# taken only if braking at this fraction of the jerk limit keeps under it (near a kink of
# the ceiling the full ramp down must stay available)
TRACK_TAU_S = 0.02
TRACK_BRAKE = 0.8


@reader
def _track(cs, cx, kc, r, v, acc, dt, L, reverse):
    """The acceleration that follows the ceiling: its own acceleration where this step
    ends, and the gap below it closed over TRACK_TAU_S."""
    x_here, _, kc = _ceil(cs, cx, kc, (L - r) if reverse else r)
    r_end = r + v * dt + 0.5 * acc * dt * dt
    _, slope, kc = _ceil(cs, cx, kc, (L - r_end) if reverse else r_end)
    a_c = 0.5 * slope * (-1.0 if reverse else 1.0)
    return a_c + (x_here - v * v) / (2.0 * v * TRACK_TAU_S)


@nb.njit(cache=True, inline="always")
def _blend(s_grid, k, sq, l0, h0, l1, h1):
    """The u-interval at distance sq between knots k and k + 1 whose intervals are
    (l0, h0) and (l1, h1), linear between them (the stricter of the two where either is
    empty or unbounded)."""
    lo = max(l0, l1)
    hi = min(h0, h1)
    if l0 <= h0 and l1 <= h1:
        h = s_grid[k + 1] - s_grid[k]
        f = min(max((sq - s_grid[k]) / h, 0.0), 1.0) if h > 0.0 else 0.0
        if np.isfinite(l0) and np.isfinite(l1):
            lo = l0 + f * (l1 - l0)
        if np.isfinite(h0) and np.isfinite(h1):
            hi = h0 + f * (h1 - h0)
    return lo, hi


@reader
def _step_interval(A, B, C, Q, R, s_grid, a, b, i, s0, s1, x):
    """u-interval valid along s0..s1 (s0 <= s1) at x: the bounds linear between knots,
    read at both ends and at every knot between, so that it moves continuously with the
    step (a knot counts as an end reaches it: no stairs at the grid's spacing). Empty:
    span_interval's hardest braking over the knots around. ``i``: a grid search hint.
    Each knot's interval is evaluated once (both ends often lie between the same two)."""
    k0 = _grid_index(s_grid, a, b, i, s0)
    k1 = k0
    l0, h0 = u_interval(A, B, C, Q, R, k0, x)
    l1, h1 = u_interval(A, B, C, Q, R, k0 + 1, x)
    lo, hi = _blend(s_grid, k0, s0, l0, h0, l1, h1)
    if s1 > s0:
        k1 = _grid_index(s_grid, a, b, k0, s1)
        if k1 == k0:
            l2, h2 = _blend(s_grid, k0, s1, l0, h0, l1, h1)
        else:
            m0, n0 = u_interval(A, B, C, Q, R, k1, x)
            m1, n1 = u_interval(A, B, C, Q, R, k1 + 1, x)
            l2, h2 = _blend(s_grid, k1, s1, m0, n0, m1, n1)
            # every knot between: k0 + 1 and k1 are read already
            for k in range(k0 + 2, k1):
                l3, h3 = u_interval(A, B, C, Q, R, k, x)
                lo = max(lo, l3)
                hi = min(hi, h3)
            lo = max(lo, max(l1, m0))
            hi = min(hi, min(h1, n0))
        lo = max(lo, l2)
        hi = min(hi, h2)
    if lo <= hi:
        return lo, hi
    return span_interval(A, B, C, Q, R, k0, min(k1 + 1, b - 1), x)


@reader
def _bounds_on(A, B, C, Q, R, s_grid, a, b, i, s0, s1, v, dt, jmax, reverse, x):
    """The u-interval a step over s0..s1 from speed v keeps at x: with a jerk limit
    _step_interval's (continuous along the path, so a binding bound is followed without
    stairs); without one, where the acceleration jumps at every knot anyway, every knot
    the step may cross and the next one (ahead by up to 1.5 v dt)."""
    if jmax < INF:
        return _step_interval(A, B, C, Q, R, s_grid, a, b, i, s0, s1, x)
    reach = 1.5 * v * dt + 0.5 * 4.0 * dt * dt + 1e-9
    sg = s1 if reverse else s0
    if reverse:
        j0 = _grid_index(s_grid, a, b, i, max(sg - reach, s_grid[a]))
        j1 = min(i + 1, b - 1)
    else:
        j0 = i
        j1 = min(_grid_index(s_grid, a, b, i, min(sg + reach, s_grid[b - 1])) + 1, b - 1)
    return span_interval(A, B, C, Q, R, j0, j1, x)


# steps ahead over which a fall of the bound is met by ramping down at the jerk limit
AHEAD_STEPS = 12


@reader
def _bound_ahead(A, B, C, Q, R, s_grid, a, b, i, sg, v, acc, dt, jmax, reverse):
    """The largest end acceleration of this step from which ramping down at ``jmax`` meets
    the upper bound (the sweep's direction) over the next AHEAD_STEPS steps, read where
    the motion at today's speed and acceleration would be: so the sweep enters a bound that
    falls faster than the jerk limit allows on a jerk-limited ramp, not on a step."""
    top = INF
    for k in range(1, AHEAD_STEPS + 1):
        tau = k * dt
        d = v * tau + 0.5 * acc * tau * tau
        vk = v + acc * tau
        if d <= 0.0 or vk <= 0.0:
            break
        sk = sg - d if reverse else sg + d
        if sk <= s_grid[a] or sk >= s_grid[b - 1]:
            break
        lo, hi = _step_interval(A, B, C, Q, R, s_grid, a, b, i, sk, sk, vk * vk)
        if lo > hi:
            break
        up = -lo if reverse else hi
        top = min(top, up + jmax * (tau - dt))
    return top


@nb.njit(cache=True, inline="always")
def _allows(A, B, C, Q, R, k, x0, x1, reverse, need):
    """Whether row k allows u = need in the sweep's direction at every x in [x0, x1]: the
    feasible (u, x) set of a row is convex, so the upper u edge is concave in x and least
    at an end (finite at both ends, it is finite between)."""
    lo0, hi0 = u_interval(A, B, C, Q, R, k, x0)
    lo1, hi1 = u_interval(A, B, C, Q, R, k, x1)
    if not (np.isfinite(lo0) and np.isfinite(hi0) and np.isfinite(lo1) and np.isfinite(hi1)):
        return False
    if lo0 > hi0 or lo1 > hi1:
        return False
    up = min(-lo0, -lo1) if reverse else min(hi0, hi1)
    return up >= need


@reader
def _ahead_clear(A, B, C, Q, R, s_grid, a, b, i, sg, v, acc, dt, a_new, reverse, up_min, x_top):
    """Whether _bound_ahead surely leaves a_new as it is, so the sweep may skip it (the
    most of a step's cost): every row its look-ahead can read allows a_new at every speed
    it projects (a bound linear between two such rows does too). A row whose _edge_bounds
    bound ``up_min`` (rows a:b, for x up to ``x_top``) clears a_new allows it without
    being read."""
    T = AHEAD_STEPS * dt
    v1 = v + acc * T
    x0 = max(min(v, v1), 0.0) ** 2
    x1 = max(v, v1) ** 2
    d = v * T + 0.5 * max(acc, 0.0) * T * T
    k0 = _grid_index(s_grid, a, b, i, max(sg - d, s_grid[a]) if reverse else sg)
    k1 = _grid_index(s_grid, a, b, k0, sg if reverse else min(sg + d, s_grid[b - 1]))
    # room for round-off in the blend between knots
    need = a_new + 1e-9 * (1.0 + abs(a_new))
    fast = need + UP_BOUND_MARGIN * (1.0 + abs(need)) if x1 <= x_top else INF
    for k in range(k0, k1 + 2):
        if up_min[k - a] >= fast:
            continue
        if not _allows(A, B, C, Q, R, k, x0, x1, reverse, need):
            return False
    return True


# _held_at_end's bisection steps, and the width (a fraction of its bracket) to which
# _held_bracket closes in on the root first, in at most HELD_BRACKET_STEPS secant steps
HELD_STEPS = 14
HELD_WIDTH = 2.0 ** -24
HELD_BRACKET_STEPS = 6


@reader
def _held_at_end(A, B, C, Q, R, s_grid, a, b, i, s0, s1, v, acc, a_lo, a_hi, gap_hi, dt,
                 reverse):
    """The largest u in [a_lo, a_hi] within the bounds on s0..s1 (_step_interval) at the
    speed a step from (v, acc) to u reaches (bisection; a_lo is taken as held), where
    a_hi's _held_gap is ``gap_hi`` < 0. The gap falls with u (per unit of u, the bound at
    the end speed moves by only v_end dt times its slope in x), so the bisection reads it
    only at midpoints inside _held_bracket's bracket: the others lie on a side of the root
    it has read. Same steps, same answer, a few bound reads in place of HELD_STEPS."""
    held, over = _held_bracket(A, B, C, Q, R, s_grid, a, b, i, s0, s1, v, acc, a_lo, a_hi,
                               gap_hi, dt, reverse)
    for _ in range(HELD_STEPS):
        mid = 0.5 * (a_lo + a_hi)
        if mid <= held:
            a_lo = mid
        elif mid >= over:
            a_hi = mid
        elif _held_gap(A, B, C, Q, R, s_grid, a, b, i, s0, s1, v, acc, mid, dt, reverse) >= 0.0:
            a_lo = mid
        else:
            a_hi = mid
    return a_lo


@nb.njit(cache=True, inline="always")
def _held_gap(A, B, C, Q, R, s_grid, a, b, i, s0, s1, v, acc, u, dt, reverse):
    """How far the bound on s0..s1 (_step_interval) at the speed a step from (v, acc) to
    u reaches lies above u (>= 0: u is held)."""
    ve = max(v + 0.5 * (acc + u) * dt, 0.0)
    lo, hi = _step_interval(A, B, C, Q, R, s_grid, a, b, i, s0, s1, ve * ve)
    return (-lo if reverse else hi) - u


@nb.njit(cache=True, inline="always")
def _held_bracket(A, B, C, Q, R, s_grid, a, b, i, s0, s1, v, acc, a_lo, a_hi, gap_hi, dt,
                  reverse):
    """(a held u, a u not held) around the root of _held_gap in [a_lo, a_hi], about
    HELD_WIDTH of the interval apart: a secant step lands next to the root (the gap is
    close to linear in u), and a probe the bracket's width beyond it, across the root,
    closes it. (-inf, a_lo) where a_lo is not held: then nothing above it is."""
    g_lo = _held_gap(A, B, C, Q, R, s_grid, a, b, i, s0, s1, v, acc, a_lo, dt, reverse)
    if not g_lo >= 0.0:
        return -INF, a_lo
    g_hi = gap_hi
    width = HELD_WIDTH * (a_hi - a_lo)
    for _ in range(HELD_BRACKET_STEPS):
        if a_hi - a_lo <= width:
            break
        if np.isfinite(g_lo) and g_lo - g_hi > 0.0:
            m = a_lo + (a_hi - a_lo) * g_lo / (g_lo - g_hi)
        else:
            m = 0.5 * (a_lo + a_hi)     # an unbounded side: a bisection step
        m = min(max(m, a_lo + 0.5 * width), a_hi - 0.5 * width)
        g = _held_gap(A, B, C, Q, R, s_grid, a, b, i, s0, s1, v, acc, m, dt, reverse)
        a_lo, g_lo, a_hi, g_hi = _narrowed(a_lo, g_lo, a_hi, g_hi, m, g)
        p = a_lo + width if g >= 0.0 else a_hi - width
        if a_lo < p < a_hi:
            g = _held_gap(A, B, C, Q, R, s_grid, a, b, i, s0, s1, v, acc, p, dt, reverse)
            a_lo, g_lo, a_hi, g_hi = _narrowed(a_lo, g_lo, a_hi, g_hi, p, g)
    return a_lo, a_hi


@nb.njit(cache=True, inline="always")
def _narrowed(a_lo, g_lo, a_hi, g_hi, u, g):
    """The bracket (a_lo, its gap, a_hi, its gap) with u, whose gap is g, at its held end
    (g >= 0) or its other one."""
    if g >= 0.0:
        return u, g, a_hi, g_hi
    return a_lo, g_lo, u, g


# what _steps stopped at
_DONE = 0
_FULL = 1       # the output buffers: grown, and _steps called again
_STALLED = 2    # at rest between the ends, with stop_at_stall


@nb.njit(cache=True, _nrt=False)
def _steps(A, B, C, Q, R, s_grid, a, b, cs, cx, dt, jmax, reverse, splice_r, stop_at_stall,
           edges, out_r, out_v, state):
    """_sweep_pass's time steps, from ``state`` (r, v, the acceleration, the output's length
    n, the grid and ceiling cursors, the following-the-ceiling flag, the first touch, the
    stall and safe distances, the steps taken) into out_r, out_v (the sweep's own distance
    and speed at each knot): (what it stopped at, the state).

    Without numba's reference counting (it makes no array). A call passes each array as
    its 7 or 9 words on the stack (the bounds' five arrays alone are 43), so the helpers
    called in the loop of _overshoots are inlined (_grid_index; u_interval already is),
    and _overshoots itself: a sixth of the vase's planning time. The others stay calls:
    inlining _ahead_clear or _bounds_on too costs numba more to compile (9-17 s) than it
    saves. ``edges``: _edge_bounds' (floor_max, up_min) for x up to x_top, and x_top."""
    floor_max, up_min, x_top = edges
    r, v, acc, n, i, kc, following, first_touch, stall_r, safe_r, count = state
    L = s_grid[b - 1] - s_grid[a]
    status = _DONE
    while count < MAX_SWEEP_STEPS:
        if n + 24 > len(out_r):
            status = _FULL
            break
        count += 1
        sg = s_grid[a] + (L - r if reverse else r)
        i = _grid_index(s_grid, a, b, i, sg)
        # the stretch this step covers (ahead by a little more than it can reach)
        reach = v * dt + 0.5 * (abs(acc) + 4.0) * dt * dt + 1e-12
        if reverse:
            j0 = max(sg - reach, s_grid[a])
            j1 = sg
        else:
            j0 = sg
            j1 = min(sg + reach, s_grid[b - 1])
        lo, hi = _bounds_on(A, B, C, Q, R, s_grid, a, b, i, j0, j1, v, dt, jmax, reverse, v * v)
        amax = -lo if reverse else hi
        amin = -hi if reverse else lo
        a_new = min(acc + jmax * dt, amax) if jmax < INF else amax
        if following:
            # having just followed the ceiling, never brake harder than it does: where it
            # flattens, the jerk ramp alone would carry the braking on to a standstill
            _, sl_here, kc = _ceil(cs, cx, kc, (L - r) if reverse else r)
            a_ceil = 0.5 * sl_here * (-1.0 if reverse else 1.0)
            if a_new < a_ceil:
                a_new = min(a_ceil, amax)
        # the bounds depend on the speed too (centripetal terms): hold the step's
        # acceleration to what is allowed at its predicted end speed as well
        v_end = max(v + 0.5 * (acc + a_new) * dt, 0.0)
        lo2, hi2 = _bounds_on(A, B, C, Q, R, s_grid, a, b, i, j0, j1, v, dt, jmax, reverse,
                              v_end * v_end)
        amax2 = -lo2 if reverse else hi2
        amin2 = -hi2 if reverse else lo2
        if jmax < INF and amin2 <= amax2 and a_new > amax2:
            # the bound falls with the speed this step reaches: the largest a_new held
            # at its own end speed (one evaluation alone alternates above and below it)
            amax2 = _held_at_end(A, B, C, Q, R, s_grid, a, b, i, j0, j1, v, acc, amax2, a_new,
                                 amax2 - a_new, dt, reverse)
        if amin2 <= amax2:
            amax = min(amax, amax2)
            amin = max(amin, amin2)
            if amin > amax:
                amin = amax
            if a_new > amax:
                a_new = amax
        if jmax < INF and a_new > amin and not _ahead_clear(A, B, C, Q, R, s_grid, a, b, i, sg, v,
                                                            acc, dt, a_new, reverse, up_min,
                                                            x_top):
            a_new = min(a_new, _bound_ahead(A, B, C, Q, R, s_grid, a, b, i, sg, v, acc, dt, jmax,
                                            reverse))
        if a_new < amin:
            # acceleration and tension come before jerk: leave a braking the bounds
            # no longer allow faster than the jerk ramp would
            a_new = amin
        if r >= splice_r and v > 0.0:
            x_here, slope_here, kc = _ceil(cs, cx, kc, (L - r) if reverse else r)
            a_here = 0.5 * slope_here * (-1.0 if reverse else 1.0)
            close = v * v >= (1.0 - 1e-3) * x_here
            # matched to a small part of a jerk step: a mismatch on the splice reads as a
            # jerk step that the ramps at the limit on both sides leave JCON no room for
            matched = jmax == INF or abs(acc - a_here) <= 0.01 * jmax * dt
            if close and (matched or v * v >= (1.0 - 1e-6) * x_here):
                # at the end curve's pure stop: take it from here
                first_touch = r if first_touch < 0.0 else first_touch
                break
        if jmax < INF and a_new > amin and _overshoots(A, B, C, Q, R, s_grid, a, b, i, cs, cx, kc,
                                                       v, acc, a_new, r, dt, jmax, L, reverse,
                                                       floor_max, x_top):
            lower = max(acc - jmax * dt, amin)
            a_trk = _track(cs, cx, kc, r, v, acc, dt, L, reverse) if v > 0.0 else lower
            if a_trk < lower:
                # a ceiling that falls ahead of the sweep's own ramp is caught up with at
                # up to CATCH_UP_JERK of the limit: at the sweep's jerk it stays ahead, and
                # where the two meet the acceleration steps down (a kink that no JCON
                # window spreads between two ramps at the sweep's jerk)
                a_new = max(a_trk, acc - CATCH_UP_JERK / SWEEP_JERK_MARGIN * jmax * dt, amin)
            # on a binding ceiling: follow it where that is safe, not full jerk down
            elif lower < a_trk < a_new and not _overshoots(A, B, C, Q, R, s_grid, a, b, i, cs,
                                                           cx, kc, v, acc, a_trk, r, dt,
                                                           TRACK_BRAKE * jmax, L, reverse,
                                                           floor_max, x_top):
                a_new = a_trk
            else:
                a_new = lower
        if jmax == INF:
            acc = a_new     # no jerk limit: the acceleration jumps at the knot
        v_new = v + 0.5 * (acc + a_new) * dt
        if v_new < 0.0:
            v_new = 0.0
        r_new = r + 0.5 * (v + v_new) * dt + (acc - a_new) * dt * dt / 12.0
        xc, _, kc = _ceil(cs, cx, kc, (L - r_new) if reverse else r_new)
        touched = False
        following = False
        if v_new * v_new > xc:
            following = True
            if first_touch < 0.0:
                first_touch = r
            touched = True
            x_here, _, _ = _ceil(cs, cx, kc, (L - r) if reverse else r)
            if v * v >= x_here * (1.0 - 1e-9) - 1e-12:
                # on the ceiling: step onto its own next knot (its equal-time samples)
                q = _next_knot(cs, r, L, reverse)
                if q >= 0:
                    r_new = (L - cs[q]) if reverse else cs[q]
                    v_new = np.sqrt(max(cx[q], 0.0))
                    dtq = 2.0 * (r_new - r) / (v + v_new) if v + v_new > 0 else dt
                    a_new = (v_new - v) / dtq if dtq > 0 else 0.0
                    # a cliff in the ceiling (a slope no motion could have: below the
                    # floor by more than a jerk step) carries no acceleration forward: the
                    # ramp restarts from zero after it
                    if a_new < amin - (jmax * dt if jmax < INF else 0.0):
                        a_new = 0.0
                    elif a_new > amax:
                        a_new = amax
                else:
                    r_new = L
                    v_new = 0.0
            else:
                # below it: end the step where the free motion meets the ceiling
                t_lo = 0.0
                t_hi = dt
                for _it in range(40):
                    tm = 0.5 * (t_lo + t_hi)
                    jr = (a_new - acc) / dt
                    vm = v + acc * tm + 0.5 * jr * tm * tm
                    rm = r + v * tm + 0.5 * acc * tm * tm + jr * tm ** 3 / 6.0
                    xm, _, kc = _ceil(cs, cx, kc, (L - rm) if reverse else rm)
                    if vm * vm > xm:
                        t_hi = tm
                    else:
                        t_lo = tm
                jr = (a_new - acc) / dt
                v_new = max(v + acc * t_lo + 0.5 * jr * t_lo * t_lo, 0.0)
                r_new = r + v * t_lo + 0.5 * acc * t_lo * t_lo + jr * t_lo ** 3 / 6.0
                a_new = acc + jr * t_lo
                if t_lo <= 1e-9:
                    # already touching: next step follows the ceiling
                    q = _next_knot(cs, r, L, reverse)
                    if q < 0:
                        r_new = L
                        v_new = 0.0
                    else:
                        r_new = (L - cs[q]) if reverse else cs[q]
                        v_new = min(np.sqrt(max(cx[q], 0.0)), v + max(a_new, 0.0) * dt)
        if touched and r_new >= splice_r and r_new < L - 1e-12:
            out_r[n] = r_new
            out_v[n] = v_new
            n += 1
            r, v, acc = r_new, v_new, a_new
            break
        if r_new >= L - 1e-12:
            out_r[n] = L
            out_v[n] = 0.0 if not reverse else v_new
            n += 1
            break
        if v_new <= 1e-9:
            if not reverse and r >= splice_r:
                first_touch = r if first_touch < 0.0 else first_touch
                # at the end curve's stop: _sweep_pass's splice takes it from here
                break
            # stalled short of the end: come to rest here and start again from rest
            if stall_r < 0.0:
                stall_r = r_new
                if stop_at_stall:
                    status = _STALLED
                    break
            v_new = 0.0
            a_new = 0.0
            if r_new <= r:
                r_new = r + 1e-9
        m = _sub_steps(acc, a_new, v, v_new, dt) if not touched and v_new > 1e-9 else 1
        jr = (a_new - acc) / dt
        if m > 1 and jr != 0.0:
            # no sub-knot where the step's motion would turn back (a stalling step)
            tau_ext = -acc / jr
            if 0.0 < tau_ext < dt and v + acc * tau_ext + 0.5 * jr * tau_ext * tau_ext <= 0.0:
                m = 1
        if m > 1 and n + m < len(out_r) - 8:
            # the time law takes constant acceleration between knots; on a jerk step at
            # low speed that misplaces its time by |da| dt / (12 v), so the step gets
            # sub-knots (see _sub_steps)
            for q in range(1, m):
                tau = dt * q / m
                out_r[n] = r + v * tau + 0.5 * acc * tau * tau + jr * tau ** 3 / 6.0
                out_v[n] = v + acc * tau + 0.5 * jr * tau * tau
                n += 1
        out_r[n] = r_new
        out_v[n] = v_new
        n += 1
        # a braking the jerk ramp can still end before rest (v > a^2 / 2j)
        if stall_r < 0.0 and not (a_new < 0.0 and v_new * 2.0 * jmax < a_new * a_new):
            safe_r = r_new
        r, v, acc = r_new, v_new, a_new
    return (status, r, v, acc, n, i, kc, following, first_touch, stall_r, safe_r, count)


@nb.njit(cache=True)
def _sweep_pass(A, B, C, Q, R, s_grid, a, b, cs, cx, dt, jmax, reverse, splice_r, stop_at_stall):
    """One time-domain sweep from rest: (s, v) with s increasing along the path, the
    distance r at which it first touched its ceiling (L if never), the distance at which it
    first came to rest between its ends (-1: nowhere) and the last distance before that
    at which it was free of a braking that the jerk ramp cannot end before rest. With
    ``stop_at_stall`` it returns at that rest, with no curve (it is to be run again).

    Works in the sweep's own distance r (= s forward, = L - s in reverse); the ceiling
    (cs, cx = v^2) is given in forward s. From the first touch of the ceiling at or
    beyond ``splice_r`` on, the ceiling's own knots are taken to the end.

    A compiled integrator: _steps takes the time steps, into output buffers grown here
    as they fill; the state it carries from step to step (r, v, the acceleration, the
    grid and ceiling cursors, the following-the-ceiling flag) is what makes it long.
    """
    jmax = jmax * SWEEP_JERK_MARGIN
    first_touch = -1.0
    following = False
    L = s_grid[b - 1] - s_grid[a]
    # grown as needed: a buffer sized for MAX_SWEEP_STEPS costs more to map than a short
    # subpath takes to plan
    out_r = np.empty(1024)
    out_v = np.empty(1024)
    out_r[0] = 0.0
    out_v[0] = 0.0
    r = 0.0
    v = 0.0
    acc = 0.0
    n = 1
    i = b - 2 if reverse else a
    kc = len(cs) - 2 if reverse else 0
    x_top = 0.0
    for q in range(len(cx)):
        x_top = max(x_top, cx[q])
    floor_max, up_min = _edge_bounds(A, B, C, Q, R, a, b, x_top, reverse)
    stall_r = -1.0
    safe_r = 0.0
    state = (r, v, acc, n, i, kc, following, first_touch, stall_r, safe_r, 0)
    while True:
        status, r, v, acc, n, i, kc, following, first_touch, stall_r, safe_r, count = _steps(
            A, B, C, Q, R, s_grid, a, b, cs, cx, dt, jmax, reverse, splice_r, stop_at_stall,
            (floor_max, up_min, x_top), out_r, out_v, state)
        if status != _FULL:
            break
        out_r = _grown(out_r, 2 * len(out_r))
        out_v = _grown(out_v, 2 * len(out_v))
        state = (r, v, acc, n, i, kc, following, first_touch, stall_r, safe_r, count)
    if status == _STALLED:
        return np.zeros(0), np.zeros(0), L, stall_r, safe_r
    if n + len(cs) + 2 > len(out_r):
        out_r = _grown(out_r, max(2 * len(out_r), n + len(cs) + 2))
        out_v = _grown(out_v, max(2 * len(out_v), n + len(cs) + 2))
    if first_touch >= 0.0 and r >= splice_r and out_r[n - 1] < L:
        # take the ceiling's own knots from here to the end (forward sweeps only),
        # scaled to the speed reached so there is no jump (a uniformly slower stop
        # stays within every limit: the feasible set is convex and contains rest)
        x_here, _, kc = _ceil(cs, cx, kc, r)
        ratio = min(v / np.sqrt(x_here), 1.0) if x_here > 0.0 else 1.0
        for q in range(len(cs)):
            if cs[q] > r + 1e-12:
                out_r[n] = cs[q]
                out_v[n] = ratio * np.sqrt(max(cx[q], 0.0))
                n += 1
    if out_r[n - 1] < L:
        out_r[n] = L
        out_v[n] = 0.0 if not reverse else out_v[n - 1]
        n += 1
    if first_touch < 0.0:
        first_touch = L
    rs = np.empty(n)
    rv = np.empty(n)
    for q in range(n):
        if reverse:
            rs[q] = L - out_r[n - 1 - q]
            rv[q] = out_v[n - 1 - q]
        else:
            rs[q] = out_r[q]
            rv[q] = out_v[q]
    rs, rv = _drop_rest_runs(rs, rv)
    return rs, rv, first_touch, stall_r, safe_r


# a sweep that comes to rest between its ends is run again under its ceiling lowered
# before that point (_released), at most this often
STALL_RESTARTS = 4
# the lowered ceiling's jerk, a fraction of the sweeps' own (so that they can follow it)
RELEASE_JERK = 0.9
# the release curve's length in steps (4 s at 1 ms: far longer than any release)
RELEASE_STEPS = 4096


@nb.njit(cache=True)
def _release_curve(cs, cx, s_stall, s_safe, dt, j, reverse):
    """(s, x) in increasing s: the motion that leaves the ceiling (cs, cx) at s_stall at zero
    acceleration, integrated against the sweep's direction with its acceleration ramping
    up at jerk j, and back at the ceiling with zero acceleration wherever it meets it;
    it ends where it meets the ceiling again beyond s_safe, having been below it.
    Followed in the sweep's direction, it is a braking that ends at s_stall."""
    d = 1.0 if reverse else -1.0
    # just under the ceiling: where the curve meets it, a sweep on the curve stays below it
    f = 1.0 - 1e-3
    kc = 0
    xc, _, kc = _ceil(cs, cx, kc, s_stall)
    v = np.sqrt(max(xc * f, 0.0))
    acc = 0.0
    s = s_stall
    ms = np.empty(RELEASE_STEPS)
    mx = np.empty(RELEASE_STEPS)
    ms[0] = s
    mx[0] = v * v
    m = 1
    below = False
    while m < RELEASE_STEPS:
        a2 = acc + j * dt
        v2 = v + 0.5 * (acc + a2) * dt
        s2 = s + d * (v * dt + (2.0 * acc + a2) * dt * dt / 6.0)
        if s2 <= cs[0] or s2 >= cs[len(cs) - 1]:
            break
        xc, _, kc = _ceil(cs, cx, kc, s2)
        met = v2 * v2 > xc * f
        if met:
            v2 = np.sqrt(max(xc * f, 0.0))
            a2 = 0.0
        ms[m] = s2
        mx[m] = v2 * v2
        m += 1
        s, v, acc = s2, v2, a2
        below = below or not met
        if met and below and (s2 >= s_safe if reverse else s2 <= s_safe):
            break
    if reverse:
        return ms[:m].copy(), mx[:m].copy()
    return ms[:m][::-1].copy(), mx[:m][::-1].copy()


@nb.njit(cache=True)
def _lowered(cs, cx, ms, mx):
    """The ceiling (cs, cx) under the curve (ms, mx) over the curve's span: knots of both
    there (each the lower of the two), the ceiling's own elsewhere."""
    n = len(cs)
    m = len(ms)
    out_s = np.empty(n + m)
    out_x = np.empty(n + m)
    q = 0
    k = 0
    p = 0
    kc = 0
    km = 0
    while k < n or p < m:
        take_m = p < m and (k >= n or ms[p] <= cs[k])
        if take_m:
            sq = ms[p]
            xc, _, kc = _ceil(cs, cx, kc, sq)
            xq = min(mx[p], xc)
            p += 1
        else:
            sq = cs[k]
            xq = cx[k]
            if ms[0] <= sq <= ms[m - 1]:
                xm, _, km = _ceil(ms, mx, km, sq)
                xq = min(xq, xm)
            k += 1
        if q > 0 and sq <= out_s[q - 1]:
            out_x[q - 1] = min(out_x[q - 1], xq)
        else:
            out_s[q] = sq
            out_x[q] = xq
            q += 1
    return out_s[:q].copy(), out_x[:q].copy()


@nb.njit(cache=True)
def _released(cs, cx, L, stall_r, safe_r, dt, jmax, reverse):
    """The ceiling lowered before a sweep's stall at its distance stall_r (last free of
    a braking it could not end before rest at safe_r), so that the sweep brakes early
    enough to end its braking at the stall point (_release_curve at RELEASE_JERK x the
    sweeps' jerk jmax)."""
    s_stall = (L - stall_r) if reverse else stall_r
    s_safe = (L - safe_r) if reverse else safe_r
    ms, mx = _release_curve(cs, cx, s_stall, s_safe, dt, RELEASE_JERK * jmax, reverse)
    if len(ms) < 2:
        return cs, cx
    return _lowered(cs, cx, ms, mx)


@nb.njit(cache=True)
def _sweep(A, B, C, Q, R, s_grid, a, b, cs, cx, dt, jmax, reverse, splice_r):
    """One time-domain sweep from rest (_sweep_pass: (s, v, first touch)). Where it comes to
    rest between its ends (a braking followed along a falling ceiling that it cannot end
    before rest, at the jerk limit, where the ceiling stops falling), it runs again under
    the ceiling lowered before that point (_released), up to STALL_RESTARTS times."""
    L = s_grid[b - 1] - s_grid[a]
    rs, rv, touch, stall_r, safe_r = _sweep_pass(A, B, C, Q, R, s_grid, a, b, cs, cx, dt, jmax,
                                                 reverse, splice_r, STALL_RESTARTS > 0)
    restarts = 0
    while stall_r >= 0.0 and restarts < STALL_RESTARTS:
        restarts += 1
        cs, cx = _released(cs, cx, L, stall_r, safe_r, dt, jmax * SWEEP_JERK_MARGIN, reverse)
        rs, rv, touch, stall_r, safe_r = _sweep_pass(A, B, C, Q, R, s_grid, a, b, cs, cx, dt,
                                                     jmax, reverse, splice_r,
                                                     restarts < STALL_RESTARTS)
    return rs, rv, touch


@nb.njit(cache=True)
def _grown(buf, size):
    """buf copied into the start of a new buffer of ``size`` (>= len(buf))."""
    out = np.empty(size)
    out[:len(buf)] = buf
    return out


@nb.njit(cache=True)
def _drop_rest_runs(s, v):
    """Knots at rest next to each other span distance in no time: keep one of each run
    (the ends stay: the first and last knot are always kept)."""
    n = len(s)
    keep = np.ones(n, np.bool_)
    for q in range(1, n - 1):
        if v[q] <= 0.0 and v[q - 1] <= 0.0:
            keep[q] = False
    last = n - 2
    while last > 0 and not keep[last]:
        last -= 1
    if last > 0 and v[last] <= 0.0 and v[n - 1] <= 0.0:
        keep[last] = False
    return s[keep], v[keep]


def _call(bounds, s_grid, a, b, ceil_s, ceil_v, dt_s, jerk, reverse, splice_r):
    j = np.inf if jerk is None else float(jerk)
    return _sweep(bounds.A, bounds.B, bounds.C, bounds.Q, bounds.R, s_grid, a, b,
                  np.ascontiguousarray(ceil_s, float), np.ascontiguousarray(ceil_v, float) ** 2,
                  float(dt_s), j, reverse, float(splice_r))


def end_curve(bounds, s_grid, a, b, ceil_s, ceil_v, dt_s, jerk):
    """(s, v, tail_start_s) of the reverse sweep from rest at the end of rows a:b.

    tail_start_s: where the sweep first met its ceiling; beyond it (to the end) the curve
    is a pure jerk-limited stop.
    """
    s, v, touch = _call(bounds, s_grid, a, b, ceil_s, ceil_v, dt_s, jerk, True, np.inf)
    L = s_grid[b - 1] - s_grid[a]
    return s, v, L - touch


def forward_curve(bounds, s_grid, a, b, ceil_s, ceil_v, dt_s, jerk, splice_from_s=np.inf):
    """(s, v) of the forward sweep from rest under (ceil_s, ceil_v); from its first touch
    of the ceiling beyond ``splice_from_s`` it takes the ceiling's knots to the end."""
    s, v, _ = _call(bounds, s_grid, a, b, ceil_s, ceil_v, dt_s, jerk, False, splice_from_s)
    return s, v
