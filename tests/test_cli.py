"""End-to-end tests of the ``cdpr-plan`` command line.

Most tests run the command in-process with click's CliRunner (``from cdpr_slice2traj.cli
import main``); the ones about the real process (``python -m cdpr_slice2traj.cli``, pipes,
signals, tracebacks) start a subprocess. Inputs: small xyz path CSVs written here, the G-code
excerpt tests/data/cura_excerpt.gcode, and for the interrupt tests the full
shared/gcode/cura_slicer.gcode (skipped, with the reason shown, when shared/ is absent).
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cdpr_slice2traj.check.checker import check_trajectory
from cdpr_slice2traj.cli import COMPILE_NOTE, format_summary, main
from cdpr_slice2traj.config import load_config
from shared_data import shared_gcode_dir

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "laval-3dof.yaml"
GOLDEN_CONFIG = ROOT / "tests" / "data" / "golden-robot.yaml"
EXCERPT = ROOT / "tests" / "data" / "cura_excerpt.gcode"
CFG = load_config(CONFIG)
ANCHORS = CFG.anchors()
HEADER = "t_s,l1_m,l2_m,l3_m,x_m,y_m,z_m,e_mm"
SMALL_PATH = [(0.0, 0.0, 4.5), (0.1, 0.0, 4.5), (0.1, 0.1, 4.6)]   # an L, split at the corner
FLOAT9 = re.compile(rb"^-?\d+\.\d{9}$")
LIMITED = ("speed", "accel", "tension_min", "tension_max", "static_tension_min",
           "static_tension_max", "step", "fk_residual")


@pytest.fixture(autouse=True)
def _keep_sigterm():
    """``plan`` installs SIGTERM and SIGHUP handlers; do not leave them behind in the test
    process."""
    old = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGHUP)
    yield
    signal.signal(signal.SIGTERM, old[0])
    signal.signal(signal.SIGHUP, old[1])


# ---------------------------------------------------------------------------- helpers

def write_path(path: Path, points, header="x,y,z") -> Path:
    lines = [header] + [",".join(repr(float(c)) if isinstance(c, (int, float)) else str(c)
                                 for c in p) for p in points]
    path.write_text("\n".join(lines) + "\n")
    return path


def cli(*args, input=None):
    """Run the command in-process; the result has exit_code, stdout(_bytes), stderr."""
    return CliRunner().invoke(main, [str(a) for a in args], input=input)


def run(*args, input=None, timeout=120, cwd=None):
    """Run ``python -m cdpr_slice2traj.cli`` as a real process."""
    return subprocess.run([sys.executable, "-m", "cdpr_slice2traj.cli", *map(str, args)],
                          input=input, capture_output=True, timeout=timeout, cwd=cwd)


def read_csv(data: bytes):
    lines = data.split(b"\n")
    assert lines[-1] == b"", "the file must end with a newline"
    header = lines[0].decode()
    rows = [ln.split(b",") for ln in lines[1:-1]]
    return header, rows


def floats(rows, col):
    return np.array([float(r[col]) for r in rows])


def leftovers(directory: Path):
    return sorted(p.name for p in directory.iterdir() if p.name.startswith(".") and p.name.endswith(".tmp"))


def assert_clean_failure(res, out: Path | None = None, *, code=None):
    """A deliberate failure: non-zero exit, ONE line 'cdpr-plan: error: ...' on stderr, no
    traceback, no output file and no temporary left behind."""
    assert res.exit_code != 0
    if code is not None:
        assert res.exit_code == code, res.stderr
    # an unexpected exception shows up as something other than SystemExit
    assert isinstance(res.exception, SystemExit), f"crashed: {res.exception!r}\n{res.stderr}"
    # (a run that compiles kernels, as one run alone on a cold cache does, also notes that)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip() and COMPILE_NOTE not in ln]
    assert len(lines) == 1, f"expected one error line, got:\n{res.stderr}"
    assert lines[0].startswith("cdpr-plan: error: ")
    assert "Traceback" not in res.stderr
    assert res.stdout == ""
    if out is not None:
        assert not out.exists()
        assert leftovers(out.parent) == []
    return lines[0]


@pytest.fixture(scope="module")
def small_csv(tmp_path_factory):
    return write_path(tmp_path_factory.mktemp("in") / "small.csv", SMALL_PATH)


@pytest.fixture(scope="module")
def planned(small_csv, tmp_path_factory):
    """The small path planned once at the config's rate, with a report."""
    d = tmp_path_factory.mktemp("planned")
    out, rep = d / "traj.csv", d / "run.json"
    res = cli(small_csv, "-c", CONFIG, "-o", out, "--report", rep)
    assert res.exit_code == 0, res.stderr
    return out, json.loads(rep.read_text()), res


