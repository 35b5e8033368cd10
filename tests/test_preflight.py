"""Pre-flight (check-config): the static workspace at the bed, and whether a part fits."""
from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cdpr_slice2traj import pipeline
from cdpr_slice2traj.cli import main
from cdpr_slice2traj.config import load_config
from cdpr_slice2traj.errors import ConfigError, InputError, WorkspaceError
from cdpr_slice2traj.preflight import format_report, preflight_main, preflight_report
from cdpr_slice2traj.frontend.segment import robot_to_bed_vector
from cdpr_slice2traj.frontend.workspace import static_workspace_violations

ROOT = Path(__file__).resolve().parents[1]
CFG_PATH = ROOT / "configs" / "laval-3dof.yaml"

PART = """\
G28
G90
M83
G1 Z0.2 F3000
;TYPE:WALL-OUTER
G1 X10 Y10 F3000
G1 X30 Y10 E1 F1800
G1 X30 Y30 E1
G1 X10 Y30 E1
G1 X10 Y10 E1
;TYPE:FILL
G1 X30 Y30 E1.4
G0 X10 Y10 Z5
"""


def far_config(tmp_path, origin=(3.3, -0.1, 5.0)) -> Path:
    """The laval config with the bed moved off to the side of the workspace."""
    text = CFG_PATH.read_text()
    text, n = re.subn(r"origin_m: \[[^\]]*\]", f"origin_m: [{origin[0]}, {origin[1]}, {origin[2]}]", text)
    assert n == 1
    p = tmp_path / "far.yaml"
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def cfg():
    return load_config(CFG_PATH)


@pytest.fixture(scope="module")
def workspace_report(cfg):
    return preflight_report(cfg)


