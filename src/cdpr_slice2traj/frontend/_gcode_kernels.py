"""Numba kernel behind :mod:`cdpr_slice2traj.gcode`: one pass over the raw bytes.

``parse_kernel`` walks the byte buffer once. Per line it strips the ``N`` word, the
``*`` checksum and comments, reads the command and its words, and runs the modal state
machine (G90/G91, M82/M83, G92 offsets, G20/G21, G28, arcs) straight into growing record
buffers. Everything Python has to look at later (events, feature tags, warnings) is
written as rows of the int64 ``notes`` table holding byte spans into the buffer, so the
Python side decodes only those few lines. Errors stop the pass and come back as codes.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba import types as nt

# --- record layout ------------------------------------------------------------------
# P (cap, 3): x y z; S (3, cap): rows e, feed (mm/s), dwell (s); L (cap,): line;
# K (2, cap) uint8: rows kind, flags. Rows of S and K are the output columns as they are.
MOTION, E_ONLY, DWELL = 0, 1, 2
FLAG_VERTEX, FLAG_ARC, FLAG_G0 = 1, 2, 4

# --- notes: (type, line, record count, span start, span end, arg) ---------------------
N_EVENT = 0        # span = command text (no N word, checksum, comment)
N_TAG = 1          # ;TYPE:... / ; feature ... line; span = tag text, arg = hash
N_TRAIL = 2        # trailing comment on G0-G3; span = comment text, arg = hash
W_UNKNOWN_G = 3    # unknown G code; span = the G word, arg = code * 1e6 + subcode + 1
W_POSITION = 4     # axis position unknown at first motion, home assumed; arg = axis
W_CHECKSUM = 5     # arg = computed * 1000 + given
W_WORD = 6         # word not used by the command, ignored; span = word, arg = G number
W_FEED = 7         # F <= 0 ignored; span = word
W_BAD_CHECKSUM = 8  # '*' not followed by a number; span = from '*'

# --- error codes (err = code, line, byte pos, aux; errf = floats) ---------------------
E_NUMBER = 1       # malformed number, pos = word start
E_CHAR = 2         # unexpected character, pos
E_PLANE = 3        # G18 / G19, aux = 18 or 19
E_UNKNOWN_POS = 4  # relative move / arc on an axis whose position is unknown, aux = axis
E_R_SMALL = 5      # R-form radius too small, errf = r, half chord
E_IJ_RADIUS = 6    # I/J centre not equidistant, errf = r start, r end
E_ARC_NO_CENTRE = 7
E_ARC_BOTH = 8
E_ARC_R_FULL = 9
E_MULTI_CMD = 10   # pos = second command word
E_DWELL_NEG = 11
E_ARC_ZERO_R = 12
E_ARC_TOO_LONG = 13  # errf = number of segments

# word slots
SX, SY, SZ, SE, SF, SI, SJ, SR, SP, SS = range(10)
_SLOT = np.full(256, -1, np.int8)
for _c, _s in zip(b"XYZEFIJRPS", range(10)):
    _SLOT[_c] = _s
    _SLOT[_c + 32] = _s
for _c in b"GM":
    _SLOT[_c] = -2
    _SLOT[_c + 32] = -2

_P10 = np.array([float(10 ** k) for k in range(23)])   # all exact doubles

MAX_ARC_SEGMENTS = 1_000_000   # one arc longer than this many segments is an error
TWO_PI = 2.0 * math.pi


# explicit signatures: each helper compiles once (and loads from cache at import)
BUF = nt.Array(nt.uint8, 1, "C", readonly=True)
I64, F64, BOOL = nt.int64, nt.float64, nt.boolean
F1 = nt.Array(nt.float64, 1, "C")
I1 = nt.Array(nt.int64, 1, "C")
F2 = nt.Array(nt.float64, 2, "C")
I2 = nt.Array(nt.int64, 2, "C")
U2 = nt.Array(nt.uint8, 2, "C")


@njit(BOOL(I64), cache=True)
def _is_ws(c):
    return c == 32 or c == 9 or c == 13 or c == 11 or c == 12


@njit(BOOL(I64), cache=True)
def _is_digit(c):
    return 48 <= c <= 57


@njit(BOOL(I64), cache=True)
def _is_letter(c):
    return (65 <= c <= 90) or (97 <= c <= 122)


@njit(I64(I64), cache=True)
def _upper(c):
    if 97 <= c <= 122:
        return c - 32
    return c


@njit(nt.Tuple((F64, I64, BOOL))(BUF, I64, I64), cache=True)
def parse_number(buf, i, end):
    """Read ``[+-]digits[.digits]`` at ``buf[i:end]``; return (value, end index, ok).

    Up to 18 significant digits go into an int64 and are scaled by an exact power of ten
    (one correctly rounded operation), so ordinary decimals come out exactly as
    ``float(text)``; longer ones are within an ulp or so.
    """
    neg = False
    if i < end and (buf[i] == 43 or buf[i] == 45):
        neg = buf[i] == 45
        i += 1
    m = np.int64(0)
    sig = 0
    exp = 0
    nd = 0
    point = False
    while i < end:
        c = np.int64(buf[i])
        if 48 <= c <= 57:
            nd += 1
            d = c - 48
            if sig < 18:
                if m == 0 and d == 0:
                    if point:
                        exp -= 1
                else:
                    m = m * 10 + d
                    sig += 1
                    if point:
                        exp -= 1
            elif not point:
                exp += 1
            i += 1
        elif c == 46 and not point:
            point = True
            i += 1
        else:
            break
    if nd == 0:
        return 0.0, i, False
    v = float(m)
    if exp < 0:
        k = -exp
        while k > 22:
            v /= 1e22
            k -= 22
        v /= _P10[k]
    elif exp > 0:
        k = exp
        while k > 22:
            v *= 1e22
            k -= 22
        v *= _P10[k]
    if neg:
        v = -v
    return v, i, True


@njit(BOOL(BUF, I64, I64), cache=True)
def _ends_number(buf, i, end):
    """A number must be followed by the end, a blank, a letter or one of ; ( *."""
    if i >= end:
        return True
    c = np.int64(buf[i])
    return _is_ws(c) or _is_letter(c) or c == 59 or c == 40 or c == 42


@njit(I64(BUF, I64, I64), cache=True)
def _tag_hash(buf, s, e):
    """FNV-1a of the ASCII-lower-cased bytes (wrapping int64 arithmetic)."""
    h = np.int64(-3750763034362895579)
    for k in range(s, e):
        c = np.int64(buf[k])
        if 65 <= c <= 90:
            c += 32
        h ^= c
        h *= np.int64(1099511628211)
    return h


@njit(I2(I2, I64, I64, I64, I64, I64, I64, I64), cache=True)
def _note(notes, nn, t, line, rec, s, e, arg):
    if nn >= notes.shape[0]:
        new = np.empty((notes.shape[0] * 2, 6), np.int64)
        for q in range(nn):
            for c in range(6):
                new[q, c] = notes[q, c]
        notes = new
    notes[nn, 0] = t
    notes[nn, 1] = line
    notes[nn, 2] = rec
    notes[nn, 3] = s
    notes[nn, 4] = e
    notes[nn, 5] = arg
    return notes


@njit(nt.Tuple((F2, F2, I1, U2))(F2, F2, I1, U2, I64, I64), cache=True)
def _reserve(P, S, L, K, nrec, extra):
    """Room for ``extra`` more records (capacity doubles; untouched pages cost nothing)."""
    need = nrec + extra
    if need <= L.shape[0]:
        return P, S, L, K
    cap = max(need, 2 * L.shape[0])
    P2 = np.empty((cap, 3))
    S2 = np.empty((3, cap))
    L2 = np.empty(cap, np.int64)
    K2 = np.empty((2, cap), np.uint8)
    for q in range(nrec):
        P2[q, 0] = P[q, 0]
        P2[q, 1] = P[q, 1]
        P2[q, 2] = P[q, 2]
        L2[q] = L[q]
    for r in range(3):
        for q in range(nrec):
            S2[r, q] = S[r, q]
    for r in range(2):
        for q in range(nrec):
            K2[r, q] = K[r, q]
    return P2, S2, L2, K2


@njit(nt.none(F2, F2, I1, U2, I64, F64, F64, F64, F64, F64, F64, I64, I64, I64), cache=True)
def _put(P, S, L, K, k, x, y, z, e, f, d, line, kind, flags):
    P[k, 0] = x
    P[k, 1] = y
    P[k, 2] = z
    S[0, k] = e
    S[1, k] = f
    S[2, k] = d
    L[k] = line
    K[0, k] = kind
    K[1, k] = flags


@njit(nt.UniTuple(I64, 2)(BUF, I64, I64), cache=True)
def _strip_span(buf, s, e):
    while s < e and _is_ws(buf[s]):
        s += 1
    while e > s and _is_ws(buf[e - 1]):
        e -= 1
    return s, e


@njit(I64(BUF, I64, I64), cache=True)
def _tag_start(buf, t, le):
    """Comment text at ``t``: start of the tag after ``TYPE:`` / ``FEATURE:`` /
    ``feature `` (any case), or -1 if the comment is not a feature tag."""
    while t < le and _is_ws(buf[t]):
        t += 1
    if le - t >= 5 and _upper(buf[t]) == 84 and _upper(buf[t + 1]) == 89 \
            and _upper(buf[t + 2]) == 80 and _upper(buf[t + 3]) == 69 and buf[t + 4] == 58:
        return t + 5
    if le - t >= 8:
        word = (70, 69, 65, 84, 85, 82, 69)  # FEATURE
        for q in range(7):
            if _upper(buf[t + q]) != word[q]:
                return -1
        c = buf[t + 7]
        if c == 58 or c == 32 or c == 9:
            return t + 8
    return -1


@njit(I64(BUF, I64, I64, I64, I1), cache=True)
def _event_end(buf, ls, cs, le, cks):
    """End of an event's text: before a ';' outside double quotes and any ``*nn``
    checksum. A checksum is reported in ``cks`` = (found, star, end, computed*1000+given)."""
    t = cs
    inq = False
    first_semi = -1
    semi = -1
    while t < le:
        c = buf[t]
        if c == 34:
            inq = not inq
        elif c == 59:
            if first_semi < 0:
                first_semi = t
            if not inq:
                semi = t
                break
        t += 1
    if semi < 0:
        semi = first_semi if (inq and first_semi >= 0) else le
    ce = semi
    while ce > cs and _is_ws(buf[ce - 1]):
        ce -= 1
    cks[0] = 0
    t = ce
    while t > cs and _is_digit(buf[t - 1]):
        t -= 1
    if cs < t < ce and buf[t - 1] == 42:
        star = t - 1
        given = 0
        for q in range(t, ce):
            given = min(given * 10 + (np.int64(buf[q]) - 48), 100000)
        x = 0
        for q in range(ls, star):
            x ^= np.int64(buf[q])
        if x != given:
            cks[0] = 1
            cks[1] = star
            cks[2] = ce
            cks[3] = x * 1000 + min(given, 999)
        ce = star
        while ce > cs and _is_ws(buf[ce - 1]):
            ce -= 1
    return ce


@njit(nt.UniTuple(I64, 3)(BUF, I64, I64, I64, I64, BOOL, F1, I1, I1, I1, I1, I1), cache=True)
def _read_words(buf, ls, t, le, line, value_optional, vals, wstart, oth_s, oth_e, cks, err):
    """Words of an interpreted command from ``t``: letter slots into ``vals``/``wstart``,
    other letters into ``oth_s``/``oth_e``. Returns (have mask, number of others, byte
    index of the ';' comment or -1). Checksum problems go to ``cks`` (1 mismatch,
    2 missing number), errors to ``err``."""
    have = 0
    n_oth = 0
    comment = -1
    cks[0] = 0
    while True:
        while t < le and _is_ws(buf[t]):
            t += 1
        if t >= le:
            break
        c = np.int64(buf[t])
        if c == 59:
            comment = t
            break
        if c == 40:
            while t < le and buf[t] != 41:
                t += 1
            t += 1
            continue
        if c == 42:
            star = t
            t += 1
            q = t
            given = 0
            while q < le and _is_digit(buf[q]):
                given = min(given * 10 + (np.int64(buf[q]) - 48), 100000)
                q += 1
            if q == t:
                cks[0] = 2
                cks[1] = star
                cks[2] = t
            else:
                x = 0
                for r in range(ls, star):
                    x ^= np.int64(buf[r])
                if x != given:
                    cks[0] = 1
                    cks[1] = star
                    cks[2] = q
                    cks[3] = x * 1000 + min(given, 999)
            t = q
            while t < le and _is_ws(buf[t]):
                t += 1
            if t < le and buf[t] == 59:
                comment = t
            elif t < le:
                err[0] = E_CHAR
                err[1] = line
                err[2] = t
            break
        if not _is_letter(c):
            err[0] = E_CHAR
            err[1] = line
            err[2] = t
            break
        w0 = t
        slot = _SLOT[c]
        if slot == -2:
            err[0] = E_MULTI_CMD
            err[1] = line
            err[2] = t
            break
        t += 1
        v = np.nan
        if t < le and (_is_digit(buf[t]) or buf[t] == 46 or buf[t] == 43 or buf[t] == 45):
            v, t, ok = parse_number(buf, t, le)
            if not ok or not _ends_number(buf, t, le):
                err[0] = E_NUMBER
                err[1] = line
                err[2] = w0
                break
        elif not value_optional:
            err[0] = E_NUMBER
            err[1] = line
            err[2] = w0
            break
        if slot >= 0:
            vals[slot] = v
            wstart[slot] = w0
            have |= 1 << slot
        elif n_oth < oth_s.shape[0]:
            oth_s[n_oth] = w0
            oth_e[n_oth] = t
            n_oth += 1
    return have, n_oth, comment


@njit(I64(F1, F1, F1, I64, F64, BOOL, F64, F64, F1, I1, F1, I64), cache=True)
def _arc_plan(pos, tgt, vals, have, units, ccw, seg_mm, max_ang_rad, geo, err, errf, line):
    """Centre, radii and sweep of a G2/G3 from ``pos`` to ``tgt``. Writes
    geo = (cx, cy, r_start, r_end, start angle, signed sweep); returns the number of
    segments, or 0 with ``err`` set."""
    has_r = (have & (1 << SR)) != 0
    has_ij = (have & ((1 << SI) | (1 << SJ))) != 0
    err[1] = line
    if has_r and has_ij:
        err[0] = E_ARC_BOTH
        return 0
    if not has_r and not has_ij:
        err[0] = E_ARC_NO_CENTRE
        return 0
    sx = pos[0]
    sy = pos[1]
    ex = tgt[0]
    ey = tgt[1]
    same = math.hypot(ex - sx, ey - sy) <= 1e-7
    if has_r:
        r = vals[SR] * units
        if r == 0:
            err[0] = E_ARC_ZERO_R
            return 0
        if same:
            err[0] = E_ARC_R_FULL
            return 0
        ra = abs(r)
        dx = ex - sx
        dy = ey - sy
        d = math.hypot(dx, dy)
        half = 0.5 * d
        hsq = ra * ra - half * half
        if hsq < 0:
            if half - ra > max(0.05, 0.005 * ra):
                err[0] = E_R_SMALL
                errf[0] = ra
                errf[1] = half
                return 0
            hsq = 0.0
        h = math.sqrt(hsq)
        # centre left of the chord for a short counter-clockwise arc (as Marlin)
        sgn = 1.0 if (ccw == (r > 0)) else -1.0
        cx = 0.5 * (sx + ex) - sgn * h * dy / d
        cy = 0.5 * (sy + ey) + sgn * h * dx / d
    else:
        cx = sx + (vals[SI] * units if have & (1 << SI) else 0.0)
        cy = sy + (vals[SJ] * units if have & (1 << SJ) else 0.0)
    ux = sx - cx
    uy = sy - cy
    vx = ex - cx
    vy = ey - cy
    rs = math.hypot(ux, uy)
    re_ = math.hypot(vx, vy)
    if rs == 0.0 or re_ == 0.0:
        err[0] = E_ARC_ZERO_R
        return 0
    if abs(rs - re_) > max(0.05, 0.005 * max(rs, re_)):
        err[0] = E_IJ_RADIUS
        errf[0] = rs
        errf[1] = re_
        return 0
    ang = math.atan2(ux * vy - uy * vx, ux * vx + uy * vy)  # counter-clockwise positive
    if not ccw:
        ang = -ang
    if ang < 0:
        ang += TWO_PI
    if same:
        ang = TWO_PI
    dz = tgt[2] - pos[2]
    length = math.sqrt((max(rs, re_) * ang) ** 2 + dz * dz)
    # (the 1e-9 keeps rounding in the sweep from adding a segment: 300 deg / 5 deg = 60)
    nseg_f = max(1.0, np.ceil(ang / max_ang_rad - 1e-9), np.ceil(length / seg_mm - 1e-9))
    if nseg_f > MAX_ARC_SEGMENTS:
        err[0] = E_ARC_TOO_LONG
        errf[0] = nseg_f
        return 0
    geo[0] = cx
    geo[1] = cy
    geo[2] = rs
    geo[3] = re_
    geo[4] = math.atan2(uy, ux)
    geo[5] = ang if ccw else -ang
    err[1] = 0
    return np.int64(nseg_f)


@njit(I64(F2, F2, I1, U2, I64, F1, I64, F1, F1, F64, F64, F64, I64), cache=True)
def _arc_emit(P, S, L, K, nrec, geo, nseg, pos, tgt, e0, e1, feed, line):
    """Write the ``nseg`` points of a planned arc; the last is exactly ``tgt``."""
    cx = geo[0]
    cy = geo[1]
    rs = geo[2]
    dr = geo[3] - rs
    a0 = geo[4]
    sweep = geo[5]
    z0 = pos[2]
    dz = tgt[2] - z0
    de = e1 - e0
    inv = 1.0 / nseg
    for q in range(1, nseg):
        tq = q * inv
        th = a0 + sweep * tq
        rq = rs + dr * tq
        _put(P, S, L, K, nrec, cx + rq * math.cos(th), cy + rq * math.sin(th), z0 + dz * tq,
             e0 + de * tq, feed, 0.0, line, MOTION, FLAG_ARC)
        nrec += 1
    _put(P, S, L, K, nrec, tgt[0], tgt[1], tgt[2], e1, feed, 0.0, line, MOTION,
         FLAG_ARC | FLAG_VERTEX)
    return nrec + 1


@njit(I64(F2, I64, F1), cache=True)
def _backfill(P, nrec, start):
    for q in range(nrec):
        P[q, 0] = start[0]
        P[q, 1] = start[1]
        P[q, 2] = start[2]
    return 0


# state vectors shared by the kernel and the command executors
# stf: pos 0-2, G92 offset 3-5, e 6, e offset 7, units 8, feed 9, start 10-12
# sti: absolute xyz 0, absolute e 1, started 2, known 3-5, n records 6, n notes 7
_POS, _OFF, _E, _EOFF, _UNITS, _FEED, _START = 0, 3, 6, 7, 8, 9, 10
_ABS, _ABSE, _STARTED, _KNOWN, _NREC, _NN = 0, 1, 2, 3, 6, 7

RecT = nt.Tuple((F2, F2, I1, U2, I2))


@njit(I2(I2, I1, F1, F2, I64, I64, I64, I64), cache=True)
def _first_motion(notes, sti, stf, P, named, line, ls, le):
    """The first MOTION record is about to be written: axes never set and not ``named``
    (bit mask) are assumed at home (they already hold it) with a warning; the position
    so learned is the start, also of any E-only / dwell record before."""
    for ax in range(3):
        if not sti[_KNOWN + ax] and not (named & (1 << ax)):
            notes = _note(notes, sti[_NN], W_POSITION, line, sti[_NREC], ls, le, ax)
            sti[_NN] += 1
    for ax in range(3):
        stf[_START + ax] = stf[_POS + ax]
        sti[_KNOWN + ax] = 1
    for q in range(sti[_NREC]):
        P[q, 0] = stf[_START]
        P[q, 1] = stf[_START + 1]
        P[q, 2] = stf[_START + 2]
    sti[_STARTED] = 1
    return notes


@njit(RecT(I64, I64, I64, I64, I64, F1, I64, F1, I1, F64, F64, F2, F2, I1, U2, I2,
           F1, F1, I1, F1), cache=True)
def _exec_move(code, have, line, ls, le, vals, wf, stf, sti, seg_mm, max_ang_rad,
               P, S, L, K, notes, geo, tgt, err, errf):
    """G0 G1 G2 G3 (``wf`` = byte index of the F word)."""
    if have & (1 << SF):
        fv = vals[SF]
        if fv > 0:
            stf[_FEED] = fv * stf[_UNITS] / 60.0
        else:
            notes = _note(notes, sti[_NN], W_FEED, line, sti[_NREC], wf, wf + 1, 0)
            sti[_NN] += 1
    units = stf[_UNITS]
    for ax in range(3):
        p = stf[_POS + ax]
        tgt[ax] = p
        if have & (1 << ax):
            if sti[_ABS]:
                tgt[ax] = vals[ax] * units + stf[_OFF + ax]
            elif sti[_KNOWN + ax]:
                tgt[ax] = p + vals[ax] * units
            else:
                err[0] = E_UNKNOWN_POS
                err[1] = line
                err[3] = ax
                return P, S, L, K, notes
    e_pos = stf[_E]
    e_new = e_pos
    if have & (1 << SE):
        if sti[_ABSE]:
            e_new = vals[SE] * units + stf[_EOFF]
        else:
            e_new = e_pos + vals[SE] * units
    if code <= 1:
        moved = tgt[0] != stf[_POS] or tgt[1] != stf[_POS + 1] or tgt[2] != stf[_POS + 2]
        if not moved and e_new == e_pos:
            for ax in range(3):
                if have & (1 << ax):
                    sti[_KNOWN + ax] = 1
            return P, S, L, K, notes
    else:
        moved = True
        for ax in range(2):
            if not sti[_KNOWN + ax]:
                err[0] = E_UNKNOWN_POS
                err[1] = line
                err[3] = ax
                return P, S, L, K, notes
    if moved and not sti[_STARTED]:
        notes = _first_motion(notes, sti, stf, P, have & 0b111, line, ls, le)
    for ax in range(3):
        if have & (1 << ax):
            sti[_KNOWN + ax] = 1
    nrec = sti[_NREC]
    if code <= 1:
        P, S, L, K = _reserve(P, S, L, K, nrec, 1)
        _put(P, S, L, K, nrec, tgt[0], tgt[1], tgt[2], e_new, stf[_FEED], 0.0, line,
             MOTION if moved else E_ONLY, FLAG_VERTEX | (FLAG_G0 if code == 0 else 0))
        nrec += 1
    else:
        pos = stf[_POS:_POS + 3]
        nseg = _arc_plan(pos, tgt, vals, have, units, code == 3, seg_mm, max_ang_rad, geo,
                         err, errf, line)
        if err[0]:
            return P, S, L, K, notes
        P, S, L, K = _reserve(P, S, L, K, nrec, nseg)
        nrec = _arc_emit(P, S, L, K, nrec, geo, nseg, pos, tgt, e_pos, e_new, stf[_FEED], line)
    sti[_NREC] = nrec
    for ax in range(3):
        stf[_POS + ax] = tgt[ax]
    stf[_E] = e_new
    return P, S, L, K, notes


@njit(RecT(I64, I64, I64, I64, I64, I64, F1, I1, I64, I1, I1, F1, I1, F1, F64, F64,
           F2, F2, I1, U2, I2, F1, F1, I1, F1), cache=True)
def _execute(letter, code, have, line, ls, le, vals, wstart, n_oth, oth_s, oth_e, stf, sti,
             home, seg_mm, max_ang_rad, P, S, L, K, notes, geo, tgt, err, errf):
    """Run one interpreted command on the state."""
    if letter == 77:
        sti[_ABSE] = 1 if code == 82 else 0
        return P, S, L, K, notes
    if code == 90 or code == 91:
        sti[_ABS] = 1 if code == 90 else 0
        sti[_ABSE] = sti[_ABS]
        return P, S, L, K, notes
    if code == 20 or code == 21:
        stf[_UNITS] = 25.4 if code == 20 else 1.0
        return P, S, L, K, notes
    if code == 17:
        return P, S, L, K, notes
    if code == 18 or code == 19:
        err[0] = E_PLANE
        err[1] = line
        err[3] = code
        return P, S, L, K, notes

    # words this command does not use: warn (G28 ignores them silently)
    if code <= 1:
        allowed = 0b11111
    elif code <= 3:
        allowed = 0b11111111
    elif code == 4:
        allowed = (1 << SP) | (1 << SS)
    elif code == 92:
        allowed = 0b1111
    else:
        allowed = 0b111
    if code != 28:
        unused = have & ~allowed
        for sl in range(10):
            if unused & (1 << sl):
                notes = _note(notes, sti[_NN], W_WORD, line, sti[_NREC], wstart[sl],
                              wstart[sl] + 1, code)
                sti[_NN] += 1
        for q in range(n_oth):
            notes = _note(notes, sti[_NN], W_WORD, line, sti[_NREC], oth_s[q], oth_e[q], code)
            sti[_NN] += 1
    have &= allowed

    if code <= 3:
        return _exec_move(code, have, line, ls, le, vals, wstart[SF], stf, sti, seg_mm,
                          max_ang_rad, P, S, L, K, notes, geo, tgt, err, errf)
    units = stf[_UNITS]
    if code == 4:
        d = 0.0
        if have & (1 << SP):
            d = vals[SP] / 1000.0
        if have & (1 << SS):
            d = vals[SS]
        if d < 0:
            err[0] = E_DWELL_NEG
            err[1] = line
            errf[0] = d
            return P, S, L, K, notes
        nrec = sti[_NREC]
        P, S, L, K = _reserve(P, S, L, K, nrec, 1)
        _put(P, S, L, K, nrec, stf[_POS], stf[_POS + 1], stf[_POS + 2], stf[_E], stf[_FEED], d,
             line, DWELL, FLAG_VERTEX)
        sti[_NREC] = nrec + 1
        return P, S, L, K, notes
    if code == 92:
        for ax in range(3):
            if have & (1 << ax):
                if sti[_KNOWN + ax]:
                    stf[_OFF + ax] = stf[_POS + ax] - vals[ax] * units
                else:
                    stf[_POS + ax] = vals[ax] * units
                    stf[_OFF + ax] = 0.0
                    sti[_KNOWN + ax] = 1
        if have & (1 << SE):
            stf[_EOFF] = stf[_E] - vals[SE] * units
        return P, S, L, K, notes
    # G28
    axes = have & 0b111
    if axes == 0:
        axes = 0b111
    moved = False
    for ax in range(3):
        tgt[ax] = stf[_POS + ax]
        if axes & (1 << ax):
            tgt[ax] = home[ax]
            stf[_OFF + ax] = 0.0
            moved = moved or tgt[ax] != stf[_POS + ax]
    if moved and not sti[_STARTED]:
        notes = _first_motion(notes, sti, stf, P, axes, line, ls, le)
    for ax in range(3):
        if axes & (1 << ax):
            sti[_KNOWN + ax] = 1
        stf[_POS + ax] = tgt[ax]
    if moved:
        nrec = sti[_NREC]
        P, S, L, K = _reserve(P, S, L, K, nrec, 1)
        _put(P, S, L, K, nrec, tgt[0], tgt[1], tgt[2], stf[_E], np.nan, 0.0, line, MOTION,
             FLAG_VERTEX | FLAG_G0)
        sti[_NREC] = nrec + 1
    return P, S, L, K, notes


@njit(cache=True, nogil=True)
def parse_kernel(buf, home, seg_mm, max_ang_rad, cap):
    """Parse the whole buffer (read-only uint8), with room for ``cap`` records to start
    with. Returns (P, S, L, K, n records, notes, n notes, start position, n lines, err,
    errf), the record arrays as described at the top of the module. ``err[0] != 0``
    means an error at line ``err[1]`` (byte ``err[2]``, detail ``err[3]``, floats in
    ``errf``)."""
    n = buf.shape[0]
    cap = max(cap, 16)
    P = np.empty((cap, 3))
    S = np.empty((3, cap))
    L = np.empty(cap, np.int64)
    K = np.empty((2, cap), np.uint8)
    notes = np.empty((256, 6), np.int64)
    err = np.zeros(4, np.int64)
    errf = np.zeros(4)
    cks = np.zeros(4, np.int64)
    geo = np.zeros(6)
    tgt = np.zeros(3)
    vals = np.zeros(10)
    wstart = np.zeros(10, np.int64)
    oth_s = np.zeros(32, np.int64)
    oth_e = np.zeros(32, np.int64)
    stf = np.zeros(13)
    for ax in range(3):
        stf[_POS + ax] = home[ax]
        stf[_START + ax] = home[ax]
    stf[_UNITS] = 1.0
    stf[_FEED] = np.nan
    sti = np.zeros(8, np.int64)
    sti[_ABS] = 1
    sti[_ABSE] = 1

    i = 0
    if n >= 3 and buf[0] == 0xEF and buf[1] == 0xBB and buf[2] == 0xBF:
        i = 3
    line = 0
    while i < n:
        ls = i
        j = i
        while j < n and buf[j] != 10:
            j += 1
        le = j
        i = j + 1
        line += 1
        if le > ls and buf[le - 1] == 13:
            le -= 1
        # ---- leading blanks and ( ) comments ----
        k = ls
        while k < le:
            c = buf[k]
            if _is_ws(c):
                k += 1
            elif c == 40:
                while k < le and buf[k] != 41:
                    k += 1
                k += 1
            else:
                break
        if k >= le:
            continue
        c = buf[k]
        if c == 59:  # comment-only line: a feature tag?
            t = _tag_start(buf, k + 1, le)
            if t >= 0:
                s2, e2 = _strip_span(buf, t, le)
                notes = _note(notes, sti[_NN], N_TAG, line, sti[_NREC], s2, e2,
                              _tag_hash(buf, s2, e2))
                sti[_NN] += 1
            continue
        # ---- N line number ----
        if (c == 78 or c == 110) and k + 1 < le and _is_digit(buf[k + 1]):
            k += 1
            while k < le and _is_digit(buf[k]):
                k += 1
            while k < le and _is_ws(buf[k]):
                k += 1
            if k >= le or buf[k] == 59:
                continue
        # ---- command word ----
        cs = k
        cu = _upper(buf[k])
        letter = 0
        code = -1
        sub = -1
        if (cu == 71 or cu == 77) and k + 1 < le and _is_digit(buf[k + 1]):
            t = k + 1
            code = 0
            while t < le and _is_digit(buf[t]) and code < 100000:
                code = code * 10 + (np.int64(buf[t]) - 48)
                t += 1
            if t + 1 < le and buf[t] == 46 and _is_digit(buf[t + 1]):
                t += 1
                sub = 0
                while t < le and _is_digit(buf[t]) and sub < 100000:
                    sub = sub * 10 + (np.int64(buf[t]) - 48)
                    t += 1
            if _ends_number(buf, t, le):
                letter = cu
                k = t
            else:
                code = -1
        interp = False
        if letter == 71 and sub <= 0:
            interp = code <= 4 or 17 <= code <= 21 or code == 28 or 90 <= code <= 92
        elif letter == 77 and sub <= 0:
            interp = code == 82 or code == 83
        if not interp:
            # ---- event ----
            ce = _event_end(buf, ls, cs, le, cks)
            if cks[0]:
                notes = _note(notes, sti[_NN], W_CHECKSUM, line, sti[_NREC], cks[1], cks[2],
                              cks[3])
                sti[_NN] += 1
            if ce > cs:
                notes = _note(notes, sti[_NN], N_EVENT, line, sti[_NREC], cs, ce, 0)
                sti[_NN] += 1
            if letter == 71:
                notes = _note(notes, sti[_NN], W_UNKNOWN_G, line, sti[_NREC], cs, k,
                              code * 1000000 + sub + 1)
                sti[_NN] += 1
            continue

        # ---- interpreted command ----
        value_optional = not (letter == 71 and (code <= 4 or code == 92))
        have, n_oth, comment = _read_words(buf, ls, k, le, line, value_optional, vals, wstart,
                                           oth_s, oth_e, cks, err)
        if err[0]:
            break
        if cks[0]:
            notes = _note(notes, sti[_NN], W_CHECKSUM if cks[0] == 1 else W_BAD_CHECKSUM, line,
                          sti[_NREC], cks[1], cks[2], cks[3] if cks[0] == 1 else 0)
            sti[_NN] += 1
        if letter == 71 and code <= 3 and comment >= 0:
            # trailing comment on a move: maybe a Slic3r 1.3 style feature tag
            s2, e2 = _strip_span(buf, comment + 1, le)
            if e2 > s2:
                notes = _note(notes, sti[_NN], N_TRAIL, line, sti[_NREC], s2, e2,
                              _tag_hash(buf, s2, e2))
                sti[_NN] += 1
        if letter == 71 and code <= 1 and sti[_STARTED] and n_oth == 0 and not (have & ~0b11111) \
                and (not (have & (1 << SF)) or vals[SF] > 0):
            # fast path for the common case, a G0/G1 once every axis is known: inline here,
            # because the general call below passes (and ref-counts) two dozen arguments
            units = stf[_UNITS]
            if have & (1 << SF):
                stf[_FEED] = vals[SF] * units / 60.0
            moved = False
            for ax in range(3):
                p = stf[_POS + ax]
                tgt[ax] = p
                if have & (1 << ax):
                    if sti[_ABS]:
                        tgt[ax] = vals[ax] * units + stf[_OFF + ax]
                    else:
                        tgt[ax] = p + vals[ax] * units
                    moved = moved or tgt[ax] != p
            e_new = stf[_E]
            if have & (1 << SE):
                if sti[_ABSE]:
                    e_new = vals[SE] * units + stf[_EOFF]
                else:
                    e_new = e_new + vals[SE] * units
            if moved or e_new != stf[_E]:
                nrec = sti[_NREC]
                if nrec >= L.shape[0]:
                    P, S, L, K = _reserve(P, S, L, K, nrec, 1)
                P[nrec, 0] = tgt[0]
                P[nrec, 1] = tgt[1]
                P[nrec, 2] = tgt[2]
                S[0, nrec] = e_new
                S[1, nrec] = stf[_FEED]
                S[2, nrec] = 0.0
                L[nrec] = line
                K[0, nrec] = MOTION if moved else E_ONLY
                K[1, nrec] = FLAG_VERTEX | (FLAG_G0 if code == 0 else 0)
                sti[_NREC] = nrec + 1
                for ax in range(3):
                    stf[_POS + ax] = tgt[ax]
                stf[_E] = e_new
            continue
        P, S, L, K, notes = _execute(letter, code, have, line, ls, le, vals, wstart, n_oth,
                                     oth_s, oth_e, stf, sti, home, seg_mm, max_ang_rad,
                                     P, S, L, K, notes, geo, tgt, err, errf)
        if err[0]:
            break

    start = np.empty(3)
    for ax in range(3):
        start[ax] = stf[_START + ax]
    if not sti[_STARTED] and not err[0]:
        for ax in range(3):
            start[ax] = stf[_POS + ax]
        _backfill(P, sti[_NREC], start)
    return P, S, L, K, sti[_NREC], notes, sti[_NN], start, line, err, errf
