"""Property tests of the G-code parser (hypothesis, derandomized).

1. Random valid programs of G0/G1/G90/G91/G92/M82/M83/G4 with random spelling (case,
   spacing, number forms, comments, N words and checksums) give the records that a small
   independent interpreter, written here and working on the abstract commands rather than
   the text, says they should.
2. Random garbage lines inserted into a valid program either raise GcodeError naming the
   garbage line, or parse (as events / warnings); never any other exception.
3. Numbers parse exactly as ``float()`` does.
"""
from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cdpr_slice2traj.frontend.lexer import parse_number
from cdpr_slice2traj.errors import GcodeError
from cdpr_slice2traj.frontend.gcode import DWELL, E_ONLY, FLAG_G0, FLAG_VERTEX, MOTION, parse_gcode

SETTINGS = settings(derandomize=True, max_examples=200, deadline=None)

AXES = "XYZ"


# ----------------------------------------------------------------- reference interpreter

def reference(cmds, home):
    """Expected (pos, e, kind, flags, dwell, line, feed) per record for abstract commands.

    cmds: list of (line, op, words) with words a dict letter -> decimal string."""
    pos = list(home)
    off = [0.0, 0.0, 0.0]
    e = 0.0
    e_off = 0.0
    rel = False
    rel_e = False
    feed = math.nan
    out = []
    for line, op, words in cmds:
        v = {k: float(s) for k, s in words.items()}
        if op == "G28":
            if pos != list(home):
                out.append((tuple(home), e, MOTION, FLAG_VERTEX | FLAG_G0, 0.0, line, math.nan))
            pos = list(home)
            off = [0.0, 0.0, 0.0]
        elif op in ("G90", "G91"):
            rel = rel_e = op == "G91"
        elif op in ("M82", "M83"):
            rel_e = op == "M83"
        elif op == "G92":
            for i, a in enumerate(AXES):
                if a in v:
                    off[i] = pos[i] - v[a]
            if "E" in v:
                e_off = e - v["E"]
        elif op == "G4":
            out.append((tuple(pos), e, DWELL, FLAG_VERTEX, v.get("P", 0.0) / 1000, line, feed))
        elif op in ("G0", "G1"):
            if "F" in v:
                feed = v["F"] / 60
            new = list(pos)
            for i, a in enumerate(AXES):
                if a in v:
                    new[i] = pos[i] + v[a] if rel else v[a] + off[i]
            ne = e
            if "E" in v:
                ne = e + v["E"] if rel_e else v["E"] + e_off
            if new != pos or ne != e:
                kind = MOTION if new != pos else E_ONLY
                out.append((tuple(new), ne, kind, FLAG_VERTEX | (FLAG_G0 if op == "G0" else 0),
                            0.0, line, feed))
            pos, e = new, ne
    return out


# ----------------------------------------------------------------- random spelling

decimal = st.integers(-300_000, 300_000)          # thousandths of a mm


@st.composite
def spelled_number(draw, k):
    """A decimal spelling of k / 1000 in one of the forms G-code allows."""
    neg = k < 0
    ip, fp = divmod(abs(k), 1000)
    frac = f"{fp:03d}"
    form = draw(st.sampled_from(["full", "strip", "nolead", "int"]))
    if form == "int" and fp == 0:
        body = str(ip)
    elif form == "strip":
        f = frac.rstrip("0")
        body = f"{ip}.{f}" if f else f"{ip}."
    elif form == "nolead" and ip == 0:
        body = "." + frac
    else:
        body = f"{ip}.{frac}"
    sign = "-" if neg else draw(st.sampled_from(["", "", "+"]))
    if neg and k == 0:
        sign = "-"
    return sign + body


@st.composite
def command(draw):
    op = draw(st.sampled_from(["G0", "G1", "G1", "G1", "G90", "G91", "G92", "M82", "M83",
                               "G4", "G28", "EVENT", "COMMENT", "BLANK"]))
    words = {}
    if op in ("G0", "G1"):
        letters = draw(st.lists(st.sampled_from("XYZEF"), unique=True, max_size=5))
    elif op == "G92":
        letters = draw(st.lists(st.sampled_from("XYZE"), unique=True, min_size=1, max_size=4))
    elif op == "G4":
        letters = ["P"]
    else:
        letters = []
    for a in letters:
        k = draw(decimal)
        if a == "F" or a == "P":
            k = abs(k) + 1
        words[a] = draw(spelled_number(k))
    return op, words


