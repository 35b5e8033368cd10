"""What a user of ``cdpr-plan`` sees besides the output file: the progress bar (on a
terminal only, never with -q or into a pipe), the summary's fields, the exit status of
unexpected errors, the help text's examples (run as they are written), standard input, and
the MCAP metadata. See test_cli.py for the output files themselves.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import select
import shlex
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from cdpr_slice2traj import __version__
from cdpr_slice2traj import cli as cli_mod
from cdpr_slice2traj import pipeline
from cdpr_slice2traj.cli import main
from cdpr_slice2traj.errors import PlanningError

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "laval-3dof.yaml"
GOLDEN_CONFIG = ROOT / "tests" / "data" / "golden-robot.yaml"
EXCERPT = ROOT / "tests" / "data" / "cura_excerpt.gcode"
SAMPLE = ROOT / "samples" / "cura_part.gcode"
PAPER = ROOT / "samples" / "paper_path.csv"


def cli(*args, input=None):
    return CliRunner().invoke(main, [str(a) for a in args], input=input)


# ---------------------------------------------------------------------------- progress

def _run_on_a_terminal(args, timeout=180):
    """Run ``python -m cdpr_slice2traj.cli ARGS`` with stderr on a pseudo-terminal;
    returns (exit status, everything written to the terminal)."""
    master, slave = os.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "cdpr_slice2traj.cli", *map(str, args)],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=slave,
                            close_fds=True)
    os.close(slave)
    chunks = []
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            r, _, _ = select.select([master], [], [], 0.2)
            if r:
                try:
                    data = os.read(master, 65536)
                except OSError:           # EIO: the child closed the terminal
                    break
                if not data:
                    break
                chunks.append(data)
            elif proc.poll() is not None:
                break
        proc.wait(timeout=max(1.0, deadline - time.monotonic()))
    finally:
        os.close(master)
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, b"".join(chunks).decode("utf-8", "replace")


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal (POSIX)")
def test_progress_bar_on_a_terminal_and_silent_with_q(tmp_path):
    out = tmp_path / "o.csv"
    code, tty = _run_on_a_terminal([EXCERPT, "-c", GOLDEN_CONFIG, "-o", out])
    assert code == 0, tty
    # planning and writing go together, chunk by chunk (the output streams)
    assert "\rreading " in tty and "\rplanning and writing [" in tty, tty
    assert re.search(r"planning and writing \[#{30}\] (\d+)/\1 paths", tty), tty
    # the bar is cleared before the summary, which starts on a clean line
    assert re.search(r"\r {79}\rcdpr-plan \S+: ", tty), tty
    assert "print time" in tty
    # -q: nothing at all on the terminal
    code, tty = _run_on_a_terminal([EXCERPT, "-c", GOLDEN_CONFIG, "-o", out, "--overwrite", "-q"])
    assert code == 0 and tty == "", repr(tty)


def test_the_progress_line_says_when_kernels_compile():
    """A real compile (numba's compile event, fired for no cached kernel) puts the note on
    the progress line; a call that compiles nothing leaves it alone."""
    import numba
    seen = []
    bar = type("Bar", (), {"note": lambda self, text: seen.append(text)})()

    @numba.njit
    def fresh(x):
        return x + 1

    with cli_mod._compile_note(bar):
        fresh(1)
        assert seen == [cli_mod.COMPILE_NOTE]
        fresh(2)
    assert seen == [cli_mod.COMPILE_NOTE]
    fresh(3.0)                   # a new signature, but the command is over: no listener
    assert seen == [cli_mod.COMPILE_NOTE]


def test_the_compile_note_is_one_line_in_a_pipe_and_none_when_quiet(capsys):
    for quiet, want in ((False, f"cdpr-plan: {cli_mod.COMPILE_NOTE}\n"), (True, "")):
        bar = cli_mod._Progress(enabled=False, quiet=quiet)
        bar.note(cli_mod.COMPILE_NOTE)
        bar.note(cli_mod.COMPILE_NOTE)
        assert capsys.readouterr().err == want


def test_no_progress_into_a_pipe_or_a_file(tmp_path):
    res = subprocess.run([sys.executable, "-m", "cdpr_slice2traj.cli", str(EXCERPT), "-c",
                          str(GOLDEN_CONFIG), "-o", str(tmp_path / "o.csv")],
                         capture_output=True, timeout=180)
    assert res.returncode == 0, res.stderr
    assert b"\r" not in res.stderr and b"planning [" not in res.stderr
    # a cold kernel cache adds the compile note's line before the summary
    err = res.stderr.replace(f"cdpr-plan: {cli_mod.COMPILE_NOTE}\n".encode(), b"")
    assert err.startswith(b"cdpr-plan ")


def test_no_progress_between_the_rows_on_a_terminal(monkeypatch):
    """-o - with stdout and stderr both a terminal: the rows only, then the summary."""
    monkeypatch.setattr(cli_mod, "_stderr_is_tty", lambda: True)
    monkeypatch.setattr(cli_mod, "_stdout_is_tty", lambda: True)
    res = cli(EXCERPT, "-c", GOLDEN_CONFIG, "-o", "-", "--rate", "200")
    assert res.exit_code == 0, res.stderr
    assert "planning and writing [" not in res.stderr and "\r" not in res.stderr
    assert "print time" in res.stderr


def test_progress_follows_planning_and_writing(monkeypatch, tmp_path):
    """In-process, with stderr taken for a terminal: the phases in order, and the path
    counter of planning and writing reaching its end."""
    monkeypatch.setattr(cli_mod, "_stderr_is_tty", lambda: True)
    res = cli(EXCERPT, "-c", GOLDEN_CONFIG, "-o", tmp_path / "o.csv", "--rate", "200")
    assert res.exit_code == 0, res.stderr
    err = res.stderr
    i_read, i_plan = err.index("reading"), err.index("planning and writing [")
    assert i_read < i_plan < err.index("print time")
    assert re.search(r"planning and writing \[#{30}\] (\d+)/\1 paths, \d+ subpaths", err), err
    # an error clears the line before its message
    res = cli(tmp_path / "missing.gcode", "-c", GOLDEN_CONFIG, "-o", tmp_path / "x.csv")
    assert res.exit_code == 3
    assert res.stderr.splitlines()[-1].lstrip("\r ").startswith("cdpr-plan: error: ")


# ---------------------------------------------------------------------------- summary

@pytest.fixture(scope="module")
def sample_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("sum")
    rep = d / "run.json"
    res = cli(SAMPLE, "-c", CONFIG, "-o", d / "o.csv", "--report", rep)
    assert res.exit_code == 0, res.stderr
    return res, json.loads(rep.read_text())


def test_summary_fields(sample_run):
    res, s = sample_run
    text = res.stderr
    for label in ("print time", "path length", "paths", "peak speed", "peak tension",
                  "least tension", "active limits", "fill smoothing", "planning", "warnings"):
        assert re.search(rf"^  {label}\s", text, re.M), (label, text)
    # path length by feature, subpaths and events
    by = s["path_length_by_feature_m"]
    assert set(by) == {"boundary", "fill", "travel"}
    assert sum(by.values()) == pytest.approx(s["path_length_m"])
    assert f"{s['paths']} in {s['subpaths']} subpaths; {s['events']} events" in text
    for k, v in by.items():
        if v > 0:
            assert f"{k} {v:.3f} m" in text
    # peaks: value, time, place and G-code line
    t, pos, line = s["peak_speed_at"]
    assert 0 <= t <= s["duration_s"] and len(pos) == 3 and line > 0
    assert f"peak speed      {s['peak_speed_mps']:.4f} m/s at t = {t:.3f} s" in text
    assert f"G-code line {line}" in text
    t, cable, pos, line = s["peak_tension_at"]
    assert 1 <= cable <= 3 and f"{s['peak_tension_n']:.3f} N in cable {cable} at t = {t:.3f} s" in text
    t, cable, pos, line = s["min_tension_at"]
    assert f"least tension   {s['min_tension_n']:.3f} N in cable {cable}" in text
    lines = SAMPLE.read_text().splitlines()
    assert lines[line - 1].startswith(("G0", "G1", "G2", "G3")), lines[line - 1]
    # smoothing deviation (the sample's fill is blended) and warnings counted
    assert 0 < s["smoothing_deviation_mm"] <= 0.2 + 1e-9
    assert f"max deviation {s['smoothing_deviation_mm']:.4f} mm" in text
    assert s["warnings"] == len(s["warning_lines"]) or s["warnings"] > 20
    assert f"warnings        {s['warnings']}" in text
    # a long print time is also given in minutes
    assert cli_mod._hms(3349.625) == "3349.625 s (55 min 49.6 s)"
    assert cli_mod._hms(5321.0) == "5321.000 s (1 h 28 min 41 s)"
    assert cli_mod._hms(12.5) == "12.500 s"


def test_summary_counts_warnings_and_names_the_first(tmp_path):
    g = tmp_path / "w.gcode"
    g.write_text("G28\nG90\nM83\nG1 Z0.2 F3000\n;TYPE:Mystery\nG1 X10 Y10 E1 F1800\n"
                 "G1 X20 Y10 E1 Q3\nG7 X1\n")
    rep = tmp_path / "r.json"
    res = cli(g, "-c", CONFIG, "-o", tmp_path / "o.csv", "--report", rep)
    assert res.exit_code == 0, res.stderr
    s = json.loads(rep.read_text())
    assert s["warnings"] == 3 and len(s["warning_lines"]) == 3
    assert any("'mystery'" in w for w in s["warning_lines"])
    assert any("G7" in w for w in s["warning_lines"]) and any("'Q3'" in w for w in s["warning_lines"])
    assert f"warnings        3 (first: {s['warning_lines'][0]})" in res.stderr


# ---------------------------------------------------------------------------- exit status

def test_an_unexpected_exception_is_one_line_exit_1(monkeypatch, tmp_path):
    def boom(*a, **k):
        raise ValueError("negative dimensions not allowed")
    monkeypatch.setattr(pipeline, "plan_file", boom)
    out = tmp_path / "o.csv"
    res = cli(PAPER, "-c", CONFIG, "-o", out)
    assert res.exit_code == 1 and isinstance(res.exception, SystemExit)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert lines == ["cdpr-plan: error: internal error: ValueError: negative dimensions not "
                     "allowed (run with -v for the traceback)"]
    assert not out.exists()
    res = cli(PAPER, "-c", CONFIG, "-o", out, "-v")
    assert res.exit_code == 1 and "Traceback" in res.stderr and "in boom" in res.stderr
    assert res.stderr.rstrip().endswith("internal error: ValueError: negative dimensions not allowed")


def test_planning_error_exits_5(monkeypatch, tmp_path):
    def fail(*a, **k):
        raise PlanningError("subpath 3 got no finite duration", file="p.gcode", line=12)
    monkeypatch.setattr(pipeline, "plan_file", fail)
    res = cli(PAPER, "-c", CONFIG, "-o", tmp_path / "o.csv")
    assert res.exit_code == 5
    assert res.stderr.strip() == "cdpr-plan: error: p.gcode:12: subpath 3 got no finite duration"


@pytest.mark.parametrize("cmd", ["check", "check-config", "plot"])
def test_other_commands_never_show_a_traceback(cmd, monkeypatch, tmp_path):
    from cdpr_slice2traj.check import checker as check
    from cdpr_slice2traj.plots import figures as plots
    from cdpr_slice2traj import preflight
    def boom(*a, **k):
        raise RuntimeError("kaput")
    monkeypatch.setattr(check, "check_main", boom)
    monkeypatch.setattr(preflight, "preflight_main", boom)
    monkeypatch.setattr(plots, "plot_main", boom)
    args = {"check": ["check", PAPER, "-c", CONFIG], "check-config": ["check-config", CONFIG],
            "plot": ["plot", PAPER, "-c", CONFIG, "-o", tmp_path]}[cmd]
    res = cli(*args)
    assert res.exit_code == 1 and "Traceback" not in res.output
    assert "internal error: RuntimeError: kaput" in res.output


# ---------------------------------------------------------------------------- help

def _help_examples(text: str) -> list[str]:
    return [ln.strip() for ln in text.splitlines()
            if ln.strip().startswith(("cdpr-plan ", "cat "))]


def test_the_help_examples_run_as_written(tmp_path):
    """Every example of ``cdpr-plan --help`` runs from the repository root as printed (here
    from a directory that has the repository's samples/ and configs/ in it)."""
    res = cli("--help")
    assert res.exit_code == 0
    examples = _help_examples(res.output)
    assert len(examples) >= 5, res.output
    for d in ("samples", "configs"):
        (tmp_path / d).symlink_to(ROOT / d)
    env = dict(os.environ)
    bindir = tmp_path / "bin"
    bindir.mkdir()
    exe = bindir / "cdpr-plan"
    exe.write_text(f"#!/bin/sh\nexec {shlex.quote(sys.executable)} -m cdpr_slice2traj.cli \"$@\"\n")
    exe.chmod(0o755)
    env["PATH"] = f"{bindir}{os.pathsep}{env.get('PATH', '')}"
    for ex in examples:
        run = subprocess.run(ex, shell=True, cwd=tmp_path, env=env, capture_output=True, timeout=300)
        assert run.returncode in (0, 1) if " check " in f" {ex} " else run.returncode == 0, \
            (ex, run.stderr.decode())
        assert b"Traceback" not in run.stderr, ex
    for f in ("part.csv", "traj.csv", "part.mcap", "run.json"):
        assert (tmp_path / f).stat().st_size > 0, f
    # every subcommand's help has a runnable example too
    for sub in ("plan", "check", "check-config", "plot"):
        res = cli(sub, "--help")
        assert res.exit_code == 0 and _help_examples(res.output), sub


# ---------------------------------------------------------------------------- stdin, MCAP

def test_dash_reads_stdin_for_plan_and_check_config(tmp_path):
    data = SAMPLE.read_bytes()
    rep = tmp_path / "r.json"
    res = cli("-", "-c", CONFIG, "-o", tmp_path / "o.csv", "--report", rep, input=data)
    assert res.exit_code == 0, res.stderr
    s = json.loads(rep.read_text())
    assert s["input"] == "<stdin>" and s["paths"] > 0
    res = cli("check-config", CONFIG, "-", input=data)
    assert res.exit_code == 0 and "Part: <stdin>" in res.output and "FITS" in res.output


def test_mcap_topics_and_metadata(tmp_path):
    from mcap.reader import make_reader

    out = tmp_path / "p.mcap"
    res = cli(SAMPLE, "-c", CONFIG, "-o", out, "--rate", "250", "-q")
    assert res.exit_code == 0, res.stderr
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        header = reader.get_header()
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    topics = sorted(c.topic for c in summary.channels.values())
    assert topics == sorted(["/cdpr/trajectory", "/cdpr/end_effector/pose", "/tf",
                             "/cdpr/cables/markers", "/cdpr/path", "/cdpr/events"])
    md = meta["cdpr"]
    assert md["tool"] == "cdpr-plan" and md["version"] == __version__
    assert md["input"] == str(SAMPLE)
    assert md["input_sha256"] == hashlib.sha256(SAMPLE.read_bytes()).hexdigest()
    assert md["config_yaml"] == CONFIG.read_text()
    assert float(md["rate_hz"]) == 250.0
    assert __version__ in header.library
    # stdin: the hash is that of the bytes read
    res = cli("-", "-c", CONFIG, "-o", tmp_path / "s.mcap", "-q", input=SAMPLE.read_bytes())
    assert res.exit_code == 0, res.stderr
    with open(tmp_path / "s.mcap", "rb") as fh:
        md = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}["cdpr"]
    assert md["input"] == "<stdin>"
    assert md["input_sha256"] == hashlib.sha256(SAMPLE.read_bytes()).hexdigest()
