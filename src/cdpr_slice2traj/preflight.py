"""``cdpr-plan check-config``: pre-flight checks of a robot config, and of a part on it.

Without a G-code file: the static tension workspace (paper eq. 22:
every static cable tension strictly inside (tau_min, tau_max)) at the bed's height and at a
few print heights above it: extent, area, tension margin at the section's centre and at
its best point, and the heights at which the workspace exists at all.

With a G-code file: the file is parsed and cut into paths exactly as ``cdpr-plan`` does
(parse, segment, fill smoothing), but the workspace is checked here instead of raising:
the part's extent in the G-code and robot frames, whether every path point (travel
included) is inside the static workspace, the worst tension margin; when it fits, how far
(mm) the whole part could be moved along each G-code axis and still fit (``room_mm``), and
when it does not fit, the smallest translation of the whole part that makes it fit (in the
G-code frame, in mm, and as the new ``gcode.bed.origin_m``), also with the height kept.

Exit status: 0 if the part fits (or, without G-code, the workspace at the bed's height is
not empty), 1 if it does not.
"""
from __future__ import annotations

import math
import sys

import numpy as np

from .config import Config
from .errors import InputError

PRINT_HEIGHTS_M = (0.0, 0.1, 0.2, 0.3, 0.5)   # above the bed, for the workspace sections
SECTION_RESOLUTION_M = 0.01                   # at the bed
SECTION_RESOLUTION_ABOVE_M = 0.02             # the sections above it
SCAN_RESOLUTION_M = 0.05                      # coarse grid of the vertical scan
_LISTED_RUNS = 5                              # G-code line ranges listed


def _bed_point_robot(cfg: Config, height_mm: float) -> np.ndarray:
    from .frontend.segment import bed_to_robot

    return bed_to_robot(np.array([[0.0, 0.0, float(height_mm)]]), cfg.gcode.bed)[0]


def _margins(points_m: np.ndarray, cfg: Config):
    """Least static tension margin per point (N/kg, > 0 inside; -inf where undefined),
    and the cable it belongs to (0-based)."""
    from .frontend.workspace import static_workspace_violations

    an = cfg.anchors()
    lo, hi = cfg.tension_bounds_npkg()
    g = cfg.gravity_z_mps2
    _, cab, ten = static_workspace_violations(points_m, an, lo, hi, g)
    with np.errstate(invalid="ignore"):
        m = np.minimum(ten - lo, hi - ten)
    return np.where(np.isnan(m), -np.inf, m), cab


def _section(cfg: Config, z_m: float, height_m: float, resolution_m: float) -> dict:
    from .frontend.workspace import workspace_extent

    ext = workspace_extent(cfg, z_m, resolution_m)
    ext = dict(ext)
    ext["height_above_bed_m"] = float(height_m)
    if ext["feasible"]:
        ext["width_x_m"] = ext["x_max_m"] - ext["x_min_m"]
        ext["width_y_m"] = ext["y_max_m"] - ext["y_min_m"]
    else:
        ext["width_x_m"] = ext["width_y_m"] = float("nan")
    return ext


def _vertical_scan(cfg: Config) -> dict:
    """Where (in robot z) the static workspace exists, on a coarse grid below the anchors."""
    from .frontend.workspace import workspace_extent

    an = cfg.anchors()
    span = float(np.ptp(an[:, :2], axis=0).max())
    z0 = float(an[:, 2].max())
    zs = z0 + np.linspace(0.02, 2.0, 34) * span
    areas = np.array([workspace_extent(cfg, z, SCAN_RESOLUTION_M)["area_m2"] for z in zs])
    ok = areas > 0
    out = {"z_min_m": float("nan"), "z_max_m": float("nan"), "widest_z_m": float("nan"),
           "widest_area_m2": 0.0, "scanned_to_z_m": float(zs[-1])}
    if ok.any():
        out.update(z_min_m=float(zs[ok].min()), z_max_m=float(zs[ok].max()),
                   widest_z_m=float(zs[int(np.argmax(areas))]), widest_area_m2=float(areas.max()))
    return out


