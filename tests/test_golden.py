"""Golden trajectories: the CLI's CSV for two real G-code excerpts, compared BYTE FOR BYTE.

The inputs are small excerpts of real slicer output (tests/data/README.md: sources, commits,
MIT licences); the expected outputs are in tests/golden/ (tests/golden/README.md). The
command line of each case is defined once, in scripts/regen_golden.py.

When the planner's output changes on purpose, regenerate the golden files and commit them
with the change that caused them::

    python scripts/regen_golden.py           # rewrite tests/golden/*.csv
    python scripts/regen_golden.py --check   # only report which files differ
"""
from __future__ import annotations

import importlib.util
import signal
from pathlib import Path

import pytest
from click.testing import CliRunner

from cdpr_slice2traj.check.checker import check_trajectory
from cdpr_slice2traj.cli import main
from cdpr_slice2traj.config import load_config
from shared_data import shared_gcode_dir

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
GOLDEN = ROOT / "tests" / "golden"
REGEN = ROOT / "scripts" / "regen_golden.py"
HINT = "If the change is intended, regenerate the golden files: python scripts/regen_golden.py"


def _load_regen():
    spec = importlib.util.spec_from_file_location("regen_golden", REGEN)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


regen = _load_regen()
CASES = sorted(regen.CASES)


@pytest.fixture(autouse=True)
def _keep_sigterm():
    """The plan command installs a SIGTERM handler; do not leave it in the test process."""
    old = signal.getsignal(signal.SIGTERM)
    yield
    signal.signal(signal.SIGTERM, old)


def _first_difference(expected: bytes, got: bytes) -> str:
    exp, new = expected.split(b"\n"), got.split(b"\n")
    for i, (a, b) in enumerate(zip(exp, new)):
        if a != b:
            return (f"first difference at line {i + 1}:\n  golden: {a.decode(errors='replace')}\n"
                    f"  now:    {b.decode(errors='replace')}")
    shorter = "the new output" if len(new) < len(exp) else "the golden file"
    return f"{shorter} ends early, after line {min(len(exp), len(new))}"


def _plan(name: str, out: Path) -> bytes:
    res = CliRunner().invoke(main, regen.cli_args(name, out))
    assert res.exit_code == 0, f"cdpr-plan failed ({res.exit_code}): {res.stderr}\n{res.exception!r}"
    return out.read_bytes()


@pytest.mark.parametrize("name", CASES)
def test_golden_bytes(name, tmp_path):
    golden = GOLDEN / name
    if not golden.exists():
        pytest.fail(f"golden file {golden} is missing. {HINT}")
    expected = golden.read_bytes()
    got = _plan(name, tmp_path / name)
    if got != expected:
        rows_e, rows_g = expected.count(b"\n") - 1, got.count(b"\n") - 1
        pytest.fail(f"{name}: the planner's output differs from tests/golden/{name} "
                    f"({rows_g} samples now, {rows_e} in the golden file; {len(got)} vs "
                    f"{len(expected)} bytes); {_first_difference(expected, got)}\n{HINT}",
                    pytrace=False)


def test_golden_command_is_deterministic(tmp_path):
    """Two runs of the same command give the same bytes (otherwise golden files are useless)."""
    name = CASES[0]
    assert _plan(name, tmp_path / "a.csv") == _plan(name, tmp_path / "b.csv")


@pytest.mark.parametrize("name", CASES)
def test_golden_files_are_small_and_well_formed(name):
    data = (GOLDEN / name).read_bytes()
    assert len(data) < regen.MAX_BYTES, f"{name} is {len(data)} bytes; shorten the excerpt"
    lines = data.split(b"\n")
    assert lines[0] == b"t_s,l1_m,l2_m,l3_m,x_m,y_m,z_m,e_mm,feature,gcode_line"
    assert lines[-1] == b"" and b"\r" not in data
    assert len(lines) > 1000           # a real trajectory, not a stub


@pytest.mark.parametrize("name", CASES)
def test_golden_files_respect_the_limits(name):
    """What is committed as golden must itself pass ``cdpr-plan check``: every limit."""
    rep = check_trajectory(GOLDEN / name, load_config(regen.CONFIG))
    assert any(q.key == "tangential_jerk" and q.limited for q in rep.quantities)
    for q in rep.failures:
        pytest.fail(f"{name}: {q.name} = {q.worst} at t = {q.t_s} s (G-code line "
                    f"{q.gcode_line}), limit {q.limit}, {q.n_over} samples over")


def test_excerpts_match_their_sources(tmp_path):
    """The excerpts are exactly what tests/data/make_excerpts.py cuts from shared/gcode."""
    src = shared_gcode_dir() or ROOT
    if not (src / "cura_slicer.gcode").exists():
        pytest.skip(f"the full G-code files are not here ({src}); cannot rebuild the excerpts")
    spec = importlib.util.spec_from_file_location("make_excerpts", DATA / "make_excerpts.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for path in mod.build(src, tmp_path):
        assert path.read_bytes() == (DATA / path.name).read_bytes(), \
            f"{path.name} differs from what make_excerpts.py builds"


def test_excerpts_keep_their_licence_notices():
    readme = (DATA / "README.md").read_text()
    for line in ("Copyright (c) 2025 3D Printer Cost Calculator", "Copyright (c) 2017 Remco Veldkamp",
                 "0ec47967982b0af657513f9cd478d6b286dad309", "1a2d2ec7b0cf8fabc848aebe29e36a987cf78f65",
                 "Permission is hereby granted"):
        assert line in readme
    for name, holder in (("cura_excerpt.gcode", "3D Printer Cost Calculator"),
                         ("puzzle_excerpt.gcode", "Remco Veldkamp")):
        head = (DATA / name).read_text().splitlines()[0]
        assert head.startswith("; EXCERPT of") and holder in head and "MIT" in head
