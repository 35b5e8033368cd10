"""Issue 11: the tensions of the planned time law (tau = W (g - p''), p'' analytic from
the law at every written sample, the tension column the writers write) lie within
[tau_min, tau_max] to 1e-4 N/kg, with every limit of configs/laval-3dof.yaml.

The paper's path reached 1.9959 N/kg and the issue's helix 8.0058 (the planner's check
allowed 0.5 % of the band, 0.03 N/kg). Speed and total acceleration hold to 0.1 %.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cdpr_slice2traj import pipeline
from cdpr_slice2traj.config import load_config
from cdpr_slice2traj.frontend.pathcsv import read_path_csv

TOL_NPKG = 1e-4


def helix_points(step_m=5e-4):
    """The issue's helix: 3 turns of radius 0.5 m, 0.3 m descent per turn (9.5 m), its
    middle 3.5 m below the anchors' centroid (z down)."""
    turns, r, pitch = 3.0, 0.5, 0.3
    th = np.linspace(0.0, 2 * math.pi * turns, int(turns * math.hypot(2 * math.pi * r, pitch) / step_m) + 1)
    return np.column_stack([r * np.cos(th), r * np.sin(th),
                            3.5 - 0.5 * turns * pitch + pitch * th / (2 * math.pi)])


@pytest.fixture(scope="module")
def cfg(helpers):
    return load_config(helpers.ROOT / "configs" / "laval-3dof.yaml")


def written(points, cfg, rate_hz=1000.0):
    job = pipeline.plan_toolpaths(pipeline.toolpaths_from_points(points), cfg, rate_hz=rate_hz)
    blocks = list(pipeline.iter_samples(job))
    cat = lambda k: np.concatenate([getattr(b, k) for b in blocks])   # noqa: E731
    return job, cat("tension_n") / cfg.robot.mass_kg, cat("speed_mps"), cat("position_m")


@pytest.mark.parametrize("name", ["paper path", "helix"])
def test_planned_tensions_within_the_band(helpers, cfg, name):
    pts = (read_path_csv(helpers.ROOT / "samples" / "paper_path.csv")
           if name == "paper path" else helix_points())
    _, tau, speed, P = written(pts, cfg)
    lo, hi = cfg.tension_bounds_npkg()
    assert tau.min() >= lo - TOL_NPKG, (name, tau.min())
    assert tau.max() <= hi + TOL_NPKG, (name, tau.max())
    # the band binds (these are not slow trajectories that never reach it)
    assert tau.min() < lo + 0.05 and tau.max() > hi - 0.05, (tau.min(), tau.max())
    assert speed.max() <= cfg.limits.speed_mps * 1.001
    acc = np.linalg.norm(P[2:] - 2 * P[1:-1] + P[:-2], axis=1) / 1e-6
    assert acc.max() <= cfg.limits.accel_mps2 * 1.001, acc.max()
