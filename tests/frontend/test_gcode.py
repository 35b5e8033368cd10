"""Tests of the G-code parser (``cdpr_slice2traj.frontend.gcode``).

Tiny inline programs with answers worked out by hand, every error case with its line
number, and the real slicer / firmware samples in ``shared/gcode`` (found beside the
repository clone, else at /work/shared/gcode; those tests skip when neither exists).
"""
from __future__ import annotations

import io
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from cdpr_slice2traj.frontend.lexer import parse_number
from cdpr_slice2traj.errors import GcodeError, InputError
from cdpr_slice2traj.frontend.gcode import (DWELL, E_ONLY, FLAG_ARC, FLAG_G0, FLAG_VERTEX, MOTION,
                                   Moves, parse_gcode, parse_gcode_file)
from shared_data import shared_gcode_dir

REPO = Path(__file__).resolve().parents[2]


def shared_gcode() -> Path:
    d = shared_gcode_dir()
    if d is None:
        pytest.skip("shared/gcode samples not available")
    return d


def sample(name: str) -> Path:
    p = shared_gcode() / name
    if not p.exists():
        pytest.skip(f"{name} not in {p.parent}")
    return p


def P(text: str, **kw) -> Moves:
    return parse_gcode(text, "t.gcode", **kw)


def err(text: str, **kw) -> GcodeError:
    with pytest.raises(GcodeError) as ei:
        P(text, **kw)
    return ei.value


def checksum(cmd: str) -> int:
    x = 0
    for b in cmd.encode():
        x ^= b
    return x


# ------------------------------------------------------------------ straight moves, modes

def test_basic_moves_feed_flags_lines():
    m = P("G28\nG1 X10 Y5 F600\nG0 Z2 F6000\n\nG1 X0\n")
    np.testing.assert_array_equal(m.pos_mm, [[10, 5, 0], [10, 5, 2], [0, 5, 2]])
    np.testing.assert_array_equal(m.feed_mmps, [10.0, 100.0, 100.0])
    np.testing.assert_array_equal(m.line, [2, 3, 5])
    np.testing.assert_array_equal(m.kind, [MOTION] * 3)
    np.testing.assert_array_equal(m.flags, [FLAG_VERTEX, FLAG_VERTEX | FLAG_G0, FLAG_VERTEX])
    assert m.line.dtype == np.int64 and m.kind.dtype == np.int8 and m.flags.dtype == np.uint8
    assert m.feature.dtype == np.int32 and m.pos_mm.shape == (3, 3)
    assert m.n_lines == 5 and m.warnings == () and m.event_text == ()
    np.testing.assert_array_equal(m.start_mm, [0, 0, 0])
    assert m.start_e_mm == 0.0
    np.testing.assert_array_equal(m.dwell_s, 0)


def test_feed_nan_before_any_f_and_modal():
    m = P("G28\nG1 X1\nG1 F1200\nG1 X2\nG0 X3\n")
    assert math.isnan(m.feed_mmps[0])
    np.testing.assert_array_equal(m.feed_mmps[1:], [20.0, 20.0])
    assert len(m) == 3          # the F-only line makes no record


def test_no_change_makes_no_record():
    m = P("G28\nG1 X0 Y0 Z0\nG1\nG91\nG1 X0 E0\nG90\nG1 X5\nG1 X5\n")
    assert len(m) == 1 and m.pos_mm[0, 0] == 5


def test_e_only_records_retract_prime():
    m = P("G28\nG1 X1 E1 F1200\nG1 E-1 F2400\nG1 E1\nG0 E1.5\n")
    np.testing.assert_array_equal(m.kind, [MOTION, E_ONLY, E_ONLY, E_ONLY])
    np.testing.assert_array_equal(m.e_mm, [1, -1, 1, 1.5])
    np.testing.assert_array_equal(m.pos_mm[1:], [[1, 0, 0]] * 3)
    assert m.flags[3] == FLAG_VERTEX | FLAG_G0


def test_m83_relative_e_and_g92_e_continuity():
    m = P("G28\nM83\nG1 X1 E1\nG1 X2 E0.5\nG92 E0\nG1 X3 E0.25\nG1 E-0.75\n")
    np.testing.assert_allclose(m.e_mm, [1, 1.5, 1.75, 1.0])
    # absolute E: G92 E0 does not make e_mm jump
    m = P("G28\nM82\nG1 X1 E5\nG92 E0\nG1 X2 E1\nG92 E10\nG1 X3 E12\n")
    np.testing.assert_allclose(m.e_mm, [5, 6, 8])


