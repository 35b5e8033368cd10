"""``cdpr-plan check``: an independent verifier of a written trajectory file.

It trusts nothing but the samples the controller will play: the time column and the cable
lengths (plus ``gcode_line``, only to say where a problem comes from). It shares no code with
the planner, its kinematics or its writers: the readers, the forward kinematics and the
finite differences below are written again from the file formats and design.md.

What is computed, per sample k of the file (dt the sample period, p_k the end-effector
position rebuilt from the cable lengths of sample k alone, l_k the cable lengths):

- speed            ``|v_k|``,  ``v_k = (p_{k+1} - p_{k-1}) / (2 dt)``
- acceleration     ``|a_k|``,  ``a_k = (p_{k+1} - 2 p_k + p_{k-1}) / dt^2``
- tangential jerk  ``|a_t,{k+1} - a_t,{k-1}| / (2 dt)`` with ``a_t,k = v_k . a_k / |v_k|`` the
                   tangential acceleration (d^3 s / dt^3, s the arc length travelled); below
                   ``SLOW_MPS`` (1 mm/s), where the tangent is undefined, the jerk ``|p'''|``,
                   which bounds it (a stop with a kink in the speed shows up either way)
- jerk             ``|p_{k+2} - 2 p_{k+1} + 2 p_{k-1} - p_{k-2}| / (2 dt^3)`` (5-point central)
- cable speed / acceleration / jerk: the same stencils on each cable length, worst cable
- tensions         ``tau_k = M_k^-1 (g - a_k)`` per kg, M_k = [e_1 e_2 e_3] at p_k,
                   e_i = (p_k - a_i)/|p_k - a_i|, g = (0, 0, +g) (z down). More than three
                   cables: the minimum-norm distribution M^T (M M^T)^-1 (g - a) (conservative:
                   a controller using the null space can only do better).
- static tensions  ``M_k^-1 g``: the static workspace (tensions holding p_k at rest)
- position step    ``|p_k - p_{k-1}|`` against ``v_max dt`` (a sample-to-sample jump can
                   never be shorter than this bound allows: |∫v dt| <= v_max dt)
- FK residual      ``max_i | |p_k - a_i| - l_{k,i} |``: cable lengths that no point fits
                   (slack or over-stretched cables, a corrupted sample)

Before the first sample and after the last the machine holds still: the samples are padded
with two copies of the first and of the last, so a trajectory that does not start and end
at rest shows up as an acceleration spike at its ends.

A value passes if ``value <= limit * (1 + tol)`` (tension: ``tau_min - tol <= tau <=
tau_max + tol``) with the tolerances of ``cfg.check``. A limit that is ``None`` is not
checked (the value is still reported). The minimum tension is always checked against
``tau_min`` (0 when the config has none: a slack cable drops the end-effector).

Time grid: sample k must be at ``t_k = k dt`` (within 2 ns: the CSV has 9 decimals), from
t = 0. dt is 1 / rate with the rate from the MCAP metadata record ``cdpr`` (``rate_hz``) when
the file has one, else ``cfg.output.rate_hz``, else inferred from the t column (a note in the
report says so). In an MCAP file the time base is the first message: sample k is at its
log_time minus the first message's (exact integer nanoseconds, so a file may start at any
log time, the epoch included), and the messages' ``t`` field must agree with that once the
first message's ``t`` is subtracted (a file whose ``t`` does not start at 0, a piece cut out
of a longer recording, checks the same; a file without ``t`` fields is timed by log_time).
A gap, a repeated or a jittered time stamp is an :class:`InputError` naming
the file and the line (CSV) or message (MCAP), as are missing columns and non-numbers.

Noise floor: lengths rounded to 9 decimals (1 nm) at 1 kHz make the differences noisy by
about 0.005 m/s^2 in acceleration, 2-3 m/s^3 in tangential and total jerk and 1.5 m/s^3 in
cable jerk (a file at rest). ``check.jerk_rel_tol`` must leave room for it.

The file is streamed in blocks of samples with a halo of four samples carried across block
boundaries, so memory stays bounded and the differences are those of the whole file. The
readers are written here from the formats (CSV: header of column names, columns found by
name; MCAP: records, chunks and protobuf wire format parsed by this module), so that a bug
in the writers or in the ``mcap`` package cannot hide itself.
"""
from __future__ import annotations

import json
import math
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numba
import numpy as np

from ..config import Config
from ..errors import InputError

TOPIC = "/cdpr/trajectory"
SCHEMA_NAME = "cdpr.TrajectorySample"
FK_RESIDUAL_TOL_M = 1e-6     # cable lengths inconsistent with any point by more than this fail
SLOW_MPS = 1e-3              # below this speed the tangent is undefined (see tangential jerk)
CSV_CHUNK_BYTES = 1 << 23    # 8 MiB of CSV text per block
MCAP_BATCH = 1 << 16         # messages decoded per block
_GRID_SAMPLES = 1024         # samples looked at before the time grid is decided


# --------------------------------------------------------------------------------------
# forward kinematics (independent of kinematics.py)
# --------------------------------------------------------------------------------------

# Vectors are stored as (3, n) arrays (x, y, z rows): every operation below runs on
# contiguous rows of n samples.

def _cross(u, w):
    return np.stack((u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                     u[0] * w[1] - u[1] * w[0]))


def _dot(u, w):
    return u[0] * w[0] + u[1] * w[1] + u[2] * w[2]


