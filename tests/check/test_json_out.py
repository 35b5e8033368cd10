"""``check --json`` follows the CLI's output rule (issue 12): never the file being checked,
whatever the spelling, never an existing file without overwrite, written atomically."""
from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cdpr_slice2traj.check.checker import check_main
from cdpr_slice2traj.cli import main
from cdpr_slice2traj.config import load_config
from cdpr_slice2traj.errors import OutputError

CFG_PATH = Path(__file__).resolve().parents[2] / "configs" / "laval-3dof.yaml"
CFG = load_config(CFG_PATH)


@pytest.fixture()
def traj(tmp_path):
    t = np.arange(400) / 1000.0
    p = np.tile([0.0, 0.0, 5.0], (400, 1))
    L = np.linalg.norm(p[:, None, :] - CFG.anchors()[None], axis=2)
    path = tmp_path / "traj.csv"
    with open(path, "w") as fh:
        fh.write("t_s,l1_m,l2_m,l3_m\n")
        np.savetxt(fh, np.column_stack([t, L]), fmt="%.9f", delimiter=",")
    return path


def _spellings(path: Path):
    d = path.parent
    (d / "sub").mkdir(exist_ok=True)
    os.symlink(path, d / "link.csv")
    os.link(path, d / "hard.csv")
    return [path, d / "sub" / ".." / path.name, d / "link.csv", d / "hard.csv"]


def test_the_report_never_replaces_the_checked_file(traj):
    before = traj.read_bytes()
    for spelling in _spellings(traj):
        for overwrite in (False, True):
            with pytest.raises(OutputError, match="being checked") as ei:
                check_main(traj, CFG, json_out=spelling, stream=io.StringIO(), overwrite=overwrite)
            assert ei.value.file == str(spelling)
    assert traj.read_bytes() == before
    assert sorted(p.name for p in traj.parent.iterdir()) == ["hard.csv", "link.csv", "sub",
                                                               "traj.csv"]


def test_an_existing_report_needs_overwrite(traj, tmp_path):
    rep = tmp_path / "r.json"
    rep.write_text("keep me")
    with pytest.raises(OutputError, match="exists"):
        check_main(traj, CFG, json_out=rep, stream=io.StringIO())
    assert rep.read_text() == "keep me"
    assert check_main(traj, CFG, json_out=rep, stream=io.StringIO(), overwrite=True) == 0
    assert json.loads(rep.read_text())["ok"] is True
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_the_command_refuses_and_keeps_the_trajectory(traj):
    before = traj.read_bytes()
    res = CliRunner().invoke(main, ["check", str(traj), "-c", str(CFG_PATH), "--json", str(traj)])
    assert res.exit_code == OutputError.exit_code and "Traceback" not in res.output
    assert str(traj) in res.output
    assert traj.read_bytes() == before