def test_g90_g91_set_e_mode_unless_m82_m83_later():
    # G91 makes E relative too (Marlin); a later M82 switches E back to absolute
    m = P("G28\nG91\nG1 X1 E1\nG1 X1 E1\nM82\nG1 X1 E5\n")
    np.testing.assert_allclose(m.pos_mm[:, 0], [1, 2, 3])
    np.testing.assert_allclose(m.e_mm, [1, 2, 5])
    # M83 then G90: E absolute again; G90 then M83: E relative (PrusaSlicer's order)
    m = P("G28\nM83\nG90\nG1 X1 E1\nG1 X2 E1\n")
    np.testing.assert_allclose(m.e_mm, [1, 1])
    m = P("G28\nG90\nM83\nG1 X1 E1\nG1 X2 E1\n")
    np.testing.assert_allclose(m.e_mm, [1, 2])


def test_g91_relative_moves():
    m = P("G28\nG1 X10 Y10 Z1\nG91\nG1 X-2 Y+3\nG1 Z0.5\nG90\nG1 X0\n")
    np.testing.assert_allclose(m.pos_mm, [[10, 10, 1], [8, 13, 1], [8, 13, 1.5], [0, 13, 1.5]])


def test_g92_offsets_keep_position_continuous():
    m = P("G28\nG1 X10 Y10\nG92 X0 Y0\nG1 X5\nG1 Y-5\nG91\nG1 X1\nG90\nG92 X0\nG1 X2\n")
    np.testing.assert_allclose(m.pos_mm[:, :2], [[10, 10], [15, 10], [15, 5], [16, 5], [18, 5]])
    # G92 Z then G28 Z: the homed axis loses its offset
    m = P("G28\nG1 Z5\nG92 Z0\nG1 Z1\nG28 Z\nG1 Z1\n")
    np.testing.assert_allclose(m.pos_mm[:, 2], [5, 6, 0, 1])


def test_g92_without_axes_does_nothing():
    m = P("G28\nG1 X1\nG92\nG1 X2\n")
    np.testing.assert_allclose(m.pos_mm[:, 0], [1, 2])


def test_g20_inches_scale_positions_feed_and_arcs():
    m = P("G28\nG20\nG1 X1 Y0.5 E0.1 F10\nG21\nG1 X30\n")
    np.testing.assert_allclose(m.pos_mm, [[25.4, 12.7, 0], [30, 12.7, 0]])
    np.testing.assert_allclose(m.e_mm[0], 2.54)
    np.testing.assert_allclose(m.feed_mmps, [254 / 60] * 2)
    m = P("G28\nG20\nG1 X1\nG2 X1 Y0 I1 J0\n")   # full circle, radius 1 in
    r = np.hypot(m.pos_mm[1:, 0] - 50.8, m.pos_mm[1:, 1])
    np.testing.assert_allclose(r, 25.4, atol=1e-9)


def test_g28_all_and_named_axes_home_mm():
    home = (10.0, 20.0, 5.0)
    m = P("G28\nG1 X0 Y0 Z0\nG28 X\nG28 Y0 Z0\nG1 X1\nG28\n", home_mm=home)
    np.testing.assert_allclose(m.pos_mm, [[0, 0, 0], [10, 0, 0], [10, 20, 5], [1, 20, 5],
                                          [10, 20, 5]])
    assert np.all(m.flags[[1, 2, 4]] == FLAG_VERTEX | FLAG_G0)
    assert np.all(np.isnan(m.feed_mmps[[1, 2, 4]]))
    np.testing.assert_array_equal(m.start_mm, home)
    assert m.warnings == ()


def test_g4_dwell_records():
    m = P("G28\nG1 X1 F600\nG4 P250\nG4 S2\nG4\nG4 P100 S1\n")
    np.testing.assert_array_equal(m.kind, [MOTION, DWELL, DWELL, DWELL, DWELL])
    np.testing.assert_allclose(m.dwell_s, [0, 0.25, 2, 0, 1])
    np.testing.assert_allclose(m.pos_mm[1:], [[1, 0, 0]] * 4)
    np.testing.assert_array_equal(m.line[1:], [3, 4, 5, 6])
    assert np.all(m.flags[1:] == FLAG_VERTEX)


def test_cura_without_g21_g90_is_mm_absolute():
    text = (";FLAVOR:Marlin\nM82 ;absolute extrusion mode\nSTART_PRINT EXTRUDER_TEMP=200\n"
            "G92 E0\nG1 F2400 E-0.5\nG0 F6000 X160.697 Y187.601 Z0.2\nG1 F2400 E0\n"
            "G1 F1200 X160.067 Y187.667 E0.02107\n")
    m = P(text)
    np.testing.assert_allclose(m.pos_mm[-1], [160.067, 187.667, 0.2])
    np.testing.assert_allclose(m.e_mm, [-0.5, -0.5, 0, 0.02107])
    np.testing.assert_array_equal(m.kind, [E_ONLY, MOTION, E_ONLY, MOTION])
    # the retract before any move sits where the first move starts (home, assumed)
    np.testing.assert_array_equal(m.pos_mm[0], [0, 0, 0])
    assert m.event_text == ("START_PRINT EXTRUDER_TEMP=200",)
    assert m.warnings == ()     # the first move names X, Y and Z


