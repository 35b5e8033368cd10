"""``timeseries.png``: speed, total and tangential acceleration, tangential jerk and the cable
tensions (N) against time, with the config's limits as dashed lines (the paper's Fig. 12).
Every curve is what ``cdpr-plan check`` reads from the samples (``check.readings``, through
:class:`~.series.Series`), the machine at rest before the first and after the last sample."""
from __future__ import annotations

import math

import numpy as np

from ..config import Config
from ..errors import InputError
from .canvas import LIMIT_STYLE, g4, limit_line, new_figure, save_png
from .series import Series

_BLOCK = 1 << 18              # samples per block when arrays are fed in memory


def draw_timeseries(ser: Series, cfg: Config, path, title: str) -> str:
    if ser.kept == 0:
        w = ser.window
        raise InputError(f"no samples in the time window {w[0]:g}..{w[1]:g} s; the trajectory "
                         f"runs from {ser.t_first:g} to {ser.t_last:g} s")
    lim = cfg.limits
    fig = new_figure((13, 11))
    axs = fig.subplots(4, 1, sharex=True)

    ax = axs[0]
    t, v = ser.line("speed")
    e = ser.ext["speed"]
    ax.plot(t, v, color="tab:blue", lw=1.0, label=f"speed (max {g4(e.hi[0])} m/s at {ser.where(e.hi)})")
    limit_line(ax, lim.speed_mps, f"speed limit {g4(lim.speed_mps or 0)} m/s")
    ax.set_ylabel("speed [m/s]")
    ax.set_title("speed |v|")

    ax = axs[1]
    t, v = ser.line("accel")
    e = ser.ext["accel"]
    ax.plot(t, v, color="tab:red", lw=1.0, label=f"total |a| (max {g4(e.hi[0])} m/s² at {ser.where(e.hi)})")
    t, v = ser.line("accel_t")
    e = ser.ext["accel_t"]
    ax.plot(t, v, color="tab:green", lw=0.9,
            label=f"tangential v·a/|v| ({g4(e.lo[0])} .. {g4(e.hi[0])} m/s²)")
    if lim.accel_mps2 is not None:
        limit_line(ax, lim.accel_mps2, f"acceleration limit ±{g4(lim.accel_mps2)} m/s²")
        ax.axhline(-lim.accel_mps2, **LIMIT_STYLE)
    ax.axhline(0.0, color="0.8", lw=0.6, zorder=0)
    ax.set_ylabel("acceleration [m/s²]")
    ax.set_title("total and tangential acceleration")

    ax = axs[2]
    t, v = ser.line("jerk_t")
    e = ser.ext["jerk_t"]
    ax.plot(t, v, color="tab:purple", lw=0.8,
            label=f"tangential jerk ({g4(e.lo[0])} .. {g4(e.hi[0])} m/s³)")
    if lim.tangential_jerk_mps3 is not None:
        j = lim.tangential_jerk_mps3
        limit_line(ax, j, f"tangential jerk limit ±{g4(j)} m/s³")
        ax.axhline(-j, **LIMIT_STYLE)
    ax.axhline(0.0, color="0.8", lw=0.6, zorder=0)
    ax.set_ylabel("jerk [m/s³]")
    ax.set_title(f"tangential jerk d³s/dt³ (as cdpr-plan check reads it: stride {ser.h} sample{'s' if ser.h > 1 else ''}, |p'''| below 1 mm/s)")

    _draw_tensions(axs[3], ser, cfg)

    for ax in axs:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    if ser.window is not None:
        axs[-1].set_xlim(max(ser.window[0], ser.t_first), min(ser.window[1], ser.t_last))
    else:
        axs[-1].set_xlim(ser.t_first, ser.t_last if ser.t_last > ser.t_first else ser.t_first + ser.dt)
    fig.suptitle(title)
    return save_png(fig, path)


