"""Time series of a streamed trajectory for the figures: the checker's readings of each
sample (``check.readings``: speed, acceleration, tangential acceleration and jerk; the
tensions written with the samples, else those of ``check.kinematics``), decimated to the minimum and maximum of each bucket of
samples, ``TS_BUCKETS`` to 4 x ``TS_BUCKETS`` points per line (peaks and limit violations
stay visible), samples never all held in memory."""
from __future__ import annotations

import math

import numpy as np

from ..check.kinematics import tension_margins, tensions_from_motion
from ..check.readings import jerk_stride, motion
from ..config import Config
from ..errors import InputError

TS_BUCKETS = 20_000           # time-series lines keep 20k .. 80k points (min/max per bucket)
_GRID_TOL = 0.01              # time stamps may be off the uniform grid by this many dt


def _reduce(idx: np.ndarray, val: np.ndarray, k: int):
    """Per bucket ``idx // k``: the samples holding its minimum and maximum, in order."""
    if k <= 1 or len(idx) == 0:
        return idx, val
    b = idx // k
    order = np.lexsort((val, b))
    bs = b[order]
    cut = bs[1:] != bs[:-1]
    first = np.concatenate([[True], cut])
    last = np.concatenate([cut, [True]])
    pick = np.unique(np.concatenate([order[first], order[last]]))
    return idx[pick], val[pick]


class _Decimator:
    """Streamed min/max decimation of one signal to between ``buckets`` and 4 * ``buckets``
    points (when it is longer than that).

    The bucket size doubles whenever the kept points grow past 4 * ``buckets``; the kept
    points of a bucket always include its true minimum and maximum, so merging buckets
    from them is exact.
    """

    def __init__(self, buckets: int = TS_BUCKETS):
        self.buckets = int(buckets)
        self.k = 1
        self._idx: list[np.ndarray] = []
        self._val: list[np.ndarray] = []
        self._n = 0

    def add(self, idx: np.ndarray, val: np.ndarray) -> None:
        i, v = _reduce(idx, val, self.k)
        self._idx.append(i)
        self._val.append(v)
        self._n += len(i)
        if self._n > 4 * self.buckets:
            i, v = self._all()
            while len(i) > 2 * self.buckets:
                self.k *= 2
                i, v = _reduce(i, v, self.k)
            self._idx, self._val, self._n = [i], [v], len(i)

    def _all(self):
        if not self._idx:
            return np.zeros(0, np.int64), np.zeros(0)
        return np.concatenate(self._idx), np.concatenate(self._val)

    def result(self):
        i, v = self._all()
        return _reduce(i, v, self.k)


class _Extreme:
    """Running minimum and maximum of a signal with the sample index and G-code line."""

    def __init__(self):
        self.lo = (math.inf, -1, 0)
        self.hi = (-math.inf, -1, 0)

    def add(self, idx, val, line):
        ok = ~np.isnan(val)
        if not ok.any():
            return
        a = int(np.argmin(np.where(ok, val, np.inf)))
        b = int(np.argmax(np.where(ok, val, -np.inf)))
        if val[a] < self.lo[0]:
            self.lo = (float(val[a]), int(idx[a]), int(line[a]))
        if val[b] > self.hi[0]:
            self.hi = (float(val[b]), int(idx[b]), int(line[b]))


