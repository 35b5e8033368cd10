"""What the pipeline keeps of a planned chunk: its active limits, read a block of points at
a time, are those of the whole-array formula; a plan holds no knot derivatives (they
serve the bounds alone), the one handed to the writers no bounds either, and it samples
exactly as the full plan does."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from cdpr_slice2traj import pipeline
from cdpr_slice2traj.config import load_config
from cdpr_slice2traj.mtts import bounds as bounds_module
from cdpr_slice2traj.mtts.bounds import CAP_NAMES
from cdpr_slice2traj.output.assemble import chunk_samples

ROOT = Path(__file__).resolve().parents[1]
GCODE = ROOT / "tests" / "data" / "cura_excerpt.gcode"
CONFIG = ROOT / "tests" / "data" / "golden-robot.yaml"


@pytest.fixture(scope="module")
def chunk():
    """(the first chunk's arguments, its plan in full) of the golden excerpt."""
    cfg = load_config(CONFIG)
    tp, _ = pipeline.toolpaths_from_gcode(GCODE.read_bytes(), cfg, str(GCODE))
    est = tp.points_after_resampling(cfg.planner.segment_length_m)
    args = next(pipeline._work(tp, cfg, est, 20_000, 1e-3, False, pipeline._Tally()))
    return args, pipeline._plan_chunk(args)


def test_path_lengths_in_blocks_are_each_paths_own_steps(monkeypatch):
    """Toolpaths' path lengths made three steps at a time are, bit for bit, those made at
    once, and each is its own steps' sum whatever paths come before it (and so is the
    points' estimate after resampling made with them)."""
    from cdpr_slice2traj import types

    pts = np.random.default_rng(5).normal(size=(1001, 3))
    off = np.array([0, 400, 401, 1001, 1001])          # one point alone, one path empty
    whole = types.path_lengths_m(pts, off)
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert whole[1] == 0.0 and whole[3] == 0.0
    assert whole[0] == pytest.approx(steps[:399].sum(), rel=1e-14)
    assert np.array_equal(types.path_lengths_m(pts[401:], [0, 600]), whole[2:3])
    tp = dataclasses.replace(types.Toolpaths.single(pts), offsets=off)
    est = tp.points_after_resampling(1e-3)
    monkeypatch.setattr(types, "LENGTH_BLOCK_ROWS", 3)
    assert np.array_equal(types.path_lengths_m(pts, off), whole)
    assert np.array_equal(tp.points_after_resampling(1e-3), est)
    assert types.path_lengths_m(pts[:0], [0, 0]).tolist() == [0.0]


def _active_whole(plan, rel=0.01):
    """active_limits as one formula over all points at once (the reference)."""
    g, bd, sub = plan.geom, plan.bounds, plan.sub
    x, u = pipeline._profile_on_grid(plan)
    seg = np.diff(g.s_m, append=g.s_m[-1:])
    seg[sub.offsets[1:] - 1] = 0.0
    out = {}
    capped = x >= (1 - rel) * bd.xcap
    for ci in np.unique(bd.cap_source[capped]):
        m = capped & (bd.cap_source == ci)
        out[CAP_NAMES[ci]] = out.get(CAP_NAMES[ci], 0.0) + float(seg[m].sum())
    lhs = bd.A * u[:, None] + bd.B * x[:, None]
    near = (lhs >= bd.C - rel * np.abs(bd.C) - 1e-9) & np.isfinite(bd.C)
    for r, label in enumerate(bd.labels):
        if near[:, r].any():
            out[label] = out.get(label, 0.0) + float(seg[near[:, r]].sum())
    q = bd.Q
    m = q[:, 0] * u * u + q[:, 1] * u * x + q[:, 2] * x * x >= (1 - 2 * rel) * bd.R
    if m.any():
        out["acceleration"] = out.get("acceleration", 0.0) + float(seg[m].sum())
    return out


@pytest.mark.parametrize("block", [7, 100, 1 << 14])
def test_active_limits_in_blocks_are_the_whole_formulas(chunk, block, monkeypatch):
    _, plan = chunk
    assert len(plan.geom.s_m) > 3 * 100                    # several blocks of 7 and of 100
    monkeypatch.setattr(bounds_module, "BLOCK_POINTS", block)
    got = pipeline.active_limits(plan)
    want = _active_whole(plan)
    assert got == want and got, got


@pytest.mark.parametrize("block", [7, 100, 1 << 14])
def test_rows_near_their_limit_in_blocks_are_the_whole_formula(block, monkeypatch):
    """On rows where a third of the points sit within 1 % of the limit, some exactly at
    it, and some limits are infinite."""
    rng = np.random.default_rng(5)
    m, k = 1000, 6
    A, B = rng.normal(size=(m, k)), rng.normal(size=(m, k))
    u, x = rng.normal(size=m), rng.uniform(0.0, 1.0, m)
    lhs = A * u[:, None] + B * x[:, None]
    C = np.where(rng.uniform(size=(m, k)) < 0.33, lhs * (1 + rng.uniform(-0.02, 0.02, (m, k))),
                 lhs + rng.uniform(0.0, 1.0, (m, k)))
    at = rng.uniform(size=(m, k)) < 0.05
    C[at] = lhs[at]
    C[rng.uniform(size=(m, k)) < 0.05] = np.inf
    bd = type("Rows", (), {"A": A, "B": B, "C": C})
    with np.errstate(invalid="ignore"):
        want = (lhs >= C - 0.01 * np.abs(C) - 1e-9) & np.isfinite(C)
    monkeypatch.setattr(bounds_module, "BLOCK_POINTS", block)
    got = pipeline._rows_near(bd, u, x, 0.01)
    assert 0.2 < want.mean() < 0.5
    assert np.array_equal(got, want)


def test_the_light_plan_keeps_what_sampling_reads_and_samples_the_same(chunk):
    args, full = chunk
    light = pipeline._plan_chunk_light(args)
    assert light.bounds is None
    assert light.active == pipeline.active_limits(full)
    for a, b in zip(chunk_samples(full, 1000.0), chunk_samples(light, 1000.0)):
        assert np.array_equal(a, b)
