"""Mistaken and hostile input: no user file lost, nothing half-written, the machine's memory
bounded, and every failure one clear line with its documented exit status.

One test (or one parametrized case) per rule; tiny inputs, most in-process. Exit statuses:
2 config, 3 input, 4 workspace, 6 output.
"""
from __future__ import annotations

import errno
import os
import resource
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
from click.testing import CliRunner

import cdpr_slice2traj
from cdpr_slice2traj import pipeline
from cdpr_slice2traj.cli import COMPILE_NOTE, main
from cdpr_slice2traj.config import load_config

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "laval-3dof.yaml"
EXCERPT = ROOT / "tests" / "data" / "cura_excerpt.gcode"
PATH_CSV = "x,y,z\n0,0,4.5\n0.02,0,4.5\n"
ANCHORS = """    - [5.0655, -1.9978, -0.0652]
    - [-5.1958, -2.3085, -0.0096]
    - [0.1302, 4.3064, 0.0747]
"""


def cli(*args, input=None):
    return CliRunner().invoke(main, [str(a) for a in args], input=input)


# the package these tests imported (site-packages in CI, src/ when installed editable), so
# the subprocesses reuse its numba cache instead of compiling a second copy
ENV = dict(os.environ, PYTHONPATH=str(Path(cdpr_slice2traj.__file__).resolve().parents[1]))


def run(*args, timeout=120, env=ENV, **kw):
    return subprocess.run([sys.executable, "-m", "cdpr_slice2traj.cli", *map(str, args)],
                          capture_output=True, timeout=timeout, env=env, **kw)


def one_error(res, code: int) -> str:
    """The run failed with ``code`` and said so in one line, no traceback (beside the
    compile note of a run that compiles kernels, as one run alone on a cold cache does)."""
    assert isinstance(res.exception, SystemExit), f"crashed: {res.exception!r}\n{res.stderr}"
    assert res.exit_code == code, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip() and COMPILE_NOTE not in ln]
    assert len(lines) == 1 and lines[0].startswith("cdpr-plan: error: "), res.stderr
    assert "internal error" not in lines[0]
    return lines[0]


def temporaries(d: Path) -> list[str]:
    return sorted(p.name for p in d.rglob(".*.tmp"))


def snapshot(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): (p.read_bytes() if p.is_file() else b"")
            for p in sorted(d.rglob("*")) if not p.is_symlink()}


@pytest.fixture
def work(tmp_path, monkeypatch):
    """A directory with a path file, a G-code file and a config, as the current directory."""
    (tmp_path / "p.csv").write_text(PATH_CSV)
    (tmp_path / "in.gcode").write_bytes(EXCERPT.read_bytes())
    (tmp_path / "robot.yaml").write_text(CONFIG.read_text())
    (tmp_path / "out").mkdir()
    monkeypatch.chdir(tmp_path)
    return tmp_path


def config_variant(d: Path, old: str, new: str) -> Path:
    text = CONFIG.read_text()
    assert old in text
    p = d / "variant.yaml"
    p.write_text(text.replace(old, new))
    return p


# ------------------------------------------------------------------------- data loss

ONTO_INPUT = {
    "input_itself": ("p.csv", ["-o", "p.csv", "--overwrite"]),
    "dotdot": ("p.csv", ["-o", "out/../p.csv", "--overwrite"]),
    "absolute": ("p.csv", ["-o", "{d}/p.csv", "--overwrite"]),
    "symlinked_input": ("lnk.csv", ["-o", "p.csv", "--overwrite"]),
    "hard_link": ("p.csv", ["-o", "hard.csv", "--overwrite"]),
    "gcode": ("in.gcode", ["-o", "in.gcode", "--overwrite"]),
    "config": ("p.csv", ["-o", "robot.yaml", "--overwrite"]),
    "report_onto_input": ("p.csv", ["-o", "o.csv", "--report", "p.csv"]),
    "report_onto_config": ("p.csv", ["-o", "o.csv", "--report", "robot.yaml", "--overwrite"]),
    "report_onto_output": ("p.csv", ["-o", "o.csv", "--report", "o.csv", "--overwrite"]),
}


@pytest.mark.parametrize("case", sorted(ONTO_INPUT))
def test_no_input_is_ever_written(work, case):
    src, opts = ONTO_INPUT[case]
    os.symlink("p.csv", "lnk.csv")
    os.link("p.csv", "hard.csv")
    before = snapshot(work)
    res = cli(src, "-c", "robot.yaml", *[o.format(d=work) for o in opts])
    line = one_error(res, 6)
    assert "this command reads" in line or "same file as the output" in line
    assert snapshot(work) == before