class Series:
    """Kinematics and tensions of a streamed uniform-time position signal, decimated.

    ``feed(t, p, gcode_line, tensions)`` blocks in order; ``finish()`` at the end. The
    readings are the checker's (the jerk at its stride h): 4h samples are carried across
    blocks and the ends are padded with 2h copies of the first / last sample (rest before
    and after). Lines: ``speed``, ``accel`` (|a|), ``accel_t`` (tangential, signed),
    ``jerk_t`` (tangential, signed; |p'''| below 1 mm/s) and ``tension1`` .. (N): the
    written tensions (``written_tensions``: every block brings them, (K, N) N), else for
    three cables the unique ones; more cables without written tensions have no unique
    tension, and the line is ``tension_margin`` (N), the checker's best margin.
    """

    def __init__(self, dt: float, cfg: Config, window=None, buckets: int = TS_BUCKETS,
                 written_tensions: bool = False):
        if not (dt > 0 and math.isfinite(dt)):
            raise InputError(f"the time step must be > 0, got {dt!r}")
        self.dt = float(dt)
        self.h = jerk_stride(1.0 / self.dt)
        self.anchors = cfg.anchors()
        self.mass = cfg.robot.mass_kg
        self.g = cfg.gravity_z_mps2
        self.n_cables = cfg.n_cables
        self.bands = cfg.cable_tension_bounds_npkg()
        self.written = written_tensions
        self.window = None if window is None else (float(window[0]), float(window[1]))
        self.names = ["speed", "accel", "accel_t", "jerk_t"] + (
            [f"tension{k + 1}" for k in range(self.n_cables)]
            if written_tensions or self.n_cables == 3 else ["tension_margin"])
        self.dec = {n: _Decimator(buckets) for n in self.names}
        self.ext = {n: _Extreme() for n in self.names}
        self.t_first = None
        self.count = 0            # samples fed
        self.next_idx = 0         # next sample to get its values
        self.kept = 0             # samples inside the window
        self._tail = None
        self._tail_line = None
        self._has_line = False

    def t_of(self, idx):
        return self.t_first + np.asarray(idx, float) * self.dt

    @property
    def t_last(self) -> float:
        return self.t_first + (self.count - 1) * self.dt if self.count else float("nan")

    def feed(self, t, p, gcode_line=None, tensions=None) -> None:
        t = np.asarray(t, float).reshape(-1)
        p = np.asarray(p, float).reshape(-1, 3)
        if self.written:
            if tensions is None:
                raise InputError("a block of samples without the tensions of the others")
            p = np.hstack([p, np.asarray(tensions, float).reshape(len(p), self.n_cables)])
        if len(t) != len(p):
            raise InputError(f"{len(t)} time stamps but {len(p)} positions")
        if not len(t):
            return
        line = None if gcode_line is None else np.asarray(gcode_line, np.int64).reshape(-1)
        if self.t_first is None:
            self.t_first = float(t[0])
            self._has_line = line is not None
        expect = self.t_first + (self.count + np.arange(len(t))) * self.dt
        off = np.abs(t - expect)
        if off.max() > _GRID_TOL * self.dt:
            k = int(np.argmax(off > _GRID_TOL * self.dt))
            raise InputError(f"sample {self.count + k}: t = {t[k]:.9f} s is not on the uniform "
                             f"time grid (expected {expect[k]:.9f} s, dt = {self.dt:g} s)")
        if line is None:
            line = np.zeros(len(t), np.int64)
        if self._tail is None:
            pad = 2 * self.h
            q = np.vstack([np.repeat(p[:1], pad, axis=0), p])
            ql = np.concatenate([np.repeat(line[:1], pad), line])
        else:
            q = np.vstack([self._tail, p])
            ql = np.concatenate([self._tail_line, line])
        self.count += len(t)
        self._run(q, ql)

    def finish(self) -> None:
        if self._tail is None:
            return
        pad = 2 * self.h
        q = np.vstack([self._tail, np.repeat(self._tail[-1:], pad, axis=0)])
        ql = np.concatenate([self._tail_line, np.repeat(self._tail_line[-1:], pad)])
        self._run(q, ql)
        self._tail = None

    def _run(self, q, ql) -> None:
        n_out = len(q) - 4 * self.h
        if n_out <= 0:
            self._tail, self._tail_line = q, ql
            return
        idx = self.next_idx + np.arange(n_out, dtype=np.int64)
        if self.window is not None:
            tt = self.t_of(idx)
            eps = 1e-9 + 1e-6 * self.dt
            sel = np.flatnonzero((tt >= self.window[0] - eps) & (tt <= self.window[1] + eps))
        else:
            sel = np.arange(n_out)
        if len(sel):
            self._add(q, ql[2 * self.h:len(q) - 2 * self.h], idx, sel)
        self.next_idx += n_out
        self._tail, self._tail_line = q[n_out:], ql[n_out:]

    def _add(self, q, line, idx, sel) -> None:
        """The readings of the window q (m, 3) at its centre samples ``sel``."""
        mo = motion(np.ascontiguousarray(q[:, :3].T), self.dt, self.h)
        pos, acc = mo.pos_m[:, sel], mo.accel_mps2[:, sel]
        vals = {"speed": mo.speed_mps[sel], "accel": np.sqrt(np.einsum("ij,ij->j", acc, acc)),
                "accel_t": mo.accel_t_mps2[sel], "jerk_t": mo.jerk_t_mps3[sel]}
        if self.written:
            tau = q[2 * self.h:len(q) - 2 * self.h, 3:][sel].T
        elif self.n_cables == 3:
            tau = tensions_from_motion(pos, acc, self.anchors, self.g)[0] * self.mass
        else:
            t, _ = tension_margins(pos, acc, self.anchors, self.g, *self.bands)
            vals["tension_margin"] = t * self.mass
        if "tension1" in self.names:
            for k in range(self.n_cables):
                vals[f"tension{k + 1}"] = tau[k]

        ii, ll = idx[sel], line[sel]
        for name, val in vals.items():
            self.dec[name].add(ii, val)
            self.ext[name].add(ii, val, ll)
        self.kept += len(ii)

    def line(self, name):
        i, v = self.dec[name].result()
        return self.t_of(i), v

    def where(self, ext) -> str:
        val, idx, line = ext
        txt = f"t = {float(self.t_of(idx)):.3f} s"
        if self._has_line and line:
            txt += f", line {line}"
        return txt
