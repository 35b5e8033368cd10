"""The bundled robots with more than three cables, end to end: the paper's path scaled into
each workspace, a helix, and the shared prints (their first lines, placed on each bed), planned, and every limit read back at every written sample with the analytic
acceleration of the time law (output.assemble.chunk_samples) and a tension reading
independent of the planner (analytic.band_excess4, the four-cable closed form): speed and
total acceleration within 0.1 %, every cable's band within 1e-4 N/kg.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from analytic import band_excess4
from cdpr_slice2traj import pipeline
from cdpr_slice2traj.config import load_config, load_config_text
from cdpr_slice2traj.frontend.gcode import MOTION, parse_gcode
from cdpr_slice2traj.frontend.pathcsv import read_path_csv
from cdpr_slice2traj.frontend.segment import segment
from cdpr_slice2traj.output.assemble import chunk_samples
from shared_data import shared_gcode_dir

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


def assert_within_limits(job, cfg, what):
    samples = [chunk_samples(p, RATE) for p in job.plans]
    pos = np.concatenate([s[1] for s in samples])
    speed = np.concatenate([s[2] for s in samples])
    acc = np.concatenate([s[3] for s in samples])
    # every sample of the motion (the dwells are rest, written apart)
    assert len(pos) == sum(round(float(d) * RATE) for p in job.plans for d in p.duration_s)
    lim = cfg.limits
    assert speed.max() <= lim.speed_mps * (1 + REL), speed.max()
    assert np.linalg.norm(acc, axis=1).max() <= lim.accel_mps2 * (1 + REL)
    lo, hi = cfg.cable_tension_bounds_npkg()
    ex = band_excess4(pos, acc, cfg.anchors(), cfg.gravity_z_mps2, lo, hi)
    assert ex.max() <= TOL_NPKG, (what, ex.max())


@pytest.mark.parametrize("path", ["paper", "helix"])
@pytest.mark.parametrize("name", list(PLACES))
def test_every_limit_on_the_written_samples(name, path):
    cfg = load_config(ROOT / "configs" / f"{name}.yaml")
    centre, size = PLACES[name]
    up = cfg.robot.frame == "z_up"
    pts = (paper_path if path == "paper" else helix)(centre, size, up)
    job = pipeline.plan_toolpaths(pipeline.toolpaths_from_points(pts), cfg, rate_hz=RATE)
    assert_within_limits(job, cfg, (name, path))


# the prints' first lines: their start, skirt and first layers (benchy's 400 lines of
# ArcWelder arcs are already 10 min of printing); about 45 s for all on 2 cores
PREFIX_LINES = {"benchy arcs.gcode": 400}
DEFAULT_PREFIX = 1500


def shared_prints() -> list:
    d = shared_gcode_dir()
    if d is not None:
        return [pytest.param(p, id=p.name) for p in sorted(d.iterdir())
                if p.is_file() and p.suffix.lower() == ".gcode"]
    return [pytest.param(None, marks=pytest.mark.skip(reason="no shared G-code directory"))]


def placed(name: str, data: bytes, gname: str):
    """The bundled config with its bed moved (in the plane) so that the middle of the
    part's extent sits over PLACES' centre; None if nothing moves."""
    path = ROOT / "configs" / f"{name}.yaml"
    cfg = load_config(path)
    moves = parse_gcode(data, gname, home_mm=cfg.gcode.home_mm)
    if not np.any(moves.kind == MOTION):
        return None
    pts = np.asarray(segment(moves, cfg, gname).points_m, float)
    mid = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    origin = np.asarray(cfg.gcode.bed.origin_m, float)
    origin[:2] += np.asarray(PLACES[name][0][:2]) - mid[:2]
    text, n = re.subn(r"origin_m: \[[^\]]*\]",
                      "origin_m: [" + ", ".join(map(repr, origin.tolist())) + "]", path.read_text())
    assert n == 1
    return load_config_text(text)


@pytest.mark.slow
@pytest.mark.shared_data
@pytest.mark.parametrize("gcode", shared_prints())
@pytest.mark.parametrize("name", list(PLACES))
def test_shared_prints_on_the_bed(name, gcode):
    n = PREFIX_LINES.get(gcode.name, DEFAULT_PREFIX)
    data = b"\n".join(gcode.read_bytes().split(b"\n")[:n]) + b"\n"
    cfg = placed(name, data, gcode.name)
    if cfg is None:
        pytest.skip(f"{gcode.name}: no motion in its first {n} lines")
    job = pipeline.plan_file(gcode.name, cfg, rate_hz=RATE, data=data)
    assert_within_limits(job, cfg, (name, gcode.name))
