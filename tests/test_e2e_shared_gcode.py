"""End to end on the public G-code samples in the shared directory (shared/gcode beside the
repository clone, else /work/shared/gcode; every test skips, saying why, when neither exists).

Every file of the directory (but its SOURCES.md) is taken as it is:

* a file with motion is planned through the command line (``cdpr-plan FILE -c robot.yaml
  -o out.csv -j 2 --report run.json``) on the paper's robot (configs/laval-3dof.yaml) with
  the bed placed so that the part sits at the middle of the static workspace at the bed's
  height, and the written CSV is checked by ``check.check_trajectory``: the sample count is
  the planned duration times the rate plus one, and every limited quantity holds (speed,
  acceleration, tangential jerk, tensions, static workspace, position steps, cable
  lengths consistent). The print time must lie between the G-code's own feedrate
  time (the planner honours F as a cap, so it cannot be faster) and a generous multiple of
  it, and the run must not take long.
* a file without motion (a firmware macro, a firmware config) must give the one-line
  "no motion to plan" error (exit 3) and a clear check-config verdict, never a traceback.

The big slicer files are planned from a PREFIX of their lines, to keep this file's run
under about 90 s on 2 cores (1 kHz output; the whole prints last hours): screw.gcode,
puzzle_all.gcode and cura_slicer.gcode their first 12000 lines (start G-code, skirt and
the first layers: PrusaSlicer arcs with relative E, 66 layer changes; Cura 2.3 with 18
layers and Cura 5.9 with 5, G0/G1 with absolute E; about 20 to 30 min of printing each),
"benchy arcs.gcode" its first 2000 lines (already 74 min of ArcWelder arcs and absolute E,
some of it at F84), any other file its first 3000 lines; move.gcode (46 lines) and the
firmware files whole. The cut is at a line end, so each prefix is itself valid G-code.
About 30 s in all today.
"""
from __future__ import annotations

import json
import re
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cdpr_slice2traj.check.checker import check_trajectory, format_report
from cdpr_slice2traj.cli import main
from cdpr_slice2traj.config import load_config, load_config_text
from cdpr_slice2traj.errors import InputError
from cdpr_slice2traj.frontend.gcode import E_ONLY, MOTION, parse_gcode
from cdpr_slice2traj.frontend.segment import segment
from cdpr_slice2traj.types import TRAVEL
from cdpr_slice2traj.frontend.workspace import (fitting_translation, static_workspace_violations,
                                       workspace_extent)
from shared_data import shared_gcode_dir