def _gcode_part(cfg: Config, gcode_path: str) -> dict:
    """Parse and segment the G-code; where the part is and whether it fits."""
    from .frontend.encoding import read_input
    from .frontend.gcode import no_motion_text, parse_gcode
    from .frontend.segment import robot_to_bed, robot_to_bed_vector, segment
    from .smooth.fill import smooth_fill
    from .types import TRAVEL
    from .frontend.workspace import fitting_translation

    data, name = read_input(gcode_path, "G-code")
    moves = parse_gcode(data, name, home_mm=cfg.gcode.home_mm,
                        arc_segment_mm=cfg.planner.segment_length_m * 1000.0)
    tp = smooth_fill(segment(moves, cfg, name), cfg)
    pts = np.asarray(tp.points_m, float)
    bed = cfg.gcode.bed
    mass = cfg.robot.mass_kg
    out = {"file": name, "gcode_lines": int(moves.n_lines), "paths": int(tp.n_paths),
           "points": int(len(pts)), "warnings": list(tp.warnings)}
    if len(pts) == 0:
        # what the planner refuses, the pre-flight refuses too
        raise InputError(no_motion_text(moves), file=name)
    off = np.asarray(tp.offsets, np.int64)
    pid = np.repeat(np.arange(tp.n_paths), np.diff(off))
    printed = np.asarray(tp.kind)[pid] != TRAVEL

    def extent(p_robot):
        g = robot_to_bed(p_robot, bed)
        return {"gcode_min_mm": g.min(axis=0).tolist(), "gcode_max_mm": g.max(axis=0).tolist(),
                "robot_min_m": p_robot.min(axis=0).tolist(), "robot_max_m": p_robot.max(axis=0).tolist()}

    out["extent_all"] = extent(pts)
    out["extent_printed"] = extent(pts[printed]) if printed.any() else None
    m, cab = _margins(pts, cfg)
    bad = ~(m > 0)
    w = int(np.argmin(m))
    out.update(fits=bool(not bad.any()), outside_points=int(bad.sum()),
               worst_margin_npkg=float(m[w]), worst_margin_n=float(m[w] * mass),
               worst_cable=int(cab[w]) + 1, worst_line=int(tp.line[w]),
               worst_gcode_mm=robot_to_bed(pts[w][None], bed)[0].tolist(),
               worst_robot_m=pts[w].tolist())
    if not bad.any():
        out["room_mm"] = _room(pts, m, cfg)
    if bad.any():
        from .frontend.workspace import _line_runs

        runs = _line_runs(bad, np.asarray(tp.line))
        out["outside_line_ranges"] = [list(r) for r in runs[:_LISTED_RUNS]]
        out["outside_line_range_count"] = len(runs)
        an = cfg.anchors()
        lo, hi = cfg.tension_bounds_npkg()
        g = cfg.gravity_z_mps2
        for key, vertical in (("move", True), ("move_horizontal", False)):
            t = fitting_translation(pts, an, lo, hi, g, vertical=vertical)
            if t is None:
                out[key] = None
                continue
            d = robot_to_bed_vector(t, bed)
            d = np.where(np.abs(d) < 0.05, 0.0, d)
            new = np.asarray(bed.origin_m, float) + t
            mt, _ = _margins(pts + t, cfg)
            out[key] = {"robot_m": t.tolist(), "gcode_mm": d.tolist(),
                        "distance_mm": float(np.linalg.norm(t) * 1000.0),
                        "new_bed_origin_m": new.tolist(),
                        "margin_after_npkg": float(mt.min())}
    return out


ROOM_DIRECTIONS = (("+x", (1, 0, 0)), ("-x", (-1, 0, 0)), ("+y", (0, 1, 0)), ("-y", (0, -1, 0)),
                   ("+z", (0, 0, 1)))            # G-code frame; +z = up, away from the bed
ROOM_MAX_MM = 10_000.0                          # room is not searched beyond 10 m
ROOM_RESOLUTION_MM = 0.1


