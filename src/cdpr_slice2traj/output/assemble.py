"""Assembly and controller-rate sampling: planned subpaths, dwells and events in order.

Subtrajectories are joined at rest (each starts where the previous one ended, at a whole
sample), dwells hold the position while the extruder moves, and events get the time of
the gap they sit in. Sample k is at exactly k / rate seconds. Each subpath's time law is
the cubic spline s(t) of its profile (timelaw.py), evaluated at the sample times and
mapped through the path's geometry: positions lie exactly on the planned curve.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator, NamedTuple

import numba as nb
import numpy as np

from ..errors import PlanningError
from ..mtts import timelaw
from ..mtts.geometry import eval_tangents, evaluate
from ..mtts.kinematics import cable_lengths, tensions_npkg
from ..mtts.wrench import Tension, distribute, tension_of
from ..mtts.planner import Plan
from ..mtts.timelaw import eval_hermite
from ..types import EventMarker, PathMarker, SampleBlock, Toolpaths


@dataclass
class Totals:
    """Running figures the summary reports.

    ``peak_speed_at`` = (t, position, gcode_line); ``peak_tension_at`` / ``min_tension_at`` /
    ``peak_flex_at`` = (t, cable (1-based), position, gcode_line); positions in the robot
    frame (m). ``peak_flex_mm``: the largest flex correction, geometric minus written
    length (flex compensation only)."""

    samples: int = 0
    peak_speed_mps: float = 0.0
    peak_speed_at: tuple = ()
    peak_tension_n: float = 0.0
    peak_tension_at: tuple = ()
    min_tension_n: float = np.inf
    min_tension_at: tuple = ()
    peak_flex_mm: float = 0.0
    peak_flex_at: tuple = ()
    dwell_s: float = 0.0
    events: int = 0


@dataclass
class _Columns:
    """A block's samples as they are added, k0, k0 + 1, ... (each piece has one feature
    code: its counts and codes make the column at the end)."""

    k0: int = -1
    pos: list = field(default_factory=list)
    e: list = field(default_factory=list)
    feat: list = field(default_factory=list)
    counts: list = field(default_factory=list)
    line: list = field(default_factory=list)
    speed: list = field(default_factory=list)
    acc: list = field(default_factory=list)
    n: int = 0

    def add(self, k, pos, e, feat, line, speed, acc):
        """The samples k, k + 1, ... (the next ones) of feature code ``feat``."""
        if self.k0 < 0:
            self.k0 = k
        self.pos.append(pos)
        self.e.append(e)
        self.feat.append(feat)
        self.counts.append(len(e))
        self.line.append(line)
        self.speed.append(speed)
        self.acc.append(acc)
        self.n += len(e)


def subpath_samples(plan: Plan, j: int, rate_hz: float):
    """Local samples of subpath j at i / rate, i = 0 .. n-1 (its end is the next start).

    Returns (n, pos (n, 3), speed (n,), acc (n, 3), e (n,), line (n,)); acc is the mean
    acceleration over each sample's interval (see _chunk_samples).
    """
    t_prof, s_prof, v_prof = plan.law(j)
    n = int(round(plan.duration_s[j] * rate_hz))
    law = timelaw.time_law(s_prof, v_prof, t_prof)
    t = np.arange(n) / rate_hz
    s, sd, _, _ = timelaw.sample(law, t)
    pos, d1, _ = evaluate(plan.geom, j, s, with_derivatives=True)
    speed = np.linalg.norm(d1, axis=1) * np.abs(sd)
    th = np.clip((np.arange(n + 1) - 0.5) / rate_hz, t_prof[0], t_prof[-1])
    sh, sdh, _, _ = timelaw.sample(law, th)
    vel = evaluate(plan.geom, j, sh, with_derivatives=True)[1] * sdh[:, None]
    acc = np.diff(vel, axis=0) / np.maximum(np.diff(th), 1e-300)[:, None]
    a, b = int(plan.sub.offsets[j]), int(plan.sub.offsets[j + 1])
    knots = plan.geom.s_m[a:b]
    e = np.interp(s, knots, plan.sub.e_mm[a:b])
    seg = np.clip(np.searchsorted(knots, s, side="right"), 1, b - a - 1)
    line = plan.sub.line[a:b][seg]
    return n, pos, speed, acc, e, line


def chunk_samples(plan: Plan, rate_hz: float, g0: int = 0, g1: int | None = None):
    """subpath_samples of every subpath of the plan, concatenated, in one compiled pass:
    (start (S + 1,) sample offsets, pos, speed, acc, e, line) of the samples g0 .. g1 - 1
    (default all N): (g1 - g0, 3), (g1 - g0,), ... Each sample is evaluated alone, so a
    window of them is what the whole pass gives there."""
    g, sub = plan.geom, plan.sub
    return _chunk_samples(plan.prof_s, plan.prof_v, plan.prof_t,
                          np.asarray(plan.prof_off, np.int64),
                          np.asarray(plan.duration_s, float), float(rate_hz), g.points_m, g.u_m,
                          g.s_m, g.d2u, np.asarray(sub.offsets, np.int64),
                          np.ascontiguousarray(sub.e_mm, float),
                          np.ascontiguousarray(sub.line, np.int64), g0, -1 if g1 is None else g1)


@nb.njit(cache=True)
def _chunk_samples(prof_s, prof_v, prof_t, prof_off, durations, rate, points, u, s_knots, d2u,
                   offsets, e_mm, line, g0, g1):
    """chunk_samples. A sample's acceleration is the mean over its interval [t - dt/2,
    t + dt/2] (within the subpath's time): the velocity change the controller makes while
    it holds the sample. The writers' tensions come from it: a bend shorter than a sample
    (a few microns of path at speed) makes the instantaneous acceleration spike at the one
    sample that lands in it, which the positions around it do not show."""
    n_sub = len(offsets) - 1
    start = np.zeros(n_sub + 1, np.int64)
    for j in range(n_sub):
        start[j + 1] = start[j] + int(round(durations[j] * rate))
    if g1 < 0:
        g1 = start[n_sub]
    N = g1 - g0
    pos = np.empty((N, 3))
    speed = np.empty(N)
    acc = np.empty((N, 3))
    e = np.empty(N)
    ln = np.empty(N, np.int64)
    for j in range(max(np.searchsorted(start, g0, side="right") - 1, 0), n_sub):
        if start[j] >= g1:
            break
        # the local samples i0 .. i1 - 1 of subpath j that fall in the window
        i0 = max(g0 - start[j], 0)
        i1 = min(g1, start[j + 1]) - start[j]
        n = i1 - i0
        if n <= 0:
            continue
        k0, k1 = prof_off[j], prof_off[j + 1]
        a, b = offsets[j], offsets[j + 1]
        tk = prof_t[k0:k1]
        # the ends of each sample's interval and the sample between them, in one sorted
        # pass: each piece of the time law and each segment of the path is set up once
        q = np.empty(2 * n + 1)
        for i in range(n + 1):
            q[2 * i] = min(max((i0 + i - 0.5) / rate, tk[0]), tk[-1])
            if i < n:
                q[2 * i + 1] = min(max((i0 + i) / rate, tk[0]), tk[-1])
        sq, sdq, _, _ = eval_hermite(tk, prof_s[k0:k1], prof_v[k0:k1], q)
        pq = np.empty((2 * n + 1, 3))
        d1 = np.zeros((2 * n + 1, 3))
        if b - a < 2:
            pq[:] = points[a]
        else:
            eval_tangents(points, u, s_knots, d2u, a, b, sq, pq, d1)
        s = np.ascontiguousarray(sq[1::2])
        knots = s_knots[a:b]
        e_sub = np.interp(s, knots, e_mm[a:b])
        seg = np.searchsorted(knots, s, side="right")
        r0 = start[j] + i0 - g0
        for i in range(n):
            r = r0 + i
            m = 2 * i + 1
            for c in range(3):
                pos[r, c] = pq[m, c]
            speed[r] = np.sqrt(d1[m, 0] ** 2 + d1[m, 1] ** 2 + d1[m, 2] ** 2) * abs(sdq[m])
            h = q[m + 1] - q[m - 1]
            for c in range(3):
                acc[r, c] = ((d1[m + 1, c] * sdq[m + 1] - d1[m - 1, c] * sdq[m - 1]) / h
                             if h > 0.0 else 0.0)
            e[r] = e_sub[i]
            ln[r] = line[a + min(max(seg[i], 1), b - a - 1)]
    return start, pos, speed, acc, e, ln


class _Windows:
    """A chunk's samples made at most ``size`` at a time: a chunk (or one subpath of a
    spiral vase) can hold hours of print, too many samples to make at once."""

    def __init__(self, plan: Plan, rate_hz: float, size: int):
        self.plan, self.rate_hz, self.size = plan, rate_hz, size
        self.start = chunk_samples(plan, rate_hz, 0, 0)[0]
        self.w0 = self.w1 = 0
        self.cols = ()

    def piece(self, i: int, end: int):
        """(pos, speed, acc, e, line) of the chunk's samples i .. e - 1, e = min(end, the
        end of the window holding sample i)."""
        if i >= self.w1:
            self.w0, self.w1 = i, min(i + self.size, int(self.start[-1]))
            self.cols = chunk_samples(self.plan, self.rate_hz, self.w0, self.w1)[1:]
        r0, r1 = i - self.w0, min(end, self.w1) - self.w0
        return tuple([c[r0:r1] for c in self.cols])


def _path_runs(path_index: np.ndarray):
    """(j0, j1) of each run of subpaths of one path: their samples follow each other with
    nothing between them (no dwell, event or path marker)."""
    cuts = np.flatnonzero(np.diff(path_index)) + 1
    edges = np.concatenate([[0], cuts, [len(path_index)]]) if len(path_index) else []
    return zip(edges[:-1], edges[1:])


def cable_tension(cfg) -> Tension | None:
    """The tension distribution's box and target for more than three cables (three: the
    tensions are unique, none needed)."""
    return tension_of(cfg) if cfg.n_cables > 3 else None


class Lines(NamedTuple):
    """How the geometric cable lengths become the written lengths and motor counts.

    stiffness_n: (N,) U_k EA_k, the force that doubles a cable's length (flex
    compensation), or None. motor: config.Motor, or None without a spool radius.
    radius_m: line length per spool radian (N,) or scalar (motor_radius_m). spool_radius_m:
    (N,) the spool radii. advantage: (N,) U_k. buildup_m: (N,) Robot.spool_buildup_m (0:
    constant radius). ref_length_m: (N,) |a_k|, the cable lengths at the robot-frame
    origin, where the spool radii hold.
    """

    stiffness_n: np.ndarray | None
    motor: object
    radius_m: object
    spool_radius_m: np.ndarray | None
    advantage: np.ndarray
    buildup_m: np.ndarray
    ref_length_m: np.ndarray


def lines_of(cfg) -> Lines:
    """The config's line model (Robot: line_stiffness_n, spool radii, mechanical
    advantage, spool_buildup_m, motor)."""
    rob, n = cfg.robot, cfg.n_cables
    u = np.ones(n) if rob.mechanical_advantage is None else np.asarray(rob.mechanical_advantage, float)
    ea = rob.line_stiffness_n
    stiff = None if ea is None else u * np.broadcast_to(np.asarray(ea, float), (n,))
    radius = motor_radius_m(cfg)
    r = rob.spool_radii_m if rob.spool_radii_m is not None else rob.spool_radius_m
    spool = None if r is None else np.broadcast_to(np.asarray(r, float), (n,))
    return Lines(stiff, None if radius is None else rob.motor, radius, spool, u,
                 np.broadcast_to(np.asarray(rob.spool_buildup_m, float), (n,)),
                 np.linalg.norm(cfg.anchors(), axis=1))


def motor_radius_m(cfg):
    """Line length per spool radian, scalar or (N,): the spool radii (per cable where
    given) over the mechanical advantage; None without a radius."""
    rob = cfg.robot
    r = rob.spool_radii_m if rob.spool_radii_m is not None else rob.spool_radius_m
    if r is None:
        return None
    if rob.mechanical_advantage is None:
        return r if rob.spool_radii_m is None else np.asarray(r, float)
    return np.asarray(r, float) / np.asarray(rob.mechanical_advantage, float)


def free_lengths(lengths_m: np.ndarray, tension_n: np.ndarray, stiffness_n: np.ndarray) -> np.ndarray:
    """Unstretched lengths (K, N) of cables of lengths ``lengths_m`` (K, N) under
    ``tension_n`` (K, N): Hooke's law on the free length, L = l (1 + tau / (U EA))."""
    return lengths_m / (1.0 + tension_n / stiffness_n)