# ------------------------------------------------------------------ syntax

def test_comments_case_spacing_number_forms():
    text = ("g28 ; home\n"
            "g1x10y10e.5f1200\n"
            "G1 X+1.5 (paren comment) Y-0.000 ; trailing\n"
            "(whole line paren comment)\n"
            "  \tG1\tX.25  Y-.75  \n"
            "G1 X5. Y-3\n")
    m = P(text)
    np.testing.assert_allclose(m.pos_mm[:, :2], [[10, 10], [1.5, 0], [0.25, -0.75], [5, -3]])
    assert m.e_mm[0] == 0.5 and m.feed_mmps[0] == 20.0


def test_line_numbers_and_checksums():
    good = "N10 G1 X5"
    bad = "N11 G1 X6"
    text = (f"G28\n{good}*{checksum(good)}\n{bad}*{(checksum(bad) + 1) % 256}\n"
            f"N12 M104 S200*{checksum('N12 M104 S200')}\nN13 G1 X7 ; no checksum\n")
    m = P(text)
    np.testing.assert_allclose(m.pos_mm[:, 0], [5, 6, 7])
    assert m.event_text == ("M104 S200",)
    assert len(m.warnings) == 1 and m.warnings[0].startswith("t.gcode:3: checksum mismatch")


def test_crlf_bom_str_and_bytes():
    text = "G28\r\nG1 X1 ; c\r\nM104 S200 \r\nG1 X2"
    a = P(text)
    b = parse_gcode(b"\xef\xbb\xbf" + text.encode(), "t.gcode")
    for m in (a, b):
        np.testing.assert_allclose(m.pos_mm[:, 0], [1, 2])
        assert m.event_text == ("M104 S200",) and m.n_lines == 4
        np.testing.assert_array_equal(m.line, [2, 4])


def test_empty_and_comment_only_files():
    for text in ("", "\n\n", "; nothing\n(nothing)\n"):
        m = P(text)
        assert len(m) == 0 and m.pos_mm.shape == (0, 3) and m.feature_names == ()
    assert P("").n_lines == 0 and P("\n\n").n_lines == 2


def test_parse_number_matches_float_exactly():
    rng = np.random.default_rng(7)
    cases = ["0", "-0.000", ".5", "5.", "+1.25", "-.001", "123456789012345",
             "0.1", "0.3", "2.675", "1e3"[:1], "000123.4500", "9007199254740993",
             "0.000000000000000000000000123", "123456789012345678901234567890"]
    for _ in range(3000):
        nd = rng.integers(1, 16)
        digits = "".join(rng.choice(list("0123456789"), nd))
        p = rng.integers(0, nd + 1)
        sgn = rng.choice(["", "-", "+"])
        cases.append(f"{sgn}{digits[:p]}.{digits[p:]}" if p < nd or rng.random() < .5
                     else sgn + digits)
    for s in cases:
        if s.strip("+-.") == "":
            continue
        b = np.frombuffer(s.encode(), np.uint8)
        v, end, ok = parse_number(b, 0, len(b))
        assert ok and end == len(b)
        ref = float(s)
        sig = len(s.strip("+-").replace(".", "").lstrip("0"))
        if sig <= 15:
            assert v == ref and math.copysign(1, v) == math.copysign(1, ref), s
        else:
            assert abs(v - ref) <= math.ulp(ref), s


# ------------------------------------------------------------------ arcs

def arc_points(m, line):
    sel = m.line == line
    return m.pos_mm[sel], m.flags[sel], m.e_mm[sel]


def check_on_circle(pts, c, r, max_angle_deg=5.0, seg=1.0, start=None):
    d = np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1])
    np.testing.assert_allclose(d, r, rtol=0, atol=1e-9)
    if start is not None:
        full = np.vstack([start, pts])
        ch = np.linalg.norm(np.diff(full, axis=0), axis=1)
        assert ch.max() <= seg + 1e-9
        ang = 2 * np.arcsin(np.clip(np.hypot(*np.diff(full[:, :2], axis=0).T) / (2 * r), 0, 1))
        assert np.degrees(ang).max() <= max_angle_deg + 1e-9


