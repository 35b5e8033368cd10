"""Issue 11 on real prints: the written samples of shared slicer prints (the prefixes
tests/test_e2e_shared_gcode.py plans, placed as it places them) keep the tangential jerk
limit to 0.5 % (docs/model.md's stride-h reading of positions read back from the
9-decimal lengths) and the planned tensions within the band to 1e-4 N/kg, at 1 kHz.

Before: screw.gcode read 56.3 m/s^3 (limit 50) and a least tension of 1.979 N/kg,
cura_slicer.gcode 53.6 m/s^3 (benchmarks/bench_limits.py).
"""
from __future__ import annotations

import importlib.util
import tempfile
from pathlib import Path

import numpy as np
import pytest

from cdpr_slice2traj import pipeline
from test_sampled_jerk import as_written, team_reading
from shared_data import shared_gcode_dir

ROOT = Path(__file__).resolve().parents[2]
FILES = ("screw.gcode", "cura_slicer.gcode")


def _e2e():
    spec = importlib.util.spec_from_file_location("e2e_shared", ROOT / "tests" / "test_e2e_shared_gcode.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
@pytest.mark.shared_data
@pytest.mark.parametrize("name", FILES)
def test_print_keeps_jerk_and_tension(name):
    e2e = _e2e()
    d = shared_gcode_dir()
    if d is None or not (d / name).is_file():
        pytest.skip(f"no shared {name}")
    data = e2e.prefix(d / name)[0]
    with tempfile.TemporaryDirectory() as tmp:
        _, cfg, _ = e2e.placed_config(data, name, Path(tmp))
    tp, _ = pipeline.toolpaths_from_gcode(data, cfg, name)
    job = pipeline.plan_toolpaths(tp, cfg, rate_hz=1000.0, jobs=2)
    an = cfg.anchors()
    worst, lo_seen, hi_seen = 0.0, np.inf, -np.inf
    tail = np.zeros((0, 3))
    for blk in pipeline.iter_samples(job):
        P = np.vstack([tail, as_written(blk.position_m, an)])
        if len(P) > 9:
            worst = max(worst, float(team_reading(P, 1e-3).max()))
        tail = P[-8:]
        tau = blk.tension_n / cfg.robot.mass_kg
        lo_seen, hi_seen = min(lo_seen, tau.min()), max(hi_seen, tau.max())
    lo, hi = cfg.tension_bounds_npkg()
    assert worst <= 1.005 * cfg.limits.tangential_jerk_mps3, (name, worst)
    assert lo_seen >= lo - 1e-4 and hi_seen <= hi + 1e-4, (name, lo_seen, hi_seen)