def motor_counts(lengths_m: np.ndarray, lines: Lines) -> np.ndarray:
    """Motor positions (K, N) for cable lengths (K, N).

    Constant radius: spool turns U L / (2 pi r). With buildup Q the radius squared at
    length L is r(L)^2 = A - Q U L, A = r^2 + Q U L_ref (the spool takes U metres of line
    per metre of cable, each adding Q to r^2), and the spool angle is the integral of
    U dL / r(L) from 0: 2 (sqrt(A) - sqrt(A - Q U L)) / Q = 2 U L / (sqrt(A) + sqrt(A - Q U L)).
    Zero counts (before ``zero_offset_counts``) at zero length either way.
    """
    m = lines.motor
    if not lines.buildup_m.any():
        turns = lengths_m / (2 * np.pi * lines.radius_m) * m.gear_ratio
    else:
        u, q = lines.advantage, lines.buildup_m
        r = lines.spool_radius_m
        a = r * r + q * u * lines.ref_length_m
        left = a - q * u * lengths_m
        if not np.all(left > 0):
            i, c = np.unravel_index(int(np.argmin(left)), left.shape)
            raise PlanningError(f"cable {c + 1} at {lengths_m[i, c]:.4f} m would leave its spool "
                                f"empty ('robot.spool_buildup_m' {q[c]:g} m, radius {r[c]:g} m at "
                                f"{lines.ref_length_m[c]:.4f} m)")
        angle = 2 * u * lengths_m / (np.sqrt(a) + np.sqrt(left))
        turns = angle / (2 * np.pi) * m.gear_ratio
    return turns * m.counts_per_rev + m.zero_offset_counts


