"""Issue 11, part 2: no jerk chatter where a second-order limit binds.

A reversal (benchmarks/bench_limits.py): a turn of the zigzag filter of threshold
10 m/s^3 through the signed tangential jerk of the written positions at 1 kHz,
(a_t,k+1 - a_t,k-1) / 2 dt with a_t = v . a / |v| from central differences (below
1 mm/s the magnitude of the 5-point third difference: a rest-to-rest S-curve starts and
ends at +jerk). A straight rest-to-rest S-curve has 5. The goal is at most 15 per second
of motion on the issue's helix, where the tension and acceleration limits bind along
most of its 7.7 s, and on samples/paper_path.csv, and about 8 per subpath on a print.

Before AREST followed the binding limits: 17 (helix) and 56 (paper path) per second.
"""
from __future__ import annotations

import numpy as np
import pytest

from cdpr_slice2traj import pipeline
from cdpr_slice2traj.config import load_config
from cdpr_slice2traj.frontend.pathcsv import read_path_csv
from test_limits_tension import helix_points

SWING = 10.0
DT = 1e-3


def signed_jerk(P):
    """The signed reading above at rows 2 .. K-3 of P (K, 3)."""
    v = (P[2:] - P[:-2]) / (2 * DT)
    a = (P[2:] - 2 * P[1:-1] + P[:-2]) / DT ** 2
    sp = np.linalg.norm(v, axis=1)
    at = np.einsum("ij,ij->i", v, a) / np.maximum(sp, 1e-300)
    jt = (at[2:] - at[:-2]) / (2 * DT)
    j5 = np.linalg.norm(P[4:] - 2 * P[3:-1] + 2 * P[1:-3] - P[:-4], axis=1) / (2 * DT ** 3)
    return np.where(sp[1:-1] < 1e-3, j5, jt)


def reversals(j, swing=SWING):
    n, direction, hi, lo = 0, 0, j[0], j[0]
    for x in j:
        if direction >= 0:
            hi = max(hi, x)
            if x <= hi - swing:
                n += direction > 0
                direction, lo = -1, x
        if direction <= 0:
            lo = min(lo, x)
            if x >= lo + swing:
                n += direction < 0
                direction, hi = 1, x
    return n


def test_the_counter_reads_five_on_a_straight_s_curve():
    t = np.arange(0, 1.2, DT)
    # a rest-to-rest S-curve: jerk +50, 0, -50, 0 (cruise), -50, 0, +50 (phases of 0.1 s)
    jk = np.select([t < 0.1, t < 0.2, t < 0.3, t < 0.6, t < 0.7, t < 0.8, t < 0.9],
                   [50.0, 0.0, -50.0, 0.0, -50.0, 0.0, 50.0], 0.0)
    acc = np.cumsum(jk) * DT
    s = np.cumsum(np.cumsum(acc) * DT) * DT
    s = np.concatenate([np.zeros(100), s])        # from rest, as a written file starts
    P = np.column_stack([s, np.zeros_like(s), np.full_like(s, 5.0)])
    assert reversals(signed_jerk(P)) == 5
    # a +-12 m/s^3 jerk square wave of 4 ms period over 0.1 s of the cruise: 2 turns
    # a period
    k = np.arange(len(s) - 400)
    wave = np.where((k % 4 < 2) & (k < 100), 12.0, 0.0) - np.where((k % 4 >= 2) & (k < 100), 12.0, 0.0)
    P[400:, 0] += np.cumsum(np.cumsum(np.cumsum(wave))) * DT ** 3
    assert reversals(signed_jerk(P)) >= 5 + 45


def _reversals_per_s(job):
    P = np.concatenate([b.position_m for b in pipeline.iter_samples(job)])
    return reversals(signed_jerk(P)) / job.duration_s


@pytest.fixture(scope="module")
def cfg(helpers):
    return load_config(helpers.ROOT / "configs" / "laval-3dof.yaml")


@pytest.mark.parametrize("name", ["helix", "paper path"])
def test_jerk_reverses_at_most_15_times_a_second(helpers, cfg, name):
    pts = (helix_points() if name == "helix"
           else read_path_csv(helpers.ROOT / "samples" / "paper_path.csv"))
    job = pipeline.plan_toolpaths(pipeline.toolpaths_from_points(pts), cfg, rate_hz=1000.0)
    assert _reversals_per_s(job) <= 15.0, (name, _reversals_per_s(job), job.duration_s)


@pytest.mark.parametrize("name", ["cura_excerpt.gcode", "puzzle_excerpt.gcode"])
def test_print_excerpt_reverses_at_most_8_times_a_subpath(helpers, name):
    cfg = load_config(helpers.ROOT / "tests" / "data" / "golden-robot.yaml")
    path = helpers.ROOT / "tests" / "data" / name
    tp, _ = pipeline.toolpaths_from_gcode(path.read_bytes(), cfg, name)
    job = pipeline.plan_toolpaths(tp, cfg, rate_hz=1000.0)
    P = np.concatenate([b.position_m for b in pipeline.iter_samples(job)])
    n = reversals(signed_jerk(P))
    assert n / job.subpaths.n <= 8.0, (name, n, job.subpaths.n)
