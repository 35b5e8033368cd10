"""End to end: plan a path with every limit of configs/laval-3dof.yaml and check the
controller-rate output INDEPENDENTLY of the planner, from the sample positions alone.

From the positions p_k at t_k = k / 1000 s (pipeline.iter_samples), with dt = 1 ms:

* speed           |p_{k+1} - p_{k-1}| / (2 dt)                  <= v_max  + 2 %
* acceleration    |p_{k+1} - 2 p_k + p_{k-1}| / dt^2            <= a_max  + 2 %
* tangential jerk third differences of the arc length s_k = sum |p_i - p_{i-1}|, and
                  second differences of the speed |v_k|, both at the stride h = 2
                  samples of docs/model.md's reading             <= j_max  + 10 %
* tensions        tau = M(p_k)^-1 (g - a_k), M the cable unit vectors   in [2, 8] N/kg
                  +- 0.05 N/kg

(the tolerances are those of ``cdpr-plan check``, README "What the checker accepts").
The paper's sample path, and (hypothesis, seeded) random short polylines inside the
workspace.
"""
from __future__ import annotations


import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cdpr_slice2traj import pipeline
from cdpr_slice2traj.config import load_config
from cdpr_slice2traj.frontend.pathcsv import read_path_csv

RATE = 1000.0
DT = 1.0 / RATE
REL_TOL = 0.02            # speed, acceleration
JERK_REL_TOL = 0.10       # tangential jerk
JERK_STRIDE = 2           # samples: docs/model.md's stride at 1 kHz
TENSION_TOL = 0.05        # N/kg


def run(points, cfg):
    job = pipeline.plan_toolpaths(pipeline.toolpaths_from_points(np.asarray(points, float)), cfg,
                                  rate_hz=RATE)
    blocks = list(pipeline.iter_samples(job))
    cat = lambda name: np.concatenate([getattr(b, name) for b in blocks])
    return job, {k: cat(k) for k in ("index", "t_s", "position_m", "length_m", "speed_mps",
                                      "tension_n")}


def finite_differences(p):
    """Speed, |acceleration| and acceleration vectors at the interior samples 1..K-2,
    tangential jerk by third differences of arc length and by second differences of speed."""
    v = (p[2:] - p[:-2]) / (2 * DT)
    acc = (p[2:] - 2 * p[1:-1] + p[:-2]) / DT ** 2
    speed = np.linalg.norm(v, axis=1)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    h, H = JERK_STRIDE, JERK_STRIDE * DT
    jerk_s = np.abs(s[4 * h:] - 2 * s[3 * h:-h] + 2 * s[h:-3 * h] - s[:-4 * h]) / (2 * H ** 3)
    sp = np.linalg.norm(p[2 * h:] - p[:-2 * h], axis=1) / (2 * H)
    jerk_v = np.abs(sp[2 * h:] - 2 * sp[h:-h] + sp[:-2 * h]) / H ** 2
    return speed, np.linalg.norm(acc, axis=1), acc, jerk_s, jerk_v


def tensions_from_positions(helpers, p, anchors):
    _, _, acc, _, _ = finite_differences(p)
    return helpers.tensions(p[1:-1], acc, anchors)


def worst(values, limit, times):
    """A readable summary of the samples above ``limit``."""
    bad = np.flatnonzero(values > limit)
    if not len(bad):
        return ""
    order = bad[np.argsort(values[bad])[::-1]][:8]
    return (f"{len(bad)} samples above {limit:g}: "
            + ", ".join(f"t={times[i]:.3f}s {values[i]:.2f}" for i in order))


# ------------------------------------------------------------------------- the paper's path

@pytest.fixture(scope="module")
def cfg(helpers):
    return load_config(helpers.ROOT / "configs" / "laval-3dof.yaml")


@pytest.fixture(scope="module")
def paper(helpers, cfg):
    pts = read_path_csv(helpers.ROOT / "samples" / "paper_path.csv")
    job, out = run(pts, cfg)
    return pts, job, out


def test_output_time_grid_and_ends(paper):
    pts, job, out = paper
    k = out["index"]
    assert np.array_equal(k, np.arange(len(k)))
    assert np.array_equal(out["t_s"], k / RATE)
    assert len(k) == round(job.duration_s * RATE) + 1
    p = out["position_m"]
    assert np.allclose(p[0], pts[0], atol=1e-12) and np.allclose(p[-1], pts[-1], atol=1e-12)
    # the sharp corner (the one turn above 30 degrees) is passed exactly, at rest
    d = np.diff(pts, axis=0)
    c = np.einsum("ij,ij->i", d[:-1], d[1:]) / (np.linalg.norm(d[:-1], axis=1)
                                                * np.linalg.norm(d[1:], axis=1))
    corner = pts[int(np.argmin(c)) + 1]
    i = int(np.argmin(np.linalg.norm(p - corner, axis=1)))
    assert np.linalg.norm(p[i] - corner) < 1e-9
    assert np.linalg.norm(p[i + 1] - p[i - 1]) / (2 * DT) < 1e-3


def test_lengths_are_the_positions_cable_lengths(paper, cfg):
    _, _, out = paper
    p, l = out["position_m"], out["length_m"]
    want = np.linalg.norm(p[:, None, :] - cfg.anchors()[None], axis=2)
    assert np.abs(l - want).max() < 1e-12


