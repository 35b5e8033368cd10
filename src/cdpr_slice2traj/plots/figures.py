"""Figures of a planned job or a written trajectory (``cdpr-plan plot``).

Four PNG figures, drawn with matplotlib's Agg canvas (no pyplot, no global state;
matplotlib is imported inside the functions, so the package imports without it):

``stages.png``        the s-ṡ curve after each MTTS stage, one axes per chosen subpath (the
                      paper's Fig. 11: VCON envelope dotted, ACON dashed, AREST dash-dot,
                      JCON solid).
``timeseries.png``    speed, total and tangential acceleration, tangential jerk and the cable
                      tensions (N) against time, with the config's limits as dashed lines (the
                      paper's Fig. 12). Everything is computed from positions on the uniform
                      time grid by central differences, as ``cdpr-plan check`` does::

                          v_k = (p_{k+1} - p_{k-1}) / 2dt      a_k = (p_{k+1} - 2p_k + p_{k-1}) / dt^2
                          a_t,k = (|v|_{k+1} - |v|_{k-1}) / 2dt   j_t,k = (|v|_{k+1} - 2|v|_k + |v|_{k-1}) / dt^2
                          tension_k = mass * M_k^-1 (g - a_k)

                      with the machine at rest before the first and after the last sample
                      (two copies of each end sample are padded on).
``path_feature.png``  the path in 3D and in plan view coloured by feature (boundary / fill /
                      travel), with the static workspace boundary (static tension margin = 0)
                      at the print's median height in the plan view.
``path_speed.png``    the trajectory's samples in 3D and plan view coloured by speed.

Views: the robot frame has z down. The 3D axes invert y and z (a rotation by 180° about x,
so the print is upright and not mirrored) and the plan view inverts y: both show the print
as seen from above, the way a slicer shows the G-code (with ``flip_z`` and no bed rotation
the G-code's x and y point right and up on the page).

Large prints are streamed: samples are never all held in memory. Time series are decimated
to the minimum and maximum of each bucket of samples, ``TS_BUCKETS`` to 4 x ``TS_BUCKETS``
points per line (peaks and limit violations stay visible); path lines are thinned by a stride to at most
``MAX_LINE_POINTS`` points each.
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np

from ..config import Config
from ..errors import InputError
from ..types import BOUNDARY, FEATURE_NAMES, FILL, TRAVEL, Toolpaths

MAX_LINE_POINTS = 200_000     # points per drawn path line at most
TS_BUCKETS = 20_000           # time-series lines keep 20k .. 80k points (min/max per bucket)
_BLOCK = 1 << 18              # samples per block when arrays are fed in memory
_ZOOM_FRACTION = 0.02         # plan view zooms on parts smaller than this share of the section
_GRID_TOL = 0.01              # time stamps may be off the uniform grid by this many dt

# the paper's Fig. 11 styles
STAGE_STYLES = {
    "vcon": dict(ls=":", color="tab:blue", lw=1.6, label="VCON (speed envelope)"),
    "acon": dict(ls="--", color="tab:green", lw=1.4, label="ACON"),
    "arest": dict(ls="-.", color="tab:purple", lw=1.4, label="AREST"),
    "jcon": dict(ls="-", color="tab:red", lw=1.6, label="JCON (final)"),
}
FEATURE_STYLES = {
    BOUNDARY: dict(color="tab:blue", lw=1.0, ls="-", label="boundary"),
    FILL: dict(color="tab:orange", lw=0.7, ls="-", label="fill"),
    TRAVEL: dict(color="0.55", lw=0.6, ls=":", label="travel"),
}
LIMIT_STYLE = dict(ls="--", color="black", lw=1.0, alpha=0.8)


# --------------------------------------------------------------------------------------
# matplotlib, lazily
# --------------------------------------------------------------------------------------

def _figure(figsize):
    """A matplotlib Figure on an Agg canvas (no pyplot, no backend switching)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path) -> str:
    path = str(path)
    parent = os.path.dirname(path)
    if parent:
        os.makedirs(parent, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def _limit_line(ax, y, label):
    if y is not None and math.isfinite(y):
        ax.axhline(y, label=label, **LIMIT_STYLE)


def _g(x: float) -> str:
    return f"{x:.4g}"


# --------------------------------------------------------------------------------------
# streamed derivatives and min/max decimation
# --------------------------------------------------------------------------------------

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


class _Series:
    """Kinematics and tensions of a streamed uniform-time position signal, decimated.

    ``feed(t, p, gcode_line)`` blocks in order; ``finish()`` at the end. Four samples are
    carried across blocks (the 5-point stencil of the tangential jerk), and the ends are
    padded with two copies of the first / last sample (rest before and after).
    """

    def __init__(self, dt: float, cfg: Config, window=None, buckets: int = TS_BUCKETS):
        if not (dt > 0 and math.isfinite(dt)):
            raise InputError(f"the time step must be > 0, got {dt!r}")
        self.dt = float(dt)
        self.anchors = cfg.anchors()
        self.mass = cfg.robot.mass_kg
        self.g = cfg.robot.gravity_mps2
        self.n_cables = cfg.n_cables
        self.window = None if window is None else (float(window[0]), float(window[1]))
        self.names = ["speed", "accel", "accel_t", "jerk_t"] + \
            [f"tension{k + 1}" for k in range(self.n_cables)]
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

    def feed(self, t, p, gcode_line=None) -> None:
        t = np.asarray(t, float).reshape(-1)
        p = np.asarray(p, float).reshape(-1, 3)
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
            q = np.vstack([p[:1], p[:1], p])
            ql = np.concatenate([line[:1], line[:1], line])
        else:
            q = np.vstack([self._tail, p])
            ql = np.concatenate([self._tail_line, line])
        self.count += len(t)
        self._run(q, ql)

    def finish(self) -> None:
        if self._tail is None:
            return
        q = np.vstack([self._tail, self._tail[-1:], self._tail[-1:]])
        ql = np.concatenate([self._tail_line, self._tail_line[-1:], self._tail_line[-1:]])
        self._run(q, ql)
        self._tail = None

    def _run(self, q, ql) -> None:
        from ..check.checker import tensions_from_motion

        m = len(q)
        n_out = m - 4
        if n_out > 0:
            dt = self.dt
            v = (q[2:] - q[:-2]) / (2 * dt)                         # centred 1 .. m-2
            a = (q[2:] - 2 * q[1:-1] + q[:-2]) / (dt * dt)
            s = np.sqrt(np.einsum("ij,ij->i", v, v))
            a_t = (s[2:] - s[:-2]) / (2 * dt)                      # centred 2 .. m-3
            j_t = (s[2:] - 2 * s[1:-1] + s[:-2]) / (dt * dt)
            acc = a[1:-1]
            pos = q[2:-2]
            idx = self.next_idx + np.arange(n_out, dtype=np.int64)
            line = ql[2:-2]
            if self.window is not None:
                tt = self.t_of(idx)
                eps = 1e-9 + 1e-6 * dt
                sel = np.flatnonzero((tt >= self.window[0] - eps) & (tt <= self.window[1] + eps))
            else:
                sel = np.arange(n_out)
            if len(sel):
                pos, acc = pos[sel], acc[sel]
                tau, _ = tensions_from_motion(np.ascontiguousarray(pos.T),
                                              np.ascontiguousarray(acc.T), self.anchors, self.g)
                vals = {"speed": s[1:-1][sel], "accel": np.sqrt(np.einsum("ij,ij->i", acc, acc)),
                        "accel_t": a_t[sel], "jerk_t": j_t[sel]}
                for k in range(self.n_cables):
                    vals[f"tension{k + 1}"] = tau[k] * self.mass
                ii, ll = idx[sel], line[sel]
                for name, val in vals.items():
                    self.dec[name].add(ii, val)
                    self.ext[name].add(ii, val, ll)
                self.kept += len(ii)
            self.next_idx += n_out
            self._tail, self._tail_line = q[n_out:], ql[n_out:]
        else:
            self._tail, self._tail_line = q, ql

    def line(self, name):
        i, v = self.dec[name].result()
        return self.t_of(i), v

    def where(self, ext) -> str:
        val, idx, line = ext
        txt = f"t = {float(self.t_of(idx)):.3f} s"
        if self._has_line and line:
            txt += f", line {line}"
        return txt


# --------------------------------------------------------------------------------------
# time series (paper Fig. 12)
# --------------------------------------------------------------------------------------

def _draw_timeseries(ser: _Series, cfg: Config, path, title: str) -> str:
    if ser.kept == 0:
        w = ser.window
        raise InputError(f"no samples in the time window {w[0]:g}..{w[1]:g} s; the trajectory "
                         f"runs from {ser.t_first:g} to {ser.t_last:g} s")
    lim = cfg.limits
    lo, hi = cfg.tension_bounds_npkg()
    mass = cfg.robot.mass_kg
    fig = _figure((13, 11))
    axs = fig.subplots(4, 1, sharex=True)

    ax = axs[0]
    t, v = ser.line("speed")
    e = ser.ext["speed"]
    ax.plot(t, v, color="tab:blue", lw=1.0, label=f"speed (max {_g(e.hi[0])} m/s at {ser.where(e.hi)})")
    _limit_line(ax, lim.speed_mps, f"speed limit {_g(lim.speed_mps or 0)} m/s")
    ax.set_ylabel("speed [m/s]")
    ax.set_title("speed |v|")

    ax = axs[1]
    t, v = ser.line("accel")
    e = ser.ext["accel"]
    ax.plot(t, v, color="tab:red", lw=1.0, label=f"total |a| (max {_g(e.hi[0])} m/s² at {ser.where(e.hi)})")
    t, v = ser.line("accel_t")
    e = ser.ext["accel_t"]
    ax.plot(t, v, color="tab:green", lw=0.9,
            label=f"tangential dv/dt ({_g(e.lo[0])} .. {_g(e.hi[0])} m/s²)")
    if lim.accel_mps2 is not None:
        _limit_line(ax, lim.accel_mps2, f"acceleration limit ±{_g(lim.accel_mps2)} m/s²")
        ax.axhline(-lim.accel_mps2, **LIMIT_STYLE)
    ax.axhline(0.0, color="0.8", lw=0.6, zorder=0)
    ax.set_ylabel("acceleration [m/s²]")
    ax.set_title("total and tangential acceleration")

    ax = axs[2]
    t, v = ser.line("jerk_t")
    e = ser.ext["jerk_t"]
    ax.plot(t, v, color="tab:purple", lw=0.8,
            label=f"tangential jerk ({_g(e.lo[0])} .. {_g(e.hi[0])} m/s³)")
    if lim.tangential_jerk_mps3 is not None:
        j = lim.tangential_jerk_mps3
        _limit_line(ax, j, f"tangential jerk limit ±{_g(j)} m/s³")
        ax.axhline(-j, **LIMIT_STYLE)
    ax.axhline(0.0, color="0.8", lw=0.6, zorder=0)
    ax.set_ylabel("jerk [m/s³]")
    ax.set_title("tangential jerk d³s/dt³")

    ax = axs[3]
    for k in range(ser.n_cables):
        name = f"tension{k + 1}"
        t, v = ser.line(name)
        e = ser.ext[name]
        ax.plot(t, v, lw=1.0, color=f"C{k}",
                label=f"cable {k + 1} (min {_g(e.lo[0])} N at {ser.where(e.lo)}; "
                      f"max {_g(e.hi[0])} N)")
    _limit_line(ax, lo * mass if lo > 0 else None, f"tension min {_g(lo * mass)} N")
    if lo <= 0:
        ax.axhline(0.0, label="slack (0 N)", **LIMIT_STYLE)
    _limit_line(ax, hi * mass, f"tension max {_g(hi * mass)} N")
    ax.set_ylabel("tension [N]")
    ax.set_xlabel("t [s]")
    ax.set_title(f"cable tensions (mass {_g(mass)} kg)")

    for ax in axs:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    if ser.window is not None:
        axs[-1].set_xlim(max(ser.window[0], ser.t_first), min(ser.window[1], ser.t_last))
    else:
        axs[-1].set_xlim(ser.t_first, ser.t_last if ser.t_last > ser.t_first else ser.t_first + ser.dt)
    fig.suptitle(title)
    return _save(fig, path)


def _ts_title(name, ser: _Series) -> str:
    rate = 1.0 / ser.dt
    txt = (f"{name}: {ser.t_last - ser.t_first:.3f} s, {ser.count} samples at {rate:g} Hz "
           f"(finite differences of positions)")
    if ser.window is not None:
        txt += f"; window {ser.window[0]:g} .. {ser.window[1]:g} s"
    return txt


def _check_window(window):
    if window is None:
        return None
    t0, t1 = (float(window[0]), float(window[1]))
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
        raise InputError(f"time window must be START < END, got {t0:g} {t1:g}")
    return t0, t1


def plot_timeseries(t, position_m, cfg: Config, path, window=None, gcode_line=None,
                    title: str | None = None) -> str:
    """Speed, accelerations, tangential jerk and cable tensions against time (Fig. 12).

    ``t`` (K,) s on a uniform grid, ``position_m`` (K, 3) robot frame; ``window`` (t0, t1)
    restricts the time range drawn (the differences still use the neighbouring samples);
    ``gcode_line`` (K,) names the G-code line of each peak in the legends. Returns ``path``.
    """
    t = np.asarray(t, float).reshape(-1)
    p = np.asarray(position_m, float).reshape(-1, 3)
    if len(t) == 0:
        raise InputError("no samples to plot")
    dt = (t[-1] - t[0]) / (len(t) - 1) if len(t) > 1 else 1.0 / cfg.output.rate_hz
    ser = _Series(dt, cfg, _check_window(window))
    for a in range(0, len(t), _BLOCK):
        b = a + _BLOCK
        ser.feed(t[a:b], p[a:b], None if gcode_line is None else gcode_line[a:b])
    ser.finish()
    return _draw_timeseries(ser, cfg, path, title or _ts_title("trajectory", ser))


# --------------------------------------------------------------------------------------
# MTTS stages (paper Fig. 11)
# --------------------------------------------------------------------------------------

def _thin(x, y, n_max=MAX_LINE_POINTS):
    if len(x) <= n_max:
        return x, y
    k = int(math.ceil(len(x) / n_max))
    sel = np.unique(np.concatenate([np.arange(0, len(x), k), [len(x) - 1]]))
    return x[sel], y[sel]


def _subpath_stages(job, j: int):
    """(plan, local index) of global subpath ``j``."""
    n_total = int(sum(p.sub.n for p in job.plans))
    if not 0 <= j < n_total:
        raise InputError(f"subpath {j} does not exist: the job has {n_total} subpaths "
                         f"(0..{n_total - 1})")
    base = 0
    for plan in job.plans:
        if j < base + plan.sub.n:
            if not plan.stages:
                raise InputError("the job was planned without its stages (keep_stages=True)")
            return plan, j - base
        base += plan.sub.n
    raise AssertionError("unreachable")  # pragma: no cover


def plot_stages(job, subpaths, path) -> str:
    """The s-ṡ curve after each MTTS stage for the chosen subpaths (paper Fig. 11).

    ``job`` must have been planned with ``keep_stages=True``; ``subpaths`` are global
    subpath indices (0-based, in print order). One axes per subpath. Returns ``path``.
    """
    chosen = list(dict.fromkeys(int(j) for j in (subpaths or [0])))
    if len(chosen) > 36:
        raise InputError(f"at most 36 subpaths per stage figure, got {len(chosen)}")
    found = [(j, *_subpath_stages(job, j)) for j in chosen]
    n = len(found)
    ncols = min(n, 2 if n == 4 else 3)
    nrows = int(math.ceil(n / ncols))
    fig = _figure((5.6 * ncols + 1.0, 4.0 * nrows + 0.6))
    axs = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    vmax = job.cfg.limits.speed_mps
    for ax, (j, plan, jl) in zip(axs, found):
        st = plan.stages[jl]
        for key in ("vcon", "acon", "arest", "jcon"):
            if key in st:
                s, v = _thin(*st[key])
                ax.plot(s, v, **STAGE_STYLES[key])
        if vmax is not None:
            ax.axhline(vmax, ls="--", color="0.5", lw=0.8, label=f"speed limit {_g(vmax)} m/s")
        kind = FEATURE_NAMES[int(plan.sub.kind[jl])]
        a, b = int(plan.sub.offsets[jl]), int(plan.sub.offsets[jl + 1])
        length = float(plan.geom.s_m[b - 1] - plan.geom.s_m[a]) if b > a else 0.0
        line = int(plan.sub.line[a]) if b > a else 0
        ax.set_title(f"subpath {j}: {kind}, path {int(plan.sub.path_index[jl])}, "
                     f"{length:.3f} m, {float(plan.duration_s[jl]):.3f} s"
                     + (f" (from line {line})" if line else ""), fontsize=9)
        ax.set_xlabel("s [m]")
        ax.set_ylabel("ṡ [m/s]")
        ax.set_ylim(bottom=0.0)
        ax.set_xlim(0.0, max(length, 1e-9))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="lower center")
    for ax in axs[n:]:
        ax.set_visible(False)
    fig.suptitle(f"MTTS stages (s-ṡ curves): {job.name}")
    return _save(fig, path)