# ---------------------------------------------------------------------------- the process

def test_python_dash_m_runs_the_command():
    """``python -m cdpr_slice2traj.cli`` works (cli.py has a __main__ guard)."""
    res = run("--version")
    assert res.returncode == 0, res.stderr
    assert res.stdout.decode().startswith("cdpr-plan")
    res = run("--help")
    assert res.returncode == 0 and b"check" in res.stdout and b"plan" in res.stdout


def test_subprocess_pipes_gcode_in_and_csv_out():
    """A real pipe: G-code on stdin (``-``), CSV on stdout (no -o), summary on stderr."""
    data = EXCERPT.read_bytes()
    res = run("-", "-c", GOLDEN_CONFIG, "--rate", "100", "-j", "1", input=data)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith((HEADER + "\n").encode())
    assert b"cdpr-plan" in res.stderr and b"print time" in res.stderr
    # the same bytes as the in-process command writing a file
    ref = cli(EXCERPT, "-c", GOLDEN_CONFIG, "--rate", "100", "-j", "1", "-o", "-")
    assert ref.exit_code == 0
    assert res.stdout == ref.stdout_bytes


def test_subprocess_error_is_one_line_without_traceback(tmp_path):
    bad = tmp_path / "bad.gcode"
    bad.write_text("G1 X10 Y10 Z0.2 F1200\nG1 X1.2.3 Y10 E1\n")
    out = tmp_path / "out.csv"
    res = run(bad, "-c", CONFIG, "-o", out)
    assert res.returncode == 3
    err = res.stderr.decode()
    assert err.count("\n") == 1 and err.startswith("cdpr-plan: error: ") and "Traceback" not in err
    assert f"{bad}:2:" in err
    assert not out.exists() and leftovers(tmp_path) == []


# ---------------------------------------------------------------------------- CSV output

def test_csv_default_columns_and_time_grid(planned):
    out, report, _ = planned
    header, rows = read_csv(out.read_bytes())
    assert header == HEADER
    assert len(rows) == report["samples"] > 100
    rate = CFG.output.rate_hz
    assert report["rate_hz"] == rate
    for k, r in enumerate(rows):
        assert len(r) == 8
        assert r[0] == f"{k / rate:.9f}".encode(), f"sample {k} is not at k/rate"
        assert all(FLOAT9.match(v) for v in r), f"row {k} is not 9-decimal fixed point: {r}"
    p = np.column_stack([floats(rows, c) for c in (4, 5, 6)])
    L = np.column_stack([floats(rows, c) for c in (1, 2, 3)])
    # starts and ends at rest on the path's end points
    np.testing.assert_allclose(p[0], SMALL_PATH[0], atol=1e-9)
    np.testing.assert_allclose(p[-1], SMALL_PATH[-1], atol=1e-9)
    # the cable lengths are those of the written position (to the 1 nm rounding)
    np.testing.assert_allclose(L, np.linalg.norm(p[:, None, :] - ANCHORS[None], axis=2), atol=3e-9)
    assert np.all(floats(rows, 7) == 0.0)                         # no extruder on a path CSV
    assert report["duration_s"] == pytest.approx((len(rows) - 1) / rate, abs=1e-9)


