"""``path_feature.png`` (the path in 3D and in plan view coloured by feature, with the static
workspace boundary at the print's median height) and ``path_speed.png`` (the samples
coloured by speed).

Views: in the z-down frame (the paper's) the 3D axes invert y and z (a rotation by 180°
about x, so the print is upright and not mirrored) and the plan view inverts y: both show
the print as seen from above, the way a slicer shows the G-code (with ``flip_z`` and no bed
rotation the G-code's x and y point right and up on the page). In the z-up frame
(Hangprinter) the axes are drawn as they are, which is already that view. Path lines are thinned by a stride
to at most ``MAX_LINE_POINTS`` points each.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..check.kinematics import tension_margins
from ..config import Config
from ..errors import InputError
from ..types import BOUNDARY, FILL, TRAVEL, Toolpaths
from .canvas import FEATURE_STYLES, MAX_LINE_POINTS, g4, new_figure, save_png

_ZOOM_FRACTION = 0.02         # plan view zooms on parts smaller than this share of the section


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
    robot height ``z_m``: (xs (n,), ys (n,), margin (n, n) indexed [y, x]). The margin is
    the checker's (``check.kinematics.tension_margins`` at rest, each cable's band)."""
    an = cfg.anchors()
    lo, hi = cfg.cable_tension_bounds_npkg()
    xs = np.linspace(an[:, 0].min(), an[:, 0].max(), n)
    ys = np.linspace(an[:, 1].min(), an[:, 1].max(), n)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, float(z_m))])
    m, _ = tension_margins(pts, np.zeros_like(pts), an, cfg.gravity_z_mps2, lo, hi)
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


def _setup_3d(ax, lo, hi, z_up: bool):
    """Equal scale box around lo..hi, seen from above and upright: y and z inverted in the
    z-down frame, as they are in the z-up one."""
    span = np.maximum(hi - lo, 0.0)
    big = float(span.max()) or 1.0
    span = np.maximum(span, 0.15 * big)          # flat prints: some depth to see
    mid = 0.5 * (lo + hi)
    pad = 0.04 * big
    ax.set_xlim(mid[0] - span[0] / 2 - pad, mid[0] + span[0] / 2 + pad)
    ylim = (mid[1] + span[1] / 2 + pad, mid[1] - span[1] / 2 - pad)
    zlim = (mid[2] + span[2] / 2 + pad, mid[2] - span[2] / 2 - pad)
    ax.set_ylim(*(ylim[::-1] if z_up else ylim))
    ax.set_zlim(*(zlim[::-1] if z_up else zlim))
    ax.set_box_aspect(tuple(span + 2 * pad), zoom=0.85)
    _few_ticks(ax, ax.xaxis, ax.yaxis)
    _few_ticks(ax, ax.zaxis, nbins=3)
    ax.set_xlabel("x [m]", labelpad=8)
    ax.set_ylabel("y [m]", labelpad=8)
    ax.set_zlabel("z (up) [m]" if z_up else "z (down) [m]", labelpad=8)


def _frame_title(cfg: Config) -> str:
    return f"3D (robot frame, z {'up' if cfg.robot.frame == 'z_up' else 'down'}; seen from above)"


def _setup_plan(ax, lo, hi, z_up: bool, pad_frac=0.06):
    span = max(float(hi[0] - lo[0]), float(hi[1] - lo[1]), 1e-6)
    pad = pad_frac * span
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    if z_up:
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    else:
        ax.set_ylim(hi[1] + pad, lo[1] - pad)      # y inverted: seen from above
    ax.set_aspect("equal", adjustable="box")
    _few_ticks(ax, ax.xaxis, ax.yaxis)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]" if z_up else "y [m] (inverted)")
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
    lim = f"{g4(lo_t)}..{g4(hi_t)} N/kg" if math.isfinite(hi_t) else f"> {g4(lo_t)} N/kg"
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
    fig = new_figure((15, 6.8))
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
    _setup_3d(ax3, lo, hi, cfg.robot.frame == "z_up")
    ax3.set_title(_frame_title(cfg))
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
    _setup_plan(ax2, plo, phi, cfg.robot.frame == "z_up", pad_frac=0.25 if zoomed else 0.06)
    handles, labels = ax2.get_legend_handles_labels()
    if handle is not None:
        handles.append(handle)
        labels.append(handle.get_label())
    ax2.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
               frameon=False)
    ax2.set_title("plan view x-y, seen from above")
    fig.suptitle(f"Path by feature: {name}")
    return save_png(fig, path)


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
    ylim = (max(box[1][1], hi[1]) + pad, min(box[0][1], lo[1]) - pad)
    ins.set_ylim(*(ylim[::-1] if cfg.robot.frame == "z_up" else ylim))   # as the plan view

    ins.set_aspect("equal", adjustable="box")
    ins.set_title("part (red) in the workspace", fontsize=7)
    ins.tick_params(labelsize=6)


def _collect_path_samples(job, blocks=None):
    from .. import pipeline

    coll = PathSamples(expected_samples(job))
    for blk in (blocks if blocks is not None else pipeline.iter_samples(job)):
        coll.add(blk.position_m, blk.speed_mps)
    return coll.result()


def expected_samples(job) -> int:
    return max(1, int(round(job.duration_s * job.rate_hz)) + 1)


class PathSamples:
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
    fig = new_figure((15, 6.8))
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
    _setup_3d(ax3, lo, hi, cfg.robot.frame == "z_up")
    ax3.set_title(_frame_title(cfg))
    _setup_plan(ax2, lo[:2], hi[:2], cfg.robot.frame == "z_up")

    ax2.set_title("plan view x-y, seen from above")
    k = int(np.nanargmax(speed))
    ax2.plot(pos[k, 0], pos[k, 1], marker="*", color="tab:red", ms=10, ls="none",
             label=f"peak speed {g4(float(speed[k]))} m/s")
    ax2.legend(loc="upper left", fontsize=8)
    cb = fig.colorbar(lc2, ax=[ax3, ax2], shrink=0.8, pad=0.02)
    if cfg.limits.speed_mps is not None:
        cb.ax.axhline(cfg.limits.speed_mps, color="black", ls="--", lw=1.2)
        cb.set_label(f"speed [m/s] (dashed: limit {g4(cfg.limits.speed_mps)} m/s)")
    else:
        cb.set_label("speed [m/s]")
    fig.suptitle(f"Trajectory coloured by speed: {name} ({len(pos)} samples drawn)")
    return save_png(fig, path)