# --------------------------------------------------------------------------------------
# paths in 3D and plan view
# --------------------------------------------------------------------------------------

def _feature_lines(tp: Toolpaths, kind: int, n_max=MAX_LINE_POINTS):
    """The points of all paths of one kind, NaN rows between paths, thinned to ~n_max."""
    off = np.asarray(tp.offsets, np.int64)
    kinds = np.asarray(tp.kind)
    if len(off) < 2:
        return np.zeros((0, 3))
    pid = np.repeat(np.arange(len(off) - 1), np.diff(off))
    mine = kinds[pid] == kind
    pts = np.asarray(tp.points_m, float)[mine]
    pid = pid[mine]
    if len(pts) == 0:
        return np.zeros((0, 3))
    if len(pts) > n_max:
        k = int(math.ceil(len(pts) / n_max))
        keep = np.arange(len(pts)) % k == 0
        ends = np.concatenate([pid[1:] != pid[:-1], [True]])
        starts = np.concatenate([[True], pid[1:] != pid[:-1]])
        if ends.sum() * 2 <= n_max:
            keep |= ends | starts
        pts, pid = pts[keep], pid[keep]
    brk = np.flatnonzero(pid[1:] != pid[:-1]) + 1
    return np.insert(pts, brk, np.nan, axis=0)


