"""The checker's tolerances come from the file's own noise (issue 11): the noise floor of the
written digits is measured and reported, a trajectory at its limits passes, the same one
played 1 % faster (times / 1.01: jerk +3 %) fails.

The reference trajectories are straight-line S-curves built here in closed form (piecewise
cubic, jerk exactly +-J): on a straight line every reading of the checker is a positive
weighted average of the true derivative, so the exact samples read at most the limit and
only the 1 nm rounding of the written lengths adds to it.
"""
from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cdpr_slice2traj.check.checker import check_arrays, check_trajectory, format_report
from cdpr_slice2traj.check.kinematics import position_noise_gain
from cdpr_slice2traj.check.noise import length_resolution_m
from cdpr_slice2traj.config import load_config

ROOT = Path(__file__).resolve().parents[2]
CFG_PATH = ROOT / "configs" / "laval-3dof.yaml"
CFG = load_config(CFG_PATH)
A = CFG.anchors()
P0 = np.array([-0.55, -0.2, 4.95])
U = np.array([0.8, 0.3, 0.1]) / np.linalg.norm([0.8, 0.3, 0.1])


def ik(p):
    return np.linalg.norm(p[:, None, :] - A[None], axis=2)


def scurve(J=50.0, Amax=3.0, V=1.5, cruise_s=0.2, rate=1000.0, rest_s=0.1):
    """t (K,), arc length s (K,) of a 7-phase S-curve: jerk +-J, acceleration Amax, speed V."""
    tj = Amax / J
    ta = V / Amax - tj
    pieces = [(rest_s, 0.0), (tj, J), (ta, 0.0), (tj, -J), (cruise_s, 0.0), (tj, -J),
              (ta, 0.0), (tj, J), (rest_s, 0.0)]
    total = sum(d for d, _ in pieces)
    t = np.arange(int(math.floor(total * rate)) + 1) / rate
    s = np.empty_like(t)
    t0, s0, v0, a0 = 0.0, 0.0, 0.0, 0.0
    for d, j in pieces:
        inside = (t >= t0) & (t <= t0 + d)
        tau = t[inside] - t0
        s[inside] = s0 + v0 * tau + a0 * tau ** 2 / 2 + j * tau ** 3 / 6
        s0, v0, a0 = s0 + v0 * d + a0 * d * d / 2 + j * d ** 3 / 6, v0 + a0 * d + j * d * d / 2, a0 + j * d
        t0 += d
    s[t > t0] = s0
    return t, s


def write_csv(path, t, L, t_fmt="%.9f"):
    with open(path, "w") as fh:
        fh.write("t_s," + ",".join(f"l{k + 1}_m" for k in range(L.shape[1])) + "\n")
        np.savetxt(fh, np.column_stack([t, L]), fmt=[t_fmt] + ["%.9f"] * L.shape[1], delimiter=",")
    return Path(path)


def failing(r):
    return {q.key for q in r.failures}


@pytest.fixture(scope="module")
def line(tmp_path_factory):
    t, s = scurve()
    L = np.round(ik(P0 + s[:, None] * U), 9)
    return t, L, write_csv(tmp_path_factory.mktemp("l") / "line.csv", t, L)


# ---------------------------------------------------------------------------- noise floor

def test_resolution_of_the_written_digits():
    rng = np.random.default_rng(5)
    L = rng.uniform(3.0, 9.0, (3, 2000))
    for d in (3, 6, 9, 12):
        assert length_resolution_m(np.round(L, d)) == pytest.approx(10.0 ** -d)
    # full doubles: the spacing of doubles, not a decimal resolution
    assert length_resolution_m(L) <= 1e-14