def test_positions_follow_the_path(paper):
    """Every sample lies within 5 um of the input polyline (0.5 mm chords of the curve):
    the distance to the segments next to the 4 nearest vertices."""
    from scipy.spatial import cKDTree
    pts, _, out = paper
    q = out["position_m"]
    _, near = cKDTree(pts).query(q, k=4)
    best = np.full(len(q), np.inf)
    for col in range(near.shape[1]):
        for off in (-1, 0):
            i = np.clip(near[:, col] + off, 0, len(pts) - 2)
            a, b = pts[i], pts[i + 1]
            d = b - a
            t = np.clip(np.einsum("ij,ij->i", q - a, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
            best = np.minimum(best, np.linalg.norm(q - (a + t[:, None] * d), axis=1))
    assert best.max() < 5e-6, best.max()


def test_speed_within_limit(paper, cfg):
    _, _, out = paper
    speed, _, _, _, _ = finite_differences(out["position_m"])
    lim = cfg.limits.speed_mps * (1 + REL_TOL)
    assert speed.max() <= lim, worst(speed, lim, out["t_s"][1:-1])
    assert speed.max() > 0.9 * cfg.limits.speed_mps           # and it does go fast


def test_acceleration_within_limit(paper, cfg):
    _, _, out = paper
    _, acc, _, _, _ = finite_differences(out["position_m"])
    lim = cfg.limits.accel_mps2 * (1 + REL_TOL)
    assert acc.max() <= lim, worst(acc, lim, out["t_s"][1:-1])


def test_tangential_jerk_within_limit_arc_length(paper, cfg):
    _, _, out = paper
    _, _, _, jerk_s, _ = finite_differences(out["position_m"])
    lim = cfg.limits.tangential_jerk_mps3 * (1 + JERK_REL_TOL)
    # jerk_s[i] spans samples i..i+4h: report it at i + 2h
    assert jerk_s.max() <= lim, worst(jerk_s, lim, out["t_s"][:-4 * JERK_STRIDE] + 2 * JERK_STRIDE * DT)


def test_tangential_jerk_within_limit_speed(paper, cfg):
    _, _, out = paper
    _, _, _, _, jerk_v = finite_differences(out["position_m"])
    lim = cfg.limits.tangential_jerk_mps3 * (1 + JERK_REL_TOL)
    h = JERK_STRIDE
    assert jerk_v.max() <= lim, worst(jerk_v, lim, out["t_s"][2 * h:-2 * h])


def test_tensions_within_limits(helpers, paper, cfg):
    _, _, out = paper
    tau = tensions_from_positions(helpers, out["position_m"], cfg.anchors())
    lo, hi = cfg.tension_bounds_npkg()
    t = out["t_s"][1:-1]
    assert tau.min() >= lo - TENSION_TOL, worst(lo - tau.min(axis=1), TENSION_TOL, t)
    assert tau.max() <= hi + TENSION_TOL, worst(tau.max(axis=1) - hi, TENSION_TOL, t)
    # the tension limits are what shapes this path (paper, section 4): they are reached
    assert tau.min() < lo + 0.1 or tau.max() > hi - 0.1


def test_reported_speed_agrees_with_the_positions(paper, cfg):
    _, _, out = paper
    speed, _, _, _, _ = finite_differences(out["position_m"])
    assert np.abs(out["speed_mps"][1:-1] - speed).max() < 0.01 * cfg.limits.speed_mps


def test_reported_tensions_within_limits(paper, cfg):
    """The output's own (instantaneous) tension column, not only the differenced one: where
    the path's curvature changes within a millimetre the acceleration changes within a
    couple of samples (no total-jerk limit here), which second differences smooth out."""
    _, _, out = paper
    tau = out["tension_n"] / cfg.robot.mass_kg
    lo, hi = cfg.tension_bounds_npkg()
    assert tau.min() >= lo - TENSION_TOL and tau.max() <= hi + TENSION_TOL, (tau.min(), tau.max())


def test_duration_is_not_below_the_speed_and_tension_optimum(paper):
    """With speed and tension limits alone the optimum is 4.432 s (paper; TOPP-RA 4.4-4.7 s
    in test_paper_path.py); every further limit can only make it longer."""
    _, job, _ = paper
    assert job.duration_s >= 4.40


# ------------------------------------------------------------------------- random polylines

BOX = dict(x=(-0.4, 0.4), y=(-0.4, 0.4), z=(4.6, 5.2))


def static_margin(helpers, pts, anchors, lo, hi):
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    dense = np.concatenate([pts[i] + np.linspace(0, 1, 20)[:, None] * (pts[i + 1] - pts[i])
                            for i in range(len(seg))])
    f = np.linalg.solve(helpers.unit_vectors(dense, anchors),
                        np.tile([0.0, 0.0, helpers.G], (len(dense), 1))[:, :, None])[:, :, 0]
    return min(f.min() - lo, hi - f.max())


point = st.tuples(st.floats(*BOX["x"]), st.floats(*BOX["y"]), st.floats(*BOX["z"]))


@settings(max_examples=12, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(point, min_size=2, max_size=4))
def test_random_polylines_respect_speed_accel_and_tension(helpers, cfg, vertices):
    pts = np.array(vertices)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assume(seg.min() >= 0.005)                  # not a point repeated, or nearly
    lo, hi = cfg.tension_bounds_npkg()
    assert static_margin(helpers, pts, cfg.anchors(), lo, hi) > 0.3   # the box is inside
    _, out = run(pts, cfg)
    p = out["position_m"]
    assert np.allclose(p[0], pts[0], atol=1e-12) and np.allclose(p[-1], pts[-1], atol=1e-12)
    speed, acc, accv, _, _ = finite_differences(p)
    t = out["t_s"][1:-1]
    assert speed.max() <= cfg.limits.speed_mps * (1 + REL_TOL), worst(speed, 2.04, t)
    assert acc.max() <= cfg.limits.accel_mps2 * (1 + REL_TOL), worst(acc, 4.08, t)
    tau = helpers.tensions(p[1:-1], accv, cfg.anchors())
    assert tau.min() >= lo - TENSION_TOL and tau.max() <= hi + TENSION_TOL, (tau.min(), tau.max())