def _print_points(tp: Toolpaths) -> np.ndarray:
    """Points that are printed (not travel), or all points if nothing is printed."""
    off = np.asarray(tp.offsets, np.int64)
    pid = np.repeat(np.arange(len(off) - 1), np.diff(off))
    pts = np.asarray(tp.points_m, float)
    printed = np.asarray(tp.kind)[pid] != TRAVEL
    return pts[printed] if printed.any() else pts


def workspace_section(cfg: Config, z_m: float, n: int = 301):
    """Static tension margin (N/kg, > 0 inside) on an x-y grid over the anchors' box at
    robot height ``z_m``: (xs (n,), ys (n,), margin (n, n) indexed [y, x])."""
    from ..frontend.workspace import static_workspace_violations

    an = cfg.anchors()
    lo, hi = cfg.tension_bounds_npkg()
    xs = np.linspace(an[:, 0].min(), an[:, 0].max(), n)
    ys = np.linspace(an[:, 1].min(), an[:, 1].max(), n)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, float(z_m))])
    _, _, ten = static_workspace_violations(pts, an, lo, hi, cfg.robot.gravity_mps2)
    with np.errstate(invalid="ignore"):
        m = np.minimum(ten - lo, hi - ten)
    m = np.where(np.isnan(m), -1e3, m)
    return xs, ys, m.reshape(gx.shape)


