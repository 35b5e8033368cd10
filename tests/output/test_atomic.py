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
    child = textwrap.dedent("""
        import sys, time
        from cdpr_slice2traj.output.atomic import atomic_output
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
        _, err = proc.communicate(timeout=20)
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