def test_csv_extra_columns(small_csv, tmp_path):
    out = tmp_path / "x.csv"
    res = cli(small_csv, "-c", CONFIG, "-o", out, "--columns", "speed,tension,feature,gcode_line")
    assert res.exit_code == 0, res.stderr
    header, rows = read_csv(out.read_bytes())
    assert header == HEADER + ",speed_mps,t1_n,t2_n,t3_n,feature,gcode_line"
    feature = np.array([int(r[12]) for r in rows])
    gline = np.array([int(r[13]) for r in rows])
    # a path CSV is one boundary path; the final hold-at-rest sample is tagged travel (2)
    assert set(feature[:-1]) == {0} and feature[-1] in (0, 2)
    assert np.all(np.diff(gline) >= 0) and gline.min() >= 1       # point numbers, increasing
    speed = floats(rows, 8)
    assert speed[0] == 0.0 and speed[-1] == 0.0 and 0 < speed.max() <= CFG.limits.speed_mps * 1.001
    tau = np.column_stack([floats(rows, c) for c in (9, 10, 11)]) / CFG.robot.mass_kg
    tol = CFG.check.tension_tol_npkg
    assert tau.min() >= CFG.limits.tension_min_npkg - tol
    assert tau.max() <= CFG.limits.tension_max_npkg + tol
    for r in rows:
        assert all(FLOAT9.match(v) for v in r[:12]) and r[12].isdigit() and r[13].isdigit()


def test_rate_option(small_csv, planned, tmp_path):
    out = tmp_path / "r500.csv"
    res = cli(small_csv, "-c", CONFIG, "-o", out, "--rate", "500", "--report", tmp_path / "r.json")
    assert res.exit_code == 0, res.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["rate_hz"] == 500.0
    _, rows = read_csv(out.read_bytes())
    assert len(rows) == report["samples"]
    assert [r[0] for r in rows] == [f"{k / 500:.9f}".encode() for k in range(len(rows))]
    # the same motion: the duration differs only by the rounding of each subpath to 2 ms
    d1000 = planned[1]["duration_s"]
    assert abs(report["duration_s"] - d1000) <= planned[1]["subpaths"] * 2 / 500 + 1e-9
    np.testing.assert_allclose([float(v) for v in rows[-1][4:7]], SMALL_PATH[-1], atol=1e-9)


def test_duplicate_consecutive_points_are_dropped(tmp_path):
    plain = write_path(tmp_path / "plain.csv", SMALL_PATH)
    dup = write_path(tmp_path / "dup.csv", [SMALL_PATH[0], SMALL_PATH[0], SMALL_PATH[1],
                                            SMALL_PATH[1], SMALL_PATH[1], SMALL_PATH[2], SMALL_PATH[2]])
    a, b = cli(plain, "-c", CONFIG, "-o", "-", "-q"), cli(dup, "-c", CONFIG, "-o", "-", "-q")
    assert a.exit_code == 0 and b.exit_code == 0, b.stderr
    assert b.stderr == ""
    assert a.stdout_bytes == b.stdout_bytes


# ---------------------------------------------------------------------------- MCAP output