def _bbox(p):
    p = p[np.all(np.isfinite(p), axis=1)]
    return p.min(axis=0), p.max(axis=0)


def _few_ticks(ax, *axes, nbins=4):
    from matplotlib.ticker import MaxNLocator, ScalarFormatter

    for a in axes:
        a.set_major_locator(MaxNLocator(nbins=nbins))
        fmt = ScalarFormatter(useOffset=True)
        fmt.set_powerlimits((-3, 4))
        a.set_major_formatter(fmt)


def _setup_3d(ax, lo, hi):
    """Equal scale box around lo..hi, y and z inverted (seen from above, upright)."""
    span = np.maximum(hi - lo, 0.0)
    big = float(span.max()) or 1.0
    span = np.maximum(span, 0.15 * big)          # flat prints: some depth to see
    mid = 0.5 * (lo + hi)
    pad = 0.04 * big
    ax.set_xlim(mid[0] - span[0] / 2 - pad, mid[0] + span[0] / 2 + pad)
    ax.set_ylim(mid[1] + span[1] / 2 + pad, mid[1] - span[1] / 2 - pad)     # inverted
    ax.set_zlim(mid[2] + span[2] / 2 + pad, mid[2] - span[2] / 2 - pad)     # inverted (z down)
    ax.set_box_aspect(tuple(span + 2 * pad), zoom=0.85)
    _few_ticks(ax, ax.xaxis, ax.yaxis)
    _few_ticks(ax, ax.zaxis, nbins=3)
    ax.set_xlabel("x [m]", labelpad=8)
    ax.set_ylabel("y [m]", labelpad=8)
    ax.set_zlabel("z (down) [m]", labelpad=8)


