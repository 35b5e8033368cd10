"""Assembly (output/assemble.py): the samples of a job, its event and path markers do
not depend on how they are blocked."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cdpr_slice2traj import pipeline
from cdpr_slice2traj.config import load_config

ROOT = Path(__file__).resolve().parents[2]
CFG = ROOT / "configs" / "laval-3dof.yaml"

# paths with sharp corners (several subpaths each), a dwell and events between them
GCODE = b"""G21
G90
M82
G92 E0
G0 X100 Y100 Z0.3 F6000
;TYPE:WALL-OUTER
G1 X120 Y100 E1 F1800
G1 X120 Y120 E2
G1 X100 Y120 E3
G1 X100 Y100 E4
M106 S255
G4 P120
G0 X105 Y105
;TYPE:FILL
G1 X115 Y105 E5
G1 X115 Y115 E6
G1 X105 Y115 E7
M107
G0 X100 Y100 Z0.5
"""


@pytest.fixture(scope="module")
def job():
    return pipeline.plan_file("corners.gcode", load_config(CFG), data=GCODE)


def _flat(job, block_size):
    blocks = list(pipeline.iter_samples(job, block_size=block_size))
    cols = {name: np.concatenate([getattr(b, name) for b in blocks])
            for name in ("index", "position_m", "length_m", "e_mm", "feature", "gcode_line",
                         "speed_mps", "tension_n")}
    events = [ev for b in blocks for ev in b.events]
    paths = [(m.path_id, m.start_index, m.kind) for b in blocks for m in b.paths]
    return blocks, cols, events, paths


@pytest.mark.parametrize("block_size", [1, 7, 100, 1000])
def test_the_samples_do_not_depend_on_the_block_size(job, block_size):
    assert job.subpaths.n > job.toolpaths.n_paths >= 3
    _, want, want_ev, want_paths = _flat(job, 1 << 20)
    blocks, got, ev, paths = _flat(job, block_size)
    for name, col in want.items():
        assert np.array_equal(got[name], col), name
    assert ev == want_ev and len(ev) == 2
    assert paths == want_paths
    # a block is written once it holds block_size samples: only the last is short
    assert all(len(b) >= block_size for b in blocks[:-1])