def test_arc_ij_ccw_quarter():
    m = P("G28\nG1 X10 Y0 F600\nG3 X0 Y10 I-10 J0 E2\n")
    pts, fl, e = arc_points(m, 3)
    check_on_circle(pts, (0, 0), 10, start=[10, 0, 0])
    # quarter of radius 10 = 15.7 mm -> 16 chords of 1 mm (angle 5.6 deg > 5 -> 18 by angle)
    assert len(pts) == 18
    np.testing.assert_array_equal(pts[-1], [0, 10, 0])
    assert np.all(fl[:-1] == FLAG_ARC) and fl[-1] == FLAG_ARC | FLAG_VERTEX
    ang = np.arctan2(pts[:, 1], pts[:, 0])
    assert np.all(np.diff(ang) > 0)                                  # counter-clockwise
    np.testing.assert_allclose(e, 2 * ang / (np.pi / 2), atol=1e-12)  # E by angle
    np.testing.assert_array_equal(m.feed_mmps[m.line == 3], 10.0)
    assert np.all(m.kind == MOTION)


def test_arc_ij_cw_and_segment_limits():
    m = P("G28\nG1 X0 Y0\nG2 X20 Y0 I10 J0\n", arc_segment_mm=0.5, arc_max_angle_deg=10)
    pts, fl, _ = arc_points(m, 3)
    check_on_circle(pts, (10, 0), 10, max_angle_deg=10, seg=0.5, start=[0, 0, 0])
    assert np.all(pts[:-1, 1] > 0)          # clockwise from (0,0) goes over the top
    assert len(pts) == math.ceil(10 * math.pi / 0.5)
    # a tiny arc still gets one segment: just its end point
    m = P("G28\nG1 X10\nG3 X9.999 Y0.1 I-10 J0\n")
    pts, fl, _ = arc_points(m, 3)
    assert len(pts) == 1 and fl[0] == FLAG_ARC | FLAG_VERTEX