def _setup_plan(ax, lo, hi, pad_frac=0.06):
    span = max(float(hi[0] - lo[0]), float(hi[1] - lo[1]), 1e-6)
    pad = pad_frac * span
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(hi[1] + pad, lo[1] - pad)          # y inverted: seen from above
    ax.set_aspect("equal", adjustable="box")
    _few_ticks(ax, ax.xaxis, ax.yaxis)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m] (inverted)")
    ax.grid(True, alpha=0.3)


def _draw_workspace(ax, cfg, z_m, lo, hi):
    """The static workspace section at z_m: shaded inside, boundary dashed. Returns the
    legend handle and the section's bounding box (or None if empty)."""
    from matplotlib.lines import Line2D

    xs, ys, m = workspace_section(cfg, z_m)
    inside = m > 0
    if not inside.any():
        ax.text(0.5, 0.02, f"no static workspace at z = {z_m:.3f} m", transform=ax.transAxes,
                ha="center", color="red")
        return None, None
    ax.contourf(xs, ys, m, levels=[0.0, np.inf], colors=["tab:green"], alpha=0.08)
    ax.contour(xs, ys, m, levels=[0.0], colors=["tab:green"], linestyles="--", linewidths=1.2)
    iy, ix = np.nonzero(inside)
    box = (np.array([xs[ix].min(), ys[iy].min()]), np.array([xs[ix].max(), ys[iy].max()]))
    lo_t, hi_t = cfg.tension_bounds_npkg()
    lim = f"{_g(lo_t)}..{_g(hi_t)} N/kg" if math.isfinite(hi_t) else f"> {_g(lo_t)} N/kg"
    handle = Line2D([], [], ls="--", color="tab:green",
                    label=f"static workspace boundary\n(z = {z_m:.3f} m, tension {lim})")
    return handle, box