def _room(pts: np.ndarray, margin_npkg: np.ndarray, cfg: Config) -> dict:
    """How far (mm) the whole part can be moved along each G-code axis and stay inside the
    static workspace (every path point, travel included): the room it fits with.

    A geometric scan (1 mm .. 10 m, 48 steps) finds the first distance that fails, then
    bisection to 0.1 mm; a workspace hole thinner than a scan step could be missed. The
    search runs on the part's extreme points (many directions) and the points of least
    margin; the distance found is then checked on every point (and searched again on all
    of them if that fails). ``inf`` = more than 10 m."""
    from .frontend.segment import bed_matrix
    from .frontend.workspace import _fibonacci_dirs, _min_margin

    an = cfg.anchors()
    lo, hi = cfg.tension_bounds_npkg()
    g = cfg.gravity_z_mps2
    p = np.ascontiguousarray(pts, float)
    m = margin_npkg
    rep_idx = np.unique(np.concatenate([np.argmax(_fibonacci_dirs(96) @ p.T, axis=1),
                                        np.argsort(m)[:64]]))
    rep = np.ascontiguousarray(p[rep_idx])
    a = bed_matrix(cfg.gcode.bed) / 1000.0            # G-code mm -> robot m
    steps = np.concatenate([[0.0], np.geomspace(1.0, ROOM_MAX_MM, 48)])

    def ok(q, d_mm, u):
        cand = np.ascontiguousarray(np.outer(np.atleast_1d(d_mm), a @ u), float)
        return _min_margin(q, an, cand, lo, hi, g) > 0

    def search(q, u, top):
        s = steps[steps <= top]
        good = ok(q, s, u)
        if good.all():
            return float(s[-1])
        j = int(np.argmin(good))               # first failing step (step 0 = the part fits)
        a_mm, b_mm = float(s[j - 1]), float(s[j])
        while b_mm - a_mm > ROOM_RESOLUTION_MM:
            mid = 0.5 * (a_mm + b_mm)
            if ok(q, mid, u)[0]:
                a_mm = mid
            else:
                b_mm = mid
        return a_mm

    out = {}
    for key, e in ROOM_DIRECTIONS:
        u = np.asarray(e, float)
        d = search(rep, u, ROOM_MAX_MM)
        if d > 0 and not ok(p, d, u)[0]:
            d = search(p, u, d)
        out[key] = math.inf if d >= ROOM_MAX_MM else d
    return out


def _room_text(room: dict) -> str:
    return ", ".join(f"{k} {'> 10 m' if math.isinf(v) else f'{v:.1f} mm'}" for k, v in room.items())


def preflight_report(cfg: Config, gcode_path=None) -> dict:
    """The pre-flight figures as a dict (see the module docstring).

    Keys: ``tension_bounds_npkg``, ``mass_kg``, ``bed_origin_m``, ``bed_z_m``,
    ``sections`` (one :func:`workspace.workspace_extent` dict per print height, plus
    ``height_above_bed_m``, ``width_x_m``, ``width_y_m``), ``vertical`` (z range where the
    workspace exists and its widest section), ``workspace_ok`` (the section at the bed is
    not empty), and with G-code ``part`` (extents, ``fits``, worst margin, ``room_mm`` when
    it fits, ``move`` and ``move_horizontal`` translations when it does not fit), and ``ok``
    (the exit verdict).
    """
    lo, hi = cfg.tension_bounds_npkg()
    bed = cfg.gcode.bed
    sections = []
    for h in PRINT_HEIGHTS_M:
        z = float(_bed_point_robot(cfg, h * 1000.0)[2])
        sections.append(_section(cfg, z, h, SECTION_RESOLUTION_M if h == 0 else
                                 SECTION_RESOLUTION_ABOVE_M))
    rep = {"tension_bounds_npkg": (lo, hi), "mass_kg": cfg.robot.mass_kg,
           "bed_origin_m": tuple(float(v) for v in bed.origin_m),
           "bed_z_m": float(bed.origin_m[2]), "sections": sections,
           "vertical": _vertical_scan(cfg), "workspace_ok": bool(sections[0]["feasible"])}
    if gcode_path is not None:
        rep["part"] = _gcode_part(cfg, gcode_path)
        rep["ok"] = bool(rep["part"]["fits"])
    else:
        rep["ok"] = rep["workspace_ok"]
    return rep