def test_existing_report_is_not_replaced_without_overwrite(work):
    (work / "run.json").write_text("mine")
    line = one_error(cli("p.csv", "-c", "robot.yaml", "-o", "o.csv", "--report", "run.json"), 6)
    assert "run.json: exists; use --overwrite" in line
    assert (work / "run.json").read_text() == "mine" and not (work / "o.csv").exists()


def test_overwrite_replaces_only_a_regular_file(work):
    (work / "target.csv").write_text("kept")
    os.symlink("target.csv", "link.csv")
    line = one_error(cli("p.csv", "-c", "robot.yaml", "-o", "link.csv", "--overwrite"), 6)
    assert "symbolic link" in line
    assert os.readlink("link.csv") == "target.csv" and (work / "target.csv").read_text() == "kept"
    assert "is a directory" in one_error(cli("p.csv", "-c", "robot.yaml", "-o", "out",
                                             "--overwrite"), 6)
    os.symlink("missing.csv", "dangling.csv")
    one_error(cli("p.csv", "-c", "robot.yaml", "-o", "dangling.csv", "--overwrite"), 6)
    assert os.path.islink("dangling.csv")
    assert temporaries(work) == []


def test_a_device_is_a_stream(work):
    res = cli("p.csv", "-c", "robot.yaml", "-o", os.devnull, "-q")
    assert res.exit_code == 0, res.stderr
    assert Path(os.devnull).exists() and not Path(os.devnull).is_file()


def test_check_json_never_onto_its_inputs_and_not_clobbered(work):
    assert cli("p.csv", "-c", "robot.yaml", "-o", "t.csv", "-q").exit_code == 0
    before = snapshot(work)
    for target in ("t.csv", "robot.yaml", "./out/../t.csv"):
        one_error(cli("check", "t.csv", "-c", "robot.yaml", "--json", target, "--overwrite"), 6)
    (work / "r.json").write_text("mine")
    before = snapshot(work)
    one_error(cli("check", "t.csv", "-c", "robot.yaml", "--json", "r.json"), 6)
    assert snapshot(work) == before
    res = cli("check", "t.csv", "-c", "robot.yaml", "--json", "r.json", "--overwrite")
    assert res.exit_code == 0 and (work / "r.json").read_text().startswith("{")
    assert temporaries(work) == []
    if Path("/dev/full").exists():
        line = one_error(cli("check", "t.csv", "-c", "robot.yaml", "--json", "/dev/full"), 6)
        assert "/dev/full: cannot write output: No space left on device" in line


# ------------------------------------------------------------------ atomic multi-output

def test_a_failing_report_leaves_no_trajectory(work):
    line = one_error(cli("p.csv", "-c", "robot.yaml", "-o", "o.csv", "--report", "nodir/run.json"), 6)
    assert "nodir/run.json" in line
    assert not (work / "o.csv").exists() and temporaries(work) == []


def test_a_failing_write_leaves_neither_output(work, monkeypatch):
    """Disk full while writing the trajectory: exit 6 naming the file; the report (opened
    before) does not appear either."""
    from cdpr_slice2traj.output import csvfile

    def full(stream, blocks, **kw):
        stream.write(b"t_s\n")
        stream._raw.write = lambda data: (_ for _ in ()).throw(OSError(errno.ENOSPC, "No space left on device"))
        stream.write(b"more")
    monkeypatch.setattr(csvfile, "write_csv", full)
    line = one_error(cli("p.csv", "-c", "robot.yaml", "-o", "o.csv", "--report", "run.json"), 6)
    assert "o.csv: cannot write output: No space left on device" in line
    assert not (work / "o.csv").exists() and not (work / "run.json").exists()
    assert temporaries(work) == []


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_disk_full_on_a_device_is_exit_6(work):
    line = one_error(cli("p.csv", "-c", "robot.yaml", "-o", "/dev/full"), 6)
    assert "/dev/full: cannot write output: No space left on device" in line


def test_file_too_large_is_exit_6_naming_the_file(work):
    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
    # the same run once without the limit: on a cold numba cache the kernels' cache files
    # are written on the first run, and they are larger than the limit too
    assert run(work / "p.csv", "-c", CONFIG, "-o", os.devnull, timeout=900).returncode == 0
    res = run(work / "p.csv", "-c", CONFIG, "-o", work / "o.csv", preexec_fn=small_files)
    err = res.stderr.decode()
    assert res.returncode == 6, err
    assert "o.csv: cannot write output: File too large" in err and "Traceback" not in err
    assert not (work / "o.csv").exists() and temporaries(work) == []