def plot_path(src, cfg: Config, path, *, speed_path=None, samples=None,
              title: str | None = None) -> list[str]:
    """The path in 3D and plan view coloured by feature, and the samples coloured by speed.

    ``src``: a :class:`Toolpaths` or a planned Job. The feature figure goes to ``path``
    (with the static workspace boundary at the print's median height in the plan view).
    The speed figure goes to ``speed_path`` (default: ``path`` with ``_feature`` replaced
    by ``_speed``, or ``<stem>_speed.png``) when samples are available: ``samples`` =
    (positions (K, 3), speed (K,)), or taken from ``iter_samples`` when ``src`` is a Job.
    Returns the written paths.
    """
    job = None
    if isinstance(src, Toolpaths):
        tp = src
    else:
        job = src
        tp = job.toolpaths
    name = title or (job.name if job is not None else "path")
    out = [_plot_feature(tp, cfg, path, name)]
    if samples is None and job is not None:
        samples = _collect_path_samples(job)
    if samples is not None:
        if speed_path is None:
            p = Path(path)
            stem = p.stem.replace("_feature", "_speed") if "_feature" in p.stem else p.stem + "_speed"
            speed_path = p.with_name(stem + p.suffix)
        out.append(_plot_speed(samples[0], samples[1], cfg, speed_path, name))
    return out


def _plot_feature(tp: Toolpaths, cfg: Config, path, name: str) -> str:
    fig = _figure((15, 6.8))
    fig.get_layout_engine().set(wspace=0.08)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    allp = np.asarray(tp.points_m, float)
    if len(allp) == 0:
        raise InputError("the job has no path points to draw")
    lo, hi = _bbox(allp)
    counts = {}
    for kind in (TRAVEL, FILL, BOUNDARY):
        line = _feature_lines(tp, kind)
        if not len(line):
            continue
        st = FEATURE_STYLES[kind]
        n_paths = int(np.count_nonzero(np.asarray(tp.kind) == kind))
        counts[kind] = n_paths
        lab = f"{st['label']} ({n_paths} path{'s' if n_paths != 1 else ''})"
        kw = dict(color=st["color"], lw=st["lw"], ls=st["ls"])
        ax3.plot(line[:, 0], line[:, 1], line[:, 2], label=lab, **kw)
        ax2.plot(line[:, 0], line[:, 1], label=lab, **kw)
    p0 = allp[0]
    for ax, args in ((ax3, (p0[0], p0[1], p0[2])), (ax2, (p0[0], p0[1]))):
        ax.plot(*args, marker="o", color="tab:green", ls="none", ms=6, label="start")
    _setup_3d(ax3, lo, hi)
    ax3.set_title("3D (robot frame, z down; seen from above)")
    ax3.legend(loc="upper left", fontsize=8)

    z_mid = float(np.median(_print_points(tp)[:, 2]))
    handle, box = _draw_workspace(ax2, cfg, z_mid, lo, hi)
    plo, phi = lo[:2], hi[:2]
    part_area = max(float(np.prod(phi - plo)), 1e-12)
    if box is not None:
        ws_area = float(np.prod(box[1] - box[0]))
        zoomed = part_area < _ZOOM_FRACTION * ws_area
        if zoomed:
            _inset_workspace(ax2, cfg, z_mid, lo, hi, box)
        else:
            plo, phi = np.minimum(plo, box[0]), np.maximum(phi, box[1])
    else:
        zoomed = False
    _setup_plan(ax2, plo, phi, pad_frac=0.25 if zoomed else 0.06)
    handles, labels = ax2.get_legend_handles_labels()
    if handle is not None:
        handles.append(handle)
        labels.append(handle.get_label())
    ax2.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
               frameon=False)
    ax2.set_title("plan view x-y, seen from above")
    fig.suptitle(f"Path by feature: {name}")
    return _save(fig, path)


