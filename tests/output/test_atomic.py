import io
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from cdpr_slice2traj.output.atomic import atomic_output
from cdpr_slice2traj.errors import OutputError


def test_writes_the_file_and_leaves_no_temporary(tmp_path):
    dest = tmp_path / "out.csv"
    with atomic_output(dest, overwrite=False, binary=True) as f:
        f.write(b"a,b\n1,2\n")
        assert not dest.exists()                       # only visible once complete
        assert [p.name for p in tmp_path.iterdir()][0].startswith(".out.csv.")
    assert dest.read_bytes() == b"a,b\n1,2\n"
    assert os.listdir(tmp_path) == ["out.csv"]


def test_permissions_follow_the_umask(tmp_path):
    mask = os.umask(0o027)
    try:
        with atomic_output(tmp_path / "x", overwrite=False, binary=True) as f:
            f.write(b"x")
    finally:
        os.umask(mask)
    assert (tmp_path / "x").stat().st_mode & 0o777 == 0o640


def test_text_mode_writes_utf8_with_newlines(tmp_path):
    dest = tmp_path / "out.txt"
    with atomic_output(str(dest), overwrite=False, binary=False) as f:
        f.write("µ\n")
    assert dest.read_bytes() == "µ\n".encode()


def test_existing_file_is_refused_and_untouched(tmp_path):
    dest = tmp_path / "out.csv"
    dest.write_bytes(b"old")
    with pytest.raises(OutputError) as info:
        with atomic_output(dest, overwrite=False, binary=True) as f:
            f.write(b"new")                            # pragma: no cover
    assert str(dest) in str(info.value) and "exists; use --overwrite" in str(info.value)
    assert dest.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["out.csv"]


def test_overwrite_replaces(tmp_path):
    dest = tmp_path / "out.csv"
    dest.write_bytes(b"old")
    with atomic_output(dest, overwrite=True, binary=True) as f:
        f.write(b"new")
    assert dest.read_bytes() == b"new"
    assert os.listdir(tmp_path) == ["out.csv"]


def test_file_appearing_meanwhile_is_not_clobbered(tmp_path):
    dest = tmp_path / "out.csv"
    with pytest.raises(OutputError, match="exists; use --overwrite"):
        with atomic_output(dest, overwrite=False, binary=True) as f:
            f.write(b"mine")
            dest.write_bytes(b"theirs")
    assert dest.read_bytes() == b"theirs"
    assert os.listdir(tmp_path) == ["out.csv"]


@pytest.mark.parametrize("exc", [RuntimeError("boom"), KeyboardInterrupt()])
@pytest.mark.parametrize("existing", [False, True])
def test_exception_inside_leaves_nothing(tmp_path, exc, existing):
    dest = tmp_path / "out.mcap"
    if existing:
        dest.write_bytes(b"old")
    with pytest.raises(type(exc)):
        with atomic_output(dest, overwrite=True, binary=True) as f:
            f.write(b"partial" * 1000)
            raise exc
    assert os.listdir(tmp_path) == (["out.mcap"] if existing else [])
    if existing:
        assert dest.read_bytes() == b"old"


def test_missing_directory_and_directory_dest(tmp_path):
    with pytest.raises(OutputError, match="cannot create output"):
        with atomic_output(tmp_path / "nope" / "x.csv", overwrite=False, binary=True):
            pass                                       # pragma: no cover
    with pytest.raises(OutputError, match="is a directory"):
        with atomic_output(tmp_path, overwrite=True, binary=True):
            pass                                       # pragma: no cover


@pytest.mark.parametrize("binary", [True, False])
def test_dash_is_stdout(monkeypatch, binary):
    raw = io.BytesIO()
    fake = io.TextIOWrapper(raw, encoding="utf-8", newline="")
    monkeypatch.setattr(sys, "stdout", fake)
    with atomic_output("-", overwrite=False, binary=binary) as f:
        f.write(b"x\n" if binary else "x\n")
    assert raw.getvalue() == b"x\n"


