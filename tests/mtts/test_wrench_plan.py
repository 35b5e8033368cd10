"""More than three cables, planned end to end: a helix on the bundled four-cable configs
and on an eight-cable box, the written samples judged independently of the planner
(finite differences of the positions, tension feasibility by linprog), the tension
columns (the distribution) against Newton's law and the limits, the bundled sample print
on both bundled configs, and the wrench-feasible workspace check."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

from cdpr_slice2traj import pipeline
from cdpr_slice2traj.config import load_config, load_config_text
from cdpr_slice2traj.errors import ConfigError, WorkspaceError

ROOT = Path(__file__).resolve().parents[2]
RATE = 1000.0
DT = 1.0 / RATE
REL_TOL = 0.02
TENSION_TOL = 0.002         # N/kg: check.tension_tol_npkg's default

BOX8 = """robot:
  anchors_m:
""" + "".join(f"    - [{x}, {y}, {z}]\n" for z in (0.0, 3.0) for x in (-1.5, 1.5)
              for y in (-1.2, 1.2)) + """  mass_kg: 1.0
limits:
  speed_mps: 0.5
  accel_mps2: 3.0
  tangential_jerk_mps3: 50.0
  tension_min_n: 1.0
  tension_max_n: 30.0
"""


def helix(centre, radius=0.12, pitch=0.03, turns=1.5, ds=0.001, up=1.0):
    n = int(2 * np.pi * radius * turns / ds)
    t = np.linspace(0, 2 * np.pi * turns, n)
    c = np.asarray(centre, float)
    return c + np.column_stack([radius * np.cos(t) - radius, radius * np.sin(t),
                                up * pitch * t / (2 * np.pi)])


def run(points, cfg):
    job = pipeline.plan_toolpaths(pipeline.toolpaths_from_points(np.asarray(points, float)), cfg,
                                  rate_hz=RATE)
    blocks = list(pipeline.iter_samples(job))
    cat = lambda name: np.concatenate([getattr(b, name) for b in blocks])
    return job, {k: cat(k) for k in ("t_s", "position_m", "length_m", "speed_mps", "tension_n")}


def lp_feasible_excess(p, acc, anchors, g_z, lo, hi):
    """Least L1 residual |M tau - (g - a)| over the tension box, by linprog, per sample."""
    out = np.empty(len(p))
    n = len(anchors)
    for q in range(len(p)):
        d = p[q][None] - anchors
        M = (d / np.linalg.norm(d, axis=1, keepdims=True)).T
        w = np.array([0.0, 0.0, g_z]) - acc[q]
        r = linprog(np.concatenate([np.zeros(n), np.ones(6)]),
                    A_eq=np.hstack([M, np.eye(3), -np.eye(3)]), b_eq=w,
                    bounds=[(lo, hi)] * n + [(0, None)] * 6, method="highs")
        out[q] = r.fun
    return out


CASES = {
    "hangprinter-4": (lambda: load_config(ROOT / "configs" / "hangprinter-4.yaml"), (0.05, 0.0, 0.3), 1.0),
    "suspended-4": (lambda: load_config(ROOT / "configs" / "suspended-4.yaml"), (0.05, 0.0, 1.6), -1.0),
    "eight": (lambda: load_config_text(BOX8), (0.05, 0.0, 1.5), -1.0),
}


@pytest.fixture(scope="module", params=list(CASES))
def planned(request):
    make, centre, up = CASES[request.param]
    cfg = make()
    pts = helix(centre, up=up)
    job, out = run(pts, cfg)
    return cfg, job, out


def test_helix_samples_within_every_limit(planned):
    cfg, job, out = planned
    p = out["position_m"]
    v = (p[2:] - p[:-2]) / (2 * DT)
    acc = (p[2:] - 2 * p[1:-1] + p[:-2]) / DT ** 2
    lim = cfg.limits
    assert np.linalg.norm(v, axis=1).max() <= lim.speed_mps * (1 + REL_TOL)
    assert np.linalg.norm(acc, axis=1).max() <= lim.accel_mps2 * (1 + REL_TOL)
    lo, hi = cfg.tension_bounds_npkg()
    idx = np.arange(0, len(acc), 5)
    ex = lp_feasible_excess(p[1:-1][idx], acc[idx], cfg.anchors(), cfg.gravity_z_mps2, lo, hi)
    assert ex.max() <= TENSION_TOL


def test_tension_columns_are_the_distribution(planned):
    cfg, job, out = planned
    p, tau = out["position_m"], out["tension_n"] / cfg.robot.mass_kg
    lo, hi = cfg.cable_tension_bounds_npkg()
    assert tau.shape[1] == cfg.n_cables
    assert np.all(tau >= lo - 1e-9) and np.all(tau <= hi + 1e-9)
    # Newton's law on the samples: M tau = g - a, a by finite differences
    acc = (p[2:] - 2 * p[1:-1] + p[:-2]) / DT ** 2
    d = p[1:-1, None, :] - cfg.anchors()[None]
    e = d / np.linalg.norm(d, axis=2, keepdims=True)
    w = np.einsum("kn,kni->ki", tau[1:-1], e)
    resid = np.linalg.norm(w - (np.array([0.0, 0.0, cfg.gravity_z_mps2]) - acc), axis=1)
    assert resid.max() < 0.1          # finite-difference acceleration noise, N/kg
    # continuous: no step larger than the motion itself makes
    assert np.abs(np.diff(tau, axis=0)).max() < 0.2


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hangprinter-4", "suspended-4"])
def test_bundled_configs_plan_the_sample_print(name):
    cfg = load_config(ROOT / "configs" / f"{name}.yaml")
    job = pipeline.plan_file(str(ROOT / "samples" / "cura_part.gcode"), cfg)
    blocks = list(pipeline.iter_samples(job))
    tau = np.concatenate([b.tension_n for b in blocks])
    lo, hi = cfg.cable_tension_bounds_npkg()
    m = cfg.robot.mass_kg
    assert tau.shape[1] == 4
    assert tau.min() >= lo.min() * m - 1e-9 and tau.max() <= hi.max() * m + 1e-9
    assert sum(len(b.t_s) for b in blocks) > 1000


def test_outside_the_wrench_workspace_names_the_lines():
    cfg = load_config(ROOT / "configs" / "suspended-4.yaml")
    # G-code (140, 160) is under the centre; x = 1.6 m from it is outside the anchors
    gcode = b"G90\nG1 X140 Y160 Z0.2 F3000\nG1 X160 Y160\nG1 X1800 Y160\nG1 X140 Y160\n"
    with pytest.raises(WorkspaceError) as exc:
        pipeline.toolpaths_from_gcode(gcode, cfg, "t.gcode")
    msg = str(exc.value)
    assert "wrench-feasible" in msg and "lines 4" in msg.replace("lines 4-5", "lines 4")


@pytest.mark.parametrize("extra, key", [
    ("robot:\n  frame: y_up\n", "robot.frame"),
    ("limits:\n  cable_tension_min_n: [1, 1, 1]\n", "limits.cable_tension_min_n"),
    ("limits:\n  cable_tension_min_n: [1, 1, 70, 1]\n", "limits.cable_tension_min_n"),
    ("robot:\n  spool_radii_m: [0.1, 0.1]\n", "robot.spool_radii_m"),
])
def test_bad_ncable_settings_name_the_key(extra, key):
    base = (ROOT / "configs" / "suspended-4.yaml").read_text()
    section, line = extra.split("\n", 1)
    text = base.replace(section + "\n", section + "\n" + line, 1)
    with pytest.raises(ConfigError) as exc:
        load_config_text(text)
    assert key in str(exc.value)


def test_more_than_eight_anchors_refused():
    text = BOX8.replace("  mass_kg", "    - [0.0, 0.0, -1.0]\n  mass_kg")
    with pytest.raises(ConfigError, match="3 to 8"):
        load_config_text(text)


def test_per_cable_limits_in_the_rows():
    text = BOX8 + "  cable_tension_max_n: [30, 30, 30, 30, 30, 30, 30, 12]\n"
    cfg = load_config_text(text)
    lo, hi = cfg.cable_tension_bounds_npkg()
    assert hi[-1] == 12.0 and hi[0] == 30.0 and lo[0] == 1.0
    assert cfg.tension_bounds_npkg() == (1.0, 30.0)


def test_check_config_for_four_cables(tmp_path):
    from click.testing import CliRunner
    from cdpr_slice2traj.cli import main
    cfg = str(ROOT / "configs" / "suspended-4.yaml")
    r = CliRunner().invoke(main, ["check-config", cfg, str(ROOT / "samples" / "cura_part.gcode")])
    assert r.exit_code == 0, r.output
    assert "wrench-feasible" in r.output and "fits" in r.output
    far = tmp_path / "far.gcode"
    far.write_bytes(b"G90\nG1 X140 Y160 Z0.2 F3000\nG1 X1800 Y160\n")
    r = CliRunner().invoke(main, ["check-config", cfg, str(far)])
    assert r.exit_code == 1 and "does NOT fit" in r.output and "lines 3" in r.output


def test_collinear_anchors_refused():
    text = BOX8.split("  anchors_m:")[0] + "  anchors_m:\n" + "".join(
        f"    - [{x}, 0.0, 0.0]\n" for x in (-1.0, 0.0, 1.0, 2.0)) + "  mass_kg: 1.0\n"
    with pytest.raises(ConfigError, match="robot.anchors_m.*on one line"):
        load_config_text(text)