def _inset_workspace(ax, cfg, z_m, lo, hi, box):
    """A small overview of the whole workspace section with the part's box, for parts much
    smaller than the section (the main plan view is zoomed on the part)."""
    from matplotlib.patches import Rectangle

    ins = ax.inset_axes([1.04, 0.0, 0.42, 0.42])
    xs, ys, m = workspace_section(cfg, z_m, n=151)
    ins.contourf(xs, ys, m, levels=[0.0, np.inf], colors=["tab:green"], alpha=0.15)
    ins.contour(xs, ys, m, levels=[0.0], colors=["tab:green"], linestyles="--", linewidths=0.8)
    w = max(hi[0] - lo[0], 0.01 * (box[1][0] - box[0][0]))
    h = max(hi[1] - lo[1], 0.01 * (box[1][1] - box[0][1]))
    ins.add_patch(Rectangle((lo[0], lo[1]), w, h, color="tab:red"))
    pad = 0.05 * float(max(box[1] - box[0]))
    ins.set_xlim(min(box[0][0], lo[0]) - pad, max(box[1][0], hi[0]) + pad)
    ins.set_ylim(max(box[1][1], hi[1]) + pad, min(box[0][1], lo[1]) - pad)
    ins.set_aspect("equal", adjustable="box")
    ins.set_title("part (red) in the workspace", fontsize=7)
    ins.tick_params(labelsize=6)


def _collect_path_samples(job, blocks=None):
    from .. import pipeline

    coll = _PathSamples(_expected_samples(job))
    for blk in (blocks if blocks is not None else pipeline.iter_samples(job)):
        coll.add(blk.position_m, blk.speed_mps)
    return coll.result()


def _expected_samples(job) -> int:
    return max(1, int(round(job.duration_s * job.rate_hz)) + 1)


class _PathSamples:
    """Every k-th sample's position and speed, k chosen for ~MAX_LINE_POINTS in all."""

    def __init__(self, n_expected: int, n_max: int = MAX_LINE_POINTS):
        self.k = max(1, int(math.ceil(n_expected / n_max)))
        self.n = 0
        self.pos: list[np.ndarray] = []
        self.speed: list[np.ndarray] = []

    def add(self, pos, speed):
        pos = np.asarray(pos, float).reshape(-1, 3)
        first = (-self.n) % self.k
        self.pos.append(pos[first::self.k])
        self.speed.append(np.asarray(speed, float).reshape(-1)[first::self.k])
        self.n += len(pos)

    def result(self):
        if not self.pos:
            return np.zeros((0, 3)), np.zeros(0)
        return np.concatenate(self.pos), np.concatenate(self.speed)


def _plot_speed(pos, speed, cfg: Config, path, name: str) -> str:
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    pos = np.asarray(pos, float).reshape(-1, 3)
    speed = np.asarray(speed, float).reshape(-1)
    if len(pos) < 2:
        raise InputError("fewer than two samples: no speed figure")
    fig = _figure((15, 6.8))
    fig.get_layout_engine().set(wspace=0.08)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    top = max(float(np.nanmax(speed)), cfg.limits.speed_mps or 0.0)
    norm = Normalize(0.0, 1.05 * top if top > 0 else 1.0)
    segs = np.stack([pos[:-1], pos[1:]], axis=1)
    vmid = 0.5 * (speed[:-1] + speed[1:])
    lc3 = Line3DCollection(segs, cmap="viridis", norm=norm, linewidths=1.0)
    lc3.set_array(vmid)
    ax3.add_collection(lc3)
    lc2 = LineCollection(segs[:, :, :2], cmap="viridis", norm=norm, linewidths=1.0)
    lc2.set_array(vmid)
    ax2.add_collection(lc2)
    lo, hi = _bbox(pos)
    _setup_3d(ax3, lo, hi)
    ax3.set_title("3D (robot frame, z down; seen from above)")
    _setup_plan(ax2, lo[:2], hi[:2])
    ax2.set_title("plan view x-y, seen from above")
    k = int(np.nanargmax(speed))
    ax2.plot(pos[k, 0], pos[k, 1], marker="*", color="tab:red", ms=10, ls="none",
             label=f"peak speed {_g(float(speed[k]))} m/s")
    ax2.legend(loc="upper left", fontsize=8)
    cb = fig.colorbar(lc2, ax=[ax3, ax2], shrink=0.8, pad=0.02)
    if cfg.limits.speed_mps is not None:
        cb.ax.axhline(cfg.limits.speed_mps, color="black", ls="--", lw=1.2)
        cb.set_label(f"speed [m/s] (dashed: limit {_g(cfg.limits.speed_mps)} m/s)")
    else:
        cb.set_label("speed [m/s]")
    fig.suptitle(f"Trajectory coloured by speed: {name} ({len(pos)} samples drawn)")
    return _save(fig, path)


# --------------------------------------------------------------------------------------
# plot_main
# --------------------------------------------------------------------------------------