def test_noise_floor_is_reported_and_propagated(line):
    t, L, path = line
    r = check_trajectory(path, CFG)
    assert r.ok, format_report(r)
    tol = r.tolerances
    assert tol["length_resolution_m"] == pytest.approx(1e-9)
    assert tol["length_sigma_m"] == pytest.approx(1e-9 / math.sqrt(12))
    assert tol["jerk_stride_samples"] == 2
    jt = r.quantity("tangential_jerk")
    # sigma = s_l G sqrt(10) / (2 H^3), H = 2 ms, G the FK gain at the worst sample
    g = position_noise_gain(np.array(jt.position_m)[:, None], A)[0]
    assert 1.0 < g < 3.0
    want = 1e-9 / math.sqrt(12) * g * math.sqrt(10) / (2 * 0.002 ** 3)
    assert jt.noise_sigma == pytest.approx(want, rel=1e-6)
    assert jt.allowed == pytest.approx(50.0 * 1.005 + 5 * want, rel=1e-9)
    assert jt.tolerance == "limit x 1.005 + 5 sigma"
    # and the measured noise of the written digits is within that floor: the rounded and
    # the exact samples differ by a few sigma at most
    exact = check_arrays(t, ik(P0 + scurve()[1][:, None] * U), CFG)
    assert exact.quantity("tangential_jerk").noise_sigma < 1e-4
    assert abs(jt.worst - exact.quantity("tangential_jerk").worst) < 5 * jt.noise_sigma
    assert exact.quantity("tangential_jerk").worst <= 50.0 + 1e-6
    text = format_report(r)
    assert "noise floor: lengths written to 1e-09 m" in text
    assert "tolerance: tangential jerk |d3s/dt3|: limit x 1.005 + 5 sigma" in text
    d = r.to_dict()
    q = next(q for q in d["quantities"] if q["key"] == "tension_min")
    assert q["tolerance"] == "limit - 0.002 N/kg - 5 sigma" and q["noise_sigma"] > 0


def test_a_noise_floor_that_hides_the_limit_is_said(tmp_path, line):
    t, L, _ = line
    r = check_trajectory(write_csv(tmp_path / "coarse.csv", t, np.round(L, 6)), CFG)
    assert r.tolerances["length_resolution_m"] == pytest.approx(1e-6)
    assert any("resolve tangential jerk" in n for n in r.notes), r.notes


# ---------------------------------------------------------------------------- 1 % faster

def test_at_the_jerk_limit_passes_and_one_percent_faster_fails(tmp_path, line):
    t, L, path = line
    r = check_trajectory(path, CFG)
    assert r.ok, format_report(r)
    assert r.quantity("tangential_jerk").worst == pytest.approx(50.0, abs=0.5)
    fast = check_trajectory(write_csv(tmp_path / "fast.csv", t / 1.01, L), CFG)
    assert fast.rate_hz == pytest.approx(1010.0) and fast.rate_source == "file"
    # speed 1.515 of 2, acceleration 3.06 of 4: the jerk alone (+3 %) fails
    assert failing(fast) == {"tangential_jerk"}, format_report(fast)
    assert fast.quantity("tangential_jerk").worst == pytest.approx(50 * 1.01 ** 3, abs=0.5)
    # 0.3 % faster (jerk +0.9 %) is within the relative slack and the noise allowance
    assert check_trajectory(write_csv(tmp_path / "f3.csv", t / 1.003, L), CFG).ok


def test_speed_and_acceleration_at_their_limits(tmp_path):
    # 4 m/s^2 along this line slackens a cable below 2 N/kg: a lower tension limit here
    cfg = dataclasses.replace(CFG, limits=dataclasses.replace(CFG.limits, tension_min_npkg=1.0))
    t, s = scurve(J=50.0, Amax=4.0, V=2.0, cruise_s=0.3)
    L = np.round(ik(P0 + s[:, None] * U), 9)
    r = check_trajectory(write_csv(tmp_path / "full.csv", t, L), cfg)
    assert r.ok, format_report(r)
    assert r.quantity("speed").worst == pytest.approx(2.0, rel=1e-6)
    assert r.quantity("accel").worst == pytest.approx(4.0, rel=1e-3)
    fast = check_trajectory(write_csv(tmp_path / "fast.csv", t / 1.01, L), cfg)
    assert {"speed", "accel", "tangential_jerk", "step"} <= failing(fast), format_report(fast)


def test_tension_tolerance_is_the_band_plus_its_noise():
    cfg = dataclasses.replace(CFG, check=dataclasses.replace(CFG.check, tension_tol_npkg=0.01))
    t, s = scurve()
    L = ik(P0 + s[:, None] * U)
    r = check_arrays(t, L, cfg)
    lo = r.quantity("tension_min").worst
    ok = dataclasses.replace(cfg, limits=dataclasses.replace(cfg.limits, tension_min_npkg=lo + 0.009))
    bad = dataclasses.replace(cfg, limits=dataclasses.replace(cfg.limits, tension_min_npkg=lo + 0.011))
    assert check_arrays(t, L, ok).quantity("tension_min").ok
    assert not check_arrays(t, L, bad).quantity("tension_min").ok


# ---------------------------------------------------------------------------- the planner

