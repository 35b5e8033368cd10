"""Shared helpers of the planner tests (test_pathsplit, test_vcon, test_acon, test_arest,
test_jcon, test_planner, test_planner_e2e): robot configs built from YAML text with the
paper's anchors (configs/laval-3dof.yaml, Table 1), xyz polylines turned into subpaths and
planned, and the independent physics (cable unit vectors, tensions) the tests check
against. The test files reach them through the session-scoped ``helpers`` fixture (a namespace,
so hypothesis tests can use it too).
"""
from __future__ import annotations

import dataclasses
import math
import types
from pathlib import Path

import numpy as np
import pytest

from cdpr_slice2traj.mtts.bounds import build_bounds
from cdpr_slice2traj.config import load_config_text
from cdpr_slice2traj.mtts.geometry import fit_geometry
from cdpr_slice2traj.mtts.pathsplit import pathsplit
from cdpr_slice2traj.mtts.planner import plan_subpaths
from cdpr_slice2traj.types import Toolpaths

ROOT = Path(__file__).resolve().parents[1]
LAVAL_ANCHORS = ((5.0655, -1.9978, -0.0652), (-5.1958, -2.3085, -0.0096),
                 (0.1302, 4.3064, 0.0747))
G = 9.81


def config_text(limits: dict | None = None, *, anchors=LAVAL_ANCHORS, mass_kg: float = 1.0,
                robot_extra: dict | None = None, planner: dict | None = None) -> str:
    """YAML of a robot config: the given anchors and mass, only the limits given."""
    lines = ["robot:", "  anchors_m:"]
    lines += [f"    - [{float(a[0])!r}, {float(a[1])!r}, {float(a[2])!r}]" for a in anchors]
    lines.append(f"  mass_kg: {mass_kg!r}")
    for k, v in (robot_extra or {}).items():
        lines.append(f"  {k}: {v!r}")
    if limits:
        lines.append("limits:")
        lines += [f"  {k}: {v!r}" for k, v in limits.items()]
    if planner:
        lines.append("planner:")
        lines += [f"  {k}: {v!r}" for k, v in planner.items()]
    return "\n".join(lines) + "\n"


def make_config(limits: dict | None = None, **kw):
    return load_config_text(config_text(limits, **kw))


def subpaths_of(points, cfg, *, exact: bool = False):
    """PATHSPLIT of one polyline (all vertices kept exactly if ``exact``)."""
    tp = Toolpaths.single(np.asarray(points, float))
    if exact:
        tp = dataclasses.replace(tp, exact=np.ones(len(tp.points_m), bool))
    return pathsplit(tp, math.radians(cfg.planner.beta_max_deg), cfg.planner.segment_length_m)


def bounds_of(points, limits: dict, *, exact: bool = True):
    """(config, subpaths, geometry, bounds) of one polyline that PATHSPLIT keeps whole."""
    cfg = make_config(limits)
    sub = subpaths_of(points, cfg, exact=exact)
    assert sub.n == 1
    geom = fit_geometry(sub.points_m, sub.offsets)
    return cfg, sub, geom, build_bounds(geom, sub.speed_cap_mps, cfg)


def plan_points(points, cfg, *, exact: bool = False, keep_stages: bool = True):
    """The Plan of one polyline, every duration a whole number of 1 ms."""
    return plan_subpaths(subpaths_of(points, cfg, exact=exact), cfg, keep_stages=keep_stages,
                         quantum_s=0.001)


def unit_vectors(p, anchors):
    """(K, 3) points -> (K, 3, 3) matrices whose columns are e_k = (p - a_k)/|p - a_k|."""
    d = np.asarray(p, float)[:, None, :] - np.asarray(anchors, float)[None, :, :]
    e = d / np.linalg.norm(d, axis=2, keepdims=True)
    return np.transpose(e, (0, 2, 1))


def tensions(p, acc, anchors, g: float = G):
    """Tensions per kg solving M tau = (0, 0, g) - acc (paper eq. 13), (K, 3) each."""
    rhs = np.array([0.0, 0.0, g])[None, :] - np.asarray(acc, float)
    return np.linalg.solve(unit_vectors(p, anchors), rhs[:, :, None])[:, :, 0]


def circle_arc(centre, r, deg, *, max_chord=0.001):
    """Points on a horizontal circular arc (chords <= max_chord), from angle 0 to ``deg``."""
    n = int(math.ceil(r * math.radians(deg) / max_chord))
    th = np.linspace(0.0, math.radians(deg), n + 1)
    c = np.asarray(centre, float)
    return np.c_[c[0] + r * np.cos(th), c[1] + r * np.sin(th), np.full(n + 1, c[2])]


@pytest.fixture(scope="session")
def helpers():
    """The functions above, as ``helpers.make_config(...)`` etc."""
    return types.SimpleNamespace(
        LAVAL_ANCHORS=np.array(LAVAL_ANCHORS), G=G, ROOT=ROOT, config_text=config_text,
        make_config=make_config, subpaths_of=subpaths_of, bounds_of=bounds_of,
        plan_points=plan_points,
        unit_vectors=unit_vectors, tensions=tensions, circle_arc=circle_arc)
