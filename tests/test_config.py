"""Config loading (config.py): strict keys, signs, required keys, optional limits, units.

Every error is a ConfigError whose message names the dotted key; an optional limit left
out (or null) is ``None`` = not limited; a motor torque limit becomes a tension limit
T / (r m) per kg (paper 2.2: T_k = r_k F_k).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cdpr_slice2traj.mtts.bounds import build_bounds, static_tensions_npkg
from cdpr_slice2traj.config import Limits, load_config, load_config_text
from cdpr_slice2traj.errors import ConfigError
from cdpr_slice2traj.mtts.geometry import fit_geometry

MINIMAL = """\
robot:
  anchors_m:
    - [5.0655, -1.9978, -0.0652]
    - [-5.1958, -2.3085, -0.0096]
    - [0.1302, 4.3064, 0.0747]
  mass_kg: 1.0
"""


def with_section(section: str, body: str, base: str = MINIMAL) -> str:
    return base + f"{section}:\n" + "".join(f"  {ln}\n" for ln in body.strip().splitlines())


def error_of(text: str) -> str:
    with pytest.raises(ConfigError) as ei:
        load_config_text(text)
    assert ei.value.exit_code == 2
    return str(ei.value)


# ------------------------------------------------------------------------- the paper's robot

def test_laval_config_is_the_papers_robot_and_limits(helpers):
    cfg = load_config(helpers.ROOT / "configs" / "laval-3dof.yaml")
    assert np.array_equal(cfg.anchors(), helpers.LAVAL_ANCHORS)
    assert cfg.n_cables == 3 and cfg.robot.mass_kg == 1.0 and cfg.robot.gravity_mps2 == 9.81
    lim = cfg.limits
    assert (lim.speed_mps, lim.accel_mps2, lim.tangential_jerk_mps3) == (2.0, 4.0, 50.0)
    assert cfg.tension_bounds_npkg() == (2.0, 8.0)
    assert (cfg.planner.beta_max_deg, cfg.planner.segment_length_m, cfg.planner.time_step_s) \
        == (30.0, 0.001, 0.001)
    # what the file leaves out is not limited
    for name in ("total_jerk_mps3", "cable_speed_mps", "cable_accel_mps2", "cable_jerk_mps3",
                 "tension_min_n", "tension_max_n"):
        assert getattr(lim, name) is None, name
    assert cfg.source.startswith("# The paper's robot")


# ------------------------------------------------------------------------- strict keys

@pytest.mark.parametrize("text, key", [
    (MINIMAL + "limitz:\n  speed_mps: 1.0\n", "limitz"),
    (with_section("limits", "speed_mpss: 1.0"), "limits.speed_mpss"),
    (with_section("limits", "jerk: 1.0"), "limits.jerk"),
    (MINIMAL.replace("  mass_kg: 1.0\n", "  mass_kg: 1.0\n  colour: red\n"), "robot.colour"),
    (MINIMAL.replace("  mass_kg: 1.0\n", "  mass_kg: 1.0\n  motor:\n    gear: 3\n"), "robot.motor.gear"),
    (with_section("gcode", "bed:\n  origin: [0, 0, 5]"), "gcode.bed.origin"),
    (with_section("planner", "beta_max: 30"), "planner.beta_max"),
    (with_section("check", "speed_tol: 0.1"), "check.speed_tol"),
])
def test_unknown_key_is_an_error_naming_its_dotted_path(text, key):
    msg = error_of(text)
    assert f"unknown key '{key}'" in msg, msg


def test_unknown_key_suggests_the_near_miss():
    msg = error_of(with_section("limits", "speed_mpss: 1.0"))
    assert "did you mean 'limits.speed_mps'" in msg, msg


def test_error_names_the_file(tmp_path):
    p = tmp_path / "robot.yaml"
    p.write_text(with_section("limits", "sped_mps: 1.0"))
    with pytest.raises(ConfigError) as ei:
        load_config(p)
    assert str(ei.value).startswith(f"{p}: ")
    assert "'limits.sped_mps'" in str(ei.value)


# ------------------------------------------------------------------------- values

@pytest.mark.parametrize("key, value, expect", [
    ("speed_mps", -2.0, "'limits.speed_mps' must be > 0, got -2.0"),
    ("speed_mps", 0, "'limits.speed_mps' must be > 0, got 0.0"),
    ("accel_mps2", -4.0, "'limits.accel_mps2' must be > 0"),
    ("tangential_jerk_mps3", -50.0, "'limits.tangential_jerk_mps3' must be > 0"),
    ("cable_speed_mps", -1.0, "'limits.cable_speed_mps' must be > 0"),
    ("tension_max_npkg", -8.0, "'limits.tension_max_npkg' must be > 0"),
    ("tension_min_npkg", -2.0, "'limits.tension_min_npkg' must be >= 0"),
    ("tension_min_n", -0.5, "'limits.tension_min_n' must be >= 0"),
])
def test_wrong_sign_limit_is_an_error_naming_it(key, value, expect):
    msg = error_of(with_section("limits", f"{key}: {value}"))
    assert expect in msg, msg


def test_zero_minimum_tension_is_allowed():
    cfg = load_config_text(with_section("limits", "tension_min_npkg: 0\ntension_max_npkg: 8"))
    assert cfg.tension_bounds_npkg() == (0.0, 8.0)


@pytest.mark.parametrize("text, expect", [
    (MINIMAL.replace("mass_kg: 1.0", "mass_kg: -1.0"), "'robot.mass_kg' must be > 0"),
    (with_section("planner", "segment_length_m: 0"), "'planner.segment_length_m' must be > 0"),
    (with_section("planner", "time_step_s: -0.001"), "'planner.time_step_s' must be > 0"),
    (with_section("planner", "beta_max_deg: 190"), "'planner.beta_max_deg' must be in (0, 180)"),
    (with_section("limits", "speed_mps: fast"), "'limits.speed_mps' must be a number"),
    (with_section("limits", "speed_mps: true"), "'limits.speed_mps' must be a number"),
    (with_section("limits", "speed_mps: .inf"), "'limits.speed_mps' must be finite"),
    (with_section("limits", "speed_mps: .nan"), "'limits.speed_mps' must be finite"),
    (MINIMAL.replace("[0.1302, 4.3064, 0.0747]", "[0.1302, 4.3064]"),
     "'robot.anchors_m[2]' must have 3 entries, got 2"),
    (MINIMAL.replace("    - [0.1302, 4.3064, 0.0747]\n", ""),
     "'robot.anchors_m' needs at least 3 anchors, got 2"),
    (MINIMAL + "limits: 3\n", "'limits' must be a mapping"),
])
def test_bad_values_are_errors_naming_the_key(text, expect):
    msg = error_of(text)
    assert expect in msg, msg


# ------------------------------------------------------------------------- required keys

@pytest.mark.parametrize("text, key", [
    ("", "robot"),
    ("limits:\n  speed_mps: 1.0\n", "robot"),
    (MINIMAL.replace("  mass_kg: 1.0\n", ""), "robot.mass_kg"),
    ("robot:\n  mass_kg: 1.0\n", "robot.anchors_m"),
])
def test_missing_required_key_is_an_error_naming_it(text, key):
    msg = error_of(text)
    assert f"missing required key '{key}'" in msg, msg


# ------------------------------------------------------------------------- optional limits

def test_absent_optional_limits_are_none_meaning_not_limited():
    cfg = load_config_text(MINIMAL)
    for f in Limits.__dataclass_fields__:
        assert getattr(cfg.limits, f) is None, f
    lo, hi = cfg.tension_bounds_npkg()
    assert lo == 0.0 and hi == math.inf          # cables can only pull; nothing else
    assert cfg.robot.spool_radius_m is None and cfg.robot.motor_torque_max_nm is None


def test_null_limit_is_the_same_as_absent():
    cfg = load_config_text(with_section("limits", "speed_mps: null\naccel_mps2: 3.0"))
    assert cfg.limits.speed_mps is None and cfg.limits.accel_mps2 == 3.0


def test_absent_limit_builds_no_bound(helpers):
    """With only an acceleration limit, the bounds carry no speed cap and no tension
    maximum; the acceleration norm is there."""
    cfg = load_config_text(with_section("limits", "accel_mps2: 3.0"))
    pts = np.c_[np.linspace(-0.1, 0.1, 201), np.zeros(201), np.full(201, 5.0)]
    g = fit_geometry(pts, np.array([0, 201]))
    bd = build_bounds(g, np.full(201, np.inf), cfg)
    assert np.all(np.isinf(bd.xcap))
    assert np.all(np.isinf(bd.C[:, 3:]))          # tension max rows: inf
    assert np.allclose(bd.C[:, :3], static_tensions_npkg(pts, cfg))   # tension min 0: C = f - 0
    assert np.all(bd.R == 9.0)


# ------------------------------------------------------------------------- tension units

def test_tension_in_newtons_is_divided_by_the_mass():
    text = MINIMAL.replace("mass_kg: 1.0", "mass_kg: 2.5")
    cfg = load_config_text(with_section("limits", "tension_min_n: 5.0\ntension_max_n: 20.0", text))
    assert cfg.tension_bounds_npkg() == (2.0, 8.0)


def test_tension_in_both_units_is_an_error():
    msg = error_of(with_section("limits", "tension_max_n: 8.0\ntension_max_npkg: 8.0"))
    assert "'limits.tension_max_n' or 'limits.tension_max_npkg', not both" in msg, msg


def test_empty_tension_range_is_an_error():
    msg = error_of(with_section("limits", "tension_min_npkg: 8.0\ntension_max_npkg: 2.0"))
    assert "tension limits are empty" in msg, msg


# ------------------------------------------------------------------------- torque limit

TORQUE = MINIMAL.replace("  mass_kg: 1.0\n", "  mass_kg: 2.0\n  spool_radius_m: 0.05\n"
                                             "  motor_torque_max_nm: 0.6\n")


def test_torque_limit_becomes_a_tension_limit():
    # F = T / r = 0.6 / 0.05 = 12 N on a 2 kg end-effector: 6 N/kg
    cfg = load_config_text(with_section("limits", "tension_min_npkg: 2.0", TORQUE))
    assert cfg.tension_bounds_npkg() == pytest.approx((2.0, 6.0), abs=1e-12)
    # the stricter of the two limits wins
    cfg = load_config_text(with_section("limits", "tension_max_npkg: 8.0", TORQUE))
    assert cfg.tension_bounds_npkg()[1] == pytest.approx(6.0, abs=1e-12)
    cfg = load_config_text(with_section("limits", "tension_max_n: 10.0", TORQUE))
    assert cfg.tension_bounds_npkg()[1] == pytest.approx(5.0, abs=1e-12)
    cfg = load_config_text(TORQUE)
    assert cfg.tension_bounds_npkg() == pytest.approx((0.0, 6.0), abs=1e-12)


def test_torque_limit_without_spool_radius_is_an_error():
    text = MINIMAL.replace("  mass_kg: 1.0\n", "  mass_kg: 1.0\n  motor_torque_max_nm: 0.6\n")
    msg = error_of(text)
    assert "'robot.motor_torque_max_nm' needs 'robot.spool_radius_m'" in msg, msg


def test_planner_bounds_use_the_torque_limit():
    """The tension-maximum rows of the bounds are those of the equivalent N/kg limit."""
    pts = np.c_[np.zeros(101), np.linspace(-0.05, 0.05, 101), np.full(101, 4.6)]
    g = fit_geometry(pts, np.array([0, 101]))
    torque = load_config_text(with_section("limits", "tension_min_npkg: 2.0", TORQUE))
    by_torque = build_bounds(g, np.full(101, np.inf), torque)
    by_npkg = build_bounds(g, np.full(101, np.inf), load_config_text(
        with_section("limits", "tension_min_npkg: 2.0\ntension_max_npkg: 6.0",
                     MINIMAL.replace("mass_kg: 1.0", "mass_kg: 2.0"))))
    assert np.allclose(by_torque.C, by_npkg.C, rtol=0, atol=1e-12)
    at_rest = static_tensions_npkg(pts, torque)
    assert np.allclose(by_torque.C[:, 3:], 6.0 - at_rest, atol=1e-12)


# --------------------------------------------------- line stiffness and spool buildup

def test_line_stiffness_and_buildup_default_off_and_take_one_or_per_cable():
    rob = load_config_text(MINIMAL).robot
    assert rob.line_stiffness_n is None and rob.spool_buildup_m == 0.0
    rob = load_config_text(MINIMAL + "  spool_radius_m: 0.02\n  line_stiffness_n: 20000\n"
                           "  spool_buildup_m: 1.28e-4\n").robot
    assert rob.line_stiffness_n == 20000.0 and isinstance(rob.line_stiffness_n, float)
    assert rob.spool_buildup_m == 1.28e-4
    rob = load_config_text(MINIMAL + "  spool_radius_m: 0.02\n  line_stiffness_n: [1, 2.5, 3]\n"
                           "  spool_buildup_m: [0, 1.0e-4, 2.0e-4]\n").robot
    assert rob.line_stiffness_n == (1.0, 2.5, 3.0) and rob.spool_buildup_m == (0.0, 1e-4, 2e-4)


@pytest.mark.parametrize("text, expect", [
    ("  line_stiffness_n: -5.0\n", "'robot.line_stiffness_n' must be > 0"),
    ("  line_stiffness_n: [1.0, 2.0]\n", "'robot.line_stiffness_n' needs 3 positive entries"),
    ("  line_stiffness_n: [1.0, true, 2.0]\n", "'robot.line_stiffness_n[1]' must be a number"),
    ("  line_stiffness_n: {a: 1}\n", "'robot.line_stiffness_n' must be a number"),
    ("  spool_buildup_m: null\n", "'robot.spool_buildup_m' must be a number"),
    ("  spool_buildup_m: [1.0e-4, -1.0e-4, 0.0]\n", "'robot.spool_buildup_m' needs 3 entries >= 0"),
])
def test_bad_line_stiffness_and_buildup_name_the_key(text, expect):
    assert expect in error_of(MINIMAL + "  spool_radius_m: 0.02\n" + text)
