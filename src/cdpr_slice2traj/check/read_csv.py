"""The CSV reader of ``cdpr-plan check``: a header of column names, columns found by name,
numbers parsed here (compiled), streamed in blocks of complete lines. Tension columns are
read when the header has all of them, ``t1_n .. tN_n`` or ``tension1_n .. tensionN_n``."""
from __future__ import annotations

import re
from typing import Iterator

import numba
import numpy as np

from ..errors import InputError
from .block import Block, open_input

CSV_CHUNK_BYTES = 1 << 23    # 8 MiB of CSV text per block

_POW10 = np.array([10.0 ** k for k in range(23)])
_CABLE_COL = re.compile(r"^l(\d+)_m$")
_SP, _TAB, _CR, _LF, _HASH, _COMMA, _PLUS, _MINUS, _DOT = 32, 9, 13, 10, 35, 44, 43, 45, 46


@numba.njit(cache=True, nogil=True, inline="always")
def _digits(buf, i, n, m, ex, count_exp):
    """Decimal digits from buf[i]: (mantissa, exponent, i, any digit). Past 17 digits the
    mantissa stops growing; integer digits then raise the exponent, fraction digits are
    dropped (``count_exp``: digits after the point lower the exponent)."""
    anyd = False
    while i < n and 48 <= buf[i] <= 57:
        anyd = True
        if m < 100000000000000000:
            m = m * 10 + (buf[i] - 48)
            if count_exp:
                ex -= 1
        elif not count_exp:
            ex += 1
        i += 1
    return m, ex, i, anyd


@numba.njit(cache=True, nogil=True, inline="always")
def _sign(buf, i, n):
    """An optional '+' or '-' at buf[i]: (negative, index after it)."""
    if i < n and buf[i] == _MINUS:
        return True, i + 1
    if i < n and buf[i] == _PLUS:
        return False, i + 1
    return False, i


@numba.njit(cache=True, nogil=True)
def _number(buf, i, n):
    """Parse one decimal number at buf[i] (sign, digits, point, exponent): (value, i, ok)."""
    neg, i = _sign(buf, i, n)
    m, ex, i, anyd = _digits(buf, i, n, 0, 0, False)
    if i < n and buf[i] == _DOT:
        m, ex, i, anyf = _digits(buf, i + 1, n, m, ex, True)
        anyd = anyd or anyf
    if not anyd:
        return 0.0, i, False
    if i < n and (buf[i] == 101 or buf[i] == 69):           # e, E
        i += 1
        eneg, i = _sign(buf, i, n)
        e = 0
        anye = False
        while i < n and 48 <= buf[i] <= 57:
            anye = True
            if e < 10000:
                e = e * 10 + (buf[i] - 48)
            i += 1
        if not anye:
            return 0.0, i, False
        ex += -e if eneg else e
    v = float(m)
    if -22 <= ex < 0:
        v = v / _POW10[-ex]           # exact powers of ten: correctly rounded
    elif 0 < ex <= 22:
        v = v * _POW10[ex]
    elif ex != 0:
        v = v * 10.0 ** ex
    return (-v if neg else v), i, True


@numba.njit(cache=True, nogil=True)
def _skip_blank(buf, i, n):
    while i < n and (buf[i] == _SP or buf[i] == _TAB):
        i += 1
    return i


@numba.njit(cache=True, nogil=True)
def _parse_csv(buf, nfields, colmap, out, lines, line0):
    """Parse complete CSV lines of numbers; only the fields with colmap >= 0 are converted
    (into out[colmap[field], row]); blank and '#' lines are skipped.

    Returns (rows, status, line, field, next line): status 0 ok, 1 not a number, 2 too
    many fields, 3 too few fields (line, field 0-based of the problem).
    """
    n = buf.size
    i = 0
    row = 0
    line = line0
    while i < n:
        j = i
        while j < n and (buf[j] == _SP or buf[j] == _TAB or buf[j] == _CR):
            j += 1
        if j >= n:
            break
        if buf[j] == _LF or buf[j] == _HASH:                # blank or comment line
            while j < n and buf[j] != _LF:
                j += 1
            i = j + 1
            line += 1
            continue
        fld = 0
        while True:
            dest = colmap[fld]
            if dest >= 0:
                v, i, ok = _number(buf, _skip_blank(buf, i, n), n)
                if not ok:
                    return row, 1, line, fld, line
                out[dest, row] = v
                i = _skip_blank(buf, i, n)
            else:
                while i < n and buf[i] != _COMMA and buf[i] != _LF:
                    i += 1
            c = buf[i] if i < n else _LF
            if c == _COMMA:
                fld += 1
                i += 1
                if fld >= nfields:
                    return row, 2, line, fld, line
                continue
            if c == _CR and i + 1 < n and buf[i + 1] == _LF:
                i += 1
                c = _LF
            if c != _LF:
                return row, 1, line, fld, line
            if fld != nfields - 1:
                return row, 3, line, fld + 1, line
            lines[row] = line
            row += 1
            line += 1
            i += 1
            break
    return row, 0, line, 0, line