@pytest.fixture(scope="module")
def part(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("part") / "part.gcode"
    p.write_text(PART)
    return p


@pytest.fixture(scope="module")
def far(tmp_path_factory):
    """(config path, config) with the bed moved off to the side of the workspace."""
    path = far_config(tmp_path_factory.mktemp("far"))
    return path, load_config(path)


@pytest.fixture(scope="module")
def fit_report(cfg, part):
    return preflight_report(cfg, str(part))


@pytest.fixture(scope="module")
def far_report(far, part):
    return preflight_report(far[1], str(part))


def test_workspace_at_the_bed(workspace_report):
    rep = workspace_report
    s0 = rep["sections"][0]
    assert rep["bed_z_m"] == 5.0 and s0["z_m"] == pytest.approx(5.0)
    assert s0["feasible"] and rep["workspace_ok"] and rep["ok"]
    # the shared robot holds at least a 2 m x 2 m square around the middle at z = 4 .. 5.5 m
    assert s0["x_min_m"] <= -1.0 and s0["x_max_m"] >= 1.0
    assert s0["y_min_m"] <= -1.0 and s0["y_max_m"] >= 1.0
    assert 4.0 < s0["area_m2"] < 40.0
    assert s0["margin_centre_npkg"] > 1.0 and s0["margin_best_npkg"] >= s0["margin_centre_npkg"]
    lo, hi = rep["tension_bounds_npkg"]
    assert all(lo < f < hi for f in s0["tension_centre_npkg"])
    # print heights go up from the bed: robot z gets smaller (z down)
    zs = [s["z_m"] for s in rep["sections"]]
    hs = [s["height_above_bed_m"] for s in rep["sections"]]
    assert hs[0] == 0 and hs[-1] == pytest.approx(0.5)
    assert np.all(np.diff(zs) < 0) and zs[-1] == pytest.approx(4.5)
    vz = rep["vertical"]
    assert vz["z_min_m"] < 4.0 and vz["z_max_m"] > 5.5
    assert "part" not in rep


def test_workspace_text(workspace_report):
    text = format_report(workspace_report)
    assert "Static workspace sections" in text
    assert "5.000" in text and "13." in text           # z and area at the bed
    assert text.rstrip().endswith("(the workspace at the bed is not empty)")


def test_a_part_that_fits(cfg, part, fit_report):
    text = format_report(fit_report)
    assert "FITS" in text and "verdict: OK" in text and fit_report["ok"]
    p = fit_report["part"]
    assert p["fits"] and p["outside_points"] == 0 and p["worst_margin_npkg"] > 1.0
    assert p["worst_margin_n"] == pytest.approx(p["worst_margin_npkg"] * cfg.robot.mass_kg)
    ext = p["extent_printed"]
    assert np.allclose(ext["gcode_min_mm"], [10, 10, 0.2]) and np.allclose(ext["gcode_max_mm"], [30, 30, 0.2])
    assert np.allclose(ext["robot_min_m"], [-0.09, -0.13, 4.9998])
    assert np.allclose(p["extent_all"]["gcode_min_mm"], [0, 0, 0])          # G28 home
    assert np.allclose(p["extent_all"]["gcode_max_mm"], [30, 30, 5])
    pipeline.toolpaths_from_gcode(part.read_bytes(), cfg, str(part))          # the planner agrees


def test_preflight_main_exit_status(cfg, part, far):
    buf = io.StringIO()
    assert preflight_main(cfg, str(part), stream=buf) == 0
    assert "FITS" in buf.getvalue()
    buf = io.StringIO()
    assert preflight_main(far[1], str(part), stream=buf) == 1
    assert "DOES NOT FIT" in buf.getvalue()


def test_a_part_far_off_does_not_fit(tmp_path, part, far, far_report):
    cfg = far[1]
    text = format_report(far_report)
    assert "DOES NOT FIT" in text and "verdict: NOT OK" in text and not far_report["ok"]
    assert "move the part by" in text and "gcode.bed.origin_m: [" in text
    p = far_report["part"]
    assert not p["fits"] and p["outside_points"] > 0 and p["worst_margin_npkg"] < 0
    assert p["outside_line_ranges"][0][0] >= 1
    mv = p["move"]
    t = np.array(mv["robot_m"])
    assert mv["margin_after_npkg"] > 0
    assert t[0] < -0.01                                   # back towards the middle
    assert np.allclose(np.array(mv["new_bed_origin_m"]) - cfg.gcode.bed.origin_m, t)
    assert np.allclose(mv["gcode_mm"], robot_to_bed_vector(t, cfg.gcode.bed), atol=0.05)
    assert f"{mv['gcode_mm'][0]:+.1f}" in text
    mh = p["move_horizontal"]
    assert mh is not None and mh["robot_m"][2] == 0.0 and mh["margin_after_npkg"] > 0
    # the planner's front end agrees that it does not fit, and that the moved bed does
    with pytest.raises(WorkspaceError):
        pipeline.toolpaths_from_gcode(part.read_bytes(), cfg, str(part))
    moved = load_config(far_config(tmp_path, tuple(mv["new_bed_origin_m"])))
    pipeline.toolpaths_from_gcode(part.read_bytes(), moved, str(part))


def test_a_part_larger_than_the_workspace(tmp_path, cfg):
    g = tmp_path / "huge.gcode"
    g.write_text("G28\nG90\nM83\n;TYPE:WALL-OUTER\nG1 X0 Y0 Z0.2 F3000\nG1 X8000 Y0 E10\n"
                 "G1 X8000 Y8000 E10\nG1 X0 Y8000 E10\n")
    rep = preflight_report(cfg, str(g))
    assert not rep["ok"] and rep["part"]["move"] is None
    assert "no translation of the part fits it" in format_report(rep)


def tight_config(tmp_path, old, new) -> Path:
    text = CFG_PATH.read_text()
    assert old in text
    p = tmp_path / "tight.yaml"
    p.write_text(text.replace(old, new))
    return p


def test_no_workspace_at_the_bed(tmp_path):
    """The report says where the workspace is; check-config refuses the config (nothing
    on the bed can be printed), naming the bed's key and the same heights."""
    # 6..8 N/kg: only high up, where the cables pull more sideways, are the tensions large enough
    cfg = load_config(tight_config(tmp_path, "tension_min_npkg: 2.0", "tension_min_npkg: 6.0"))
    rep = preflight_report(cfg)
    out = format_report(rep)
    assert not rep["workspace_ok"] and not any(s["feasible"] for s in rep["sections"])
    vz = rep["vertical"]
    assert 2.0 < vz["z_min_m"] <= vz["z_max_m"] < 4.0
    assert "(empty: no point holds" in out and "NOT OK" in out
    assert f"put the bed between z = {vz['z_min_m']:.2f}" in out
    with pytest.raises(ConfigError) as exc:
        preflight_main(cfg, None, stream=io.StringIO())
    msg = str(exc.value)
    assert msg.startswith("'gcode.bed.origin_m': no point of the bed's plane (robot z = 5 m")
    lo, hi = map(float, re.search(r"workspace is at robot z ([-\d.]+) \.\. ([-\d.]+) m", msg).groups())
    assert abs(lo - vz["z_min_m"]) < 0.4 and abs(hi - vz["z_max_m"]) < 0.4, (lo, hi, vz)


def test_no_workspace_anywhere(tmp_path):
    # at most 3 N/kg: even hanging straight down each cable would need g/3 = 3.27 N/kg
    cfg = load_config(tight_config(tmp_path, "tension_max_npkg: 8.0", "tension_max_npkg: 3.0"))
    out = format_report(preflight_report(cfg))
    assert "EMPTY at every height" in out and "widen the tension limits" in out
    with pytest.raises(ConfigError, match="'gcode.bed.origin_m'.*nor any other point.*widen the "
                                          "tension limits"):
        preflight_main(cfg, None, stream=io.StringIO())
    an = cfg.anchors()
    bad, _, _ = static_workspace_violations(np.array([[0, 0, 5.0], [0, 0.1, 3.0], [0, 0, 50.0]]),
                                            an, 2.0, 3.0)
    assert bad.all()


def test_cli_check_config(part, far):
    r = CliRunner()
    res = r.invoke(main, ["check-config", str(CFG_PATH)])
    assert res.exit_code == 0, res.output
    assert "Static workspace sections" in res.output and "verdict: OK" in res.output
    res = r.invoke(main, ["check-config", str(far[0]), str(part)])
    assert res.exit_code == 1, res.output
    assert "DOES NOT FIT" in res.output and "move the part by" in res.output


def test_cli_check_config_bad_gcode(tmp_path):
    g = tmp_path / "bad.gcode"
    g.write_text("G1 X1 Y2\nG2 X10 Y0 I0 J0 R5\nG18\n")
    res = CliRunner().invoke(main, ["check-config", str(CFG_PATH), str(g)])
    assert res.exit_code not in (0, 1), res.output          # a G-code error, not a verdict
    assert "error" in res.output


# ---------------------------------------------------------------------------- by how much

def test_a_part_that_fits_says_how_much_room_it_has(cfg, fit_report):
    """The room along each G-code axis is how far the whole part can move and still fit:
    a little less still fits, a little more does not."""
    from cdpr_slice2traj.frontend.segment import bed_matrix

    room = fit_report["part"]["room_mm"]
    assert list(room) == ["+x", "-x", "+y", "-y", "+z"]
    assert all(50.0 < v < 10_000.0 for v in room.values()), room
    text = format_report(fit_report)
    assert "room to move the part" in text and f"+x {room['+x']:.1f} mm" in text
    tp = pipeline.toolpaths_from_gcode(PART.encode(), cfg, "part.gcode")[0]
    an = cfg.anchors()
    lo, hi = cfg.tension_bounds_npkg()
    a = bed_matrix(cfg.gcode.bed) / 1000.0
    for key, e in (("+x", (1, 0, 0)), ("-x", (-1, 0, 0)), ("+y", (0, 1, 0)), ("-y", (0, -1, 0)),
                   ("+z", (0, 0, 1))):
        u = a @ np.asarray(e, float)
        for d_mm, fits in ((room[key] - 1.0, True), (room[key] + 1.0, False)):
            bad, _, _ = static_workspace_violations(tp.points_m + d_mm * u, an, lo, hi, 9.81)
            assert (not bad.any()) == fits, (key, d_mm)


def test_a_part_that_does_not_fit_has_no_room(far_report):
    assert "room_mm" not in far_report["part"]
    assert "room to move" not in format_report(far_report)


@pytest.mark.parametrize("data", [b"M104 S200\nG4 S2\nG95 A1 B1\nM117 hello\n", b"",
                                  b"\x00\x01\x02binary\xff", "G1 X1\n".encode("utf-16")],
                         ids=["macro", "empty", "binary", "utf16"])
def test_gcode_the_planner_refuses_is_refused(cfg, tmp_path, data):
    """The pre-flight refuses what ``plan`` refuses, with the same error (exit status 3)."""
    g = tmp_path / "part.gcode"
    g.write_bytes(data)
    with pytest.raises(InputError) as pre:
        preflight_report(cfg, str(g))
    with pytest.raises(InputError) as plan:
        pipeline.plan_file(str(g), cfg)
    assert str(pre.value) == str(plan.value)
    assert str(pre.value).startswith(f"{g}:")


def test_check_config_shows_each_cables_band(tmp_path):
    text = (ROOT / "configs" / "hangprinter-4.yaml").read_text()
    p = tmp_path / "robot.yaml"
    p.write_text(text.replace("  tension_target_n: 10.0\n", "  tension_target_n: 10.0\n"
                              "  cable_tension_max_n: [70, 70, 70, 30]\n"))
    res = CliRunner().invoke(main, ["check-config", str(p)])
    assert res.exit_code == 0, res.output
    assert ("tension limits cable 1 2 .. 70, cable 2 2 .. 70, cable 3 2 .. 70, cable 4 2 .. 30 N"
            in res.output), res.output