def test_arc_r_form_both_signs():
    # from (0,0) to (10,0), R = 10: centre (5, +-8.66); R>0 short way, R<0 long way
    h = math.sqrt(100 - 25)
    for code, r, cy, sweep in [("G3", 10, h, 60), ("G3", -10, -h, 300),
                               ("G2", 10, -h, 60), ("G2", -10, h, 300)]:
        m = P(f"G28\nG1 X0 Y0\n{code} X10 Y0 R{r}\n")
        pts, fl, _ = arc_points(m, 3)
        check_on_circle(pts, (5, cy), 10, start=[0, 0, 0])
        assert len(pts) == max(math.ceil(sweep / 5), math.ceil(10 * math.radians(sweep)))
        np.testing.assert_array_equal(pts[-1], [10, 0, 0])
    # semicircle with a radius exactly half the chord, and one rounded a hair too small
    for r in ("5", "4.9999"):
        m = P(f"G28\nG1 X0 Y0\nG2 X10 Y0 R{r}\n")
        pts, _, _ = arc_points(m, 3)
        np.testing.assert_allclose(np.hypot(pts[:, 0] - 5, pts[:, 1]), 5, atol=1e-9)
        assert pts[len(pts) // 2, 1] > 4.9


def test_full_circle_and_helix():
    m = P("G28\nG1 X10 Y0 Z1 F600\nG2 X10 Y0 Z2 I-10 J0 E3\n")
    pts, fl, e = arc_points(m, 3)
    check_on_circle(pts, (0, 0), 10, start=[10, 0, 1])
    assert len(pts) == 72            # 360 / 5 deg (the length alone would need 63 chords)
    np.testing.assert_array_equal(pts[-1], [10, 0, 2])
    ang = np.unwrap(np.arctan2(pts[:, 1], pts[:, 0]))
    frac = (0 - ang) / (2 * np.pi)                                      # clockwise
    frac[-1] = 1.0
    np.testing.assert_allclose(pts[:, 2], 1 + frac, atol=1e-12)         # Z linear in angle
    np.testing.assert_allclose(e, 3 * frac, atol=1e-12)
    # no X/Y at all also means a full circle
    m = P("G28\nG1 X10 Y0\nG3 I-10\n")
    pts, _, _ = arc_points(m, 3)
    assert len(pts) == 72 and np.allclose(pts[-1], [10, 0, 0])
    m = P("G28\nG1 X10 Y0\nG3 I-10\n", arc_max_angle_deg=90)
    assert len(arc_points(m, 3)[0]) == 63


def test_arcs_in_g91_and_with_g92_offsets():
    m = P("G28\nG1 X10 Y10\nG91\nG3 X-10 Y10 I-10 J0 Z0.5\n")
    pts, _, _ = arc_points(m, 4)
    check_on_circle(pts, (0, 10), 10, start=[10, 10, 0])
    np.testing.assert_allclose(pts[-1], [0, 20, 0.5])
    m = P("G28\nG1 X100 Y100\nG92 X0 Y0\nG3 X-10 Y10 I-10 J0\n")
    pts, _, _ = arc_points(m, 4)
    check_on_circle(pts, (90, 100), 10, start=[100, 100, 0])
    np.testing.assert_allclose(pts[-1], [90, 110, 0])


def test_arc_radius_mismatch_tolerance():
    # end radius 10.04 vs 10: within 0.05 mm -> accepted, points spiral to the exact end
    m = P("G28\nG1 X10 Y0\nG3 X0 Y10.04 I-10 J0\n")
    pts, _, _ = arc_points(m, 3)
    np.testing.assert_array_equal(pts[-1], [0, 10.04, 0])
    e = err("G28\nG1 X10 Y0\nG3 X0 Y10.2 I-10 J0\n")
    assert e.line == 3 and "not equidistant" in e.message and e.text == "G3 X0 Y10.2 I-10 J0"


def test_g17_ok_g18_g19_rejected():
    assert len(P("G17\nG28\nG1 X1\n")) == 1
    for code in ("G18", "G19"):
        e = err(f"G28\n{code}\n")
        assert e.line == 2 and "only the XY plane (G17) is supported" in e.message


# ------------------------------------------------------------------ errors

@pytest.mark.parametrize("text,line,msg", [
    ("G28\nG1 X1..2\n", 2, "malformed number in word 'X1..2'"),
    ("G28\n\nG1 Xabc Y2\n", 3, "malformed number in word 'Xabc'"),
    ("G28\nG1 X-\n", 2, "malformed number in word 'X-'"),
    ("G28\nG1 X.\n", 2, "malformed number in word 'X.'"),
    ("G28\nG1 X1 Y\n", 2, "malformed number in word 'Y'"),
    ("G28\nG1X1..2Y3\n", 2, "malformed number in word 'X1..2'"),
    ("G28\nG4 P1,5\n", 2, "malformed number in word 'P1,5'"),
    ("G28\nG1 X1 %\n", 2, "unexpected character '%'"),
    ("G28\nG1 X1 G0 Y1\n", 2, "more than one command on a line ('G0')"),
    ("G28\nG1 X0 Y0\nG2 X10 Y0 R4\n", 3, "too small for the chord"),
    ("G28\nG1 X0 Y0\nG2 X10 Y0 R0\n", 3, "radius is zero"),
    ("G28\nG1 X0 Y0\nG2 X0 Y0 R5\n", 3, "cannot be a full circle"),
    ("G28\nG1 X0 Y0\nG2 X10 Y0\n", 3, "needs a centre"),
    ("G28\nG1 X0 Y0\nG2 X10 Y0 I5 R5\n", 3, "both a radius"),
    ("G28\nG1 X0 Y0\nG2 X10 Y0 I0 J0\n", 3, "radius is zero"),
    ("G28\nG4 P-5\n", 2, "negative dwell"),
    ("G28\nG1 X1000000\nG2 I-1000000\n", 3, "arc would need 6283186 segments"),
    ("M104 S200\nG91\nG1 X10\n", 3, "move before any position is known"),
    ("G28 X Y\nG91\nG1 Z1\n", 3, "move before any position is known"),
    ("G92 X0\nG2 X10 I5\n", 2, "move before any position is known"),
])
def test_errors_name_the_line(text, line, msg):
    e = err(text)
    assert e.line == line and e.file == "t.gcode"
    assert msg in e.message, e.message
    assert e.text == text.splitlines()[line - 1]
    assert str(e).startswith(f"t.gcode:{line}: ")
    assert isinstance(e, GcodeError)


def test_relative_move_on_known_axes_before_first_motion_is_fine():
    m = P("G92 X0 Y0\nG91\nG1 X1 Y1\n")
    np.testing.assert_allclose(m.pos_mm, [[1, 1, 0]])
    assert len(m.warnings) == 1 and "position of Z unknown before line 3" in m.warnings[0]


# ------------------------------------------------------------------ unknown start position

def test_unknown_axes_assumed_home_with_warning():
    home = (1.0, 2.0, 3.0)
    m = P("M82\nG1 E-1\nG92 X5\nG4 P10\nG1 X10 F600\n", home_mm=home)
    np.testing.assert_allclose(m.start_mm, [5, 2, 3])
    np.testing.assert_allclose(m.pos_mm, [[5, 2, 3], [5, 2, 3], [10, 2, 3]])
    assert m.warnings == ("t.gcode:5: position of Y and Z unknown before line 5, "
                          "assuming home (Y=2, Z=3)",)
    # an absolute first move that names every axis needs no warning
    m = P("G1 X1 Y2 Z3\n", home_mm=home)
    assert m.warnings == () and np.allclose(m.start_mm, home)


def test_no_motion_at_all_start_is_what_is_known():
    m = P("G92 X0 Y0 Z0\nG4 P100\nG8 A-1 B2\n", home_mm=(5, 5, 5))
    np.testing.assert_array_equal(m.start_mm, [0, 0, 0])
    np.testing.assert_array_equal(m.pos_mm, [[0, 0, 0]])


# ------------------------------------------------------------------ events and warnings

def test_events_in_order_with_record_index():
    text = ("M140 S60\nG28\nM104 S200 ; heat\nG1 X1\nT0\nSTART_PRINT EXTRUDER_TEMP=200\n"
            "M117 Hello world\nG1 X2\nM669 A0.0:-1610.98:-131.53 B1314.22:1268.14\n"
            "M291 P\"Press; OK\" S2 ; real comment\nGET_POSITION\nM106\n")
    m = P(text)
    assert m.event_text == ("M140 S60", "M104 S200", "T0", "START_PRINT EXTRUDER_TEMP=200",
                            "M117 Hello world", "M669 A0.0:-1610.98:-131.53 B1314.22:1268.14",
                            'M291 P"Press; OK" S2', "GET_POSITION", "M106")
    np.testing.assert_array_equal(m.event_line, [1, 3, 5, 6, 7, 9, 10, 11, 12])
    np.testing.assert_array_equal(m.event_before, [0, 0, 1, 1, 1, 2, 2, 2, 2])
    assert m.event_before.dtype == np.int64 and m.warnings == ()


def test_unknown_g_codes_are_events_with_counted_warning():
    m = P("G28\nG29\nG1 X1\nG29 P1\nG8 A-160.054 B-7.415 D-566.258 F2500\nG29.1\nG29\n")
    assert m.event_text == ("G29", "G29 P1", "G8 A-160.054 B-7.415 D-566.258 F2500", "G29.1",
                            "G29")
    assert len(m) == 1          # G8 is not a move
    assert m.warnings[0] == ("t.gcode:2: unknown G-code G29 passed through as an event "
                             "(3 times; also lines 4, 7)")
    assert any("G8" in w and "t.gcode:5:" in w for w in m.warnings)
    assert any("G29.1" in w for w in m.warnings)


def test_unused_words_warn_but_parse():
    m = P("G28\nG1 X1 A5 S100\nG1 X2 A6\nG92 F5\nG28 W\n")
    np.testing.assert_allclose(m.pos_mm[:2, 0], [1, 2])
    assert any("word 'A5' not used by G1" in w and "2 times" in w for w in m.warnings)
    assert any("'S100'" in w for w in m.warnings)
    assert any("'F5' not used by G92" in w for w in m.warnings)
    assert not any("W" in w.split(":")[-1] and "G28" in w for w in m.warnings)


def test_feed_zero_ignored_with_warning():
    m = P("G28\nG1 X1 F600\nG1 X2 F0\n")
    np.testing.assert_allclose(m.feed_mmps, [10, 10])
    assert len(m.warnings) == 1 and "t.gcode:3:" in m.warnings[0]


# ------------------------------------------------------------------ feature tags

def test_prusaslicer_and_cura_type_tags():
    m = P("G28\n;TYPE:Custom\nG1 X1\n;TYPE:External perimeter\nG1 X2 E1\nG1 X3 E2\n"
          ";TYPE:WALL-OUTER\nG1 X4 E3\n;TYPE:External perimeter\nG1 X5 E4\n")
    assert m.feature_names == ("custom", "external perimeter", "wall-outer")
    np.testing.assert_array_equal(m.feature, [0, 1, 1, 2, 1])


def test_of_tags_before_one_move_the_last_applies_and_a_last_tag_tags_nothing():
    m = P("G28\n;TYPE:Skirt\n;TYPE:Perimeter\nG1 X1 E1\nG1 X2 E2\n;TYPE:Infill\n")
    assert m.feature_names == ("skirt", "perimeter", "infill")
    assert m.feature.dtype == np.int32
    np.testing.assert_array_equal(m.feature, [1, 1])


def test_feature_before_first_tag_is_minus_one_and_simplify3d_orca():
    m = P("G28\nG1 X1\n; feature outer perimeter\nG1 X2\n; FEATURE: Outer wall\nG1 X3\n"
          "; features of this file\nG1 X4\n")
    assert m.feature_names == ("outer perimeter", "outer wall")
    np.testing.assert_array_equal(m.feature, [-1, 0, 1, 1])


def test_trailing_comment_tags_slic3r_style():
    text = ("G28 ; home all\nG1 Z0.3 F7800 ; move to next layer\n"
            "G1 X10 Y10 ; move to first perimeter point\nG1 X20 Y10 E1 ; perimeter\n"
            "G1 X20 Y20 E2 ; Perimeter \nG1 X0 Y0 E3\nG2 X10 Y0 I5 E4 ; infill\n")
    m = P(text)
    assert m.feature_names == ("move to next layer", "move to first perimeter point",
                               "perimeter", "infill")
    assert list(m.feature[:5]) == [0, 1, 2, 2, -1]
    assert np.all(m.feature[5:] == 3)
    # with any ;TYPE: line, trailing comments are not tags
    m = P(";TYPE:Skirt\n" + text)
    assert m.feature_names == ("skirt",) and np.all(m.feature == 0)


# ------------------------------------------------------------------ files

def test_parse_gcode_file_path_stdin_and_missing(tmp_path, monkeypatch):
    f = tmp_path / "a.gcode"
    f.write_bytes(b"G28\nG1 X1\nG1 X1..2\n")
    with pytest.raises(GcodeError) as ei:
        parse_gcode_file(f)
    assert ei.value.file == str(f) and ei.value.line == 3
    f.write_bytes(b"G28\nG1 X1\n")
    assert len(parse_gcode_file(str(f), home_mm=(0, 0, 0))) == 1
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(b"G28\nG1 X3\nG4 P1\n")))
    m = parse_gcode_file("-")
    assert m.pos_mm[0, 0] == 3 and len(m) == 2
    with pytest.raises(InputError) as ei:
        parse_gcode_file(tmp_path / "missing.gcode")
    assert "cannot read" in str(ei.value)