def _is_trajectory(path: str) -> bool:
    """A trajectory written by the tool (.mcap, or .csv whose header starts with t_s)."""
    suf = Path(path).suffix.lower()
    if suf == ".mcap":
        return True
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError as exc:
        raise InputError(f"cannot read input: {exc.strerror}", file=str(path)) from None
    if head.startswith(b"\x89MCAP"):
        return True
    if suf in (".csv", ".txt"):
        for raw in head.splitlines():
            text = raw.decode("utf-8", errors="replace").lstrip("\ufeff").strip()
            if not text or text.startswith("#"):
                continue
            return text.split(",")[0].strip() == "t_s"
    return False


def _grid_dt(t: np.ndarray, cfg: Config) -> float:
    """The sample period of a written trajectory from its first time stamps: the config's
    rate if they follow it, else the file's own (rounded to a rate of 1 µHz)."""
    k = np.arange(len(t), dtype=float)
    cands = [1.0 / cfg.output.rate_hz]
    if len(t) > 1:
        est = (t[-1] - t[0]) / (len(t) - 1)
        if est > 0:
            cands += [1.0 / round(1.0 / est, 6), est]
    for dt in cands:
        if np.all(np.abs(t - t[0] - k * dt) <= 2e-9 + 1e-3 * dt):
            return dt
    return cands[-1]


def _trajectory_series(path: str, cfg: Config, window) -> _Series:
    """Stream a written trajectory (check.py's readers), positions by forward kinematics."""
    from ..check import checker as check

    fmt = check._format_of(path)
    blocks = (check._mcap_blocks(path, cfg.n_cables, check.MCAP_BATCH) if fmt == "mcap"
              else check._csv_blocks(path, cfg.n_cables, check.CSV_CHUNK_BYTES))
    an = cfg.anchors()
    ser = None
    pending: list = []

    def feed(b):
        pos, _ = check.forward_kinematics(b.lengths.T, an)
        ser.feed(b.t, pos, b.gcode_line)

    for blk in blocks:
        if ser is None:
            pending.append(blk)
            t = np.concatenate([b.t for b in pending])
            if len(t) < 64:
                continue
            ser = _Series(_grid_dt(t, cfg), cfg, window)
            for b in pending:
                feed(b)
            pending = []
        else:
            feed(blk)
    if ser is None:
        t = np.concatenate([b.t for b in pending]) if pending else np.zeros(0)
        if not len(t):
            raise InputError("the trajectory has no samples", file=path)
        ser = _Series(_grid_dt(t, cfg), cfg, window)
        for b in pending:
            feed(b)
    ser.finish()
    return ser


def plot_main(input, cfg: Config, outdir, window=None, subpaths=(0,)) -> list[str]:
    """``cdpr-plan plot``: write the figures of ``input`` into ``outdir``; their paths.

    ``input``: a G-code file or an xyz path .csv (planned with its stages kept): writes
    ``stages.png`` (for ``subpaths``), ``timeseries.png`` (restricted to ``window`` (t0,
    t1) s if given), ``path_feature.png`` and ``path_speed.png``. A written trajectory
    (.csv with a ``t_s,...`` header, or .mcap): only ``timeseries.png``, from the
    positions rebuilt from its cable lengths by forward kinematics (what the controller
    will play).
    """
    import matplotlib  # noqa: F401  (fail before planning when it is missing)

    from .. import pipeline

    window = _check_window(window)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    name = str(input)
    if name != "-" and _is_trajectory(name):
        ser = _trajectory_series(name, cfg, window)
        return [_draw_timeseries(ser, cfg, outdir / "timeseries.png", _ts_title(name, ser))]

    data = None
    if name == "-":
        data, name = sys.stdin.buffer.read(), "<stdin>"
    job = pipeline.plan_file(name, cfg, keep_stages=True, jobs=pipeline.default_jobs(), data=data)
    out = [plot_stages(job, list(subpaths) if subpaths else [0], outdir / "stages.png")]
    ser = _Series(1.0 / job.rate_hz, cfg, window)
    coll = _PathSamples(_expected_samples(job))
    for blk in pipeline.iter_samples(job):
        ser.feed(blk.t_s, blk.position_m, blk.gcode_line)
        coll.add(blk.position_m, blk.speed_mps)
    ser.finish()
    out.append(_draw_timeseries(ser, cfg, outdir / "timeseries.png", _ts_title(job.name, ser)))
    out.extend(plot_path(job, cfg, outdir / "path_feature.png", speed_path=outdir / "path_speed.png",
                         samples=coll.result()))
    return out


__all__ = ["plot_main", "plot_stages", "plot_timeseries", "plot_path", "workspace_section",
           "MAX_LINE_POINTS", "TS_BUCKETS"]