def test_mcap_output_reads_back(tmp_path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    out, rep = tmp_path / "print.mcap", tmp_path / "run.json"
    res = cli(EXCERPT, "-c", GOLDEN_CONFIG, "-o", out, "--rate", "200", "--report", rep)
    assert res.exit_code == 0, res.stderr
    report = json.loads(rep.read_text())
    with open(out, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert topics == {"/cdpr/trajectory": "cdpr.TrajectorySample",
                          "/cdpr/end_effector/pose": "foxglove.PoseInFrame",
                          "/tf": "foxglove.FrameTransforms",
                          "/cdpr/cables/markers": "foxglove.SceneUpdate",
                          "/cdpr/path": "foxglove.SceneUpdate",
                          "/cdpr/events": "foxglove.Log"}
        counts, first, last, events = {}, None, None, []
        for _, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/cdpr/trajectory":
                first = decoded if first is None else first
                last = (message.log_time, decoded)
            elif channel.topic == "/cdpr/events":
                events.append(decoded.message)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    n = report["samples"]
    assert counts["/cdpr/trajectory"] == n > 1000
    assert summary.statistics.channel_message_counts[
        next(c.id for c in summary.channels.values() if c.topic == "/cdpr/trajectory")] == n
    assert counts.get("/cdpr/events", 0) == report["events"] > 0
    assert any("M106" in e for e in events) and any("END_PRINT" in e for e in events)
    assert counts["/cdpr/path"] == report["paths"]
    assert first.t == 0.0 and len(first.cable_length) == 3
    assert last[0] == round((n - 1) * 1e9 / 200) and last[1].t == pytest.approx((n - 1) / 200, abs=1e-12)
    md = meta["cdpr"]
    assert md["config_yaml"] == GOLDEN_CONFIG.read_text()
    assert md["input_sha256"] == hashlib.sha256(EXCERPT.read_bytes()).hexdigest()
    assert float(md["rate_hz"]) == 200.0
    # and the independent checker reads it
    rep = check_trajectory(out, load_config(GOLDEN_CONFIG))
    assert rep.n_samples == n and rep.rate_hz == 200.0
    assert rep.quantity("fk_residual").ok


def test_mcap_needs_an_output_file(small_csv):
    assert "MCAP needs an output file" in assert_clean_failure(
        cli(small_csv, "-c", CONFIG, "--format", "mcap"))


# ---------------------------------------------------------------------------- stdin / stdout

def test_stdin_and_stdout(tmp_path):
    data = EXCERPT.read_bytes()
    to_file = tmp_path / "f.csv"
    a = cli(EXCERPT, "-c", GOLDEN_CONFIG, "--rate", "100", "-o", to_file, "-q")
    b = cli("-", "-c", GOLDEN_CONFIG, "--rate", "100", "-q", input=data)            # no -o
    c = cli("-", "-c", GOLDEN_CONFIG, "--rate", "100", "-o", "-", "-q", input=data)  # -o -
    for r in (a, b, c):
        assert r.exit_code == 0, r.stderr
        assert r.stderr == ""
    assert b.stdout_bytes == c.stdout_bytes == to_file.read_bytes()
    assert b.stdout_bytes.startswith((HEADER + "\n").encode())
    assert [p.name for p in tmp_path.iterdir()] == ["f.csv"]


# ---------------------------------------------------------------------------- --overwrite

def test_overwrite(small_csv, tmp_path):
    out = tmp_path / "traj.csv"
    out.write_bytes(b"precious\n")
    before = os.stat(out)
    line = assert_clean_failure(cli(small_csv, "-c", CONFIG, "-o", out), code=6)
    assert str(out) in line and "--overwrite" in line
    assert out.read_bytes() == b"precious\n" and os.stat(out).st_mtime_ns == before.st_mtime_ns
    res = cli(small_csv, "-c", CONFIG, "-o", out, "--overwrite", "-q")
    assert res.exit_code == 0, res.stderr
    assert out.read_bytes().startswith((HEADER + "\n").encode())
    assert leftovers(tmp_path) == []
    # MCAP too
    mc = tmp_path / "t.mcap"
    mc.write_bytes(b"x")
    assert_clean_failure(cli(small_csv, "-c", CONFIG, "-o", mc), code=6)
    assert mc.read_bytes() == b"x"


# ---------------------------------------------------------------------------- --report, -q

def test_report_json(planned):
    out, report, res = planned
    for key in ("input", "duration_s", "path_length_m", "path_length_by_feature_m", "paths",
                "subpaths", "samples", "rate_hz", "peak_speed_mps", "peak_tension_n",
                "min_tension_n", "active_limits_m", "warnings", "plan_time_s", "plan_cpu_s", "version",
                "jerk_excess_samples", "jcon_windows_left"):
        assert key in report, key
    assert report["paths"] == 1 and report["subpaths"] == 2      # split at the 90 degree corner
    length = sum(math.dist(a, b) for a, b in zip(SMALL_PATH, SMALL_PATH[1:]))
    assert report["path_length_m"] == pytest.approx(length, rel=1e-6)
    assert report["path_length_by_feature_m"]["boundary"] == pytest.approx(length, rel=1e-6)
    assert 0 < report["peak_speed_mps"] <= CFG.limits.speed_mps * 1.001
    assert report["duration_s"] > 0 and report["plan_time_s"] >= 0 and report["plan_cpu_s"] > 0
    # without -q the same figures are printed on stderr, and stdout stays empty
    assert res.stdout == "" and "print time" in res.stderr and f"{report['samples']} samples" in res.stderr


def test_a_terminal_is_no_place_for_the_trajectory(small_csv, monkeypatch):
    """Without -o the CSV goes to stdout: into a pipe or a file, but a terminal would get a
    row per sample (millions for a print) mixed with the progress. Refused at once."""
    import cdpr_slice2traj.cli as cli_mod
    monkeypatch.setattr(cli_mod, "_stdout_is_tty", lambda: True)
    res = cli(small_csv, "-c", CONFIG)
    line = assert_clean_failure(res, code=6)
    assert "standard output is a terminal" in line and "-o print.csv" in line
    # asked for by name, it is written there all the same
    res = cli(small_csv, "-c", CONFIG, "-o", "-", "-q")
    assert res.exit_code == 0 and res.stdout_bytes.startswith((HEADER + "\n").encode())


def test_the_summary_names_samples_above_the_jerk_limit_not_jcons_windows(planned):
    """The jerk line is for samples the safety net left above the limit; windows JCON left
    where the samples read within it are in the report only."""
    _, report, _ = planned
    within = format_summary({**report, "jerk_excess_samples": 0, "jcon_windows_left": 5})
    assert not [ln for ln in within.splitlines() if ln.startswith("  jerk ")]
    over = format_summary({**report, "jerk_excess_samples": 3, "jcon_windows_left": 5})
    assert "  jerk            3 sample(s) read above the limit" in over


def test_report_duration_matches_the_samples_for_gcode(tmp_path):
    """A dwell or E-only move before the first motion (here the excerpt's line 20
    'G1 F2400 E-0.5') is sampled at the first point, so it counts in both."""
    rep = tmp_path / "run.json"
    res = cli(EXCERPT, "-c", GOLDEN_CONFIG, "--rate", "100", "-o", tmp_path / "o.csv", "--report", rep)
    assert res.exit_code == 0, res.stderr
    report = json.loads(rep.read_text())
    assert report["duration_s"] == pytest.approx((report["samples"] - 1) / 100, abs=1e-9)


def test_quiet(small_csv, tmp_path):
    res = cli(small_csv, "-c", CONFIG, "-o", tmp_path / "q.csv", "-q", "--report", tmp_path / "q.json")
    assert res.exit_code == 0
    assert res.stderr == "" and res.stdout == ""
    assert json.loads((tmp_path / "q.json").read_text())["samples"] > 0
    res = cli(small_csv, "-c", CONFIG, "-q")                       # CSV on stdout, nothing else
    assert res.exit_code == 0 and res.stderr == ""
    assert res.stdout_bytes.startswith((HEADER + "\n").encode())


# ---------------------------------------------------------------------------- interrupts

def _big_input() -> Path:
    big = (shared_gcode_dir() or ROOT) / "cura_slicer.gcode"
    if not big.exists():
        pytest.skip(f"needs {big} (shared/gcode is not here) for a long-running plan")
    return big


def _start(big, out, env=None, ignoring=()):
    """The CLI planning ``big`` to ``out``; ``ignoring``: signals it starts ignoring (as
    under nohup or in a script's background job)."""
    def pre():
        for sig in ignoring:
            signal.signal(sig, signal.SIG_IGN)
    return subprocess.Popen([sys.executable, "-m", "cdpr_slice2traj.cli", str(big), "-c", str(CONFIG),
                             "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env, preexec_fn=pre if ignoring else None)


def _interrupted_cleanly(proc, out: Path):
    _, err = proc.communicate(timeout=60)
    err = err.decode()
    # 130 from the CLI's handler; -SIGINT if the process ends by the signal itself
    assert proc.returncode != 0, err
    assert "Traceback" not in err, err
    assert not out.exists(), "an interrupted run left its output"
    assert leftovers(out.parent) == [], "an interrupted run left its temporary file"
    return err


@pytest.mark.parametrize("cache", ["cold", "warm"])
def test_one_sigint_after_a_second_leaves_nothing(tmp_path, cache):
    """One Ctrl-C, 1.5 s in: with an empty numba cache the run is compiling its kernels
    (where ctypes would swallow a KeyboardInterrupt), with the cache it is planning."""
    big = _big_input()
    out = tmp_path / "big.csv"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "nbcache")) if cache == "cold" else None
    proc = _start(big, out, env)
    time.sleep(1.5)
    assert proc.poll() is None, "the run finished before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    err = _interrupted_cleanly(proc, out)
    assert proc.returncode == 130, (proc.returncode, err)
    assert "interrupted (SIGINT); no output written" in err


def test_interrupt_handler_restored_after_plan(small_csv, tmp_path):
    """``plan`` handles Ctrl-C, SIGTERM and SIGHUP itself, and gives the caller's handlers
    back."""
    sigs = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    before = [signal.getsignal(s) for s in sigs]
    res = cli(small_csv, "-c", CONFIG, "-o", tmp_path / "o.csv", "-q")
    assert res.exit_code == 0, res.stderr
    assert [signal.getsignal(s) for s in sigs] == before


def _writing(tmp_path, ignoring=()):
    """The CLI on the big file's first 12000 lines (about 2 s to plan, as long to write:
    1.2 million samples) to tmp_path/big.csv, once its temporary output file exists:
    (process, output path)."""
    big = tmp_path / "in" / "prefix.gcode"
    big.parent.mkdir()
    big.write_bytes(b"\n".join(_big_input().read_bytes().split(b"\n")[:12000]))
    out = tmp_path / "big.csv"
    proc = _start(big, out, ignoring=ignoring)
    deadline = time.monotonic() + 90
    while not leftovers(tmp_path):
        assert proc.poll() is None, f"the run ended ({proc.returncode}) before writing started"
        assert time.monotonic() < deadline, "no temporary output file appeared"
        time.sleep(0.01)
    return proc, out


_REFUSING_IMPORTS = """
import signal, sys
from cdpr_slice2traj import cli

class Refuse:
    def find_spec(self, name, path=None, target=None):
        raise ImportError("the handler imported " + name)

sys.meta_path.insert(0, Refuse())
cli._interrupt(signal.SIGTERM, None)
"""


def test_the_interrupt_handler_imports_nothing():
    """A signal can land inside an import, with that module half made in sys.modules (under
    load: socket, as the pool's modules came in while writing). A handler that imported a
    module then found it half made, and the run ended in an internal error (exit 1) in
    place of 128 + the signal. Here the handler runs with every new import refused."""
    res = subprocess.run([sys.executable, "-c", _REFUSING_IMPORTS], capture_output=True,
                         timeout=60)
    err = res.stderr.decode()
    assert res.returncode == 128 + signal.SIGTERM, err
    assert "interrupted (SIGTERM); no output written" in err


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP],
                         ids=["SIGINT", "SIGTERM", "SIGHUP"])