def test_closed_stdout_is_exit_6(work):
    res = run(work / "p.csv", "-c", CONFIG, "-o", "-", preexec_fn=lambda: os.close(1))
    assert res.returncode == 6, res.stderr
    assert b"standard output is closed" in res.stderr and b"Traceback" not in res.stderr


# ---------------------------------------------------------------------------- signals

@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP],
                         ids=["SIGINT", "SIGTERM", "SIGHUP"])
def test_signal_with_outputs_open_leaves_nothing(tmp_path, sig):
    """The outputs' temporary files exist from the start (the run waits for its G-code on
    standard input): any of the three signals removes them and exits 128 + signal."""
    proc = subprocess.Popen([sys.executable, "-m", "cdpr_slice2traj.cli", "-", "-c", str(CONFIG),
                             "-o", str(tmp_path / "o.csv"), "--report", str(tmp_path / "r.json")],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=ENV)
    try:
        deadline = time.monotonic() + 120
        while len(temporaries(tmp_path)) < 2:
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "no temporary files appeared"
            time.sleep(0.02)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + sig, err
    assert b"interrupted" in err and b"Traceback" not in err
    assert os.listdir(tmp_path) == []


# a signal the moment a temporary file exists: the run's handler must already know it
_SIGNAL_AT_MKSTEMP = r"""
import os, signal, sys, tempfile, time
real = tempfile.mkstemp
def mkstemp(*a, **k):
    out = real(*a, **k)
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(0.05)        # time for a handler that is not held back to run here
    return out
tempfile.mkstemp = mkstemp
from cdpr_slice2traj.cli import main
main(sys.argv[1:])
"""


