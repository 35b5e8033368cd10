"""The G-code front end as the planner sees it: parse -> segment -> smooth -> workspace
(``pipeline.toolpaths_from_gcode``), and through ``cdpr-plan`` for what a user sees.

One test per item of the front end's promise: the slicer dialects' feature tags with the
default feature map (PrusaSlicer / SuperSlicer / Orca ``;TYPE:``, Cura ``;TYPE:WALL-OUTER``,
Simplify3D ``; feature ...``, Slic3r 1.3 trailing ``; perimeter``), unknown and missing tags,
E-only moves as dwells, the feedrate modes, G28 to the configured home, spiral vase, Cura
files without G21/G90, other commands as counted events, G18/G19 refused, and files with no
motion at all. The parser's own details are in test_gcode.py.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cdpr_slice2traj import pipeline
from cdpr_slice2traj.cli import main
from cdpr_slice2traj.config import DEFAULT_FEATURES, load_config
from cdpr_slice2traj.errors import GcodeError, InputError
from cdpr_slice2traj.frontend.segment import robot_to_bed
from cdpr_slice2traj.types import BOUNDARY, FILL, TRAVEL

ROOT = Path(__file__).resolve().parents[2]
CFG_PATH = ROOT / "configs" / "laval-3dof.yaml"
CFG = load_config(CFG_PATH)


def front(text: str, cfg=CFG, name="t.gcode"):
    tp, info = pipeline.toolpaths_from_gcode(text.encode(), cfg, name)
    return tp, info


def with_gcode(cfg=CFG, **kw):
    return dataclasses.replace(cfg, gcode=dataclasses.replace(cfg.gcode, **kw))


def kind_by_line(tp) -> dict[int, int]:
    """G-code line -> kind of the path its move belongs to (the moves, not path heads)."""
    out = {}
    for p in range(tp.n_paths):
        a, b = int(tp.offsets[p]), int(tp.offsets[p + 1])
        for ln in tp.line[a + 1:b]:
            out[int(ln)] = int(tp.kind[p])
    return out


def tagged_program(tags, style: str) -> tuple[str, dict[int, str]]:
    """One extruding move per tag; returns the text and line -> tag of each move."""
    lines = ["G28", "G90", "M83", "G1 Z0.2 F3000", "G1 X10 Y10 F6000"]
    where = {}
    x = 10.0
    for tag in tags:
        x += 5.0
        if style == "type":
            lines.append(f";TYPE:{tag}")
            lines.append(f"G1 X{x:g} Y10 E0.5 F1800")
        elif style == "s3d":
            lines.append(f"; feature {tag}")
            lines.append(f"G1 X{x:g} Y10 E0.5 F1800")
        else:                                     # Slic3r 1.3: trailing comment on the move
            lines.append(f"G1 X{x:g} Y10 E0.5 F1800 ; {tag}")
        where[len(lines)] = tag
    return "\n".join(lines) + "\n", where


DIALECTS = {
    "prusaslicer": ("type", ["External perimeter", "Perimeter", "Overhang perimeter",
                             "Internal infill", "Solid infill", "Top solid infill",
                             "Bridge infill", "Gap fill", "Skirt/Brim", "Support material",
                             "Support material interface", "Ironing", "Wipe tower", "Custom"]),
    "superslicer": ("type", ["Thin wall", "Internal bridge infill", "Skirt", "Brim"]),
    "orca": ("type", ["Outer wall", "Inner wall", "Overhang wall", "Sparse infill",
                      "Internal solid infill", "Top surface", "Bottom surface", "Bridge",
                      "Internal Bridge", "Gap infill", "Support", "Support interface",
                      "Support transition", "Prime tower", "Floating vertical shell"]),
    "cura": ("type", ["WALL-OUTER", "WALL-INNER", "SKIN", "FILL", "SKIRT", "SUPPORT",
                      "SUPPORT-INTERFACE", "SUPPORT-INFILL", "PRIME-TOWER"]),
    "simplify3d": ("s3d", ["outer perimeter", "inner perimeter", "solid layer", "infill",
                           "skirt", "support", "dense support", "prime pillar", "ooze shield",
                           "gap fill", "bridge", "raft", "brim", "ironing",
                           "internal single extrusion", "external single extrusion"]),
    "slic3r_1.3_trailing": ("trail", ["perimeter", "infill", "skirt", "support material",
                                      "support material interface", "brim"]),
}

# what a tag must become: walls are followed exactly, everything else may be smoothed
WALLS = {"external perimeter", "perimeter", "overhang perimeter", "thin wall", "custom",
         "outer wall", "inner wall", "overhang wall", "wall-outer", "wall-inner",
         "outer perimeter", "inner perimeter", "external single extrusion"}


@pytest.mark.parametrize("dialect", sorted(DIALECTS))
def test_feature_tags_of_each_slicer_with_the_default_map(dialect):
    style, tags = DIALECTS[dialect]
    text, where = tagged_program(tags, style)
    tp, _ = front(text)
    got = kind_by_line(tp)
    for line, tag in where.items():
        want = BOUNDARY if tag.lower() in WALLS else FILL
        assert got[line] == want, (dialect, tag)
        assert tag.lower() in DEFAULT_FEATURES, tag
    assert not any("feature tag" in w or "no feature tag" in w for w in tp.warnings), tp.warnings


def test_unknown_tag_is_boundary_with_a_warning_naming_it():
    text, where = tagged_program(["Outer wall", "Mystery feature", "Sparse infill",
                                  "Mystery feature"], "type")
    tp, _ = front(text, name="u.gcode")
    got = kind_by_line(tp)
    lines = sorted(where)
    assert [got[ln] for ln in lines] == [BOUNDARY, BOUNDARY, FILL, BOUNDARY]
    mine = [w for w in tp.warnings if "mystery feature" in w]
    assert len(mine) == 1, tp.warnings
    assert "'mystery feature'" in mine[0] and "2 moves" in mine[0] and f"line {lines[1]}" in mine[0]
    assert "boundary" in mine[0]


def test_missing_tag_is_boundary_with_a_warning():
    tp, _ = front("G28\nG90\nM82\nG1 Z0.2\nG1 X10 Y10 F3000\nG1 X20 Y10 E1\nG1 X20 Y20 E2\n",
                  name="m.gcode")
    assert tp.kind.tolist() == [TRAVEL, BOUNDARY]
    w = [x for x in tp.warnings if "no feature tag" in x]
    assert len(w) == 1 and "2 extruding moves" in w[0] and "line 6" in w[0] and w[0].startswith("m.gcode")


def test_config_feature_map_overrides_a_default():
    cfg = with_gcode(features={**CFG.gcode.features, "outer wall": "fill"})
    text, where = tagged_program(["Outer wall"], "type")
    tp, _ = front(text, cfg)
    assert kind_by_line(tp)[max(where)] == FILL


def test_e_only_moves_become_dwells_at_rest():
    text = ("G28\nG90\nM83\nG1 Z0.2 F3000\n;TYPE:Outer wall\nG1 X10 Y10 F6000\n"
            "G1 X20 Y10 E1 F1800\n"
            "G1 E-2 F2400\n"               # retract: 2 mm at 40 mm/s = 0.05 s
            "G1 X30 Y10 F6000\n"
            "G1 E2 F1200\n"                # prime: 2 mm at 20 mm/s = 0.1 s
            "G4 P250\n"                    # 0.25 s
            "G1 X40 Y10 E1 F1800\n")
    tp, _ = front(text)
    dw = tp.dwells
    assert dw.line.tolist() == [8, 10, 11]
    assert dw.duration_s == pytest.approx([0.05, 0.1, 0.25])
    assert dw.e_end_mm - dw.e_start_mm == pytest.approx([-2.0, 2.0, 0.0])
    # the dwells sit between paths: the retract after the wall, prime and G4 before the last
    assert dw.after_path.tolist() == [2, 3, 3]
    assert tp.kind.tolist() == [TRAVEL, BOUNDARY, TRAVEL, BOUNDARY]
    # and they are sampled: the job's samples include them at rest
    job = pipeline.plan_toolpaths(tp, CFG, rate_hz=1000.0)
    n = sum(len(b) for b in pipeline.iter_samples(job))
    assert n == round(job.duration_s * 1000) + 1
    assert job.totals.dwell_s == pytest.approx(0.4, abs=2e-3)


@pytest.mark.parametrize("mode, scale, cap", [("honour", 1.0, 0.03), ("scale", 0.5, 0.015),
                                               ("scale", 2.0, 0.06), ("ignore", 1.0, np.inf)])
def test_feedrate_honour_scale_ignore(mode, scale, cap):
    cfg = with_gcode(feedrate=mode, feedrate_scale=scale)
    tp, _ = front("G28\nG90\nM83\nG1 Z0.2 F3000\n;TYPE:Outer wall\nG1 X10 Y10 F6000\n"
                  "G1 X40 Y10 E1 F1800\n", cfg)             # F1800 mm/min = 0.03 m/s
    wall = int(np.flatnonzero(tp.kind == BOUNDARY)[0])
    end = int(tp.offsets[wall + 1]) - 1
    assert tp.speed_cap_mps[end] == pytest.approx(cap)
    job = pipeline.plan_toolpaths(tp, cfg)
    blocks = list(pipeline.iter_samples(job))
    speed = np.concatenate([b.speed_mps for b in blocks])
    feat = np.concatenate([b.feature for b in blocks])
    top = speed[feat == BOUNDARY].max()
    assert top <= min(cap, CFG.limits.speed_mps) * 1.001
    if np.isfinite(cap):
        assert top == pytest.approx(cap, rel=0.02)            # 30 mm long: it gets there


def test_g28_goes_to_the_configured_home():
    cfg = with_gcode(home_mm=(50.0, 60.0, 10.0))
    tp, _ = front("G90\nG1 X10 Y10 Z1 F3000\nG28\nG1 X20 Y20 Z1\nG28 X\n", cfg)
    bed = robot_to_bed(tp.points_m, cfg.gcode.bed)
    assert np.allclose(bed[-1], [50, 20, 1])            # G28 X: only x goes home
    assert any(np.allclose(p, [50, 60, 10]) for p in bed)


def test_spiral_vase_is_one_continuous_rising_path_and_plans():
    """PrusaSlicer spiral vase: every move of a loop also climbs (Z on each G1)."""
    lines = ["G28", "G90", "M83", "G1 Z0.2 F3000", ";TYPE:External perimeter",
             "G1 X30 Y20 F6000"]
    z = 0.2
    for turn in range(3):
        for k in range(1, 37):
            a = 2 * np.pi * k / 36
            z += 0.2 / 36
            lines.append(f"G1 X{20 + 10 * np.cos(a):.3f} Y{20 + 10 * np.sin(a):.3f} Z{z:.4f} E0.05 F1800")
    tp, _ = front("\n".join(lines) + "\n")
    walls = np.flatnonzero(tp.kind == BOUNDARY)
    assert len(walls) == 1                               # no break between the turns
    a, b = int(tp.offsets[walls[0]]), int(tp.offsets[walls[0] + 1])
    zb = robot_to_bed(tp.points_m[a:b], CFG.gcode.bed)[:, 2]
    assert b - a == 3 * 36 + 1 and np.all(np.diff(zb) > 0)
    job = pipeline.plan_toolpaths(tp, CFG)
    assert job.duration_s > 0.1 * 36 * 3 * 10 * 2 * np.pi / 36 / 30     # ~ length / 30 mm/s


def test_cura_without_g21_g90_is_absolute_mm():
    text = (";FLAVOR:Marlin\n;Generated with Cura_SteamEngine 5.9.1\nM82 ;absolute extrusion\n"
            "G92 E0\nG28\nG0 F6000 X10 Y10 Z0.3\n;TYPE:WALL-OUTER\nG1 F1500 X20 Y10 E0.5\n"
            "G1 X20 Y20 E1\n;TYPE:FILL\nG1 X10 Y20 E1.5\n")
    tp, _ = front(text)
    bed = robot_to_bed(tp.points_m, CFG.gcode.bed)
    assert np.allclose(bed[-1], [10, 20, 0.3]) and tp.kind.tolist() == [TRAVEL, BOUNDARY, FILL]


def test_arcs_ij_r_full_circle_and_helix_reach_the_robot_frame():
    text = ("G28\nG90\nM83\nG17\nG1 Z0.2 F3000\n;TYPE:Outer wall\nG1 X30 Y20 F6000\n"
            "G3 X30 Y20 I-10 J0 E3 F1800\n"            # full circle, centre (20, 20)
            "G2 X20 Y10 R10 E1\n"                      # quarter, R form, clockwise
            "G2 X20 Y10 Z1.2 I0 J10 E3\n")             # full helical turn, +1 mm
    tp, _ = front(text)
    bed = robot_to_bed(tp.points_m, CFG.gcode.bed)
    wall = int(np.flatnonzero(tp.kind == BOUNDARY)[0])
    a, b = int(tp.offsets[wall]), int(tp.offsets[wall + 1])
    circle = bed[a:a + 40]
    r = np.hypot(circle[:, 0] - 20, circle[:, 1] - 20)
    assert np.allclose(r, 10, atol=1e-9)
    assert np.allclose(bed[b - 1], [20, 10, 1.2]) and bed[a:b, 2].max() == pytest.approx(1.2)
    assert b - a > 2 * 2 * np.pi * 10 / (CFG.planner.segment_length_m * 1000) * 0.5


def test_other_commands_are_events_counted_in_the_summary(tmp_path):
    g = tmp_path / "ev.gcode"
    g.write_text("M104 S200\nM140 S60\nG28\nT0\nG90\nM83\nSTART_PRINT EXTRUDER_TEMP=200\n"
                 "G1 Z0.2 F3000\n;TYPE:Outer wall\nG1 X10 Y10 F6000\nM106 S255\n"
                 "G1 X20 Y10 E1 F1800\nM117 Layer 1\nG29\nG1 X20 Y20 E1\nEND_PRINT\n")
    rep = tmp_path / "r.json"
    res = CliRunner().invoke(main, [str(g), "-c", str(CFG_PATH), "-o", str(tmp_path / "o.csv"),
                                    "--report", str(rep)])
    assert res.exit_code == 0, res.output
    s = json.loads(rep.read_text())
    # M104 M140 T0 START_PRINT M106 M117 G29 END_PRINT
    assert s["events"] == 8
    assert any("G29" in w for w in s["warning_lines"])        # an unknown G code is named
    assert "8 events" in res.stderr


def test_g18_g19_are_refused_clearly(tmp_path):
    for plane in ("G18", "G19"):
        g = tmp_path / f"{plane}.gcode"
        g.write_text(f"G28\nG90\n{plane}\nG2 X10 Z10 I5 K0\n")
        res = CliRunner().invoke(main, [str(g), "-c", str(CFG_PATH), "-o", str(tmp_path / "o.csv")])
        assert res.exit_code == GcodeError.exit_code, res.output
        assert f"{g}:3:" in res.stderr and "only the XY plane (G17)" in res.stderr
        assert "Traceback" not in res.stderr


def test_inches_relative_and_g92_through_the_front_end():
    text = ("G20\nG91\nG92 X0 Y0 Z0\nG1 Z0.01 F60\n;TYPE:Outer wall\n"
            "G1 X1 E0.1\nG1 Y1 E0.1\nG90\nG92 X0\nG1 X1 E1\n")    # inches; G92 shifts x
    tp, _ = front(text)
    bed = robot_to_bed(tp.points_m, CFG.gcode.bed)
    assert np.allclose(bed[-1], [2 * 25.4, 25.4, 0.254])


def test_lower_case_no_spaces_line_numbers_and_checksums():
    def ck(cmd):
        x = 0
        for c in cmd.encode():
            x ^= c
        return f"{cmd}*{x}"
    text = "\n".join([ck("N1 G28"), ck("N2 g90"), "n3 m83", ck("N4 g1z0.2f3000"),
                      ";TYPE:Outer wall", "N5 g1x10y10f6000 (travel)", "N6 G1 X20 Y10 E1*99",
                      "g1x20y20e1;end"]) + "\n"
    tp, _ = front(text, name="c.gcode")
    bed = robot_to_bed(tp.points_m, CFG.gcode.bed)
    assert np.allclose(bed[-1], [20, 20, 0.2])
    bad = [w for w in tp.warnings if "checksum" in w]
    assert len(bad) == 1 and "c.gcode:7:" in bad[0]


# ---------------------------------------------------------------------------- no motion

NO_MOTION = {
    "temperatures": "M104 S200\nM140 S60\nM109 S200\n",
    "dwells_only": "G4 S2\nG4 P500\n",
    "hangprinter_macro": "G92 X0 Y0 Z0\nG95 A35 B35 C35 D35\nG8 A100 B-50\nG96 A B C D\nG4 P300\n",
    "comments_only": "; nothing here\n(really nothing)\n",
    "empty": "",
}


@pytest.mark.parametrize("case", sorted(NO_MOTION))
def test_no_motion_is_a_clear_error_not_an_empty_trajectory(case, tmp_path):
    data = NO_MOTION[case].encode()
    with pytest.raises(InputError, match="no motion to plan"):
        pipeline.toolpaths_from_gcode(data, CFG, "macro.gcode")
    g = tmp_path / "macro.gcode"
    g.write_bytes(data)
    out = tmp_path / "o.csv"
    res = CliRunner().invoke(main, [str(g), "-c", str(CFG_PATH), "-o", str(out)])
    assert res.exit_code == InputError.exit_code, res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"cdpr-plan: error: {g}: no motion to plan")
    assert not out.exists()
    # check-config refuses it the same way
    pre = CliRunner().invoke(main, ["check-config", str(CFG_PATH), str(g)])
    assert pre.exit_code == InputError.exit_code and pre.stderr == res.stderr