def test_bad_keyword_arguments():
    with pytest.raises(ValueError):
        P("G1 X1", arc_segment_mm=0)
    with pytest.raises(ValueError):
        P("G1 X1", arc_max_angle_deg=0)
    with pytest.raises(ValueError):
        P("G1 X1", home_mm=(0, 0))


ALL_SAMPLES = ["screw.gcode", "benchy arcs.gcode", "puzzle_all.gcode", "cura_slicer.gcode",
               "move.gcode", "auto_calibration_macro.gcode", "config.g"]


@pytest.mark.parametrize("name", ALL_SAMPLES)
def test_every_sample_parses(name):
    m = parse_gcode_file(sample(name))
    assert m.n_lines == sample(name).read_bytes().count(b"\n") + \
        (0 if sample(name).read_bytes().endswith(b"\n") else 1)
    assert np.all(np.isfinite(m.pos_mm)) and np.all(np.isfinite(m.e_mm))
    assert np.all(np.diff(m.line) >= 0)
    assert np.all(np.diff(m.event_before) >= 0) and np.all(np.diff(m.event_line) > 0)
    assert len(m.event_text) == len(m.event_line) == len(m.event_before)
    assert m.event_before.max(initial=0) <= len(m)


def test_every_file_in_shared_gcode_parses():
    files = sorted(p for p in shared_gcode().iterdir() if p.is_file() and p.suffix != ".md")
    assert len(files) >= len(ALL_SAMPLES)
    for f in files:
        m = parse_gcode_file(f)
        assert m.n_lines > 0 and all(w.startswith(f"{f}:") for w in m.warnings)