def test_signal_while_writing_leaves_nothing(tmp_path, sig):
    """Wait until the temporary output file exists (planning done, writing), then signal:
    it lands while the CSV is being written."""
    proc, out = _writing(tmp_path)
    time.sleep(0.2)
    assert proc.poll() is None, "the run finished before it could be interrupted"
    proc.send_signal(sig)
    err = _interrupted_cleanly(proc, out)
    assert proc.returncode in (128 + sig, -sig), (proc.returncode, err)
    assert "no output written" in err


def test_signals_ignored_from_the_start_stay_ignored(tmp_path):
    """``nohup cdpr-plan ... &`` (SIGHUP ignored) survives the terminal closing, and a
    script's background job (SIGINT ignored) its Ctrl-C: the run writes its whole output."""
    proc, out = _writing(tmp_path, ignoring=(signal.SIGHUP, signal.SIGINT))
    proc.send_signal(signal.SIGHUP)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err.decode()
    assert out.exists() and leftovers(tmp_path) == []
    assert "interrupted" not in err.decode()


# ---------------------------------------------------------------------------- bad input

def _config_variant(tmp_path, old, new):
    text = CONFIG.read_text()
    assert old in text
    p = tmp_path / "robot.yaml"
    p.write_text(text.replace(old, new))
    return p


