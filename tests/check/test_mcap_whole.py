"""``check`` refuses an MCAP file that is not whole (issue 12): any 1..3000 bytes cut off its
end (end magic, footer, summary), a corrupted summary or data section, a statistics record
that counts other messages. Files from the project's writer and from the ``mcap`` package."""
from __future__ import annotations

import importlib
import os
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from click.testing import CliRunner

from cdpr_slice2traj.check.checker import check_trajectory
from cdpr_slice2traj.cli import main
from cdpr_slice2traj.config import load_config
from cdpr_slice2traj.errors import InputError

CFG_PATH = Path(__file__).resolve().parents[2] / "configs" / "laval-3dof.yaml"
CFG = load_config(CFG_PATH)
A = CFG.anchors()
N = 1500


def lengths():
    t = np.arange(N) / 1000.0
    u = t / t[-1]
    s = 0.1 * (10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5)          # minimum jerk, rest to rest
    p = np.array([-0.05, 0.0, 5.0]) + s[:, None] * np.array([1.0, 0.5, 0.0])
    return t, np.linalg.norm(p[:, None, :] - A[None], axis=2), p


@pytest.fixture(scope="module")
def project_mcap(tmp_path_factory) -> bytes:
    """An MCAP from the project's writer (its summary has a CRC, its data section none)."""
    out_mcap = importlib.import_module("cdpr_slice2traj.output.mcap")
    from cdpr_slice2traj.types import SampleBlock

    from test_check import held_n

    t, L, p = lengths()
    blk = SampleBlock(index=np.arange(N), t_s=t, position_m=p, length_m=L, e_mm=np.zeros(N),
                      feature=np.ones(N, np.int8), gcode_line=np.arange(N), speed_mps=np.zeros(N),
                      tension_n=held_n(p, A), motor_counts=np.round(L * 1e4))
    path = tmp_path_factory.mktemp("m") / "w.mcap"
    with open(path, "wb") as fh:
        out_mcap.write_mcap(fh, iter([blk]), n_cables=3, anchors_m=A, rate_hz=1000.0,
                            metadata={"rate_hz": "1000.0"}, chunk_size=1 << 13)
    return path.read_bytes()


@pytest.fixture(scope="module")
def library_mcap(tmp_path_factory) -> bytes:
    """An MCAP from the mcap package with data-section CRCs, written as test_check.py does."""
    from mcap.writer import CompressionType, Writer
    from mcap_protobuf.schema import register_schema
    from test_check import sample_class

    t, L, _ = lengths()
    path = tmp_path_factory.mktemp("m") / "lib.mcap"
    cls = sample_class()
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=1 << 13, compression=CompressionType.ZSTD, enable_data_crcs=True)
        w.start()
        ch = w.register_channel(topic="/cdpr/trajectory", message_encoding="protobuf",
                                schema_id=register_schema(w, cls))
        for k in range(N):
            ns = int(round(t[k] * 1e9))
            w.add_message(ch, log_time=ns, publish_time=ns,
                          data=cls(t=float(t[k]), cable_length=list(L[k])).SerializeToString())
        w.finish()
    return path.read_bytes()


def refused(tmp_path, data: bytes, match="not a valid MCAP file", name="x.mcap"):
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(InputError, match=match) as ei:
        check_trajectory(path, CFG)
    assert ei.value.file == str(path)
    return ei.value


@pytest.mark.parametrize("which", ["project_mcap", "library_mcap"])
def test_whole_files_pass(tmp_path, which, request):
    data = request.getfixturevalue(which)
    path = tmp_path / "ok.mcap"
    path.write_bytes(data)
    r = check_trajectory(path, CFG)
    assert r.n_samples == N and r.ok


@pytest.mark.parametrize("cut", [1, 7, 8, 9, 28, 29, 37, 38, 100, 500, 1000, 2999, 3000])
@pytest.mark.parametrize("which", ["project_mcap", "library_mcap"])
def test_a_cut_end_is_refused(tmp_path, which, cut, request):
    data = request.getfixturevalue(which)
    assert len(data) > 3000 + 1000
    refused(tmp_path, data[:-cut], "truncated|summary|footer")


@settings(max_examples=60, derandomize=True, deadline=None)
@given(cut=st.integers(1, 3000))
def test_any_cut_up_to_3000_bytes_is_refused(project_mcap, tmp_path_factory, cut):
    refused(tmp_path_factory.mktemp("c"), project_mcap[:-cut], "truncated|summary|footer")


def test_a_corrupted_summary_is_refused(tmp_path, project_mcap):
    foot = len(project_mcap) - 8 - 29
    start = struct.unpack_from("<Q", project_mcap, foot + 9)[0]
    assert 0 < start < foot
    bad = bytearray(project_mcap)
    bad[start + 20] ^= 0x01
    refused(tmp_path, bytes(bad), "summary CRC mismatch")


def test_a_corrupted_data_section_is_refused(tmp_path, library_mcap):
    bad = bytearray(library_mcap)
    bad[40] ^= 0x01                      # in the header record: only the data CRC sees it
    refused(tmp_path, bytes(bad), "data section CRC mismatch")


def test_a_statistics_record_that_counts_other_messages_is_refused(tmp_path, library_mcap):
    """The statistics record's message count is rewritten (and the summary CRC with it)."""
    data = bytearray(library_mcap)
    foot = len(data) - 8 - 29
    start, _, _ = struct.unpack_from("<QQI", data, foot + 9)
    i = start
    while data[i] != 0x0B:               # walk the summary records to the statistics
        i += 9 + struct.unpack_from("<Q", data, i + 1)[0]
    count = struct.unpack_from("<Q", data, i + 9)[0]
    assert count == N
    struct.pack_into("<Q", data, i + 9, count - 1)
    crc = zlib.crc32(bytes(data[foot:foot + 25]), zlib.crc32(bytes(data[start:foot])))
    struct.pack_into("<I", data, foot + 25, crc)
    refused(tmp_path, bytes(data), f"counts {N - 1} messages")


def test_the_command_exits_3_naming_the_file(tmp_path, project_mcap):
    path = tmp_path / "cut.mcap"
    path.write_bytes(project_mcap[:-100])
    res = CliRunner().invoke(main, ["check", str(path), "-c", str(CFG_PATH)])
    assert res.exit_code == 3 and "Traceback" not in res.output
    assert str(path) in res.output and "truncated" in res.output
    assert os.path.getsize(path) == len(project_mcap) - 100