def spell(op, words, draw):
    """One line of text for a command, with random case, spacing and decorations."""
    if op == "EVENT":
        return draw(st.sampled_from(["M104 S200", "M106 S255", "T0", "START_PRINT T=1",
                                     "M117 hello world", "G29"]))
    if op == "COMMENT":
        return draw(st.sampled_from(["; a comment", "(paren)", ";LAYER:3", "  ;  x"]))
    if op == "BLANK":
        return draw(st.sampled_from(["", "   ", "\t"]))
    case = draw(st.sampled_from([str.upper, str.lower]))
    sep = lambda: draw(st.sampled_from(["", " ", "  ", "\t"]))  # noqa: E731
    order = list(words)
    order = draw(st.permutations(order))
    text = case(op)
    first = True
    for a in order:
        s = sep() if not first else draw(st.sampled_from([" ", "", "\t"]))
        first = False
        text += s + case(a) + words[a]
    if draw(st.booleans()):
        text = draw(st.sampled_from(["", " ", "\t "])) + text
    if draw(st.integers(0, 4)) == 0:
        text += draw(st.sampled_from([" ; trailing", ";x", " (c)", "\t"]))
    elif draw(st.integers(0, 4)) == 0:
        body = f"N{draw(st.integers(0, 99999))} {text}"
        x = 0
        for b in body.encode():
            x ^= b
        text = f"{body}*{x}"
    return text


@st.composite
def program(draw):
    home = tuple(draw(st.sampled_from([0.0, 10.0, -5.5])) for _ in range(3))
    cmds = [(1, "G28", {})]
    lines = ["G28"]
    for _ in range(draw(st.integers(0, 30))):
        op, words = draw(command())
        lines.append(spell(op, words, draw))
        if op not in ("EVENT", "COMMENT", "BLANK"):
            cmds.append((len(lines), op, words))
    return home, cmds, "\n".join(lines) + draw(st.sampled_from(["", "\n", "\r\n"]))


@SETTINGS
@given(program())
def test_random_programs_match_reference(prog):
    home, cmds, text = prog
    m = parse_gcode(text, "p.gcode", home_mm=home)
    ref = reference(cmds, home)
    assert len(m) == len(ref), text
    if ref:
        np.testing.assert_allclose(m.pos_mm, [r[0] for r in ref], rtol=0, atol=1e-9)
        np.testing.assert_allclose(m.e_mm, [r[1] for r in ref], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(m.kind, [r[2] for r in ref])
        np.testing.assert_array_equal(m.flags, [r[3] for r in ref])
        np.testing.assert_allclose(m.dwell_s, [r[4] for r in ref], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(m.line, [r[5] for r in ref])
        np.testing.assert_allclose(m.feed_mmps, [r[6] for r in ref], rtol=1e-15)
    assert not any("checksum" in w for w in m.warnings)
    assert all("G29" in w for w in m.warnings)


# ----------------------------------------------------------------- garbage

BASE = ["G28", "G90", "M82", "G1 Z0.3 F1200", "G1 X10 Y10 E1", ";TYPE:Perimeter",
        "G1 X20 Y10 E2", "M106 S128", "G0 X30 Y30", "G92 E0", "G1 X30 Y40 E1.5",
        "G1 E-1", "G4 P100", "G1 X5 Y5 Z1"]

printable = st.characters(min_codepoint=32, max_codepoint=126)
garbage_text = st.one_of(
    st.text(printable, max_size=40),
    st.builds(lambda p, t: p + t,
              st.sampled_from(["G1 ", "G0", "G2 ", "g3", "G4 ", "G92 ", "G28 ", "M83 ", "N1 ",
                               "G", "M", "T", "(", ";", "*", "G17 ", "G20", "G91 ", "g1x"]),
              st.text(st.sampled_from("XYZEFIJRPSABN0123456789.-+ ;()*%"), max_size=25)),
    st.text(st.characters(min_codepoint=1, max_codepoint=0x2FFF, blacklist_characters="\n"),
            max_size=20),
)


@SETTINGS
@given(st.integers(1, len(BASE)), garbage_text)
def test_garbage_lines_error_on_their_line_or_pass(at, garbage):
    lines = BASE[:at] + [garbage] + BASE[at:]
    text = "\n".join(lines) + "\n"
    try:
        m = parse_gcode(text, "g.gcode")
    except GcodeError as exc:
        assert exc.line == at + 1, (exc, garbage)
        assert exc.file == "g.gcode"
        assert str(exc).startswith(f"g.gcode:{at + 1}: ")
    else:
        assert m.n_lines == len(lines)
        for w in m.warnings:
            assert w.startswith("g.gcode:")
        assert np.all(np.isfinite(m.pos_mm))


# ----------------------------------------------------------------- numbers

@SETTINGS
@given(st.from_regex(r"\A[+-]?[0-9]{0,12}(\.[0-9]{0,12})?\Z"))
def test_numbers_parse_like_float(s):
    if not any(c.isdigit() for c in s):
        return
    b = np.frombuffer(s.encode(), np.uint8)
    v, end, ok = parse_number(b, 0, len(b))
    ref = float(s)
    assert ok and end == len(b)
    if len(s.strip("+-").replace(".", "").lstrip("0")) <= 15:
        assert v == ref and math.copysign(1.0, v) == math.copysign(1.0, ref)
    else:
        assert abs(v - ref) <= math.ulp(ref)
