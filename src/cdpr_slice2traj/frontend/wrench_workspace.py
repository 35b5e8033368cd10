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