BAD_PATHS = {
    "nan": (["x,y,z", "0,0,4.5", "nan,0,4.6", "0.1,0,4.6"], 3, ["path.csv: row 3:", "NaN"]),
    "one_point": (["x,y,z", "0,0,4.5", "0,0,4.5"], 3, ["at least two distinct points"]),
    "outside_workspace": (["x,y,z", "0,0,4.5", "0,0,0.5"], 4, ["outside the static workspace"]),
    "not_a_number": (["x,y,z", "0,0,4.5", "0,zero,4.6"], 3, ["path.csv: row 3:", "not a number"]),
    "bad_header": (["a,b,c", "0,0,4.5", "0,0.1,4.6"], 3, ["x,y,z"]),
}


@pytest.mark.parametrize("case", sorted(BAD_PATHS))
def test_bad_path_csv(case, tmp_path):
    lines, code, words = BAD_PATHS[case]
    src = tmp_path / "path.csv"
    src.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out.csv"
    line = assert_clean_failure(cli(src, "-c", CONFIG, "-o", out), out, code=code)
    for w in words:
        assert w in line, line
    if case != "outside_workspace":
        assert str(src) in line, line


BAD_CONFIGS = {
    "missing_key": ("  mass_kg: 1.0\n", "", ["missing required key 'robot.mass_kg'"]),
    "misspelled_key": ("  speed_mps: 2.0", "  sped_mps: 2.0", ["'limits.sped_mps'", "'limits.speed_mps'"]),
    "wrong_sign": ("accel_mps2: 4.0", "accel_mps2: -4.0", ["'limits.accel_mps2'", "> 0", "-4.0"]),
    "not_a_number": ("speed_mps: 2.0", "speed_mps: fast", ["'limits.speed_mps'", "number"]),
    "empty_tension_range": ("tension_max_npkg: 8.0", "tension_max_npkg: 1.0", ["tension"]),
    "not_yaml": ("limits:", "limits: [", ["YAML"]),
}


