"""Flex compensation (robot.line_stiffness_n) and spool buildup (robot.spool_buildup_m):
the written lengths and motor counts of a static pose against a hand calculation, the
buildup's spool angle against a numerical integral, and a planned four-cable job through
the CLI whose columns agree with each other and with the summary."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.integrate import quad

from cdpr_slice2traj import pipeline
from cdpr_slice2traj.cli import main
from cdpr_slice2traj.config import load_config, load_config_text
from cdpr_slice2traj.output.assemble import lines_of, motor_counts
from cdpr_slice2traj.output.csvfile import with_flex_columns

ROOT = Path(__file__).resolve().parents[2]

# four anchors 0.6 m from the vertical axis, mover 0.8 m below their plane (z down): every
# cable is 1.0 m long and rises at 0.8 m per metre
SQUARE = """
robot:
  anchors_m: [[0.6, 0.0, 0.0], [0.0, 0.6, 0.0], [-0.6, 0.0, 0.0], [0.0, -0.6, 0.0]]
  mass_kg: 1.0
  gravity_mps2: 9.6
  spool_radius_m: 0.02
  mechanical_advantage: [2.0, 2.0, 2.0, 2.0]
  motor: {gear_ratio: 1.0, counts_per_rev: 1000.0}
EXTRA
limits:
  speed_mps: 0.1
  accel_mps2: 1.0
  tangential_jerk_mps3: 20.0
  tension_min_n: 0.5
  tension_max_n: 20.0
  tension_target_n: 3.0