def _plan(path_csv, out, *extra):
    res = subprocess.run([sys.executable, "-m", "cdpr_slice2traj.cli", str(path_csv), "-c",
                          str(CFG_PATH), "-o", str(out), "-q", *extra], capture_output=True,
                         text=True, timeout=900)
    assert res.returncode == 0, res.stderr
    return out


def test_the_planners_straight_line_passes_and_one_percent_faster_fails(tmp_path):
    """A planned straight line: within its limits (the S-curve's own jerk), passes; the
    same samples 1 % faster exceed the speed and acceleration it plans to the limit."""
    src = tmp_path / "line.csv"
    src.write_text("x,y,z\n-0.8,-0.3,4.9\n0.8,0.3,5.1\n")
    out = _plan(src, tmp_path / "traj.csv")
    r = check_trajectory(out, CFG)
    assert r.ok, format_report(r)
    data = np.loadtxt(out, delimiter=",", skiprows=1, usecols=(0, 1, 2, 3))
    fast = check_trajectory(write_csv(tmp_path / "fast.csv", data[:, 0] / 1.01, data[:, 1:]), CFG)
    assert {"speed", "accel"} <= failing(fast), format_report(fast)


@pytest.mark.slow
def test_the_planners_print_passes_and_one_percent_faster_fails(tmp_path):
    """samples/cura_part.gcode planned with configs/laval-3dof.yaml. Its expectation that the
    planner's output passes holds today on this print (tangential jerk 50.31 of 50.78
    allowed); on the shared prints it needs the planner side of issue 11 (branch limits:
    the written samples within limit x 1.005)."""
    out = _plan(ROOT / "samples" / "cura_part.gcode", tmp_path / "cura.csv")
    r = check_trajectory(out, CFG)
    assert r.ok, format_report(r)
    data = np.loadtxt(out, delimiter=",", skiprows=1, usecols=(0, 1, 2, 3))
    fast = check_trajectory(write_csv(tmp_path / "fast.csv", data[:, 0] / 1.01, data[:, 1:]), CFG)
    assert "tangential_jerk" in failing(fast), format_report(fast)


def test_the_noise_floor_bounds_the_rounding_noise_it_models():
    """Rounded and exact samples of the same S-curve read differently by the rounding noise:
    its rms is the reported floor sigma (a cable's: sigma itself, within the scatter of an
    rms over ~1000 correlated samples; a position's: below it, G bounding every direction)
    and no sample differs by the allowed 5 sigma."""
    from cdpr_slice2traj.check.kinematics import fk_columns
    from cdpr_slice2traj.check.noise import ONE_SIDED_JERK_NOISE
    from cdpr_slice2traj.check.readings import cable_rates, jerk_stride, motion

    t, s = scurve()
    L = ik(P0 + s[:, None] * U).T
    Lr = np.round(L, 9)
    h = jerk_stride(1000.0)
    ex, ro = motion(fk_columns(L, A)[0], 1e-3, h), motion(fk_columns(Lr, A)[0], 1e-3, h)
    r = check_arrays(t, Lr.T, CFG)
    moving = ex.speed_mps > 0.01
    # the tangential jerk's one-sided samples (next to the rests) have a noisier stencil:
    # their floor is ONE_SIDED_JERK_NOISE times the 5-point one's
    one_sided = ro.jerk_t_one_sided
    f_jt = np.where(one_sided, ONE_SIDED_JERK_NOISE, 1.0)
    assert 0 < np.count_nonzero(one_sided) < 40
    for key, a, b, f in (("tangential_jerk", ex.jerk_t_mps3, ro.jerk_t_mps3, f_jt),
                         ("accel", np.linalg.norm(ex.accel_mps2, axis=0),
                          np.linalg.norm(ro.accel_mps2, axis=0), 1.0),
                         ("cable_jerk", cable_rates(L, 1e-3, h)[2][0],
                          cable_rates(Lr, 1e-3, h)[2][0], 1.0)):
        d = ((b - a) / f)[moving]
        sigma = r.quantity(key).noise_sigma_max / np.max(f)
        rms = float(np.sqrt(np.mean(d * d)))
        assert sigma / 4 < rms <= 1.15 * sigma, (key, rms, sigma)
        assert np.abs(d).max() < 5 * sigma, key
    d1 = (ro.jerk_t_mps3 - ex.jerk_t_mps3)[one_sided]
    assert np.abs(d1).max() < 5 * r.quantity("tangential_jerk").noise_sigma_max