def test_sigint_mid_write_leaves_nothing(tmp_path):
    # the child takes SIGINT as Ctrl-C does (Python leaves it ignored where it starts so,
    # as under a shell's background job: then the test waited for an exit that never came)
    child = textwrap.dedent("""
        import signal, sys, time
        from cdpr_slice2traj.output.atomic import atomic_output
        signal.signal(signal.SIGINT, signal.default_int_handler)
        with atomic_output(sys.argv[1], overwrite=False, binary=True) as f:
            f.write(b"x" * 100000)
            f.flush()
            print("ready", flush=True)
            while True:
                f.write(b"y" * 1000)
                time.sleep(0.001)
    """)
    dest = tmp_path / "out.csv"
    proc = subprocess.Popen([sys.executable, "-c", child, str(dest)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    try:
        assert proc.stdout.readline() == b"ready\n"
        assert len(os.listdir(tmp_path)) == 1          # the temporary file, mid-write
        time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        # generous: the child's writes wait behind other processes' writeback on a busy
        # disk (a concurrent 6 GB write makes this test take 5 s instead of 1)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0 and b"KeyboardInterrupt" in err
    assert os.listdir(tmp_path) == []


def test_remove_pending_removes_open_temporaries_only(tmp_path):
    """What the CLI's interrupt handler calls when it cannot unwind: the open temporary file
    goes, a committed output stays."""
    from cdpr_slice2traj.output import atomic
    with atomic_output(tmp_path / "done.csv", overwrite=False, binary=False) as fh:
        fh.write("a\n")
    with pytest.raises(OutputError):         # its file is gone: nothing to rename
        with atomic_output(tmp_path / "open.csv", overwrite=False, binary=False) as fh:
            fh.write("b\n")
            fh.flush()
            assert len(list(tmp_path.glob(".open.csv.*.tmp"))) == 1
            atomic.remove_pending()
            assert list(tmp_path.glob(".open.csv.*.tmp")) == []
            assert atomic._PENDING == set()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["done.csv"]
    assert (tmp_path / "done.csv").read_text() == "a\n"


def test_outputs_appear_all_or_none(tmp_path):
    """The second destination appears meanwhile: neither output is written."""
    from cdpr_slice2traj.output.atomic import Outputs
    a, b = tmp_path / "a.csv", tmp_path / "b.json"
    with pytest.raises(OutputError, match="b.json: exists"):
        with Outputs(overwrite=False) as outs:
            outs.add(a, binary=True).write(b"a")
            outs.add(b, binary=False).write("b")
            b.write_text("theirs")
    assert not a.exists() and b.read_text() == "theirs"
    assert sorted(os.listdir(tmp_path)) == ["b.json"]


def test_a_failed_commit_restores_what_it_replaced(tmp_path):
    from cdpr_slice2traj.output.atomic import Outputs
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_bytes(b"old")
    with pytest.raises(OutputError):
        with Outputs(overwrite=True) as outs:
            outs.add(a, binary=True).write(b"new")
            outs.add(b, binary=True).write(b"b")
            for t in tmp_path.glob(".b.csv.*.tmp"):
                t.unlink()                       # b's rename will fail, after a's
    assert a.read_bytes() == b"old" and not b.exists()
    assert sorted(os.listdir(tmp_path)) == ["a.csv"]


@pytest.mark.parametrize("spelling", ["same", "dotdot", "symlink", "hardlink"])
def test_an_input_is_never_a_destination(tmp_path, spelling):
    src = tmp_path / "in.gcode"
    src.write_bytes(b"G1 X1\n")
    (tmp_path / "d").mkdir()
    dest = {"same": src, "dotdot": tmp_path / "d" / ".." / "in.gcode",
            "symlink": tmp_path / "lnk", "hardlink": tmp_path / "hard"}[spelling]
    if spelling == "symlink":
        os.symlink(src, dest)
    elif spelling == "hardlink":
        os.link(src, dest)
    with pytest.raises(OutputError, match="this command reads"):
        with atomic_output(dest, overwrite=True, binary=True, inputs=[src]) as f:
            f.write(b"x")                                # pragma: no cover
    assert src.read_bytes() == b"G1 X1\n"


def test_a_character_device_is_written_as_a_stream(tmp_path):
    with atomic_output(os.devnull, overwrite=False, binary=True) as f:
        f.write(b"x")
    assert not os.path.isfile(os.devnull)


def test_write_errors_name_the_destination(tmp_path):
    import errno as _errno
    with pytest.raises(OutputError, match="out.csv: cannot write output: No space left"):
        with atomic_output(tmp_path / "out.csv", overwrite=False, binary=True) as f:
            f._raw.write = lambda data: (_ for _ in ()).throw(
                OSError(_errno.ENOSPC, "No space left on device"))
            f.write(b"x")
    assert os.listdir(tmp_path) == []
