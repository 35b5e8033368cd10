"""Static workspace: violations, the WorkspaceError message, the fitting move, sections."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cdpr_slice2traj.config import load_config_text
from cdpr_slice2traj.errors import WorkspaceError
from cdpr_slice2traj.mtts.kinematics import static_tensions_npkg
from cdpr_slice2traj.frontend.segment import bed_to_robot, robot_to_bed_vector
from cdpr_slice2traj.types import BOUNDARY, TRAVEL, Toolpaths
from cdpr_slice2traj.frontend.workspace import (_margins, check_toolpaths_workspace, fitting_translation,
                                       static_workspace_violations, workspace_extent)

CFG_TEXT = """
robot:
  anchors_m: [[5.0655, -1.9978, -0.0652], [-5.1958, -2.3085, -0.0096], [0.1302, 4.3064, 0.0747]]
  mass_kg: 2.0
limits: {tension_min_n: 4.0, tension_max_n: 16.0}
gcode:
  bed: {origin_m: [-0.1, -0.1, 5.0], rotation_deg: 30.0, flip_z: true}
"""
CFG = load_config_text(CFG_TEXT)       # 2..8 N/kg with a 2 kg end-effector
A = CFG.anchors()
LO, HI = CFG.tension_bounds_npkg()


def tp_of(points, lines=None, kinds=None, offsets=None):
    p = np.asarray(points, float)
    n = len(p)
    off = np.array([0, n] if offsets is None else offsets, np.int64)
    kinds = [BOUNDARY] * (len(off) - 1) if kinds is None else kinds
    line = np.arange(1, n + 1) if lines is None else np.asarray(lines)
    return Toolpaths(p, off, np.array(kinds, np.int8), np.zeros(n), line.astype(np.int64),
                     np.full(n, np.inf), np.zeros(n, bool))


def test_violations_match_the_static_tensions():
    pts = np.array([[0.0, 0.0, 5.0], [0.0, 0.3, 4.5], [6.0, 0.0, 5.0], [0.0, 0.0, 0.3], [0, 0, 40.0]])
    bad, cable, ten = static_workspace_violations(pts, A, LO, HI, 9.81)
    f = static_tensions_npkg(pts, A, 9.81)
    inside = np.all((f > LO) & (f < HI), axis=1)
    assert bad.tolist() == (~inside).tolist() == [False, False, True, True, False]
    assert np.allclose(ten, f[np.arange(len(pts)), cable])
    margin = np.minimum(f - LO, HI - f)
    assert cable.tolist() == np.argmin(margin, axis=1).tolist()


def test_bounds_are_strict():
    p = np.array([[0.2, -0.1, 5.0]])
    f = static_tensions_npkg(p, A)[0]
    assert not static_workspace_violations(p, A, f.min() - 1e-9, f.max() + 1e-9)[0][0]
    assert static_workspace_violations(p, A, f.min(), f.max() + 1)[0][0]
    assert static_workspace_violations(p, A, f.min() - 1, f.max())[0][0]


def test_a_print_inside_passes():
    pts = bed_to_robot(np.array([[0, 0, 0], [200, 0, 0.2], [200, 200, 0.2], [0, 200, 50]]), CFG.gcode.bed)
    assert check_toolpaths_workspace(tp_of(pts), CFG, "ok.gcode") is None


def test_a_point_outside_raises_naming_line_cable_tension_and_the_move():
    inside = bed_to_robot(np.array([[x, 0.0, 0.2] for x in range(0, 200, 10)]), CFG.gcode.bed)
    far = np.array([[3.8, 0.1, 5.0], [3.9, 0.1, 5.0]])           # beyond the workspace's side
    pts = np.vstack([inside, far])
    lines = np.concatenate([np.arange(100, 100 + len(inside)), [410, 411]])
    tp = tp_of(pts, lines, kinds=[TRAVEL, BOUNDARY], offsets=[0, len(inside), len(pts)])
    with pytest.raises(WorkspaceError) as ei:
        check_toolpaths_workspace(tp, CFG, "part.gcode")
    err = ei.value
    msg = str(err)
    bad, cable, ten = static_workspace_violations(pts, A, LO, HI, 9.81)
    worst = int(np.flatnonzero(bad)[np.argmin(ten[bad])])      # both fail low; the lowest is worst
    assert err.file == "part.gcode" and err.line == 410 and msg.startswith("part.gcode:410: ")
    assert "2 of 22 path points" in msg
    assert "G-code lines 410-411" in msg
    assert f"cable {cable[worst] + 1} needs {ten[worst] * 2.0:.3g} N ({ten[worst]:.3g} N/kg)" in msg
    assert "below the minimum" in msg
    assert "move the part by (" in msg and "mm in the G-code frame" in msg
    assert "gcode.bed.origin_m += (" in msg
    assert err.exit_code == 4


def test_line_ranges_in_the_message():
    good = [0.0, 0.0, 5.0]
    bad_p = [6.0, 0.0, 5.0]
    pts = [good] * 3 + [bad_p] * 61 + [good] * 2 + [bad_p] + [good]
    lines = [1, 2, 3] + list(range(120, 181)) + [300, 301, 410, 411]
    with pytest.raises(WorkspaceError) as ei:
        check_toolpaths_workspace(tp_of(pts, lines), CFG, "x.gcode")
    assert "G-code lines 120-180, 410;" in str(ei.value)


def test_suggested_translation_fits_and_is_about_the_smallest():
    sq = np.array([[x, y, 5.0] for x in (3.3, 3.5) for y in (0.0, 0.2)])
    sq = np.vstack([sq, sq + [0, 0, -0.05]])
    assert _margins(sq, A, LO, HI, 9.81).min() <= 0
    t = fitting_translation(sq, A, LO, HI, 9.81)
    assert t is not None
    assert _margins(sq + t, A, LO, HI, 9.81).min() > 0
    # brute force on a 2 cm grid: nothing much shorter fits
    ax = np.arange(-1.5, 0.3001, 0.02), np.arange(-1.0, 1.0001, 0.02), np.arange(-1.0, 1.0001, 0.05)
    grid = np.stack(np.meshgrid(*ax, indexing="ij"), axis=-1).reshape(-1, 3)
    ok = np.ones(len(grid), bool)
    for p in sq:
        ok &= _margins(p + grid, A, LO, HI, 9.81) > 0
    best = np.linalg.norm(grid[ok], axis=1).min()
    assert np.linalg.norm(t) <= best + 1e-9
    assert np.linalg.norm(t) >= best - 0.05


def test_message_translation_is_in_the_gcode_frame():
    bed = CFG.gcode.bed
    part_mm = np.array([[x, y, 0.2] for x in (0.0, 100.0) for y in (0.0, 100.0)])
    shifted = dataclasses.replace(bed, origin_m=(3.4, 0.0, 5.0))
    cfg = dataclasses.replace(CFG, gcode=dataclasses.replace(CFG.gcode, bed=shifted))
    pts = bed_to_robot(part_mm, shifted)
    with pytest.raises(WorkspaceError) as ei:
        check_toolpaths_workspace(tp_of(pts), cfg, "p.gcode")
    msg = str(ei.value)
    t = fitting_translation(pts, A, LO, HI, 9.81)
    d = robot_to_bed_vector(t, shifted)
    assert f"move the part by ({d[0]:+.1f}, {d[1]:+.1f}, {d[2]:+.1f}) mm" in msg
    # moving the G-code by d (mm) is the same as moving the origin by t (m)
    assert np.allclose(bed_to_robot(part_mm + d, shifted), pts + t)


def test_a_part_larger_than_the_workspace_cannot_be_moved_in():
    pts = np.array([[-3.0, 0.0, 5.0], [3.0, 0.0, 5.0], [0.0, -1.4, 5.0], [0.0, 2.7, 5.0], [0, 0, 5.0]])
    pts = np.vstack([pts, pts * [1.0, 1.0, 1.0] + [0.0, 0.0, 0.4]])
    assert fitting_translation(pts, A, LO, HI, 9.81) is None
    with pytest.raises(WorkspaceError, match="no translation of the part fits"):
        check_toolpaths_workspace(tp_of(pts), CFG, "big.gcode")


def test_workspace_extent_sections():
    sec = workspace_extent(CFG, 5.0, resolution_m=0.05)
    assert sec["feasible"]
    assert sec["x_min_m"] < -1.0 < 1.0 < sec["x_max_m"] and sec["y_min_m"] < -1.0 < 1.0 < sec["y_max_m"]
    assert sec["area_m2"] > 4.0                                # at least the paper's 2 m x 2 m
    assert sec["margin_centre_npkg"] > 0 and sec["margin_best_npkg"] >= sec["margin_centre_npkg"] - 1e-9
    c = np.array(sec["centre_m"])
    assert np.allclose(static_tensions_npkg(c[None], A)[0], sec["tension_centre_npkg"])
    high = workspace_extent(CFG, 0.5, resolution_m=0.05)
    assert not high["feasible"] and high["area_m2"] == 0.0 and math.isnan(high["x_min_m"])
    deep = workspace_extent(CFG, 20.0, resolution_m=0.05)
    assert 0 < deep["area_m2"] < sec["area_m2"]


def test_no_points_no_error():
    empty = Toolpaths(np.zeros((0, 3)), np.zeros(1, np.int64), np.zeros(0, np.int8), np.zeros(0),
                      np.zeros(0, np.int64), np.zeros(0), np.zeros(0, bool))
    assert check_toolpaths_workspace(empty, CFG) is None
    assert static_workspace_violations(np.zeros((0, 3)), A, LO, HI)[0].shape == (0,)