def samples(plans: Iterator[Plan], tp: Toolpaths, rate_hz: float, anchors_m: np.ndarray,
            mass_kg: float, gravity_mps2: float, *, block_size: int = 65536,
            totals: Totals | None = None, lines: Lines | None = None,
            tension: Tension | None = None) -> Iterator[SampleBlock]:
    """Stream SampleBlocks for the planned chunks ``plans`` (in order) of toolpaths ``tp``
    (a Toolpaths, or a job's StreamedToolpaths: their dwells, events, first_point, path).

    ``gravity_mps2``: gravity's z component in the robot frame (Config.gravity_z_mps2).
    Tensions: three cables the unique W (g - a); more the distribution closest to
    ``tension.target`` (wrench.distribute, needed then). ``lines`` (lines_of): with a
    stiffness the lengths written (and the motor counts) are the free lengths under those
    tensions; with a motor, motor counts.
    """
    totals = totals if totals is not None else Totals()
    cols = _Columns()
    k = 0
    pending_events = []
    pending_paths = []
    dwell_ptr = 0
    event_ptr = 0
    dw, ev = tp.dwells, tp.events
    last_path = -1
    # (pos, e, line) of the last sample emitted; dwells before the first move hold the
    # print's first point, so the sample count always matches the planned duration
    last = tp.first_point()

    def flush(final=False):
        nonlocal cols, pending_events, pending_paths
        if cols.n == 0:
            return None
        kk = np.arange(cols.k0, cols.k0 + cols.n)
        pos = np.concatenate(cols.pos)
        acc = np.concatenate(cols.acc)
        speed = np.concatenate(cols.speed)
        lengths = cable_lengths(pos, anchors_m)
        if tension is None:
            tau = tensions_npkg(pos, acc, anchors_m, gravity_mps2) * mass_kg
        else:
            tau = distribute(np.ascontiguousarray(pos), np.ascontiguousarray(acc),
                             np.ascontiguousarray(anchors_m, float), float(gravity_mps2),
                             *tension)[0] * mass_kg
        gline = np.concatenate(cols.line)
        _track(totals, kk, pos, speed, tau, rate_hz, gline)
        if lines is not None and lines.stiffness_n is not None:
            free = free_lengths(lengths, tau, lines.stiffness_n)
            _track_flex(totals, kk, pos, lengths - free, rate_hz, gline)
            lengths = free
        counts = None
        if lines is not None and lines.motor is not None:
            counts = motor_counts(lengths, lines)
        blk = SampleBlock(kk, kk / rate_hz, pos, lengths, np.concatenate(cols.e),
                          np.repeat(np.array(cols.feat, np.int8), cols.counts), gline,
                          speed, tau, counts, tuple(pending_events), tuple(pending_paths))
        cols = _Columns()
        pending_events = []
        pending_paths = []
        return blk

    def gap(upto_path):
        """Dwells and events that sit before path ``upto_path`` (all remaining if None);
        yields the blocks filled on the way (a long dwell is made in pieces)."""
        nonlocal k, dwell_ptr, event_ptr, last
        while True:
            d_ok = dwell_ptr < len(dw.after_path) and (upto_path is None or dw.after_path[dwell_ptr] <= upto_path)
            e_ok = event_ptr < len(ev.after_path) and (upto_path is None or ev.after_path[event_ptr] <= upto_path)
            if not d_ok and not e_ok:
                return
            take_event = e_ok and (not d_ok or ev.line[event_ptr] <= dw.line[dwell_ptr])
            if take_event:
                pending_events.append(EventMarker(k, int(ev.line[event_ptr]), ev.text[event_ptr]))
                totals.events += 1
                event_ptr += 1
                continue
            n = int(np.ceil(dw.duration_s[dwell_ptr] * rate_hz - 1e-9))
            if n > 0 and last is not None:
                pos0, _, _ = last
                e0, e1 = dw.e_start_mm[dwell_ptr], dw.e_end_mm[dwell_ptr]
                line = dw.line[dwell_ptr]
                for i0 in range(0, n, block_size):
                    m = min(block_size, n - i0)
                    cols.add(k, np.repeat(pos0[None], m, 0),
                             e0 + np.arange(i0, i0 + m) / n * (e1 - e0), 2,
                             np.full(m, line, np.int64), np.zeros(m), np.zeros((m, 3)))
                    k += m
                    if cols.n >= block_size:
                        yield flush()
                last = (pos0, e1, int(line))
                totals.dwell_s += n / rate_hz
            dwell_ptr += 1

    for plan in plans:
        sub = plan.sub
        windows = _Windows(plan, rate_hz, block_size)
        start = windows.start
        for j0, j1 in _path_runs(np.asarray(sub.path_index)):
            p = int(sub.path_index[j0])
            if p != last_path:
                yield from gap(p)
                pending_paths.append(PathMarker(p, k, *tp.path(p)))
                last_path = p
            # the run's samples in pieces that end where a window does, or at the end of
            # the subpath in which the block fills (where the block is then written)
            ends = start[j0 + 1:j1 + 1]
            i, end = int(start[j0]), int(start[j1])
            while i < end:
                q = int(np.searchsorted(ends, i + block_size - cols.n))
                c_pos, c_speed, c_acc, c_e, c_line = windows.piece(
                    i, int(ends[q]) if q < len(ends) else end)
                n = len(c_e)
                cols.add(k, c_pos, c_e, sub.kind[j0], c_line, c_speed, c_acc)
                k += n
                i += n
                if cols.n >= block_size:
                    yield flush()
            b = int(sub.offsets[j1]) - 1
            last = (sub.points_m[b], sub.e_mm[b], int(sub.line[b]))
    yield from gap(None)
    if last is not None:
        pos0, e0, l0 = last
        cols.add(k, pos0[None].copy(), np.array([e0]), 2,
                 np.array([l0]), np.zeros(1), np.zeros((1, 3)))
        k += 1
    blk = flush(final=True)
    if blk is not None:
        yield blk
    totals.samples = k