# --------------------------------------------------------------------------------------
# text
# --------------------------------------------------------------------------------------

def _v(x, fmt="{:+.4f}") -> str:
    return "(" + ", ".join(fmt.format(float(c)) for c in x) + ")"


def format_report(rep: dict) -> str:
    lo, hi = rep["tension_bounds_npkg"]
    mass = rep["mass_kg"]
    lim = f"{lo:g} .. {hi:g} N/kg" if math.isfinite(hi) else f"above {lo:g} N/kg"
    lines = [
        "cdpr-plan pre-flight",
        f"  static tension    {lim} ({lo * mass:g} .. {hi * mass:g} N with {mass:g} kg)",
        f"  bed origin        {_v(rep['bed_origin_m'])} m (robot frame, z down)",
        "",
        "Static workspace sections (robot frame, x/y extent of the feasible points):",
        "  above bed    z [m]   x range [m]         y range [m]         size [m]      "
        "area [m²]  margin centre / best [N/kg]",
    ]
    for s in rep["sections"]:
        h = s["height_above_bed_m"]
        if not s["feasible"]:
            lines.append(f"  {h * 1000:6.0f} mm  {s['z_m']:6.3f}   (empty: no point holds static "
                         f"tensions inside the limits; best margin {s['margin_best_npkg']:.3f} N/kg)")
            continue
        lines.append(
            f"  {h * 1000:6.0f} mm  {s['z_m']:6.3f}   {s['x_min_m']:+.3f} .. {s['x_max_m']:+.3f}   "
            f"{s['y_min_m']:+.3f} .. {s['y_max_m']:+.3f}   {s['width_x_m']:.2f} x {s['width_y_m']:.2f}"
            f"   {s['area_m2']:7.3f}   {s['margin_centre_npkg']:.3f} / {s['margin_best_npkg']:.3f}")
    s0 = rep["sections"][0]
    if s0["feasible"]:
        c, b = s0["centre_m"], s0["best_m"]
        lines.append(f"  at the bed: centre ({c[0]:+.3f}, {c[1]:+.3f}) m, static tensions "
                     + ", ".join(f"{t:.3f}" for t in s0["tension_centre_npkg"])
                     + f" N/kg; best point ({b[0]:+.3f}, {b[1]:+.3f}) m, margin "
                     f"{s0['margin_best_npkg']:.3f} N/kg ({s0['margin_best_npkg'] * mass:.3f} N)")
    vz = rep["vertical"]
    if math.isfinite(vz["z_min_m"]):
        below = (f"beyond {vz['z_max_m']:.1f} m (the end of the scan)"
                 if vz["z_max_m"] >= vz["scanned_to_z_m"] else f"{vz['z_max_m']:.2f} m")
        lines.append(f"  the workspace exists from z = {vz['z_min_m']:.2f} m down to {below}; "
                     f"widest section at z = {vz['widest_z_m']:.2f} m ({vz['widest_area_m2']:.2f} m², "
                     f"{SCAN_RESOLUTION_M * 100:.0f} cm grid)")
    else:
        lines.append("  the static workspace is EMPTY at every height scanned: the tension "
                     "limits cannot hold the end-effector anywhere")
    if not s0["feasible"]:
        fix = (f"put the bed between z = {vz['z_min_m']:.2f} and {vz['z_max_m']:.2f} m "
               f"(gcode.bed.origin_m)" if math.isfinite(vz["z_min_m"]) else
               "widen the tension limits or move the anchors")
        lines.append(f"  WARNING: no static workspace at the bed's height: nothing can be printed "
                     f"there; {fix}")

    part = rep.get("part")
    if part is not None:
        lines += ["", f"Part: {part['file']} ({part['gcode_lines']} lines, {part['paths']} paths, "
                      f"{part['points']} path points)"]
        for key, what in (("extent_printed", "printed"), ("extent_all", "all motion")):
            e = part.get(key)
            if e is None:
                continue
            lines.append(f"  {what + ' extent':<22} G-code {_v(e['gcode_min_mm'], '{:.1f}')} .. "
                         f"{_v(e['gcode_max_mm'], '{:.1f}')} mm")
            lines.append(f"  {'':<22} robot  {_v(e['robot_min_m'])} .. {_v(e['robot_max_m'])} m")
        wm = part["worst_margin_npkg"]
        wm_txt = (f"{wm:.3f} N/kg ({part['worst_margin_n']:.3f} N)" if math.isfinite(wm)
                  else "undefined (a point level with the anchors)")
        lines.append(f"  worst static margin    {wm_txt}, cable {part['worst_cable']} at line "
                     f"{part['worst_line']}, G-code {_v(part['worst_gcode_mm'], '{:.1f}')} mm")
        if part["fits"]:
            lines.append("  FITS: every path point (travel included) is inside the static workspace")
            room = part.get("room_mm")
            if room:
                lines.append(f"  room to move the part  {_room_text(room)} (G-code frame, +z up; "
                             f"how far it can go and still fit)")
        else:
            rr = part["outside_line_ranges"]
            more = part["outside_line_range_count"] - len(rr)
            shown = ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in rr) + (
                f" and {more} more ranges" if more > 0 else "")
            lines.append(f"  DOES NOT FIT: {part['outside_points']} of {part['points']} path points "
                         f"are outside the static workspace (lines {shown})")
            mv = part.get("move")
            if mv is None:
                lines.append("  no translation of the part fits it in the workspace (the part is "
                             "larger than the workspace at these tension limits)")
            else:
                lines.append(f"  move the part by       {_v(mv['gcode_mm'], '{:+.1f}')} mm in the "
                             f"G-code frame ({mv['distance_mm']:.1f} mm)")
                lines.append(f"  i.e. set               gcode.bed.origin_m: "
                             f"[{', '.join(f'{v:.4f}' for v in mv['new_bed_origin_m'])}]")
                mh = part.get("move_horizontal")
                if mh is None:
                    lines.append("  keeping its height:    no horizontal move alone fits it")
                elif np.linalg.norm(np.subtract(mh["robot_m"], mv["robot_m"])) > 1e-4:
                    lines.append(f"  keeping its height:    {_v(mh['gcode_mm'], '{:+.1f}')} mm -> "
                                 f"gcode.bed.origin_m: "
                                 f"[{', '.join(f'{v:.4f}' for v in mh['new_bed_origin_m'])}]")
        for w in part["warnings"][:5]:
            lines.append(f"  note: {w}")
    lines += ["", "verdict: " + ("OK" if rep["ok"] else "NOT OK")
              + (" (the part fits)" if part is not None and rep["ok"] else
                 " (the part does not fit)" if part is not None else
                 " (the workspace at the bed is not empty)" if rep["ok"] else
                 " (no workspace at the bed)")]
    return "\n".join(lines)


def preflight_main(cfg: Config, gcode_path=None, stream=None) -> int:
    """Print the pre-flight report; exit status 0 if OK (the part fits, or without G-code
    the workspace at the bed is not empty), 1 if not; a bed where nothing can be held is
    a config error (frontend/bed_check.py)."""
    from .frontend.bed_check import check_bed_workspace

    check_bed_workspace(cfg)
    if cfg.n_cables != 3:
        from .frontend.wrench_workspace import wrench_preflight_main
        return wrench_preflight_main(cfg, gcode_path, stream)
    rep = preflight_report(cfg, gcode_path)
    print(format_report(rep), file=stream if stream is not None else sys.stdout)
    return 0 if rep["ok"] else 1


__all__ = ["preflight_report", "preflight_main", "format_report", "PRINT_HEIGHTS_M"]