def test_constants_match_the_kernel():
    from cdpr_slice2traj.frontend import records as k
    assert (MOTION, E_ONLY, DWELL) == (k.MOTION, k.E_ONLY, k.DWELL) == (0, 1, 2)
    assert (FLAG_VERTEX, FLAG_ARC, FLAG_G0) == (k.FLAG_VERTEX, k.FLAG_ARC, k.FLAG_G0) == (1, 2, 4)


def test_screw_prusaslicer_arcs_relative_e():
    m = parse_gcode_file(sample("screw.gcode"))
    ends = (m.flags & (FLAG_ARC | FLAG_VERTEX)) == FLAG_ARC | FLAG_VERTEX
    assert ends.sum() == 5722
    assert {"external perimeter", "perimeter", "internal infill", "solid infill",
            "top solid infill", "bridge infill", "skirt/brim", "custom"} == set(m.feature_names)
    assert m.pos_mm[:, :2].min() >= 0 and m.pos_mm[:, 0].max() <= 220 \
        and m.pos_mm[:, 1].max() <= 220 and m.pos_mm[:, 2].max() <= 250
    # arc chords obey the limits: consecutive points at most 1 mm apart inside an arc
    arc = (m.flags & FLAG_ARC) != 0
    step = np.linalg.norm(np.diff(m.pos_mm, axis=0), axis=1)
    assert step[arc[1:]].max() <= 1.0 + 1e-9
    # E along an arc is spread by angle: equal E steps within each arc (equal angles),
    # including the wipes that retract along an arc; the total is about 1.7 m
    ins = np.flatnonzero(arc[1:]) + 1
    de = m.e_mm[ins] - m.e_mm[ins - 1]
    ln = m.line[ins]
    first = np.r_[0, np.flatnonzero(np.diff(ln)) + 1]
    spread = np.maximum.reduceat(de, first) - np.minimum.reduceat(de, first)
    assert spread.max() < 1e-9
    assert (de < 0).any() and (de > 0).any()
    assert 1690 < m.e_mm[-1] < 1710
    assert m.warnings == ()


