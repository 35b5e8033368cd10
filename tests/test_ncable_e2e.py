"""The bundled robots with more than three cables, end to end: the paper's path scaled into
each workspace and a helix, planned, and every limit read back at every written sample
with the analytic acceleration of the time law (output.assemble.chunk_samples) and a
tension reading independent of the planner (analytic.band_excess4, the four-cable closed
form): speed and total acceleration within 0.1 %, every cable's band within 1e-4 N/kg.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from analytic import band_excess4
from cdpr_slice2traj import pipeline
from cdpr_slice2traj.config import load_config
from cdpr_slice2traj.frontend.pathcsv import read_path_csv
from cdpr_slice2traj.output.assemble import chunk_samples

ROOT = Path(__file__).resolve().parents[1]
RATE = 1000.0
TOL_NPKG = 1e-4
REL = 1e-3
# a point well inside each workspace (robot frame) and the box the paths are scaled into
PLACES = {"hangprinter-4": ((-0.05, -0.15, 0.3), 0.4), "suspended-4": ((0.0, 0.0, 1.6), 0.6)}


def paper_path(centre, size, up):
    p = read_path_csv(ROOT / "samples" / "paper_path.csv")
    p = (p - 0.5 * (p.min(axis=0) + p.max(axis=0))) * (size / np.ptp(p, axis=0).max())
    # the paper's frame is z down
    return np.asarray(centre) + p * np.array([1.0, 1.0, -1.0 if up else 1.0])


def helix(centre, size, up, turns=2.0, ds=0.001):
    r, pitch = 0.25 * size, 0.1 * size
    t = np.linspace(0, 2 * np.pi * turns, int(2 * np.pi * r * turns / ds))
    return np.asarray(centre) + np.column_stack([r * np.cos(t) - r, r * np.sin(t),
                                                 (1.0 if up else -1.0) * pitch * t / (2 * np.pi)])


@pytest.mark.parametrize("path", ["paper", "helix"])
@pytest.mark.parametrize("name", list(PLACES))
def test_every_limit_on_the_written_samples(name, path):
    cfg = load_config(ROOT / "configs" / f"{name}.yaml")
    centre, size = PLACES[name]
    up = cfg.robot.frame == "z_up"
    pts = (paper_path if path == "paper" else helix)(centre, size, up)
    job = pipeline.plan_toolpaths(pipeline.toolpaths_from_points(pts), cfg, rate_hz=RATE)
    samples = [chunk_samples(p, RATE) for p in job.plans]
    pos = np.concatenate([s[1] for s in samples])
    speed = np.concatenate([s[2] for s in samples])
    acc = np.concatenate([s[3] for s in samples])
    assert len(pos) == round(job.duration_s * RATE)
    lim = cfg.limits
    assert speed.max() <= lim.speed_mps * (1 + REL), speed.max()
    assert np.linalg.norm(acc, axis=1).max() <= lim.accel_mps2 * (1 + REL)
    lo, hi = cfg.cable_tension_bounds_npkg()
    ex = band_excess4(pos, acc, cfg.anchors(), cfg.gravity_z_mps2, lo, hi)
    assert ex.max() <= TOL_NPKG, (name, path, ex.max())