def _track(totals: Totals, kk, pos, speed, tau, rate_hz, gline):
    def where(i):
        return tuple(float(v) for v in pos[i]), int(gline[i])

    i = int(np.argmax(speed))
    if speed[i] > totals.peak_speed_mps:
        totals.peak_speed_mps = float(speed[i])
        totals.peak_speed_at = (float(kk[i] / rate_hz), *where(i))
    i, c = np.unravel_index(int(np.argmax(tau)), tau.shape)
    if tau[i, c] > totals.peak_tension_n:
        totals.peak_tension_n = float(tau[i, c])
        totals.peak_tension_at = (float(kk[i] / rate_hz), int(c) + 1, *where(i))
    i, c = np.unravel_index(int(np.argmin(tau)), tau.shape)
    if tau[i, c] < totals.min_tension_n:
        totals.min_tension_n = float(tau[i, c])
        totals.min_tension_at = (float(kk[i] / rate_hz), int(c) + 1, *where(i))


def _track_flex(totals: Totals, kk, pos, stretch_m, rate_hz, gline):
    i, c = np.unravel_index(int(np.argmax(stretch_m)), stretch_m.shape)
    if stretch_m[i, c] * 1000.0 > totals.peak_flex_mm:
        totals.peak_flex_mm = float(stretch_m[i, c] * 1000.0)
        totals.peak_flex_at = (float(kk[i] / rate_hz), int(c) + 1,
                               tuple(float(v) for v in pos[i]), int(gline[i]))