"""
POSE = (0.0, 0.0, 0.8)


def square(extra: str):
    return load_config_text(SQUARE.replace("EXTRA", extra))


def last_sample(cfg):
    """The final sample of a short line ending at POSE: the hold at rest (a = 0)."""
    pts = np.array([[0.05, 0.0, 0.8], POSE])
    job = pipeline.plan_toolpaths(pipeline.toolpaths_from_points(pts), cfg, rate_hz=1000.0)
    blocks = list(pipeline.iter_samples(job))
    return job, blocks[-1]


def test_static_pose_by_hand():
    """At rest under the axis each cable holds tau with 4 tau 0.8 = m g = 9.6 N, tau = 3 N
    (the null space (1, -1, 1, -1) trades tension between opposite pairs, and the feasible
    tension closest to the uniform target 3 N is the symmetric one). Two strands of EA =
    1000 N: l = L / (1 + tau / (U EA)) = 1.0 / (1 + 3 / 2000) = 0.998502247 m, a correction
    of 1.497753 mm. Motor, no buildup: U l / (2 pi r) turns = 2 * 0.998502247 / (2 pi 0.02)
    = 15.8916568 turns = 15891.6568 counts. With buildup Q = 1e-4 m (radius 0.02 m at the
    origin, where L = 0.6 m): A = r^2 + Q U 0.6 = 5.2e-4, A - Q U l = 3.20299551e-4, angle =
    2 U l / (sqrt(A) + sqrt(A - Q U l)) = 3.99400899 / (0.0228035085 + 0.0178969146) =
    98.1318789 rad = 15618.1736 counts (less than without: the wound-on line is at a larger
    radius)."""
    _, plain = last_sample(square(""))
    job, blk = last_sample(square("  line_stiffness_n: 1000.0\n"))
    np.testing.assert_allclose(blk.position_m[-1], POSE, atol=1e-12)
    np.testing.assert_allclose(plain.length_m[-1], 1.0, atol=1e-12)
    np.testing.assert_allclose(blk.tension_n[-1], 3.0, atol=1e-9)
    np.testing.assert_allclose(blk.length_m[-1], 0.998502247, atol=1e-9)
    np.testing.assert_allclose(blk.motor_counts[-1], 15891.6568, atol=1e-4)
    np.testing.assert_allclose(plain.motor_counts[-1], 2 * 1.0 / (2 * math.pi * 0.02) * 1000, rtol=1e-12)
    s = pipeline.summary(job)
    assert s["flex_correction_max_mm"] >= 1.497753 - 1e-6
    assert pipeline.summary(last_sample(square(""))[0])["flex_correction_max_mm"] is None
    _, blk = last_sample(square("  line_stiffness_n: 1000.0\n  spool_buildup_m: 1.0e-4\n"))
    np.testing.assert_allclose(blk.motor_counts[-1], 15618.1736, atol=1e-4)


def test_buildup_angle_is_the_integral_of_dl_over_r():
    """Spool angle = integral of U dL / r(L), r(L)^2 = r0^2 + Q U (L_ref - L), by quad; with
    per-cable buildup, zero offset and gear ratio folded in."""
    cfg = load_config_text(SQUARE.replace("EXTRA", "  spool_buildup_m: [1.0e-4, 0.0, 3.0e-4, 2.0e-5]\n")
                           .replace("gear_ratio: 1.0", "gear_ratio: 12.75, zero_offset_counts: -7.0"))
    lines = lines_of(cfg)
    L = np.array([[0.3, 1.0, 1.2, 4.0], [0.0, 0.6, 0.61, 3.0]])
    got = motor_counts(L, lines)
    for i in range(L.shape[0]):
        for k, q in enumerate((1e-4, 0.0, 3e-4, 2e-5)):
            angle = quad(lambda x: 2.0 / math.sqrt(0.02 ** 2 + q * 2.0 * (0.6 - x)), 0.0, L[i, k],
                         epsabs=1e-13, epsrel=1e-13)[0]
            assert got[i, k] == pytest.approx(angle / (2 * math.pi) * 12.75 * 1000.0 - 7.0,
                                              rel=1e-11, abs=1e-9)


def test_an_empty_spool_is_a_planning_error():
    from cdpr_slice2traj.errors import PlanningError
    lines = lines_of(square("  spool_buildup_m: 1.0e-4\n"))
    # r^2 = 4e-4 + 2e-4 (0.6 - L) reaches 0 at L = 2.6 m
    with pytest.raises(PlanningError, match="spool_buildup_m"):
        motor_counts(np.full((1, 4), 2.7), lines)


def test_without_the_keys_nothing_changes():
    cfg = square("")
    lines = lines_of(cfg)
    assert lines.stiffness_n is None and not lines.buildup_m.any()
    assert with_flex_columns(("speed",), cfg) == ("speed",)
    assert with_flex_columns(("speed",), square("  line_stiffness_n: 10.0\n")) == ("speed", "tension")
    assert with_flex_columns(("tension",), square("  line_stiffness_n: 10.0\n")) == ("tension",)


@pytest.mark.parametrize("extra, msg", [
    ("  line_stiffness_n: 0.0\n", "robot.line_stiffness_n' must be > 0"),
    ("  line_stiffness_n: [1.0, 2.0]\n", "robot.line_stiffness_n' needs 4 positive"),
    ("  line_stiffness_n: [1.0, 2.0, 3.0, -4.0]\n", "robot.line_stiffness_n' needs 4 positive"),
    ("  spool_buildup_m: -1.0e-4\n", "robot.spool_buildup_m' must be >= 0"),
    ("  spool_buildup_m: [0.0, 0.0, 0.0]\n", "robot.spool_buildup_m' needs 4 entries"),
])
def test_bad_values_name_the_key(extra, msg):
    from cdpr_slice2traj.errors import ConfigError
    with pytest.raises(ConfigError, match=msg):
        square(extra)


def test_buildup_needs_a_radius():
    from cdpr_slice2traj.errors import ConfigError
    text = SQUARE.replace("EXTRA", "  spool_buildup_m: 1.0e-4\n").replace("  spool_radius_m: 0.02\n", "")
    with pytest.raises(ConfigError, match="spool_buildup_m' needs 'robot.spool_radius_m'"):
        load_config_text(text)


def _rows(path):
    lines = path.read_text().splitlines()
    return lines[0].split(","), np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])


@pytest.mark.slow
def test_hangprinter_end_to_end(tmp_path):
    """configs/hangprinter-4.yaml (flex and buildup from config.g) on a short G-code line:
    the tension columns are written unasked, l (1 + t / (U EA)) is the geometric length
    of the written position, the motor counts are those of l, and the summary's largest
    correction is the largest in the file."""
    cfg = load_config(ROOT / "configs" / "hangprinter-4.yaml")
    gcode = tmp_path / "line.gcode"
    gcode.write_text("G90\nG1 X140 Y160 Z0.3 F3000\nG1 X200 Y160 F6000\nG1 X200 Y220\n")
    out, rep = tmp_path / "o.csv", tmp_path / "r.json"
    res = CliRunner().invoke(main, [str(gcode), "-c", str(ROOT / "configs" / "hangprinter-4.yaml"),
                                    "-o", str(out), "--columns", "motor", "--report", str(rep), "-j", "1"])
    assert res.exit_code == 0, res.output
    head, rows = _rows(out)
    n = cfg.n_cables
    assert head[-n:] == [f"t{k}_n" for k in range(1, n + 1)]
    free = rows[:, 1:1 + n]
    pos = rows[:, 1 + n:4 + n]
    counts = rows[:, 5 + n:5 + 2 * n]
    tau = rows[:, -n:]
    geo = np.linalg.norm(pos[:, None, :] - cfg.anchors()[None], axis=2)
    ua = np.array(cfg.robot.mechanical_advantage) * cfg.robot.line_stiffness_n
    np.testing.assert_allclose(free * (1 + tau / ua), geo, atol=4e-9)
    assert (geo - free).min() > 0
    np.testing.assert_allclose(counts, motor_counts(free, lines_of(cfg)), atol=2e-6)
    s = json.loads(rep.read_text())
    worst = (geo - free).max() * 1000.0
    assert s["flex_correction_max_mm"] == pytest.approx(worst, abs=1e-5)
    t, cable, _, line = s["flex_correction_at"]
    i = int(round(t * 1000))
    assert np.argmax(geo[i] - free[i]) + 1 == cable and line in (2, 3, 4)
    assert f"flex correction {s['flex_correction_max_mm']:.3f} mm in cable {cable}" in res.stderr