pytestmark = [pytest.mark.shared_data, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
BASE_CONFIG = ROOT / "configs" / "laval-3dof.yaml"

PREFIX_LINES = {"screw.gcode": 12000, "puzzle_all.gcode": 12000, "cura_slicer.gcode": 12000,
                "benchy arcs.gcode": 2000}
DEFAULT_PREFIX = 3000
RATE_HZ = 1000.0
WALL_S = 60.0                 # one file: plan, write and check (about 10 s each today)
# what the checker must pass
MUST_PASS = ("speed", "accel", "tangential_jerk", "tension_min", "tension_max",
             "static_tension_min", "static_tension_max", "step", "fk_residual")




def shared_files() -> list:
    d = shared_gcode_dir()
    if d is None:
        return [pytest.param(None, marks=pytest.mark.skip(
            reason=f"no shared G-code directory ({ROOT.parent / 'shared' / 'gcode'} or "
                   "/work/shared/gcode)"))]
    files = sorted(p for p in d.iterdir() if p.is_file() and p.suffix.lower() != ".md")
    if not files:
        return [pytest.param(None, marks=pytest.mark.skip(reason=f"{d} holds no G-code"))]
    return [pytest.param(p, id=p.name) for p in files]


def prefix(path: Path) -> tuple[bytes, int, int]:
    """(bytes planned, lines planned, lines in the file)."""
    data = path.read_bytes()
    lines = data.split(b"\n")
    n_file = len(lines) - (1 if data.endswith(b"\n") else 0)
    n = PREFIX_LINES.get(path.name, DEFAULT_PREFIX)
    if n_file <= n:
        return data, n_file, n_file
    return b"\n".join(lines[:n]) + b"\n", n, n_file


def placed_config(data: bytes, name: str, tmp_path: Path):
    """The paper's robot with the bed placed so that the part fits: the printed extent's
    middle at the middle of the workspace section at the bed's height, or, if that leaves
    a point outside, the smallest translation that fits (workspace.fitting_translation)."""
    base = load_config(BASE_CONFIG)
    moves = parse_gcode(data, name, home_mm=base.gcode.home_mm,
                        arc_segment_mm=base.planner.segment_length_m * 1000.0)
    tp = segment(moves, base, name)
    pts = np.asarray(tp.points_m, float)
    if not len(pts):                                  # nothing moves: nothing to place
        return BASE_CONFIG, base, moves
    pid = np.repeat(np.arange(tp.n_paths), np.diff(tp.offsets))
    printed = pts[np.asarray(tp.kind)[pid] != TRAVEL]
    if not len(printed):
        printed = pts
    origin = np.asarray(base.gcode.bed.origin_m, float)
    sec = workspace_extent(base, float(origin[2]), 0.02)
    assert sec["feasible"], "the paper's robot has a workspace at the bed"
    mid = 0.5 * (printed.min(axis=0) + printed.max(axis=0))
    shift = np.array([sec["centre_m"][0] - mid[0], sec["centre_m"][1] - mid[1], 0.0])
    an = base.anchors()
    lo, hi = base.tension_bounds_npkg()
    g = base.robot.gravity_mps2
    if static_workspace_violations(pts + shift, an, lo, hi, g)[0].any():
        t = fitting_translation(pts + shift, an, lo, hi, g)
        assert t is not None, f"{name}: no placement of the bed fits the part"
        shift = shift + t
    new = origin + shift
    text = BASE_CONFIG.read_text()
    text, n = re.subn(r"origin_m: \[[^\]]*\]", "origin_m: [" + ", ".join(repr(float(v)) for v in new)
                      + "]", text)
    assert n == 1
    cfg_path = tmp_path / "robot.yaml"
    cfg_path.write_text(text)
    return cfg_path, load_config_text(text, str(cfg_path)), moves


def feedrate_time_s(moves, vmax_mps: float) -> float:
    """The G-code's own time: every move at its feedrate (capped by the speed limit; no
    feedrate: the speed limit), E-only moves at theirs (25 mm/s without), and G4."""
    prev = np.vstack([moves.start_mm[None], moves.pos_mm[:-1]]) if len(moves) else moves.pos_mm
    d = np.linalg.norm(moves.pos_mm - prev, axis=1)
    pe = np.concatenate([[moves.start_e_mm], moves.e_mm[:-1]]) if len(moves) else moves.e_mm
    f = moves.feed_mmps
    ok = np.isfinite(f) & (f > 0)
    vmax = vmax_mps * 1000.0
    move = (moves.kind == MOTION) & (d > 1e-6)
    t_move = (d[move] / np.where(ok, np.minimum(f, vmax), vmax)[move]).sum()
    e_only = (moves.kind == E_ONLY) | ((moves.kind == MOTION) & ~move)
    t_e = (np.abs(moves.e_mm - pe)[e_only] / np.where(ok, f, 25.0)[e_only]).sum()
    return float(t_move + t_e + moves.dwell_s.sum())


@pytest.mark.parametrize("path", shared_files())
def test_shared_gcode_plans_end_to_end(path, tmp_path):
    data, n_lines, n_file = prefix(path)
    src = tmp_path / path.name                        # the same name (spaces and all)
    src.write_bytes(data)
    cfg_path, cfg, moves = placed_config(data, path.name, tmp_path)
    has_motion = bool(np.any(moves.kind == MOTION))
    out, rep = tmp_path / "out.csv", tmp_path / "run.json"
    runner = CliRunner()
    t0 = time.perf_counter()
    res = runner.invoke(main, [str(src), "-c", str(cfg_path), "-o", str(out), "-j", "2",
                               "--rate", str(RATE_HZ), "--report", str(rep), "-q"])
    wall = time.perf_counter() - t0
    assert "Traceback" not in res.stderr, res.stderr

    if not has_motion or res.exit_code == InputError.exit_code and "no motion" in res.stderr:
        # a firmware file: a clear one-line error, nothing written; check-config refuses it too
        assert res.exit_code == InputError.exit_code, res.stderr
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and "no motion to plan" in lines[0], res.stderr
        assert not out.exists()
        cc = runner.invoke(main, ["check-config", str(cfg_path), str(src)])
        assert cc.exit_code == InputError.exit_code and cc.stderr == res.stderr
        return

    assert res.exit_code == 0, f"{path.name} (first {n_lines} of {n_file} lines): {res.stderr}"
    s = json.loads(rep.read_text())
    assert s["paths"] > 0 and s["samples"] > 1
    # the output has exactly the samples of the planned duration, at k / rate
    assert s["samples"] == round(s["duration_s"] * RATE_HZ) + 1, s
    report = check_trajectory(out, cfg)
    assert report.n_samples == s["samples"]
    assert report.duration_s == pytest.approx(s["duration_s"], abs=1e-9)
    assert report.rate_hz == RATE_HZ
    table = format_report(report)
    for key in MUST_PASS:
        q = report.quantity(key)
        assert q.ok, f"{path.name}: {q.name} worst {q.worst} at t = {q.t_s} s (line " \
                     f"{q.gcode_line}), allowed {q.allowed}\n{table}"
    assert not report.failures, table
    # the planner's own reading agrees: no sample left above the jerk limit (the windows
    # JCON left, counted apart, read within it: on the vase's prefix one, which the check
    # above passes)
    assert s["jerk_excess_samples"] == 0
    # the summary's figures agree with the file
    assert s["peak_speed_mps"] <= cfg.limits.speed_mps * 1.001
    assert report.quantity("speed").worst == pytest.approx(s["peak_speed_mps"], rel=0.05)
    # a reasonable print time: never faster than the G-code's feedrates allow (the fill
    # smoothing shortens corners a little), and not stalled
    naive = feedrate_time_s(moves, cfg.limits.speed_mps)
    assert s["duration_s"] >= 0.98 * naive - 1e-3, (s["duration_s"], naive)
    assert s["duration_s"] <= 2.0 * naive + 0.2 * s["subpaths"], (s["duration_s"], naive)
    assert wall < WALL_S, f"{path.name}: {wall:.1f} s to plan, write and check"


# Layer 4 of cura_slicer.gcode: a wall with a 10 um G-code segment between two turns (line
# 12565), split into micro subpaths that start at rest where the wall before them stops
LAYER4_LINES = (10918, 12700)
LAYER4_STATE = b"G90\nM82\nG92 E707.59366\nG0 F300 X140.214 Y175.438 Z1\n"   # as of line 10917


@pytest.mark.parametrize("rate", [200.0, 250.0])
def test_junctions_of_a_cura_layer_read_within_the_jerk_limit(rate, tmp_path):
    """At 200 and 250 Hz the jerk stencil spans 16-20 ms, and at the junction of line 12565
    its reading adds the micro subpath's first samples to the end of the wall before it:
    that sum read 50.88 m/s^3 at 250 Hz (allowed 50.32) while each side read within the
    limit on its own."""
    d = shared_gcode_dir()
    if d is None or not (d / "cura_slicer.gcode").exists():
        pytest.skip("cura_slicer.gcode is not here (shared/gcode)")
    lines = (d / "cura_slicer.gcode").read_bytes().split(b"\n")
    data = LAYER4_STATE + b"\n".join(lines[LAYER4_LINES[0] - 1:LAYER4_LINES[1]]) + b"\n"
    src = tmp_path / "layer4.gcode"
    src.write_bytes(data)
    cfg_path, cfg, _ = placed_config(data, src.name, tmp_path)
    out = tmp_path / "out.csv"
    res = CliRunner().invoke(main, [str(src), "-c", str(cfg_path), "-o", str(out), "-j", "1",
                                    "--rate", str(rate), "--columns", "gcode_line", "-q"])
    assert res.exit_code == 0, res.stderr
    report = check_trajectory(out, cfg)
    assert report.ok, format_report(report)