def _solve3(c0, c1, c2, b):
    """Solve [c0 c1 c2] x = b for n 3x3 systems at once (columns and b (3, n)), Cramer's
    rule. A singular system gives inf / nan, never an exception."""
    k12, k20, k01 = _cross(c1, c2), _cross(c2, c0), _cross(c0, c1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_det = 1.0 / _dot(c0, k12)
        return np.stack((_dot(b, k12) * inv_det, _dot(b, k20) * inv_det, _dot(b, k01) * inv_det))


def _trilaterate(L, A):
    """Intersect the spheres |p - a_i| = l_i of three anchors: L (3, n) -> p (3, n).

    Of the two intersections (mirror images through the anchors' plane) the one below the
    anchors, larger z (z down), is taken. Where the spheres do not meet (z^2 < 0) the point
    in the anchors' plane is returned; the FK residual then tells.
    """
    a1, a2, a3 = A
    d = float(np.linalg.norm(a2 - a1))
    ex = (a2 - a1) / d
    w = a3 - a1
    i = float(ex @ w)
    ey = w - i * ex
    j = float(np.linalg.norm(ey))
    ey = ey / j
    ez = np.cross(ex, ey)
    if ez[2] < 0:
        ez = -ez
    l1s = L[0] * L[0]
    x = (l1s - L[1] * L[1] + d * d) / (2.0 * d)
    y = (l1s - L[2] * L[2] + i * i + j * j - 2.0 * i * x) / (2.0 * j)
    z = np.sqrt(np.maximum(l1s - x * x - y * y, 0.0))
    return np.stack([a1[c] + x * ex[c] + y * ey[c] + z * ez[c] for c in range(3)])


def _best_triple(A) -> list[int]:
    best, area = [0, 1, 2], -1.0
    n = len(A)
    for i in range(n):
        for j in range(i + 1, n):
            for k in range(j + 1, n):
                ar = float(np.linalg.norm(np.cross(A[j] - A[i], A[k] - A[i])))
                if ar > area:
                    best, area = [i, j, k], ar
    return best


def _unit_vectors(P, A):
    """e_i = (p - a_i)/|p - a_i| for each cable: list of N (3, n) arrays, and the |p - a_i|."""
    es, rs = [], []
    with np.errstate(divide="ignore", invalid="ignore"):
        for a in A:
            d = P - a[:, None]
            r = np.sqrt(_dot(d, d))
            es.append(d / r)
            rs.append(r)
    return es, rs


def _fk(L, A):
    """Forward kinematics, L (N, n) -> positions (3, n), residual (n,)."""
    if len(A) == 3:
        P = _trilaterate(L, A)
    else:
        tri = _best_triple(A)
        P = _trilaterate(L[tri], A[tri])
        for _ in range(50):                       # Gauss-Newton on all N lengths
            es, rs = _unit_vectors(P, A)
            cols = [np.zeros_like(P) for _ in range(3)]
            rhs = np.zeros_like(P)
            for e, r, lk in zip(es, rs, L):
                for c in range(3):
                    cols[c] += e * e[c]
                rhs += e * (r - lk)
            step = _solve3(cols[0], cols[1], cols[2], rhs)
            step[~np.isfinite(step)] = 0.0
            P = P - step
            if not P.shape[1] or np.max(np.abs(step)) < 1e-13:
                break
    resid = np.zeros(P.shape[1])
    for a, lk in zip(A, L):
        d = P - a[:, None]
        np.maximum(resid, np.abs(np.sqrt(_dot(d, d)) - lk), out=resid)
    return P, resid


def forward_kinematics(lengths, anchors) -> tuple[np.ndarray, np.ndarray]:
    """End-effector positions from cable lengths: (K, N) -> ((K, 3) m, (K,) residual m).

    Three cables: trilateration, the solution below the anchors (larger z, z down). More:
    trilateration from the three anchors spanning the largest triangle, then Gauss-Newton
    on all N lengths (least squares). The residual is ``max_i | |p - a_i| - l_i |``.
    """
    L = np.asarray(lengths, dtype=float)
    A = np.asarray(anchors, dtype=float)
    if L.ndim != 2 or L.shape[1] != len(A):
        raise ValueError(f"lengths must be (K, {len(A)}), got {L.shape}")
    P, resid = _fk(np.ascontiguousarray(L.T), A)
    return P.T.copy(), resid


def tensions_from_motion(P, acc, A, gravity):
    """Tensions per kg, tau = M^-1 (g - a) (minimum-norm for N > 3), and the static ones
    M^-1 g: positions and accelerations (3, n) -> two (N, n) arrays."""
    es, _ = _unit_vectors(P, A)
    b = -acc
    b[2] += gravity
    gz = np.zeros_like(P)
    gz[2] = gravity
    if len(A) == 3:                                # Cramer's rule, shared by both
        k12, k20, k01 = _cross(es[1], es[2]), _cross(es[2], es[0]), _cross(es[0], es[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_det = 1.0 / _dot(es[0], k12)
            tau = np.stack((_dot(b, k12) * inv_det, _dot(b, k20) * inv_det, _dot(b, k01) * inv_det))
            gi = gravity * inv_det
            tau_s = np.stack((k12[2] * gi, k20[2] * gi, k01[2] * gi))
        return tau, tau_s
    cols = [sum(e * e[c] for e in es) for c in range(3)]
    y, ys = _solve3(cols[0], cols[1], cols[2], b), _solve3(cols[0], cols[1], cols[2], gz)
    return np.stack([_dot(e, y) for e in es]), np.stack([_dot(e, ys) for e in es])


# --------------------------------------------------------------------------------------
# readers
# --------------------------------------------------------------------------------------

@dataclass
class _Block:
    t: np.ndarray                 # (n,)
    lengths: np.ndarray           # (N, n)
    gcode_line: np.ndarray | None  # (n,) int64
    first: int                    # index of the first sample in the file
    lines: np.ndarray | None = None  # (n,) CSV line numbers (1-based)


_POW10 = np.array([10.0 ** k for k in range(23)])


@numba.njit(cache=True, nogil=True)
def _parse_csv(buf, nfields, colmap, out, lines, line0):
    """Parse complete CSV lines of numbers; only the fields with colmap >= 0 are converted.

    Returns (rows, status, line, field, next line): status 0 ok, 1 not a number, 2 too
    many fields, 3 too few fields (line, field 0-based of the problem).
    """
    n = buf.size
    i = 0
    row = 0
    line = line0
    while i < n:
        j = i
        while j < n and (buf[j] == 32 or buf[j] == 9 or buf[j] == 13):
            j += 1
        if j >= n:
            break
        if buf[j] == 10:                       # blank line
            i = j + 1
            line += 1
            continue
        if buf[j] == 35:                       # '#' comment line
            while j < n and buf[j] != 10:
                j += 1
            i = j + 1
            line += 1
            continue
        fld = 0
        while True:
            dest = colmap[fld]
            if dest >= 0:
                while i < n and (buf[i] == 32 or buf[i] == 9):
                    i += 1
                neg = False
                if i < n and buf[i] == 45:
                    neg = True
                    i += 1
                elif i < n and buf[i] == 43:
                    i += 1
                m = 0
                ex = 0
                anyd = False
                while i < n and 48 <= buf[i] <= 57:
                    anyd = True
                    if m < 100000000000000000:
                        m = m * 10 + (buf[i] - 48)
                    else:
                        ex += 1
                    i += 1
                if i < n and buf[i] == 46:
                    i += 1
                    while i < n and 48 <= buf[i] <= 57:
                        anyd = True
                        if m < 100000000000000000:
                            m = m * 10 + (buf[i] - 48)
                            ex -= 1
                        i += 1
                if not anyd:
                    return row, 1, line, fld, line
                if i < n and (buf[i] == 101 or buf[i] == 69):
                    i += 1
                    eneg = False
                    if i < n and buf[i] == 45:
                        eneg = True
                        i += 1
                    elif i < n and buf[i] == 43:
                        i += 1
                    e = 0
                    anye = False
                    while i < n and 48 <= buf[i] <= 57:
                        anye = True
                        if e < 10000:
                            e = e * 10 + (buf[i] - 48)
                        i += 1
                    if not anye:
                        return row, 1, line, fld, line
                    ex += -e if eneg else e
                v = float(m)
                if ex < 0:
                    if ex >= -22:
                        v = v / _POW10[-ex]
                    else:
                        v = v * 10.0 ** ex
                elif ex > 0:
                    if ex <= 22:
                        v = v * _POW10[ex]
                    else:
                        v = v * 10.0 ** ex
                out[dest, row] = -v if neg else v
                while i < n and (buf[i] == 32 or buf[i] == 9):
                    i += 1
            else:
                while i < n and buf[i] != 44 and buf[i] != 10:
                    i += 1
            c = buf[i] if i < n else 10
            if c == 44:
                fld += 1
                i += 1
                if fld >= nfields:
                    return row, 2, line, fld, line
                continue
            if c == 13 and i + 1 < n and buf[i + 1] == 10:
                i += 1
                c = 10
            if c == 10:
                if fld != nfields - 1:
                    return row, 3, line, fld + 1, line
                lines[row] = line
                row += 1
                line += 1
                i += 1
                break
            return row, 1, line, fld, line
    return row, 0, line, 0, line


_CABLE_COL = re.compile(r"^l(\d+)_m$")


def _csv_blocks(path: str, n_cables: int, chunk_bytes: int) -> Iterator[_Block]:
    try:
        fh = open(path, "rb")
    except OSError as exc:
        raise InputError(f"cannot read trajectory: {exc.strerror}", file=path) from None
    with fh:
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
        nout = 2 + n_cables if has_g else 1 + n_cables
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
            arr = np.frombuffer(buf, dtype=np.uint8, count=cut)
            out = np.empty((nout, cap))
            lines = np.empty(cap, dtype=np.int64)
            rows, status, bad_line, fld, line_end = _parse_csv(arr, len(names), colmap, out,
                                                               lines, next_line)
            if status:
                bad = _line_text(buf, cut, bad_line - next_line)
                what = {1: f"column '{names[min(fld, len(names) - 1)]}' is not a number",
                        2: f"more than the {len(names)} fields of the header",
                        3: f"{fld} fields, the header has {len(names)}"}[status]
                raise InputError(f"sample {first + rows}: {what}", file=path, line=bad_line, text=bad)
            leftover = buf[cut:]
            next_line = line_end
            if rows:
                g = out[1 + n_cables, :rows].astype(np.int64) if has_g else None
                yield _Block(out[0, :rows], out[1:1 + n_cables, :rows], g, first, lines[:rows])
                first += rows
            if eof:
                return


def _line_text(buf: bytes, cut: int, k: int) -> str:
    start = 0
    for _ in range(k):
        start = buf.index(b"\n", start, cut) + 1
    end = buf.find(b"\n", start, cut)
    return buf[start:end if end >= 0 else cut][:200].decode("utf-8", errors="replace")


@numba.njit(cache=True, nogil=True)
def _decode_samples(buf, starts, ends, ncab, t_out, l_out, g_out):
    """Decode protobuf ``cdpr.TrajectorySample`` messages buf[starts[m]:ends[m]], only the
    fields t (1, double), cable_length (2, packed or not) and gcode_line (8, fixed32);
    absent fields are proto3 defaults (0).

    Returns (messages, status, value): status 0 ok, 1 malformed, 2 wrong cable count (value).
    """
    tmp = np.empty(8, dtype=np.uint8)
    ftmp = tmp.view(np.float64)
    nmsg = starts.size
    for m in range(nmsg):
        i = starts[m]
        end = ends[m]
        t = 0.0
        nl = 0
        gl = 0
        while i < end:
            key = 0
            shift = 0
            while True:
                if i >= end or shift > 63:
                    return m, 1, 0
                b = buf[i]
                i += 1
                key |= (b & 0x7F) << shift
                shift += 7
                if b < 0x80:
                    break
            fno = key >> 3
            wt = key & 7
            if wt == 1:
                if i + 8 > end:
                    return m, 1, 0
                if fno == 1 or fno == 2:
                    for q in range(8):
                        tmp[q] = buf[i + q]
                    if fno == 1:
                        t = ftmp[0]
                    else:
                        if nl < ncab:
                            l_out[nl, m] = ftmp[0]
                        nl += 1
                i += 8
            elif wt == 2:
                ln = 0
                shift = 0
                while True:
                    if i >= end or shift > 63:
                        return m, 1, 0
                    b = buf[i]
                    i += 1
                    ln |= (b & 0x7F) << shift
                    shift += 7
                    if b < 0x80:
                        break
                if i + ln > end:
                    return m, 1, 0
                if fno == 2:
                    if ln % 8:
                        return m, 1, 0
                    for s in range(ln // 8):
                        for q in range(8):
                            tmp[q] = buf[i + 8 * s + q]
                        if nl < ncab:
                            l_out[nl, m] = ftmp[0]
                        nl += 1
                i += ln
            elif wt == 0:
                while True:
                    if i >= end:
                        return m, 1, 0
                    b = buf[i]
                    i += 1
                    if b < 0x80:
                        break
            elif wt == 5:
                if i + 4 > end:
                    return m, 1, 0
                if fno == 8:
                    gl = (np.int64(buf[i]) | (np.int64(buf[i + 1]) << 8)
                          | (np.int64(buf[i + 2]) << 16) | (np.int64(buf[i + 3]) << 24))
                i += 4
            else:
                return m, 1, 0
        if nl != ncab:
            return m, 2, nl
        t_out[m] = t
        g_out[m] = gl
    return nmsg, 0, 0


_MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_DATA_END, _OP_FOOTER = 3, 4, 5, 6, 15, 2
_OP_METADATA = 12


@numba.njit(cache=True, nogil=True)
def _scan_records(buf, ops, starts, ends):
    """Split a run of MCAP records (opcode u8, length u64, content) -> count, truncated."""
    i = 0
    n = 0
    size = buf.size
    while i + 9 <= size:
        ln = 0
        for q in range(8):
            ln |= np.int64(buf[i + 1 + q]) << (8 * q)
        s = i + 9
        e = s + ln
        if ln < 0 or e > size:
            return n, True
        ops[n] = buf[i]
        starts[n] = s
        ends[n] = e
        n += 1
        i = e
    return n, i != size


def _u16(b: bytes, o: int) -> int:
    return int.from_bytes(b[o:o + 2], "little")


def _u32(b: bytes, o: int) -> int:
    return int.from_bytes(b[o:o + 4], "little")


def _string(b: bytes, o: int) -> tuple[str, int]:
    n = _u32(b, o)
    return b[o + 4:o + 4 + n].decode("utf-8", errors="replace"), o + 4 + n


class _McapState:
    """Schemas and channels seen so far; which channel ids carry our samples."""

    def __init__(self, path: str):
        self.path = path
        self.schemas: dict[int, tuple[str, str]] = {}
        self.ours: set[int] = set()

    def record(self, op: int, c: bytes):
        if op == _OP_SCHEMA:
            name, o = _string(c, 2)
            enc, _ = _string(c, o)
            self.schemas[_u16(c, 0)] = (name, enc)
        elif op == _OP_CHANNEL:
            cid, sid = _u16(c, 0), _u16(c, 2)
            topic, o = _string(c, 4)
            menc, _ = _string(c, o)
            if topic != TOPIC:
                return
            name, enc = self.schemas.get(sid, ("no schema", ""))
            if name != SCHEMA_NAME or enc != "protobuf" or menc != "protobuf":
                raise InputError(f"topic {TOPIC} carries {name} ({enc or menc}), expected "
                                 f"protobuf {SCHEMA_NAME}", file=self.path)
            self.ours.add(cid)


def _metadata_record(c: bytes) -> tuple[str, dict[str, str]]:
    name, o = _string(c, 0)
    end = o + 4 + _u32(c, o)
    o += 4
    out = {}
    while o < end:
        k, o = _string(c, o)
        v, o = _string(c, o)
        out[k] = v
    return name, out


def _mcap_blocks(path: str, n_cables: int, batch: int, info: dict | None = None) -> Iterator[_Block]:
    """Stream the samples of an MCAP file in file order (written by this reader from the
    MCAP spec: chunks are decompressed and split here, messages decoded in numba).
    Metadata records met on the way are put in ``info["metadata"]`` (name -> dict)."""
    import zlib

    info = {} if info is None else info
    info.setdefault("metadata", {})
    lt0 = []                          # log time of the first sample
    t0 = []                           # its t field; whether the file has no t fields

    try:
        fh = open(path, "rb")
    except OSError as exc:
        raise InputError(f"cannot read trajectory: {exc.strerror}", file=path) from None
    st = _McapState(path)
    parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    have = 0
    first = 0

    def bad(msg):
        return InputError(f"not a valid MCAP file: {msg}", file=path)

    def decode(buf: np.ndarray, ops, starts, ends):
        """Samples of the message records among (ops, starts, ends) of buf."""
        nonlocal have
        msg = ops == _OP_MESSAGE
        s, e = starts[msg], ends[msg]
        if not len(s):
            return
        if np.any(e - s < 22):
            raise bad("message record too short")
        cid = buf[s].astype(np.int64) | (buf[s + 1].astype(np.int64) << 8)
        mine = np.isin(cid, np.fromiter(st.ours, dtype=np.int64, count=len(st.ours)))
        s, e = s[mine], e[mine]
        if not len(s):
            return
        lt = np.zeros(len(s), dtype=np.uint64)
        for q in range(8):
            lt |= buf[s + 6 + q].astype(np.uint64) << np.uint64(8 * q)
        n = len(s)
        t = np.empty(n)
        L = np.empty((n_cables, n))
        g = np.empty(n, dtype=np.int64)
        done, status, val = _decode_samples(buf, s + 22, e, n_cables, t, L, g)
        k = first + have + done
        if status == 1:
            raise InputError(f"message {k} on {TOPIC} is not a valid {SCHEMA_NAME}", file=path)
        if status == 2:
            raise InputError(f"message {k} on {TOPIC} has {val} cable lengths, the config "
                             f"has {n_cables} cables", file=path)
        parts.append((t, L, g, lt.astype(np.int64)))
        have += n

    def flush() -> _Block:
        nonlocal first, have
        t = np.concatenate([p[0] for p in parts])
        L = np.concatenate([p[1] for p in parts], axis=1)
        g = np.concatenate([p[2] for p in parts])
        lt = np.concatenate([p[3] for p in parts])
        parts.clear()
        if not lt0:
            lt0.append(int(lt[0]))
            t0.append(float(t[0]))
            # a writer that leaves t out (proto3 default 0): log_time is the only clock
            t0.append(len(t) > 1 and not np.any(t) and bool(np.any(lt != lt[0])))
            if t0[1]:
                info.setdefault("notes", []).append(
                    "the messages carry no t field: sample times are their log_time")
            elif t0[0] != 0.0:
                info.setdefault("notes", []).append(
                    f"times are relative to the first message (its log_time {lt0[0]} ns, "
                    f"t = {t0[0]:.9f} s)")
        # The time base is the first message: sample k is at (log_time_k - log_time_0) ns,
        # exact integers whatever the start time (a recording may start at the epoch). The
        # t field must tell the same time, counted from the first message's t.
        rel = lt - lt0[0]
        if not t0[1]:
            off = np.flatnonzero(np.abs(rel - np.round((t - t0[0]) * 1e9)) > 1000)
            if len(off):
                k = int(off[0])
                raise InputError(f"message {first + k}: log_time {lt[k]} ns disagrees with "
                                 f"t = {t[k]:.9f} s (first message: log_time {lt0[0]} ns, "
                                 f"t = {t0[0]:.9f} s)", file=path)
        t = rel * 1e-9 if (t0[1] or t0[0] != 0.0) else t
        blk = _Block(t, L, g, first)
        first += len(t)
        have = 0
        return blk

    def run(buf: np.ndarray, raw: bytes):
        """All records of buf (a chunk's content or loose top-level records)."""
        cap = len(buf) // 9 + 1
        ops = np.empty(cap, dtype=np.uint8)
        starts = np.empty(cap, dtype=np.int64)
        ends = np.empty(cap, dtype=np.int64)
        n, trunc = _scan_records(buf, ops, starts, ends)
        if trunc:
            raise bad("truncated record inside a chunk")
        ops, starts, ends = ops[:n], starts[:n], ends[:n]
        meta = np.flatnonzero((ops == _OP_SCHEMA) | (ops == _OP_CHANNEL))
        if len(meta) == 0:
            decode(buf, ops, starts, ends)
            return
        lo = 0                                   # messages between metadata records
        for m in meta:
            decode(buf, ops[lo:m], starts[lo:m], ends[lo:m])
            st.record(int(ops[m]), raw[starts[m]:ends[m]])
            lo = m + 1
        decode(buf, ops[lo:], starts[lo:], ends[lo:])

    with fh:
        if fh.read(8) != _MCAP_MAGIC:
            raise bad("no MCAP magic at the start")
        size = os.fstat(fh.fileno()).st_size
        while True:
            head = fh.read(9)
            if len(head) < 9:                    # a file cut short: samples may be missing
                raise bad("truncated (no data-end record: the file is incomplete)")
            op, ln = head[0], int.from_bytes(head[1:], "little")
            if fh.tell() + ln > size:
                raise bad("truncated record (the file is incomplete)")
            if op in (_OP_DATA_END, _OP_FOOTER):
                break
            if op == _OP_CHUNK:
                c = fh.read(ln)
                if len(c) < ln or ln < 40:
                    raise bad("truncated chunk")
                usize = int.from_bytes(c[16:24], "little")
                crc = _u32(c, 24)
                comp, o = _string(c, 28)
                dlen = int.from_bytes(c[o:o + 8], "little")
                data = c[o + 8:o + 8 + dlen]
                try:
                    if comp == "zstd":
                        import zstandard
                        data = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
                    elif comp == "lz4":
                        import lz4.frame
                        data = lz4.frame.decompress(data)
                    elif comp:
                        raise bad(f"unsupported chunk compression {comp!r}")
                except InputError:
                    raise
                except Exception as exc:          # zstd / lz4 errors
                    raise bad(f"cannot decompress a chunk: {exc}") from None
                if crc and zlib.crc32(data) != crc:
                    raise bad("chunk CRC mismatch (corrupted file)")
                run(np.frombuffer(data, dtype=np.uint8), data)
            elif op == _OP_METADATA:
                c = fh.read(ln)
                try:
                    name, md = _metadata_record(c)
                except (IndexError, ValueError):
                    raise bad("malformed metadata record") from None
                info["metadata"][name] = md
            elif op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
                c = fh.read(ln)
                if len(c) < ln:
                    raise bad("truncated record")
                rec = head + c
                run(np.frombuffer(rec, dtype=np.uint8), rec)
            else:
                fh.seek(ln, 1)
            if have >= batch:
                yield flush()
        if parts:
            yield flush()


# --------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------

@dataclass
class Quantity:
    """One checked quantity: its limit and its worst sample."""

    key: str
    name: str
    unit: str
    kind: str                          # "max": value <= limit; "min": value >= limit
    limit: float | None                # None = not limited
    allowed: float | None              # the limit with its tolerance folded in
    worst: float | None = None         # worst value over the file (None: no samples)
    sample: int | None = None          # index of the worst sample
    t_s: float | None = None
    position_m: tuple[float, float, float] | None = None
    gcode_line: int | None = None      # from the file's gcode_line column (0 -> None)
    cable: int | None = None           # 1-based, for per-cable quantities
    n_over: int = 0                    # samples beyond the allowed value
    newtons_per: float | None = None   # mass (kg) for N/kg quantities, to report newtons

    @property
    def ok(self) -> bool:
        return self.n_over == 0 and (self.worst is None or not math.isnan(self.worst))

    @property
    def limited(self) -> bool:
        return self.limit is not None

    def to_dict(self) -> dict:
        d = {"key": self.key, "name": self.name, "unit": self.unit, "kind": self.kind,
             "limit": _jnum(self.limit), "allowed": _jnum(self.allowed),
             "worst": _jnum(self.worst), "sample": self.sample, "t_s": self.t_s,
             "position_m": list(self.position_m) if self.position_m is not None else None,
             "gcode_line": self.gcode_line, "cable": self.cable, "n_over": self.n_over,
             "ok": self.ok}
        if self.newtons_per is not None:
            m = self.newtons_per
            d["worst_n"] = _jnum(None if self.worst is None else self.worst * m)
            d["limit_n"] = _jnum(None if self.limit is None else self.limit * m)
        return d


def _jnum(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else str(x)


@dataclass
class CheckReport:
    """What ``check_trajectory`` found: one :class:`Quantity` per checked quantity."""

    path: str
    format: str                        # "csv" | "mcap" | "arrays"
    n_samples: int
    n_cables: int
    dt_s: float
    rate_hz: float
    rate_source: str                   # "config" | "file metadata" | "file" (inferred from t)
    duration_s: float
    has_gcode_line: bool
    tolerances: dict
    quantities: list[Quantity] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(q.ok for q in self.quantities)

    @property
    def failures(self) -> list[Quantity]:
        return [q for q in self.quantities if not q.ok]

    def quantity(self, key: str) -> Quantity:
        for q in self.quantities:
            if q.key == key:
                return q
        raise KeyError(key)

    def to_dict(self) -> dict:
        return {"path": self.path, "format": self.format, "ok": self.ok,
                "n_samples": self.n_samples, "n_cables": self.n_cables, "dt_s": self.dt_s,
                "rate_hz": self.rate_hz, "rate_source": self.rate_source,
                "duration_s": self.duration_s, "has_gcode_line": self.has_gcode_line,
                "tolerances": self.tolerances, "notes": list(self.notes),
                "quantities": [q.to_dict() for q in self.quantities]}


def _fmt(x: float | None) -> str:
    if x is None:
        return "-"
    if not math.isfinite(x):
        return str(x)
    return f"{x:.4g}"


def format_report(report: CheckReport) -> str:
    """A readable table: one row per quantity, worst value, where, and pass/fail."""
    r = report
    out = [f"check {r.path} ({r.format}): {r.n_samples} samples at {r.rate_hz:g} Hz "
           f"(rate from {r.rate_source}), {r.duration_s:.3f} s, {r.n_cables} cables"]
    rows = [("quantity", "unit", "limit", "worst", "t [s]", "sample", "G-code", "cable",
             "position [m]", "over", "status")]
    for q in r.quantities:
        sc, unit = (1e3, "mm") if q.unit == "m" else (1.0, q.unit)   # lengths shown in mm
        lim = "-" if q.limit is None else ("<= " if q.kind == "max" else ">= ") + _fmt(q.limit * sc)
        worst = _fmt(None if q.worst is None else q.worst * sc)
        if q.newtons_per is not None and q.worst is not None and q.newtons_per != 1.0:
            worst += f" ({_fmt(q.worst * q.newtons_per)} N)"
            if q.limit is not None:
                lim += f" ({_fmt(q.limit * q.newtons_per)} N)"
        pos = "-" if q.position_m is None else "(" + ", ".join(f"{c:.4f}" for c in q.position_m) + ")"
        status = ("FAIL" if not q.ok else "ok") if q.limited else ("-" if q.ok else "FAIL")
        rows.append((q.name, unit, lim, worst,
                     "-" if q.t_s is None else f"{q.t_s:.3f}",
                     "-" if q.sample is None else str(q.sample),
                     "-" if q.gcode_line is None else str(q.gcode_line),
                     "-" if q.cable is None else str(q.cable), pos,
                     str(q.n_over), status))
    widths = [max(len(row[c]) for row in rows) for c in range(len(rows[0]))]
    for k, row in enumerate(rows):
        out.append("  ".join(cell.ljust(widths[c]) for c, cell in enumerate(row)).rstrip())
        if k == 0:
            out.append("  ".join("-" * w for w in widths))
    tol = r.tolerances
    out.append(f"tolerances: rel {tol['rel_tol']:g}, jerk {tol['jerk_rel_tol']:g}, "
               f"tension {tol['tension_tol_npkg']:g} N/kg, FK residual {FK_RESIDUAL_TOL_M:g} m")
    for n in r.notes:
        out.append(f"note: {n}")
    if r.ok:
        out.append("result: OK, every limit holds within tolerance")
    else:
        names = ", ".join(q.name for q in r.failures)
        out.append(f"result: FAIL, limits exceeded: {names}")
        for q in r.failures:
            if q.key == "step":
                at = f"sample {q.sample}, t = {q.t_s:.3f} s" + (
                    f", G-code line {q.gcode_line}" if q.gcode_line is not None else "")
                out.append(f"  the trajectory jumps: a step of {q.worst * 1e3:.3g} mm in one "
                           f"sample ({at}), more than v_max*dt allows")
    return "\n".join(out)


# --------------------------------------------------------------------------------------
# the checker
# --------------------------------------------------------------------------------------

def _specs(cfg: Config, dt: float):
    """(key, name, unit, kind, limit, tolerance mode) for every checked quantity."""
    lim = cfg.limits
    lo, hi = cfg.tension_bounds_npkg()
    hi = None if math.isinf(hi) else hi
    step = None if lim.speed_mps is None else lim.speed_mps * dt
    return [
        ("speed", "speed |v|", "m/s", "max", lim.speed_mps, "rel"),
        ("accel", "acceleration |a|", "m/s^2", "max", lim.accel_mps2, "rel"),
        ("tangential_jerk", "tangential jerk |d3s/dt3|", "m/s^3", "max",
         lim.tangential_jerk_mps3, "jerk"),
        ("jerk", "jerk |p'''|", "m/s^3", "max", lim.total_jerk_mps3, "jerk"),
        ("cable_speed", "cable speed |l'|", "m/s", "max", lim.cable_speed_mps, "rel"),
        ("cable_accel", "cable acceleration |l''|", "m/s^2", "max", lim.cable_accel_mps2, "rel"),
        ("cable_jerk", "cable jerk |l'''|", "m/s^3", "max", lim.cable_jerk_mps3, "jerk"),
        ("tension_min", "tension min", "N/kg", "min", lo, "tension"),
        ("tension_max", "tension max", "N/kg", "max", hi, "tension"),
        ("static_tension_min", "static tension min (workspace)", "N/kg", "min", lo, "tension"),
        ("static_tension_max", "static tension max (workspace)", "N/kg", "max", hi, "tension"),
        ("step", "position step |dp| (jumps)", "m", "max", step, "rel"),
        ("fk_residual", "FK residual (lengths consistent)", "m", "max", FK_RESIDUAL_TOL_M, "abs"),
    ]


class _Checker:
    """Streaming accumulator: feed blocks of samples in file order, then finish()."""

    def __init__(self, cfg: Config, path: str, fmt: str, info: dict | None = None):
        self.info = {} if info is None else info      # filled by the reader (metadata)
        self.cfg = cfg
        self.path = path
        self.fmt = fmt
        self.A = cfg.anchors()
        self.N = len(self.A)
        self.pending: list[_Block] = []
        self.n_pending = 0
        self.dt: float | None = None
        self.dt_eps = 0.0
        self.rate_source = "config"
        self.n = 0
        self.has_g = False
        self.buf = None              # halo: (P, L, G, idx, resid) of the last <= 4 samples
        self.q: list[Quantity] = []
        self.notes: list[str] = []
        self.t_last = 0.0

    # -- time grid ---------------------------------------------------------------------
    def _err(self, blk: _Block, r: int, msg: str) -> InputError:
        k = blk.first + r
        if blk.lines is not None:
            return InputError(f"sample {k}: {msg}", file=self.path, line=int(blk.lines[r]))
        return InputError(f"message {k}: {msg}", file=self.path)

    def _file_meta(self) -> dict:
        return self.info.get("metadata", {}).get("cdpr", {})

    @staticmethod
    def _tol_t(t):
        return 2e-9 + 4e-16 * np.abs(t)

    def _decide_grid(self):
        t = np.concatenate([b.t for b in self.pending])
        k = np.arange(len(t), dtype=float)
        blk0 = self.pending[0]
        tol = self._tol_t(t)
        if abs(t[0]) > tol[0]:
            raise self._err(blk0, 0, f"t must start at 0 (samples at exactly k/rate), got {t[0]:.9f} s")
        dt_cfg = 1.0 / self.cfg.output.rate_hz
        cands = [(dt_cfg, "config")]
        try:
            rate_meta = float(self._file_meta().get("rate_hz", "nan"))
        except ValueError:
            rate_meta = math.nan
        if rate_meta > 0 and math.isfinite(rate_meta):
            cands.insert(0, (1.0 / rate_meta, "file metadata"))
        for dt, src in cands:
            if np.all(np.abs(t - k * dt) <= tol):
                self.dt, self.dt_eps, self.rate_source = dt, 0.0, src
                if src != "config" and dt != dt_cfg:
                    self.notes.append(f"sample rate {1 / dt:g} Hz from the file's metadata; "
                                      f"the config says output.rate_hz = "
                                      f"{self.cfg.output.rate_hz:g}")
                elif src == "config" and len(cands) > 1:
                    self.notes.append(f"the file's metadata says rate_hz = {rate_meta:g} but its "
                                      f"t column follows the config's {1 / dt:g} Hz")
                return
        if len(t) < 2:
            self.dt = cands[0][0]
            return
        dts = np.diff(t)
        med = float(np.median(dts))
        if not med > 0:
            raise self._locate_grid_error(self.pending, t, med)
        jumps = np.flatnonzero(np.abs(dts - med) > 2 * (tol[1:] + tol[:-1]))
        if len(jumps):
            raise self._locate_grid_error(self.pending, t, med, int(jumps[0]) + 1)
        dt_est = (t[-1] - t[0]) / (len(t) - 1)
        eps = 2 * (tol[0] + tol[-1]) / (len(t) - 1)
        cands = [1.0 / round(1.0 / dt_est, 6), round(dt_est, 12), dt_est]
        for dt in cands:
            if np.all(np.abs(t - k * dt) <= tol + k * eps):
                break
        self.dt, self.dt_eps, self.rate_source = dt, eps, "file"
        self.notes.append(f"sample period {dt:.9g} s ({1 / dt:.6g} Hz) taken from the file's t "
                          f"column; the config says output.rate_hz = {self.cfg.output.rate_hz:g}")

    def _locate_grid_error(self, blocks, t, dt, at=None) -> InputError:
        if at is None:
            at = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        for b in blocks:
            if at < b.first + len(b.t):
                r = at - b.first
                return self._err(b, r, f"non-uniform time: t = {t[at]:.9f} s after {t[at - 1]:.9f} s "
                                       f"(sample period {dt:.9g} s)")
        raise AssertionError  # pragma: no cover

    def _check_grid(self, blk: _Block):
        k = blk.first + np.arange(len(blk.t), dtype=float)
        dev = np.abs(blk.t - k * self.dt)
        bad = np.flatnonzero(dev > self._tol_t(blk.t) + k * self.dt_eps)
        if len(bad):
            r = int(bad[0])
            prev = blk.t[r - 1] if r > 0 else self.t_last
            raise self._err(blk, r, f"non-uniform time: t = {blk.t[r]:.9f} s, expected "
                                    f"k/rate = {k[r] * self.dt:.9f} s (previous sample {prev:.9f} s, "
                                    f"rate {1 / self.dt:g} Hz)")
        self.t_last = float(blk.t[-1])

    # -- streaming -----------------------------------------------------------------------
    def feed(self, blk: _Block):
        if not len(blk.t):
            return
        fin = np.isfinite(blk.t) & np.all(np.isfinite(blk.lengths), axis=0)
        if not fin.all():
            raise self._err(blk, int(np.flatnonzero(~fin)[0]), "t or a cable length is not finite")
        if blk.gcode_line is not None:
            self.has_g = True
        if self.dt is None:
            self.pending.append(blk)
            self.n_pending += len(blk.t)
            if self.n_pending >= _GRID_SAMPLES:
                self._flush_pending()
            return
        self._process(blk)

    def _flush_pending(self):
        self._decide_grid()
        self._init_quantities()
        blocks, self.pending = self.pending, []
        for b in blocks:
            self._process(b)

    def _init_quantities(self):
        tol = self.cfg.check
        mass = self.cfg.robot.mass_kg
        for key, name, unit, kind, limit, mode in _specs(self.cfg, self.dt):
            if limit is None:
                allowed = None
            elif mode == "rel":
                allowed = limit * (1 + tol.rel_tol)
            elif mode == "jerk":
                allowed = limit * (1 + tol.jerk_rel_tol)
            elif mode == "tension":
                allowed = limit - tol.tension_tol_npkg if kind == "min" else limit + tol.tension_tol_npkg
            else:
                allowed = limit
            self.q.append(Quantity(key, name, unit, kind, limit, allowed,
                                   newtons_per=mass if unit == "N/kg" else None))
        self._q = {q.key: q for q in self.q}

    def _process(self, blk: _Block):
        self._check_grid(blk)
        P, resid = _fk(blk.lengths, self.A)
        L = blk.lengths
        n = len(blk.t)
        G = blk.gcode_line if blk.gcode_line is not None else np.zeros(n, dtype=np.int64)
        idx = np.arange(blk.first, blk.first + n)
        if self.buf is None:                       # at rest before the first sample
            P = np.concatenate([P[:, :1], P[:, :1], P], axis=1)
            L = np.concatenate([L[:, :1], L[:, :1], L], axis=1)
            G = np.concatenate([G[:1], G[:1], G])
            idx = np.concatenate([[-2, -1], idx])
            resid = np.concatenate([[0.0, 0.0], resid])
        else:
            P0, L0, G0, I0, R0 = self.buf
            P, L = np.concatenate([P0, P], axis=1), np.concatenate([L0, L], axis=1)
            G, idx, resid = np.concatenate([G0, G]), np.concatenate([I0, idx]), np.concatenate([R0, resid])
        self.n = blk.first + n
        self._window(P, L, G, idx, resid)

    def _window(self, P, L, G, I, R):
        """Evaluate the samples 2 .. m-3 of the window; keep the last four as the halo."""
        m = P.shape[1]
        if m >= 5:
            self._evaluate(P, L, G[2:m - 2], I[2:m - 2], R[2:m - 2])
            s = m - 4
            self.buf = (P[:, s:].copy(), L[:, s:].copy(), G[s:], I[s:], R[s:])
        else:
            self.buf = (P, L, G, I, R)

    def finish(self) -> CheckReport:
        if self.dt is None:
            if not self.pending:
                raise InputError("no samples", file=self.path)
            self._flush_pending()
        P, L, G, I, R = self.buf
        # at rest after the last sample
        P = np.concatenate([P, P[:, -1:], P[:, -1:]], axis=1)
        L = np.concatenate([L, L[:, -1:], L[:, -1:]], axis=1)
        G = np.concatenate([G, G[-1:], G[-1:]])
        I = np.concatenate([I, [-3, -3]])
        R = np.concatenate([R, [0.0, 0.0]])
        self._window(P, L, G, I, R)
        tol = self.cfg.check
        self.notes.extend(self.info.get("notes", ()))
        planned = self._file_meta().get("config_yaml")
        if planned and self.cfg.source and planned.strip() != self.cfg.source.strip():
            self.notes.append("the file was planned with another robot config than the one it "
                              "is checked against (metadata config_yaml differs)")
        if self.N > 3:
            self.notes.append("more than 3 cables: tensions are the minimum-norm distribution "
                              "M^T (M M^T)^-1 (g - a), a conservative choice")
        self.notes.append("tangential jerk = rate of the tangential acceleration v.a/|v| "
                          "(d^3 s/dt^3), |p'''| below 1 mm/s; the machine is taken at rest before "
                          "and after the file")
        return CheckReport(
            path=self.path, format=self.fmt, n_samples=self.n, n_cables=self.N, dt_s=self.dt,
            rate_hz=1.0 / self.dt, rate_source=self.rate_source,
            duration_s=(self.n - 1) * self.dt, has_gcode_line=self.has_g,
            tolerances={"rel_tol": tol.rel_tol, "jerk_rel_tol": tol.jerk_rel_tol,
                        "tension_tol_npkg": tol.tension_tol_npkg},
            quantities=self.q, notes=self.notes)

    def _evaluate(self, P, L, G, I, R):
        """Every quantity at the window's samples 2 .. m-3 (P (3, m), L (N, m))."""
        m = P.shape[1]
        dt = self.dt
        c = slice(2, m - 2)
        pm2, pm1, p0, pp1, pp2 = P[:, 0:m - 4], P[:, 1:m - 3], P[:, c], P[:, 3:m - 1], P[:, 4:m]
        d1 = P[:, 2:] - P[:, :-2]                              # centred at 1 .. m-2
        sig = np.sqrt(_dot(d1, d1)) * (0.5 / dt)              # speed |v| at 1 .. m-2
        acc = (pp1 - 2.0 * p0 + pm1) * (1.0 / (dt * dt))
        jv = (pp2 - 2.0 * pp1 + 2.0 * pm1 - pm2) * (0.5 / dt ** 3)
        # tangential jerk: the rate of the tangential acceleration a_t = v.a / |v|. Near rest
        # the tangent is undefined (and |v| of noise-level steps kinks where the path turns):
        # there the jerk's magnitude, which bounds it, is taken instead
        a_c = (P[:, 2:] - 2.0 * P[:, 1:-1] + P[:, :-2]) * (1.0 / (dt * dt))   # at 1 .. m-2
        a_t = _dot(d1, a_c) * (0.5 / dt) / np.maximum(sig, 1e-300)
        jt = np.abs(a_t[2:] - a_t[:-2]) * (0.5 / dt)
        slow = sig[1:-1] < SLOW_MPS
        jt = np.where(slow, np.sqrt(_dot(jv, jv)), jt)
        stepv = p0 - pm1
        lm2, lm1, l0, lp1, lp2 = L[:, 0:m - 4], L[:, 1:m - 3], L[:, c], L[:, 3:m - 1], L[:, 4:m]
        ls = np.abs(lp1 - lm1) * (0.5 / dt)
        la = np.abs(lp1 - 2.0 * l0 + lm1) * (1.0 / (dt * dt))
        lj = np.abs(lp2 - 2.0 * lp1 + 2.0 * lm1 - lm2) * (0.5 / dt ** 3)
        tau, tau_s = tensions_from_motion(p0, acc, self.A, self.cfg.robot.gravity_mps2)
        q = self._q
        up = self._update
        up(q["speed"], sig[1:-1], None, p0, G, I)
        up(q["accel"], np.sqrt(_dot(acc, acc)), None, p0, G, I)
        up(q["tangential_jerk"], jt, None, p0, G, I)
        up(q["jerk"], np.sqrt(_dot(jv, jv)), None, p0, G, I)
        up(q["cable_speed"], ls.max(axis=0), ls, p0, G, I)
        up(q["cable_accel"], la.max(axis=0), la, p0, G, I)
        up(q["cable_jerk"], lj.max(axis=0), lj, p0, G, I)
        up(q["tension_min"], tau.min(axis=0), tau, p0, G, I)
        up(q["tension_max"], tau.max(axis=0), tau, p0, G, I)
        up(q["static_tension_min"], tau_s.min(axis=0), tau_s, p0, G, I)
        up(q["static_tension_max"], tau_s.max(axis=0), tau_s, p0, G, I)
        up(q["step"], np.sqrt(_dot(stepv, stepv)), None, p0, G, I)
        up(q["fk_residual"], R, None, p0, G, I)

    def _update(self, q: Quantity, vals, per, p0, G, I):
        """Fold one window into the quantity's worst value and count of samples over."""
        hi = q.kind == "max"
        k = int(np.argmax(vals) if hi else np.argmin(vals))   # a nan, if any, comes first
        if np.isnan(vals[k]):                                  # (singular M): fails
            nan = np.isnan(vals)
            q.n_over += int(np.count_nonzero(nan))
            vals = np.where(nan, np.inf if hi else -np.inf, vals)
            k = int(np.argmax(vals) if hi else np.argmin(vals))
        if q.allowed is not None:
            q.n_over += int(np.count_nonzero(vals > q.allowed if hi else vals < q.allowed))
        v = float(vals[k])
        if q.worst is None or (v > q.worst if hi else v < q.worst):
            q.worst = v
            q.sample = int(I[k])
            q.t_s = q.sample * self.dt
            q.position_m = (float(p0[0, k]), float(p0[1, k]), float(p0[2, k]))
            gl = int(G[k]) if self.has_g else 0
            q.gcode_line = gl if gl > 0 else None
            if per is not None:
                col = per[:, k]
                q.cable = None if np.isnan(col).all() else \
                    int(np.nanargmax(col) if hi else np.nanargmin(col)) + 1


def check_arrays(t, lengths, cfg: Config, *, gcode_line=None, name: str = "<arrays>",
                 block: int = 1 << 18) -> CheckReport:
    """Check samples held in memory: t (K,) s, lengths (K, N) m, gcode_line (K,) or None."""
    t = np.asarray(t, dtype=float)
    L = np.asarray(lengths, dtype=float)
    if L.ndim != 2 or L.shape[0] != t.shape[0] or L.shape[1] != cfg.n_cables:
        raise InputError(f"lengths must be ({len(t)}, {cfg.n_cables}), got {L.shape}", file=name)
    L = np.ascontiguousarray(L.T)
    g = None if gcode_line is None else np.asarray(gcode_line, dtype=np.int64)
    ch = _Checker(cfg, name, "arrays")
    for s in range(0, len(t), block):
        ch.feed(_Block(t[s:s + block], L[:, s:s + block],
                       None if g is None else g[s:s + block], s))
    return ch.finish()


def _format_of(path: str) -> str:
    suf = Path(path).suffix.lower()
    if suf == ".mcap":
        return "mcap"
    if suf in (".csv", ".txt"):
        return "csv"
    try:
        with open(path, "rb") as fh:
            magic = fh.read(8)
    except OSError as exc:
        raise InputError(f"cannot read trajectory: {exc.strerror}", file=path) from None
    return "mcap" if magic.startswith(b"\x89MCAP") else "csv"


def check_trajectory(path, cfg: Config, *, chunk_bytes: int = CSV_CHUNK_BYTES,
                     mcap_batch: int = MCAP_BATCH) -> CheckReport:
    """Check a written trajectory file (CSV or MCAP) against every limit of ``cfg``.

    Reads t and the cable lengths only (and gcode_line, to locate problems), streaming.
    Raises InputError (naming the file and line / message) for a malformed file.
    """
    path = str(path)
    fmt = _format_of(path)
    info: dict = {}
    ch = _Checker(cfg, path, fmt, info)
    blocks = _mcap_blocks(path, cfg.n_cables, mcap_batch, info) if fmt == "mcap" else \
        _csv_blocks(path, cfg.n_cables, chunk_bytes)
    for blk in blocks:
        ch.feed(blk)
    return ch.finish()


def check_main(path, cfg: Config, *, json_out=None, stream=None) -> int:
    """Run the check, print the table, optionally write the report as JSON.

    Returns 0 when every limit holds within tolerance, 1 when any is exceeded. A malformed
    file raises InputError (the CLI turns it into its exit code). ``json_out``: a path, or
    "-" for standard output (then the table goes to standard error).
    """
    report = check_trajectory(path, cfg)
    out = stream if stream is not None else (sys.stderr if json_out == "-" else sys.stdout)
    print(format_report(report), file=out)
    if json_out is not None:
        text = json.dumps(report.to_dict(), indent=2)
        if json_out == "-":
            print(text)
        else:
            Path(json_out).write_text(text + "\n")
    return 0 if report.ok else 1