def test_a_signal_as_a_temporary_file_is_made_leaves_nothing(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text(PATH_CSV)
    res = subprocess.run([sys.executable, "-c", _SIGNAL_AT_MKSTEMP, str(path), "-c", str(CONFIG),
                          "-o", str(tmp_path / "o.csv")],
                         capture_output=True, timeout=120, env=ENV)
    assert res.returncode == 128 + signal.SIGTERM, res.stderr
    assert b"interrupted" in res.stderr and b"Traceback" not in res.stderr
    assert sorted(os.listdir(tmp_path)) == ["p.csv"]


# ------------------------------------------------------------------ bounded allocation

@pytest.mark.parametrize("rate", ["1e9", "inf", "nan", "0", "-5", "1e-9"])
def test_absurd_rates_are_refused_up_front(work, rate):
    t0 = time.perf_counter()
    line = one_error(cli("p.csv", "-c", "robot.yaml", "-o", "o.csv", "--rate", rate), 2)
    assert "--rate must be between 1 and 100000 Hz" in line
    assert time.perf_counter() - t0 < 20 and not (work / "o.csv").exists()


@pytest.mark.parametrize("old,new,words", [
    ("rate_hz: 1000.0", "rate_hz: 1.0e+9", ["'output.rate_hz' must be between"]),
    ("rate_hz: 1000.0", "rate_hz: 1.0e9", ["must be a number", "1.0e+9"]),
    ("segment_length_m: 0.001", "segment_length_m: 1.0e-12", ["segment_length_m"]),
    ("time_step_s: 0.001", "time_step_s: 1.0e+6", ["time_step_s"]),
])
def test_absurd_config_sizes_are_refused(work, old, new, words):
    line = one_error(cli("p.csv", "-c", config_variant(work, old, new), "-o", "o.csv"), 2)
    for w in words:
        assert w in line


def test_a_years_dwell_is_refused_before_it_is_made(work):
    g = work / "dwell.gcode"
    g.write_text("G28\nG1 X10 F600\nG4 S100000000\nG1 X20\n")
    t0 = time.perf_counter()
    line = one_error(cli(g, "-c", "robot.yaml", "-o", "o.csv"), 3)
    assert "dwell.gcode:3:" in line and f"limit of {pipeline.MAX_DWELL_SAMPLES}" in line
    assert "split it" in line and time.perf_counter() - t0 < 30


def test_path_size_is_bounded_before_resampling(monkeypatch):
    cfg = load_config(CONFIG)
    tp = pipeline.toolpaths_from_points([[0, 0, 4.5], [0.5, 0, 4.5]])
    monkeypatch.setattr(pipeline, "MAX_PATH_POINTS", 100)
    with pytest.raises(pipeline.InputError, match="more than the limit of 100"):
        pipeline.plan_toolpaths(tp, cfg)


def test_millimetre_path_is_refused_on_its_raw_points(work):
    (work / "mm.csv").write_text("x,y,z\n0,0,4500\n20,0,4500\n")
    t0 = time.perf_counter()
    line = one_error(cli("mm.csv", "-c", "robot.yaml", "-o", "o.csv"), 3)
    assert "mm.csv: row 2:" in line and "not millimetres" in line
    assert time.perf_counter() - t0 < 10


def test_workspace_of_a_path_file_is_checked_on_its_rows(work):
    (work / "far.csv").write_text("x,y,z\n0,0,4.5\n# far\n0,0,0.5\n")
    line = one_error(cli("far.csv", "-c", "robot.yaml", "-o", "o.csv"), 4)
    assert "far.csv: row 4:" in line and "rows 4" in line and "G-code" not in line
    assert "1 of 2 path points" in line             # the raw points, not PATHSPLIT's


# ------------------------------------------------------------------------ YAML aliases

def _laughs(d: Path, where: str) -> Path:
    text = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n'
    for i in range(8):
        p, q = chr(97 + i), chr(98 + i)
        text += f"{q}: &{q} [" + ",".join([f"*{p}"] * 9) + "]\n"
    body = CONFIG.read_text().replace("  speed_mps: 2.0", "  speed_mps: *i") if where == "limits" \
        else CONFIG.read_text() + "gcode:\n  features: *i\n"
    out = d / "laughs.yaml"
    out.write_text(text + body)
    return out


@pytest.mark.parametrize("where", ["limits", "features"])
def test_billion_laughs_is_refused_at_once(work, where):
    t0 = time.perf_counter()
    line = one_error(cli("p.csv", "-c", _laughs(work, where), "-o", "o.csv"), 2)
    assert "YAML aliases" in line and time.perf_counter() - t0 < 10


def test_a_huge_config_value_gives_a_short_message(work):
    big = "[" + ",".join(["[1, 2, 3]"] * 2000) + "]"          # 20 kB of YAML
    line = one_error(cli("p.csv", "-c", config_variant(work, "speed_mps: 2.0", f"speed_mps: {big}"),
                         "-o", "o.csv"), 2)
    assert "'limits.speed_mps' must be a number" in line and len(line) < 400


# ------------------------------------------------------------------------- exit classes

def test_latin1_byte_in_a_config_comment(work):
    p = work / "latin1.yaml"
    p.write_bytes(CONFIG.read_bytes() + b"# caf\xe9\n")
    line = one_error(cli("p.csv", "-c", p, "-o", "o.csv"), 2)
    n = CONFIG.read_bytes().count(b"\n") + 1
    assert f"latin1.yaml:{n}: not UTF-8 text: byte 0xe9" in line


@pytest.mark.parametrize("name,data,words", [
    ("u16.csv", PATH_CSV.encode("utf-16"), ["u16.csv: row 1:", "UTF-16"]),
    ("bin.csv", bytes(range(256)), ["bin.csv: row 1:", "not a text file"]),
    ("u16.gcode", "G28\nG1 X10 F600\n".encode("utf-16-le"), ["u16.gcode:1:", "UTF-16"]),
    ("bin.gcode", b"G28\n\x00\x01\x02\x03", ["bin.gcode:2:", "not a text file"]),
    ("part.bgcode", b"GCDE\x01\x00\x00\x00", ["binary G-code"]),
])
def test_encodings_are_named(work, name, data, words):
    (work / name).write_bytes(data)
    line = one_error(cli(name, "-c", "robot.yaml", "-o", "o.csv"), 3)
    for w in words:
        assert w in line


@pytest.mark.parametrize("anchors,words", [
    ("    - [1, 1, 0]\n" * 3, ["coincide"]),
    ("    - [1, 0, 0]\n    - [2, 0, 0]\n    - [3, 0, 0]\n", ["on one line"]),
    ("".join(f"    - [{x}, {y}, 0]\n" for x in (-1, 0, 1) for y in (-1, 0, 1)),
     ["9 anchors", "the planner handles 3 to 8"]),
])
def test_degenerate_robots_are_config_errors(work, anchors, words):
    line = one_error(cli("p.csv", "-c", config_variant(work, ANCHORS, anchors), "-o", "o.csv"), 2)
    for w in words:
        assert w in line


def test_plot_subpaths_must_be_numbers(work):
    res = cli("plot", "p.csv", "-c", "robot.yaml", "--subpaths", "a,b")
    assert res.exit_code == 2 and "--subpaths" in res.stderr and "Traceback" not in res.stderr


# ------------------------------------------------------------------------ smaller items

@pytest.mark.parametrize("data", [b"", b"\x00\x01binary", b"M104 S200\nM117 hi\n"],
                         ids=["empty", "binary", "no_motion"])
def test_check_config_refuses_what_plan_refuses(work, data):
    (work / "x.gcode").write_bytes(data)
    pre = one_error(cli("check-config", "robot.yaml", "x.gcode"), 3)
    plan = one_error(cli("x.gcode", "-c", "robot.yaml", "-o", "o.csv"), 3)
    assert pre == plan
    assert one_error(cli("check-config", "robot.yaml", "-", input=data), 3).startswith(
        "cdpr-plan: error: <stdin>:")


@pytest.mark.parametrize("line", [b"G1 X1\x1b[2J0 F600", b"G1 X1\x1b]0;owned\x07 F600",
                                  b"G1 X1\x9b31m F600"])
def test_hostile_bytes_never_reach_the_terminal(work, line):
    (work / "h.gcode").write_bytes(b"G28\n" + line + b"\n")
    msg = one_error(cli("h.gcode", "-c", "robot.yaml", "-o", "o.csv"), 3)
    assert not any(ord(c) < 32 or 127 <= ord(c) < 160 for c in msg), repr(msg)
    assert "h.gcode:2:" in msg


def test_a_megabyte_number_is_refused_in_a_short_line(work):
    (work / "n.gcode").write_text("G28\nG1 X" + "9" * 1_000_000 + " F600\n")
    msg = one_error(cli("n.gcode", "-c", "robot.yaml", "-o", "o.csv"), 3)
    assert "n.gcode:2: number out of range" in msg and len(msg) < 400


@pytest.mark.parametrize("text,words", [
    ("G1 X101 X102 F600", ["repeats X"]),
    ("G1 X0x10 F600", ["repeats X"]),
    ("G1 X10 E1 e2 F600", ["repeats E"]),
])
def test_repeated_words_are_refused_with_the_line(work, text, words):
    (work / "r.gcode").write_text(f"G28\n{text}\n")
    msg = one_error(cli("r.gcode", "-c", "robot.yaml", "-o", "o.csv"), 3)
    assert "r.gcode:2:" in msg
    for w in words:
        assert w in msg


def test_a_bare_g_is_a_warning_with_its_line(work):
    from cdpr_slice2traj.frontend.gcode import parse_gcode
    m = parse_gcode("G28\nG1 X10 F600\nG\n", "b.gcode")
    assert any(w.startswith("b.gcode:3:") and "without a code number" in w for w in m.warnings)


@pytest.mark.parametrize("rows", ["0,0,4.5\n5.0655,-1.9978,-0.0652\n", "0,0,4.5\n1,0,0\n"],
                         ids=["at_an_anchor", "level_with_the_anchors"])
def test_no_numpy_warnings(work, rows):
    (work / "w.csv").write_text("x,y,z\n" + rows)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = cli("w.csv", "-c", "robot.yaml", "-o", "o.csv")
    one_error(res, 4)
    assert "RuntimeWarning" not in res.stderr


@pytest.mark.parametrize("jobs", ["0", "-3", "100000"])
def test_absurd_worker_counts_are_refused(work, jobs):
    line = one_error(cli("p.csv", "-c", "robot.yaml", "-o", "o.csv", "-j", jobs), 2)
    assert "-j must be between 1 and" in line and temporaries(work) == []


def test_plot_figures_all_or_none_and_not_clobbered(work, monkeypatch):
    pytest.importorskip("matplotlib")
    from cdpr_slice2traj import pipeline
    figs = work / "figs"
    figs.mkdir()
    (figs / "timeseries.png").write_bytes(b"mine")

    def not_planned(*args, **kw):
        raise AssertionError("planned before the outputs were checked")
    # refused before anything is planned (a whole print would be planned for nothing)
    with monkeypatch.context() as m:
        m.setattr(pipeline, "plan_file", not_planned)
        line = one_error(cli("plot", "p.csv", "-c", "robot.yaml", "-o", figs), 6)
    assert "timeseries.png: exists; use --overwrite" in line
    assert os.listdir(figs) == ["timeseries.png"] and (figs / "timeseries.png").read_bytes() == b"mine"
    res = cli("plot", "p.csv", "-c", "robot.yaml", "-o", figs, "--overwrite")
    assert res.exit_code == 0, res.stderr
    assert (figs / "timeseries.png").read_bytes().startswith(b"\x89PNG")
    assert sorted(Path(p).name for p in res.stdout.split()) == sorted(os.listdir(figs))
    assert temporaries(work) == []


def test_a_path_file_summary_names_rows(work):
    res = cli("p.csv", "-c", "robot.yaml", "-o", "o.csv")
    assert res.exit_code == 0, res.stderr
    assert "row 3" in res.stderr and "G-code line" not in res.stderr


def test_an_endless_input_is_refused_at_its_bound(work, monkeypatch):
    from cdpr_slice2traj.frontend import encoding
    monkeypatch.setattr(encoding, "MAX_INPUT_BYTES", 1 << 20)
    line = one_error(cli("/dev/zero", "-c", "robot.yaml", "-o", "o.csv"), 3)
    assert "/dev/zero: the G-code is larger than" in line
    # the pre-flight too, of three cables and of more
    for config in ("robot.yaml", ROOT / "configs" / "hangprinter-4.yaml"):
        line = one_error(cli("check-config", config, "/dev/zero"), 3)
        assert "/dev/zero: the G-code is larger than" in line


@pytest.mark.parametrize("how", ["file", "pipe"])
def test_the_input_bound_is_read_up_to_and_not_reserved(work, monkeypatch, how):
    """Exactly MAX_INPUT_BYTES is read, one more is refused, and reading a file or a pipe
    allocates about what it holds, not the bound (2 GiB at once is refused where memory
    is not overcommitted or the address space is limited)."""
    import io
    import tracemalloc
    from cdpr_slice2traj.errors import InputError
    from cdpr_slice2traj.frontend import encoding
    monkeypatch.setattr(encoding, "_READ_CHUNK_BYTES", 1000)
    monkeypatch.setattr(encoding, "MAX_INPUT_BYTES", 5000)

    def read(data):
        if how == "file":
            (work / "f.gcode").write_bytes(data)
            return encoding.read_input(work / "f.gcode", "G-code")[0]
        monkeypatch.setattr(sys, "stdin", type("In", (), {"buffer": io.BytesIO(data)})())
        return encoding.read_input("-", "G-code")[0]

    def peak_of(fn, *args):
        tracemalloc.start()
        try:
            fn(*args)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    def refused(data):
        with pytest.raises(InputError, match="larger than"):
            read(data)

    assert read(b"x" * 5000) == b"x" * 5000
    refused(b"x" * 5001)
    # far beyond the bound: a file is refused by its size, a pipe once a chunk passes it
    assert peak_of(refused, b"x" * (8 << 20)) < (8 << 20 if how == "pipe" else 1 << 20)
    monkeypatch.setattr(encoding, "MAX_INPUT_BYTES", 1 << 31)
    data = EXCERPT.read_bytes()
    assert peak_of(read, data) < 3 * len(data) + (1 << 20)
    assert read(data) == data


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_AS as Linux has it")
def test_a_run_fits_in_a_limited_address_space(work):
    """1.5 GiB of address space holds a whole run (about 0.55 GiB here). numpy's BLAS,
    which the run does not use, reserves address space per core for its threads: one
    thread, so that the figure does not depend on the machine's cores."""
    def limited():
        resource.setrlimit(resource.RLIMIT_AS, (3 << 29, 3 << 29))
    env = dict(ENV, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    res = run(work / "in.gcode", "-c", CONFIG, "-o", work / "o.csv", "-j", "2", env=env,
              preexec_fn=limited)
    assert res.returncode == 0, res.stderr.decode()[-2000:]


def test_closed_stdin_is_exit_3(work):
    res = run("-", "-c", CONFIG, "-o", work / "o.csv", stdin=subprocess.DEVNULL,
              preexec_fn=lambda: os.close(0))
    assert res.returncode == 3, res.stderr
    assert b"<stdin>: standard input is closed" in res.stderr


def test_an_endless_config_is_refused_at_its_bound(work):
    line = one_error(cli("p.csv", "-c", "/dev/zero", "-o", "o.csv"), 2)
    assert "/dev/zero: larger than 1 MiB" in line
