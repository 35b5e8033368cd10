"""The parser's messages: error codes and warning notes of the kernel, as text.

Input text in a message is quoted by :func:`errors.shown` (bounded, control bytes escaped):
a hostile file can neither flood the terminal nor send it escape sequences.
"""
from __future__ import annotations

import numpy as np

from . import records as _k
from ..errors import GcodeError, shown

_AXES = "XYZ"
_MAX_LISTED_LINES = 5


def _line_span(data: bytes, lineno: int) -> tuple[int, int]:
    nl = np.flatnonzero(np.frombuffer(data, np.uint8) == 10)
    s = 0 if lineno <= 1 else int(nl[lineno - 2]) + 1
    e = int(nl[lineno - 1]) if lineno - 1 < len(nl) else len(data)
    if e > s and data[e - 1:e] == b"\r":
        e -= 1
    return s, e


def _line_text(data: bytes, lineno: int) -> str:
    s, e = _line_span(data, lineno)
    return data[s:e].decode("utf-8", "replace")


_STOP = b" \t\r\n\v\f;("


def _word_at(data: bytes, pos: int) -> str:
    """The word starting at byte ``pos`` (letter and what follows it), for messages."""
    e = pos + 1
    n = len(data)
    alpha_tail = e < n and chr(data[e]).isalpha()
    while e < n and data[e] not in _STOP and (alpha_tail or not chr(data[e]).isalpha()):
        e += 1
    return data[pos:e].decode("utf-8", "replace")


def gcode_error(data: bytes, name: str, err, errf, line0: int = 0) -> GcodeError:
    """The kernel's error (err, errf) in the lines of ``data``, which follow ``line0``
    lines of the file."""
    code, lineno, pos, aux = (int(v) for v in err)
    text = _line_text(data, lineno - line0)
    if code == _k.E_NUMBER:
        msg = f"malformed number in word {shown(_word_at(data, pos))}"
    elif code == _k.E_CHAR:
        msg = f"unexpected character {data[pos:pos + 1].decode('utf-8', 'replace')!r}"
    elif code == _k.E_PLANE:
        msg = f"only the XY plane (G17) is supported, got G{aux}"
    elif code == _k.E_UNKNOWN_POS:
        msg = (f"move before any position is known: relative move or arc on {_AXES[aux]} "
               "before a G28, G92 or absolute move sets it")
    elif code == _k.E_R_SMALL:
        msg = (f"arc radius {errf[0]:.6g} mm is too small for the chord "
               f"(half chord {errf[1]:.6g} mm)")
    elif code == _k.E_IJ_RADIUS:
        msg = (f"arc centre is not equidistant from start and end "
               f"(radius {errf[0]:.6g} mm at the start, {errf[1]:.6g} mm at the end)")
    elif code == _k.E_ARC_NO_CENTRE:
        msg = "arc needs a centre (I/J) or a radius (R)"
    elif code == _k.E_ARC_BOTH:
        msg = "arc gives both a radius (R) and a centre (I/J)"
    elif code == _k.E_ARC_R_FULL:
        msg = "an R-form arc cannot be a full circle (end equals start); use I/J"
    elif code == _k.E_MULTI_CMD:
        msg = f"more than one command on a line ({shown(_word_at(data, pos))})"
    elif code == _k.E_REPEAT:
        word = _word_at(data, pos)
        msg = f"word {shown(word)} repeats {word[:1].upper()}, given before on the line"
    elif code == _k.E_RANGE:
        msg = (f"number out of range in word {shown(_word_at(data, pos))} (more than "
               f"{_k.MAX_WORD_VALUE:g} in magnitude)")
    elif code == _k.E_DWELL_NEG:
        msg = f"negative dwell time ({errf[0]:g} s)"
    elif code == _k.E_ARC_ZERO_R:
        msg = "arc radius is zero"
    elif code == _k.E_ARC_TOO_LONG:
        msg = f"arc would need {errf[0]:.0f} segments (more than {_k.MAX_ARC_SEGMENTS})"
    else:  # pragma: no cover
        msg = f"parse error {code}"
    return GcodeError(msg, file=name, line=lineno, text=text)


def warnings_text(data: bytes, name: str, notes, home) -> tuple[str, ...]:
    """One message per kind of warning (vectorised: there may be one per line), naming
    the first line, how often it happened and a few more lines."""
    if len(notes) == 0:
        return ()
    t, lines, start, arg = notes[:, 0], notes[:, 1], notes[:, 3], notes[:, 5]
    buf = np.frombuffer(data, np.uint8)
    letter = np.where(t == _k.W_WORD, buf[np.minimum(start, len(buf) - 1)] & 0xDF, 0)
    k1 = np.where((t == _k.W_UNKNOWN_G) | (t == _k.W_WORD), arg,
                  np.where(t == _k.W_POSITION, lines, 0))
    keys = np.stack([t, k1, letter.astype(np.int64)], axis=1)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    out = []
    for g in np.argsort(lines[first], kind="stable"):
        f = int(first[g])
        kind, lineno, s, e, a = int(t[f]), int(lines[f]), int(start[f]), int(notes[f, 4]), \
            int(arg[f])
        rows = np.flatnonzero(inverse == g)
        if kind == _k.W_POSITION:
            axes = sorted(int(x) for x in arg[rows])
            what = " and ".join(_AXES[x] for x in axes)
            vals = ", ".join(f"{_AXES[x]}={home[x]:g}" for x in axes)
            out.append(f"{name}:{lineno}: position of {what} unknown before line {lineno}, "
                       f"assuming home ({vals})")
            continue
        if kind == _k.W_UNKNOWN_G:
            word = data[s:e].decode("utf-8", "replace").upper()
            msg = f"unknown G-code {word} passed through as an event"
        elif kind == _k.W_CHECKSUM:
            msg = f"checksum mismatch (computed {a // 1000}, line says {a % 1000})"
        elif kind == _k.W_BARE:
            msg = f"{shown(data[s:e].decode('utf-8', 'replace'))} without a code number, kept as an event"
        elif kind == _k.W_BAD_CHECKSUM:
            msg = "'*' not followed by a checksum number"
        elif kind == _k.W_WORD:
            msg = f"word {shown(_word_at(data, s))} not used by G{a}, ignored"
        elif kind == _k.W_FEED:
            msg = f"feedrate {shown(_word_at(data, s))} is not positive, ignored"
        else:  # pragma: no cover
            msg = f"warning {kind}"
        if len(rows) > 1:
            distinct = np.unique(lines[rows])
            more = [int(x) for x in distinct[1:1 + _MAX_LISTED_LINES]]
            tail = ", ..." if len(distinct) > 1 + _MAX_LISTED_LINES else ""
            also = (f"; also line{'s' if len(more) > 1 else ''} "
                    f"{', '.join(map(str, more))}{tail}") if more else ""
            msg = f"{msg} ({len(rows)} times{also})"
        out.append(f"{name}:{lineno}: {msg}")
    return tuple(out)