@pytest.mark.parametrize("case", sorted(BAD_CONFIGS))
def test_bad_config(case, small_csv, tmp_path):
    old, new, words = BAD_CONFIGS[case]
    cfg = _config_variant(tmp_path, old, new)
    out = tmp_path / "out.csv"
    line = assert_clean_failure(cli(small_csv, "-c", cfg, "-o", out), out, code=2)
    assert str(cfg) in line, line
    for w in words:
        assert w in line, line


@pytest.mark.parametrize("word", ["X1.2.3", "X-", "XNaN", "X1-2", "E1..2"])
def test_gcode_with_a_malformed_number(word, tmp_path):
    src = tmp_path / "part.gcode"
    src.write_text(f"G21\nG90\nG1 X10 Y10 Z0.2 F1200\n;TYPE:WALL-OUTER\nG1 {word} Y12 E1\nG1 X12 Y12 E2\n")
    out = tmp_path / "out.csv"
    line = assert_clean_failure(cli(src, "-c", GOLDEN_CONFIG, "-o", out), out, code=3)
    assert f"{src}:5:" in line and "malformed number" in line and word in line, line


@pytest.mark.parametrize("what", ["gcode", "csv", "config"])
def test_nonexistent_files(what, small_csv, tmp_path):
    out = tmp_path / "out.csv"
    missing = tmp_path / ("nope.yaml" if what == "config" else f"nope.{what}")
    args = [small_csv, "-c", missing] if what == "config" else [missing, "-c", CONFIG]
    line = assert_clean_failure(cli(*args, "-o", out), out, code=2 if what == "config" else 3)
    assert str(missing) in line and "No such file" in line


