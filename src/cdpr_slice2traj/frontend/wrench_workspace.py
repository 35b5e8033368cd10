"""The wrench-feasible workspace of a robot with N > 3 cables, for the G-code's points.

A point is usable only if some tension in the limits holds the mover at rest there: the
gravity wrench lies strictly inside the zonotope of achievable wrenches (mtts/wrench.py;
its margin is the distance in N/kg from gravity to the zonotope's boundary). A path point
outside cannot be followed at any speed, so it is reported before planning, with its
G-code lines and the cable that the tension distribution at rest loads least (or most).
"""
from __future__ import annotations

import numpy as np

from ..config import Config
from ..errors import WorkspaceError
from ..mtts import wrench
from ..types import Toolpaths
from .segment import robot_to_bed


def wrench_violations(points_m, cfg: Config):
    """(bad (K,) bool, margin (K,) N/kg: > 0 inside, rest tensions (K, N) N/kg)."""
    p = np.ascontiguousarray(points_m, float).reshape(-1, 3)
    ten = wrench.tension_of(cfg)
    an = cfg.anchors()
    margin = wrench.static_margin_npkg(p, an, cfg.gravity_z_mps2, ten.tau_min, ten.tau_max)
    rest, _ = wrench.distribute(p, np.zeros_like(p), an, cfg.gravity_z_mps2, *ten)
    return ~(margin > 0), margin, rest


def check_toolpaths_wrench_workspace(tp: Toolpaths, cfg: Config, name: str = "<gcode>") -> None:
    """Raise :class:`WorkspaceError` naming the G-code lines whose points are outside the
    wrench-feasible workspace (N > 3 cables); the error's ``line`` is the first of them."""
    from .workspace import _fmt_runs, _line_runs

    pts = np.asarray(tp.points_m, float)
    if len(pts) == 0:
        return
    bad, margin, rest = wrench_violations(pts, cfg)
    if not bad.any():
        return
    w = int(np.argmin(margin))
    lo, hi = wrench.tension_of(cfg)[:2]
    slack = np.minimum(rest[w] - lo, hi - rest[w])
    k = int(np.argmin(slack))
    side = "its minimum" if rest[w, k] - lo[k] <= hi[k] - rest[w, k] else "its maximum"
    mass = cfg.robot.mass_kg
    pg = robot_to_bed(pts[w][None], cfg.gcode.bed)[0]
    where = ("the point is in a plane with every anchor" if not np.isfinite(margin[w]) else
             f"gravity is {-margin[w]:.3g} N/kg outside the wrenches the cables can make; "
             f"the nearest tensions hold cable {k + 1} at {side} "
             f"({rest[w, k] * mass:.3g} N)")
    raise WorkspaceError(
        f"{int(bad.sum())} of {len(pts)} path points are outside the wrench-feasible workspace "
        f"(no tensions within the limits hold the mover at rest there): G-code lines "
        f"{_fmt_runs(_line_runs(bad, np.asarray(tp.line)))}; worst at line {int(tp.line[w])}, "
        f"G-code ({pg[0]:.1f}, {pg[1]:.1f}, {pg[2]:.1f}) mm: {where}; move the part "
        f"(gcode.bed.origin_m) towards the middle of the anchors or widen the tension limits",
        file=name, line=int(tp.line[np.flatnonzero(bad)[0]]))


def _section(cfg: Config, z_m: float, h: float) -> str:
    """One horizontal section of the workspace over the anchors' bounding box."""
    an = cfg.anchors()
    xs = np.arange(an[:, 0].min(), an[:, 0].max() + 0.5 * h, h)
    ys = np.arange(an[:, 1].min(), an[:, 1].max() + 0.5 * h, h)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z_m)])
    ten = wrench.tension_of(cfg)
    m = wrench.static_margin_npkg(pts, an, cfg.gravity_z_mps2, ten.tau_min, ten.tau_max)
    inside = m > 0
    if not inside.any():
        return f"  z {z_m:+.3f} m: empty (best margin {np.max(m):.3f} N/kg)"
    q = pts[inside]
    return (f"  z {z_m:+.3f} m: x {q[:, 0].min():+.3f} .. {q[:, 0].max():+.3f} m, "
            f"y {q[:, 1].min():+.3f} .. {q[:, 1].max():+.3f} m, area {inside.sum() * h * h:.3f} m², "
            f"best margin {m.max():.3f} N/kg")


def wrench_preflight_main(cfg: Config, gcode_path=None, stream=None) -> int:
    """check-config for N > 3 cables: the wrench-feasible workspace's sections at the bed
    and above it, and with G-code whether every point of the part is inside (the lines
    outside named). Exit status 0 if it fits (or, without G-code, the bed's section is
    not empty), 1 if not."""
    import sys

    from ..preflight import PRINT_HEIGHTS_M
    from .encoding import read_input
    from .gcode import parse_gcode
    from .segment import segment

    out = stream if stream is not None else sys.stdout
    lo, hi = wrench.tension_of(cfg)[:2]
    up = 1.0 if cfg.robot.frame == "z_up" else -1.0
    z0 = float(cfg.gcode.bed.origin_m[2])
    m = cfg.robot.mass_kg
    bands = (f"{lo[0] * m:g} .. {hi[0] * m:g} N" if np.all(lo == lo[0]) and np.all(hi == hi[0])
             else ", ".join(f"cable {k + 1} {lo[k] * m:g} .. {hi[k] * m:g}" for k in range(len(lo)))
              + " N")
    lines = [f"cdpr-plan pre-flight ({cfg.n_cables} cables, wrench-feasible workspace)",
             f"  tension limits {bands}, frame {cfg.robot.frame}",
             "Sections (robot frame) at the bed and above it:"]
    sec = [_section(cfg, z0 + up * h, 0.01 if h == 0 else 0.02) for h in PRINT_HEIGHTS_M]
    lines += sec
    ok = "empty" not in sec[0]
    if gcode_path is not None:
        data, name = read_input(gcode_path, "G-code")
        moves = parse_gcode(data, name, home_mm=cfg.gcode.home_mm,
                            arc_segment_mm=cfg.planner.segment_length_m * 1000.0)
        tp = segment(moves, cfg, name)
        try:
            check_toolpaths_wrench_workspace(tp, cfg, name)
            pts = np.asarray(tp.points_m, float)
            margin = wrench_violations(pts, cfg)[1] if len(pts) else np.array([np.inf])
            lines.append(f"Part {name}: fits, {len(pts)} points, least margin "
                         f"{margin.min():.3f} N/kg")
        except WorkspaceError as exc:
            lines.append(f"Part {name}: does NOT fit: {exc}")
            ok = False
    print("\n".join(lines), file=out)
    return 0 if ok else 1
