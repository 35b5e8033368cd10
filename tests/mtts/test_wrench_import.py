"""cdpr-plan import-config on the public Hangprinter config.g: the YAML it writes loads,
holds the M669 anchors and M666 settings (hand-converted here), names every setting used
and ignored, plans the bundled sample print; a config without Hangprinter kinematics is
refused."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cdpr_slice2traj.config import load_config_text
from cdpr_slice2traj.errors import ConfigError
from cdpr_slice2traj.rrf_import import import_rrf

ROOT = Path(__file__).resolve().parents[2]
CONFIG_G = [p for p in (ROOT.parent / "shared" / "gcode" / "config.g",
                        Path("/work/shared/gcode/config.g")) if p.exists()]


@pytest.fixture(scope="module")
def yaml_text():
    if not CONFIG_G:
        pytest.skip("../shared/gcode/config.g not present")
    return import_rrf(CONFIG_G[0].read_text(), "config.g")


@pytest.mark.shared_data
def test_import_reads_the_hangprinter_settings(yaml_text):
    cfg = load_config_text(yaml_text)
    assert cfg.robot.frame == "z_up" and cfg.n_cables == 4
    assert cfg.anchors() == pytest.approx(np.array(
        [[0.0, -1.61098, -0.13153], [1.31422, 1.26814, -0.12128],
         [-1.41573, 0.70761, -0.12182], [0.0, 0.00001, 2.29983]]), abs=1e-9)
    assert cfg.robot.spool_radii_m == pytest.approx((0.075546, 0.075659, 0.076128, 0.075192))
    assert cfg.robot.mechanical_advantage == (2.0, 2.0, 2.0, 4.0)
    assert cfg.robot.motor.gear_ratio == pytest.approx(255 / 20)
    assert cfg.robot.motor.counts_per_rev == 25.0
    assert cfg.robot.mass_kg == 1.0
    assert cfg.robot.spool_buildup_m == pytest.approx(0.128181e-3 * 1)     # Q (mm) x O
    assert cfg.robot.line_stiffness_n == 20000.0                           # S
    lim = cfg.limits
    assert (lim.tension_min_n, lim.tension_max_n, lim.tension_target_n) == (2.0, 70.0, 10.0)
    assert lim.accel_mps2 == pytest.approx(10.0) and lim.speed_mps == pytest.approx(0.6)


@pytest.mark.shared_data
def test_import_names_every_setting(yaml_text):
    used = yaml_text.split("# used:")[1].split("# ignored:")[0]
    ignored = yaml_text.split("# ignored:")[1]
    for s in ("M669 A0.0:-1610.98:-131.53", "M666 R75.546", "M666 U2:2:2:4", "M666 W1.0",
              "M666 I0.0", "M666 X70.0", "M666 T10.0", "M201 X10000", "M203 X36000",
              "M666 Q0.128181", "M666 S20000.0", "M666 O1:1:1:1"):
        assert s in used
    for s in ("M666 Q", "M666 S", "M666 O"):
        assert s not in ignored
    for s, why in (("M204 P2000", "one limit"), ("M669 S430", "rate"), ("M566", "jerk")):
        line = next(ln for ln in ignored.splitlines() if s in ln)
        assert why in line
    # every non-comment line of config.g is accounted for
    text = CONFIG_G[0].read_text().splitlines()
    listed = {int(ln.split("line ")[1].split(":")[0]) for ln in yaml_text.splitlines()
              if ln.startswith("#   line ")}
    real = {i for i, ln in enumerate(text, 1) if ln.split(";", 1)[0].strip()}
    assert listed == real


@pytest.mark.shared_data
@pytest.mark.slow
def test_imported_config_plans_the_sample(yaml_text):
    from cdpr_slice2traj import pipeline
    cfg = load_config_text(yaml_text)
    job = pipeline.plan_file(str(ROOT / "samples" / "cura_part.gcode"), cfg)
    tau = np.concatenate([b.tension_n for b in pipeline.iter_samples(job)])
    assert tau.min() >= 2.0 - 1e-9 and tau.max() <= 70.0 + 1e-9


def test_import_buildup_per_cable_and_absent():
    """Q is per line; a spool winding O lines grows O times as fast: Q O / 1000 m per cable,
    one value when all agree. Q0 and S0 (RRF: off) write no key, nor S without a mover
    mass (RRF's W0 turns flex compensation off)."""
    head = "M669 K6 A0:-1000:0 B1000:1000:0 C-1000:1000:0 D0:0:2000\nM666 R50:50:50:50\n"
    cfg = load_config_text(import_rrf(head + "M666 W0.5 Q0.2 O1:2:1:3 S1500\n"))
    assert cfg.robot.spool_buildup_m == pytest.approx((2e-4, 4e-4, 2e-4, 6e-4))
    assert cfg.robot.line_stiffness_n == 1500.0
    cfg = load_config_text(import_rrf(head + "M666 W0.5 Q0 S0\n"))
    assert cfg.robot.spool_buildup_m == 0.0 and cfg.robot.line_stiffness_n is None
    text = import_rrf(head + "M666 W0 S1500\n")
    assert load_config_text(text).robot.line_stiffness_n is None and "W0" in text


def test_not_a_hangprinter_is_refused():
    with pytest.raises(ConfigError, match="M669 K6"):
        import_rrf("G21\nM669 K0\nM666 W1\n")
    with pytest.raises(ConfigError, match="anchors"):
        import_rrf("M669 K6\nM669 A0:0:0 B1:0:0 C0:1:0\n")


def test_a_target_below_the_raised_minimum_is_moved_into_the_band():
    """RRF allows M666 T below a 0 N minimum; the import raises the minimum to 2 N, so it
    moves the target to 2 N (said in a comment) and the YAML loads."""
    head = "M669 K6 A0:-1000:0 B1000:1000:0 C-1000:1000:0 D0:0:2000\nM666 R50:50:50:50 W1\n"
    text = import_rrf(head + "M666 I0:0:0:0 X70:70:70:70 T1\n")
    assert load_config_text(text).limits.tension_target_n == 2.0
    assert "M666 T1: moved into the band" in text
    text = import_rrf(head + "M666 I0:0:0:0 X8:8:8:8 T10\n")
    assert load_config_text(text).limits.tension_target_n == 8.0