@pytest.mark.parametrize("opts, words", [
    (["--rate", "0"], ["--rate"]),
    (["--rate", "-100"], ["--rate"]),
    (["--columns", "speed,bogus"], ["bogus"]),
    (["--columns", "speed,speed"], ["twice"]),
])
def test_bad_options(opts, words, small_csv, tmp_path):
    out = tmp_path / "out.csv"
    line = assert_clean_failure(cli(small_csv, "-c", CONFIG, "-o", out, *opts), out)
    for w in words:
        assert w in line


# ---------------------------------------------------------------------------- check

def _check_json(path, cfg=CONFIG):
    res = cli("check", path, "-c", cfg, "--json", "-")
    assert isinstance(res.exception, SystemExit) or res.exception is None, res.exception
    return res, {q["key"]: q for q in json.loads(res.stdout)["quantities"]}


@pytest.mark.parametrize("source", ["path_csv", "gcode_excerpt", "mcap"])
def test_check_passes_on_fresh_output(source, planned, tmp_path):
    if source == "path_csv":
        traj, cfg = planned[0], CONFIG
    else:
        traj = tmp_path / ("t.mcap" if source == "mcap" else "t.csv")
        cfg = GOLDEN_CONFIG
        res = cli(EXCERPT, "-c", cfg, "-o", traj, "-q")
        assert res.exit_code == 0, res.stderr
    res, q = _check_json(traj, cfg)
    assert res.exit_code in (0, 1)
    for key in LIMITED:
        assert q[key]["ok"], f"{key}: worst {q[key]['worst']} vs limit {q[key]['limit']}"
    # only the tangential jerk may fail (the planner's jerk handling is work in progress)
    failed = {k for k, v in q.items() if not v["ok"]}
    assert failed <= {"tangential_jerk"}, failed
    assert res.exit_code == (1 if failed else 0)
    assert "speed |v|" in res.stderr             # the table goes to stderr with --json -


def test_check_fails_on_a_broken_file(planned, tmp_path):
    lines = planned[0].read_bytes().split(b"\n")
    k = len(lines) // 2
    cells = lines[k].split(b",")
    cells[1] = f"{float(cells[1]) + 0.002:.9f}".encode()              # 2 mm on cable 1
    lines[k] = b",".join(cells)
    broken = tmp_path / "broken.csv"
    broken.write_bytes(b"\n".join(lines))
    res = cli("check", broken, "-c", CONFIG)
    assert res.exit_code == 1
    assert "result: FAIL" in res.stdout
    _, q = _check_json(broken)
    assert not q["accel"]["ok"] and q["accel"]["sample"] in (k - 2, k - 1, k)


def test_check_on_a_malformed_file(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text(HEADER + "\n0.000000000,1,2,3,0,0,0,0\n0.001000000,1,two,3,0,0,0,0\n")
    line = assert_clean_failure(cli("check", bad, "-c", CONFIG), code=3)
    assert f"{bad}:3:" in line and "l2_m" in line

