"""GcodePieces: the G-code parsed a block of lines at a time and cut into pieces gives the
whole file's toolpaths, warnings and errors, whatever the block size."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from cdpr_slice2traj.config import Bed
from cdpr_slice2traj.errors import GcodeError
from cdpr_slice2traj.frontend.gcode import parse_gcode
from cdpr_slice2traj.frontend.encoding import line_blocks
from cdpr_slice2traj.frontend.pieces import GcodePieces, joined_toolpaths
from cdpr_slice2traj.frontend.segment import segment
from cdpr_slice2traj.smooth.fill import smooth_fill
from shared_data import shared_gcode_dir
from test_segment import cfg_with

DATA = Path(__file__).resolve().parents[1] / "data"
CFG = cfg_with(bed=Bed(origin_m=(-0.1, -0.1, 5.0), rotation_deg=30.0, flip_z=True))
COLUMNS = ("points_m", "offsets", "kind", "e_mm", "line", "speed_cap_mps", "exact")


def whole(data: bytes, name: str, cfg=CFG):
    """parse_gcode, segment and smooth_fill of the whole file at once."""
    mv = parse_gcode(data, name, home_mm=cfg.gcode.home_mm,
                     arc_segment_mm=cfg.planner.segment_length_m * 1000.0)
    return smooth_fill(segment(mv, cfg, name), cfg)


def in_pieces(data: bytes, name: str, block_bytes: int, cfg=CFG):
    pieces = GcodePieces(data, cfg, name, block_bytes)
    parts = list(pieces)
    return joined_toolpaths(parts), pieces, len(parts)


def assert_same(a, b, what):
    for name in COLUMNS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), (what, name)
    for name in ("after_path", "duration_s", "e_start_mm", "e_end_mm", "line"):
        assert np.array_equal(getattr(a.dwells, name), getattr(b.dwells, name)), (what, name)
    assert np.array_equal(a.events.after_path, b.events.after_path), what
    assert np.array_equal(a.events.line, b.events.line) and a.events.text == b.events.text, what
    assert a.smoothing_deviation_m == b.smoothing_deviation_m, what


def test_line_blocks_are_whole_lines_that_make_the_text():
    data = b"G1 X1\nG1 X2\r\n\nG1 X3 ; a comment\nG1 X4"
    for size in (1, 2, 7, 12, 100):
        blocks = list(line_blocks(data, size))
        assert b"".join(blocks) == data
        assert all(b.endswith(b"\n") for b in blocks[:-1])
        assert all(len(b) <= max(size, 19) for b in blocks)


@pytest.mark.parametrize("block_bytes", [64, 1000, 1 << 22])
def test_the_excerpts_in_blocks_give_the_whole_files_toolpaths(block_bytes):
    for name in ("cura_excerpt.gcode", "puzzle_excerpt.gcode"):
        data = (DATA / name).read_bytes()
        ref = whole(data, name)
        tp, pieces, n = in_pieces(data, name, block_bytes)
        assert_same(tp, ref, (name, block_bytes))
        assert pieces.warnings() == ref.warnings
        assert pieces.n_lines == data.count(b"\n") + (not data.endswith(b"\n"))
        assert pieces.n_paths == ref.n_paths
        if block_bytes == 64:
            assert n > 10          # cut into many pieces, not kept whole


WARNED = b"""; a start without a position, tags and warnings spread over the file
M82
G1 E2
G1 X10 Y10 F3000
G1 X12 E2.5
;TYPE:WALL-OUTER
G1 X20 E3
G1 X20 Y20 E4 Q5
G7 X1
G1 X25 F0
;TYPE:MYSTERY
G1 X30 E5
G4 P200
G1 Y30 E6 Q7
G1 E5.5
G0 X40
;TYPE:FILL
G1 X50 Y40 E7
G1 X60 Y50 E8
G1 X60 Y60 E9
G1 X50 Y70 E10
G7 X2
M104 S200
;TYPE:MYSTERY
G1 X40 E11
"""


@pytest.mark.parametrize("block_bytes", [1, 16, 80, 1 << 20])
def test_warnings_tags_and_the_start_carry_across_blocks(block_bytes):
    """Unknown codes, unused words, a feedrate of 0, a missing start position, a tag in
    force across blocks, an unknown tag met twice, an E-only move without a feedrate: the
    same warnings, in the same order, and the same toolpaths whatever the blocks."""
    ref = whole(WARNED, "w.gcode")
    assert len(ref.warnings) >= 5
    tp, pieces, _ = in_pieces(WARNED, "w.gcode", block_bytes)
    assert_same(tp, ref, block_bytes)
    assert pieces.warnings() == ref.warnings


def test_an_error_names_its_line_in_any_block():
    data = b"G28\n" + b"G1 X1 Y1 E1\n" * 500 + b"G1 X1.2.3\n" + b"G1 X2\n" * 10
    with pytest.raises(GcodeError) as ref:
        whole(data, "e.gcode")
    for block_bytes in (1, 100, 1 << 20):
        with pytest.raises(GcodeError) as err:
            list(GcodePieces(data, CFG, "e.gcode", block_bytes))
        assert (str(err.value), err.value.line, err.value.text) == \
            (str(ref.value), ref.value.line, ref.value.text) and err.value.line == 502


def test_a_file_without_motion_is_one_piece_of_no_paths():
    data = b"G92 E0\nG1 E5 F300\nG4 S1\nM104 S200\n"
    ref = whole(data, "m.gcode")
    tp, pieces, n = in_pieces(data, "m.gcode", 8)
    assert n == 1 and tp.n_paths == 0 == pieces.n_paths
    assert_same(tp, ref, "no motion")


@pytest.mark.shared_data
@pytest.mark.parametrize("name", ["puzzle_all.gcode", "vase_slic3r-1.3.gcode", "benchy arcs.gcode"])
def test_shared_prints_in_blocks_give_the_whole_files_toolpaths(name):
    d = shared_gcode_dir()
    if d is None or not (d / name).exists():
        pytest.skip("shared G-code samples not present")
    data = (d / name).read_bytes()
    cfg = dataclasses.replace(CFG, gcode=dataclasses.replace(CFG.gcode, bed=Bed(
        origin_m=(-0.1, -0.1, 5.0), rotation_deg=0.0, flip_z=True)))
    ref = whole(data, name, cfg)
    tp, pieces, n = in_pieces(data, name, 1 << 14, cfg)
    assert n > 20
    assert_same(tp, ref, name)
    assert pieces.warnings() == ref.warnings


# ---------------------------------------------------------------------------- the input

def test_a_file_is_read_in_blocks_of_whole_lines_as_often_as_asked(tmp_path):
    from cdpr_slice2traj.frontend.encoding import InputLines

    data = (DATA / "cura_excerpt.gcode").read_bytes()
    path = tmp_path / "p.gcode"
    path.write_bytes(data)
    src = InputLines(str(path), "G-code")
    for size in (1, 100, 1 << 20):
        blocks = list(src.blocks(size))
        assert b"".join(blocks) == data == src.read()
        assert all(b.endswith(b"\n") for b in blocks[:-1])
    # the pieces of the file are those of its bytes
    ref, pieces, _ = in_pieces(data, "p.gcode", 300)
    got = joined_toolpaths(GcodePieces(src, CFG, "p.gcode", 300))
    assert_same(got, ref, "file")
    assert pieces.sha256 == GcodePieces(src, CFG, "p.gcode").sha256


def test_a_file_that_changes_between_passes_is_refused(tmp_path):
    import os

    from cdpr_slice2traj.errors import InputError
    from cdpr_slice2traj.frontend.encoding import InputLines

    path = tmp_path / "p.gcode"
    path.write_bytes(b"G1 X1\n")
    src = InputLines(str(path), "G-code")
    assert list(src.blocks(4)) == [b"G1 X1\n"]
    path.write_bytes(b"G1 X2 Y2\n")
    os.utime(path, ns=(1, 1))
    with pytest.raises(InputError, match="changed while it was read"):
        list(src.blocks(4))


def test_a_pipe_given_by_name_is_read_once_whole(tmp_path):
    import os
    import threading

    from cdpr_slice2traj.frontend.encoding import InputLines

    fifo = tmp_path / "f.gcode"
    os.mkfifo(fifo)
    data = b"G28\nG1 X10 Y10 E1\n" * 100
    writer = threading.Thread(target=fifo.write_bytes, args=(data,))
    writer.start()
    src = InputLines(str(fifo), "G-code")
    writer.join()
    assert b"".join(src.blocks(64)) == data == b"".join(src.blocks(1000))


def test_a_nul_byte_in_a_later_block_is_told_at_its_offset_and_line():
    data = (DATA / "cura_excerpt.gcode").read_bytes()
    bad = data + b"G1 X1\x00\n"
    with pytest.raises(GcodeError) as ref:
        GcodePieces(bad, CFG, "b.gcode", 1 << 30)
    with pytest.raises(GcodeError) as err:
        GcodePieces(bad, CFG, "b.gcode", 500)
    assert str(err.value) == str(ref.value) and err.value.line == ref.value.line
    assert f"offset {len(data) + 5}" in str(err.value)


def test_standard_input_is_copied_as_it_is_read_and_read_again_from_the_copy(monkeypatch):
    import io
    import sys

    from cdpr_slice2traj.errors import InputError
    from cdpr_slice2traj.frontend import encoding

    data = (DATA / "cura_excerpt.gcode").read_bytes()
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))
    monkeypatch.setattr(encoding, "_READ_CHUNK_BYTES", 1000)
    src = encoding.InputLines("-", "G-code")
    assert src.name == "<stdin>" and sys.stdin.buffer.read() == b""     # all read, once
    for size in (64, 1 << 20):
        assert b"".join(src.blocks(size)) == data
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))
    monkeypatch.setattr(encoding, "MAX_INPUT_BYTES", 5000)
    with pytest.raises(InputError, match="larger than"):
        encoding.InputLines("-", "G-code")
