"""A bend shorter than one sample: the written tensions are the mean over each sample's
interval, so they hold the motion the samples show, and ``check`` passes them.

The input is a stretch of screw.gcode's solid infill (lines 14231-14420, after its
set-up lines and layer height): at line 14356 a 7 um segment between two kinks, which
the planner passes at about 15 mm/s in half a millisecond with about 1 m/s^2 of normal
acceleration. The instantaneous tension spikes at the one sample that lands in it (and,
with the Hangprinter's flex compensation, so would the written cable lengths, by tens of
microns for one sample); the positions around it show a third of that.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cdpr_slice2traj.check.checker import check_trajectory
from cdpr_slice2traj.cli import main
from cdpr_slice2traj.config import load_config
from shared_data import shared_gcode_dir

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "hangprinter-4.yaml"


def _excerpt(tmp_path) -> Path:
    d = shared_gcode_dir()
    if d is None or not (d / "screw.gcode").is_file():
        pytest.skip("shared/gcode/screw.gcode is not here")
    lines = (d / "screw.gcode").read_text().splitlines(keepends=True)
    out = tmp_path / "bend.gcode"
    out.write_text("".join(lines[:170] + [lines[14193]] + lines[14230:14420]))
    return out


@pytest.mark.shared_data
def test_a_bend_shorter_than_a_sample_passes_check_with_its_tensions(tmp_path):
    out = tmp_path / "out.csv"
    res = CliRunner().invoke(main, [str(_excerpt(tmp_path)), "-c", str(CONFIG), "-o", str(out),
                                    "--columns", "tension,gcode_line", "-q"])
    assert res.exit_code == 0, res.output
    d = np.loadtxt(out, delimiter=",", skiprows=1)
    tau = d[:, -5:-1]
    # the bend is in the excerpt: one sample's tensions step off their neighbours' line,
    # at lines 14354-14358 of screw.gcode (the excerpt's lines count from 172 at 14231),
    # by more than 1.5 x any step elsewhere in it
    off = np.abs(tau[1:-1] - 0.5 * (tau[:-2] + tau[2:])).max(axis=1)
    at_bend = np.isin(d[1:-1, -1] - 172 + 14231, (14354, 14356, 14358))
    assert at_bend[int(np.argmax(off))]
    assert off.max() > 0.2 and off.max() > 1.5 * off[~at_bend].max()
    r = check_trajectory(out, load_config(CONFIG))
    assert r.ok, [(q.key, q.worst, q.allowed) for q in r.failures]