def _draw_tensions(ax, ser: Series, cfg: Config) -> None:
    """Each cable's tension and its band (one pair of lines when the bands are common); more
    than three cables without written tensions: the best tension margin and its zero."""
    mass = cfg.robot.mass_kg
    ax.set_xlabel("t [s]")
    if "tension_margin" in ser.names:
        t, v = ser.line("tension_margin")
        e = ser.ext["tension_margin"]
        ax.plot(t, v, lw=1.0, color="C0", label=f"best tension margin (min {g4(e.lo[0])} N at "
                                                f"{ser.where(e.lo)})")
        ax.axhline(0.0, label="a band's edge (0 N)", **LIMIT_STYLE)
        ax.set_ylabel("margin [N]")
        ax.set_title(f"tension margin over {ser.n_cables} cables: the most central tensions "
                     f"that hold the motion (mass {g4(mass)} kg)")
        return
    lo_k, hi_k = ser.bands
    common = np.all(lo_k == lo_k[0]) and np.all(hi_k == hi_k[0])
    for k in range(ser.n_cables):
        name = f"tension{k + 1}"
        t, v = ser.line(name)
        e = ser.ext[name]
        ax.plot(t, v, lw=1.0, color=f"C{k}",
                label=f"cable {k + 1} (min {g4(e.lo[0])} N at {ser.where(e.lo)}; "
                      f"max {g4(e.hi[0])} N)")
        if not common:
            style = dict(LIMIT_STYLE, color=f"C{k}")
            ax.axhline(lo_k[k] * mass, label=f"cable {k + 1} band {g4(lo_k[k] * mass)} .. "
                                             f"{g4(hi_k[k] * mass)} N", **style)
            if np.isfinite(hi_k[k]):
                ax.axhline(hi_k[k] * mass, **style)
    if common:
        lo, hi = float(lo_k[0]), float(hi_k[0])
        limit_line(ax, lo * mass if lo > 0 else None, f"tension min {g4(lo * mass)} N")
        if lo <= 0:
            ax.axhline(0.0, label="slack (0 N)", **LIMIT_STYLE)
        limit_line(ax, hi * mass, f"tension max {g4(hi * mass)} N")
    ax.set_ylabel("tension [N]")
    src = "written with the samples" if ser.written else "from the motion"
    ax.set_title(f"cable tensions, {src} (mass {g4(mass)} kg)")


def ts_title(name, ser: Series) -> str:
    rate = 1.0 / ser.dt
    txt = (f"{name}: {ser.t_last - ser.t_first:.3f} s, {ser.count} samples at {rate:g} Hz "
           f"(finite differences of positions)")
    if ser.window is not None:
        txt += f"; window {ser.window[0]:g} .. {ser.window[1]:g} s"
    return txt


def check_window(window):
    if window is None:
        return None
    t0, t1 = (float(window[0]), float(window[1]))
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
        raise InputError(f"time window must be START < END, got {t0:g} {t1:g}")
    return t0, t1


def plot_timeseries(t, position_m, cfg: Config, path, window=None, gcode_line=None,
                    title: str | None = None, tension_n=None) -> str:
    """Speed, accelerations, tangential jerk and cable tensions against time (Fig. 12).

    ``t`` (K,) s on a uniform grid, ``position_m`` (K, 3) robot frame; ``window`` (t0, t1)
    restricts the time range drawn (the differences still use the neighbouring samples);
    ``gcode_line`` (K,) names the G-code line of each peak in the legends; ``tension_n``
    (K, N) the written tensions (drawn for more than three cables). Returns ``path``.
    """
    t = np.asarray(t, float).reshape(-1)
    p = np.asarray(position_m, float).reshape(-1, 3)
    if len(t) == 0:
        raise InputError("no samples to plot")
    dt = (t[-1] - t[0]) / (len(t) - 1) if len(t) > 1 else 1.0 / cfg.output.rate_hz
    written = tension_n is not None and cfg.n_cables > 3
    ser = Series(dt, cfg, check_window(window), written_tensions=written)
    for a in range(0, len(t), _BLOCK):
        b = a + _BLOCK
        ser.feed(t[a:b], p[a:b], None if gcode_line is None else gcode_line[a:b],
                 tension_n[a:b] if written else None)

    ser.finish()
    return draw_timeseries(ser, cfg, path, title or ts_title("trajectory", ser))