def _header(fh, path: str, n_cables: int):
    """Read up to the header row: (column names, colmap, has gcode_line, has tensions, its
    line number). colmap: t -> 0, l_k -> k, gcode_line -> N + 1, tensions -> N + 2 ..."""
    line_no = 0
    while True:
        raw = fh.readline()
        line_no += 1
        if not raw:
            raise InputError("empty file: no header row", file=path, line=line_no)
        head = raw.decode("utf-8", errors="replace").lstrip("\ufeff").strip()
        if head and not head.startswith("#"):
            break
    names = [c.strip() for c in head.split(",")]
    seen: dict[str, int] = {}
    for k, nm in enumerate(names):
        if nm in seen:
            raise InputError(f"column '{nm}' appears twice in the header", file=path, line=line_no)
        seen[nm] = k
    cables = sorted(int(m.group(1)) for nm in names if (m := _CABLE_COL.match(nm)))
    want = [f"l{k}_m" for k in range(1, n_cables + 1)]
    missing = [c for c in ["t_s"] + want if c not in seen]
    if missing:
        raise InputError(f"missing column(s) {', '.join(missing)} (header: {head!r})",
                         file=path, line=line_no)
    if cables != list(range(1, n_cables + 1)):
        raise InputError(f"the file has cable columns l{cables[0]}_m..l{cables[-1]}_m "
                         f"but the config has {n_cables} cables", file=path, line=line_no)
    colmap = np.full(len(names), -1, dtype=np.int64)
    colmap[seen["t_s"]] = 0
    for k, c in enumerate(want):
        colmap[seen[c]] = 1 + k
    has_g = "gcode_line" in seen
    if has_g:
        colmap[seen["gcode_line"]] = 1 + n_cables
    has_tau = False
    for fmt in ("t{}_n", "tension{}_n"):
        cols = [fmt.format(k) for k in range(1, n_cables + 1)]
        if all(c in seen for c in cols):
            for k, c in enumerate(cols):
                colmap[seen[c]] = 2 + n_cables + k
            has_tau = True
            break
    return names, colmap, has_g, has_tau, line_no


def csv_blocks(path: str, n_cables: int, chunk_bytes: int = CSV_CHUNK_BYTES) -> Iterator[Block]:
    """Stream the samples of a trajectory CSV (t_s, l1_m .. lN_m, optional gcode_line and
    tensions)."""
    with open_input(path) as fh:
        names, colmap, has_g, has_tau, line_no = _header(fh, path, n_cables)
        nout = 2 + n_cables + (n_cables if has_tau else 0)
        next_line = line_no + 1
        first = 0
        leftover = b""
        while True:
            data = fh.read(chunk_bytes)
            eof = not data
            buf = leftover + data if leftover else data
            if eof:
                if not buf.strip():
                    return
                if not buf.endswith(b"\n"):
                    buf += b"\n"
                cut = len(buf)
            else:
                cut = buf.rfind(b"\n") + 1
                if cut == 0:
                    leftover = buf
                    continue
            cap = cut // (2 * len(names)) + 1        # a row has >= 2 bytes per field
            out = np.empty((nout, cap))
            lines = np.empty(cap, dtype=np.int64)
            rows, status, bad_line, fld, line_end = _parse_csv(
                np.frombuffer(buf, dtype=np.uint8, count=cut), len(names), colmap, out, lines,
                next_line)
            if status:
                what = {1: f"column '{names[min(fld, len(names) - 1)]}' is not a number",
                        2: f"more than the {len(names)} fields of the header",
                        3: f"{fld} fields, the header has {len(names)}"}[status]
                raise InputError(f"sample {first + rows}: {what}", file=path, line=bad_line,
                                 text=_line_text(buf, cut, bad_line - next_line))
            leftover = buf[cut:]
            next_line = line_end
            if rows:
                g = out[1 + n_cables, :rows].astype(np.int64) if has_g else None
                tau = out[2 + n_cables:, :rows] if has_tau else None
                yield Block(out[0, :rows], out[1:1 + n_cables, :rows], g, first, lines[:rows],
                            tau)
                first += rows
            if eof:
                return


def _line_text(buf: bytes, cut: int, k: int) -> str:
    start = 0
    for _ in range(k):
        start = buf.index(b"\n", start, cut) + 1
    end = buf.find(b"\n", start, cut)
    return buf[start:end if end >= 0 else cut][:200].decode("utf-8", errors="replace")