def test_benchy_arcwelder_absolute_e():
    m = parse_gcode_file(sample("benchy arcs.gcode"))
    ends = (m.flags & (FLAG_ARC | FLAG_VERTEX)) == FLAG_ARC | FLAG_VERTEX
    assert ends.sum() == 1529 + 2243
    # 1131 G92 E0 resets, yet e_mm is continuous: it never drops by more than a retraction
    assert np.diff(m.e_mm).min() > -10 and m.e_mm.max() > 1000
    assert m.pos_mm[:, :2].min() >= 0 and m.pos_mm[:, :2].max() <= 200
    assert 47 < m.pos_mm[:, 2].max() <= 60      # a 48 mm benchy


def test_cura_k1_max_klipper_macros():
    m = parse_gcode_file(sample("cura_slicer.gcode"))
    assert 1676 < m.e_mm.max() < 1678
    assert "START_PRINT EXTRUDER_TEMP=200 BED_TEMP=60" in m.event_text
    assert "END_PRINT" in m.event_text
    assert set(m.feature_names) >= {"wall-outer", "wall-inner", "skin", "fill", "skirt"}
    assert m.pos_mm.min() >= 0 and m.pos_mm[:, :2].max() <= 300
    assert (m.feature >= 0).mean() > 0.9


def test_puzzle_cura_g91_end_script():
    m = parse_gcode_file(sample("puzzle_all.gcode"))
    # "G1 Z+0.5 E-5 X-20 Y-20 F9000" in G91 after "G1 E-1": relative in XYZ and E
    sel = np.flatnonzero(m.line == 34256)
    assert len(sel) == 1
    i = sel[0]
    np.testing.assert_allclose(m.pos_mm[i] - m.pos_mm[i - 1], [-20, -20, 0.5], atol=1e-9)
    np.testing.assert_allclose(m.e_mm[i] - m.e_mm[i - 1], -5)
    np.testing.assert_allclose(m.e_mm[i - 1] - m.e_mm[i - 2], -1)
    # then G28 X0 Y0 homes X and Y only
    j = np.flatnonzero(m.line == 34257)[0]
    np.testing.assert_allclose(m.pos_mm[j], [0, 0, m.pos_mm[i, 2]])
    assert "M117 Printing..." in m.event_text
    assert m.pos_mm[:, :2].max() <= 220


def test_klipper_move_gcode_trace():
    m = parse_gcode_file(sample("move.gcode"))
    expect = [(0, 0, 1), (1, 0, 1), (1, 1, 1), (1, 2, 1), (1, 2, 1), (1, 1.5, 1), (1, 1, 1),
              (0, 0, 1), (1, 0, 2), (0, 1, 1), (0, 1, 1), (0, 1, 1), (0, 0, 1), (0, 1, 1),
              (0, 0, 1)]
    np.testing.assert_allclose(m.pos_mm, expect)
    np.testing.assert_array_equal(m.kind, [0, 0, 0, 0, 2, 0, 0, 0, 0, 0, 1, 1, 0, 0, 0])
    np.testing.assert_allclose(m.e_mm[10:13], [1, 0, 0.01])
    assert m.dwell_s[4] == 0.1
    assert m.event_text == ("M400", "GET_POSITION", "M106 S50", "M106", "M106 S90", "M106 S0",
                            "M107")


def test_hangprinter_firmware_files_are_events_not_moves():
    m = parse_gcode_file(sample("auto_calibration_macro.gcode"))
    assert not np.any(m.kind == MOTION) and np.all(m.kind == DWELL)
    assert sum(t.startswith("G8 ") for t in m.event_text) == 26
    assert sum(t.startswith("G95") for t in m.event_text) == 81
    assert any("unknown G-code G8 " in w and "26 times" in w for w in m.warnings)
    np.testing.assert_array_equal(m.pos_mm, 0)
    m = parse_gcode_file(sample("config.g"))
    assert not np.any(m.kind == MOTION)
    assert any(t.startswith("M669 A0.0:-1610.98:-131.53") for t in m.event_text)
    assert all("G31" in w or "G10" in w for w in m.warnings)
