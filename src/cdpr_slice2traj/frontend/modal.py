"""The modal machine, compiled: one pass over a G-code buffer into records and notes.

``parse_kernel`` walks the byte buffer once. Per line it strips the ``N`` word, the
``*`` checksum and comments, reads the command and its words (:mod:`.lexer`), and runs the
modal state machine (G90/G91, M82/M83, G92 offsets, G20/G21, G28, arcs (:mod:`.arcs`))
straight into growing record buffers (:mod:`.records`). Errors stop the pass and come
back as codes.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .arcs import arc_emit, arc_plan
from .lexer import (SE, SF, SP, SS, command_word, ends_number, event_end, is_letter, read_words,
                    skip_blank, skip_line_number, strip_span, tag_hash, tag_start, upper)
from .records import (DWELL, E_DWELL_NEG, E_ONLY, E_PLANE, E_UNKNOWN_POS, FLAG_G0, FLAG_VERTEX,
                      MOTION, N_EVENT, N_TAG, N_TRAIL, W_BAD_CHECKSUM, W_BARE, W_CHECKSUM, W_FEED,
                      W_POSITION, W_UNKNOWN_G, W_WORD, note, put, reserve)

# state vectors shared by the kernel and the command executors
# stf: pos 0-2, G92 offset 3-5, e 6, e offset 7, units 8, feed 9, start 10-12
# sti: absolute xyz 0, absolute e 1, started 2, known 3-5, n records 6, n notes 7
_POS, _OFF, _E, _EOFF, _UNITS, _FEED, _START = 0, 3, 6, 7, 8, 9, 10
_ABS, _ABSE, _STARTED, _KNOWN, _NREC, _NN = 0, 1, 2, 3, 6, 7


@njit(cache=True, inline="always")
def _word_target(absolute, word, units, offset, current):
    """Where an axis word sends its axis (G-code units times ``units``): from the G92
    ``offset`` in absolute mode, from ``current`` in relative mode."""
    if absolute:
        return word * units + offset
    return current + word * units


@njit(cache=True)
def _first_motion(notes, sti, stf, P, named, line, ls, le):
    """The first MOTION record is about to be written: axes never set and not ``named``
    (bit mask) are assumed at home (they already hold it) with a warning; the position
    so learned is the start, also of any E-only / dwell record before."""
    for ax in range(3):
        if not sti[_KNOWN + ax] and not (named & (1 << ax)):
            notes = note(notes, sti[_NN], W_POSITION, line, sti[_NREC], ls, le, ax)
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


@njit(cache=True)
def _exec_move(code, have, line, ls, le, vals, wf, stf, sti, seg_mm, max_ang_rad,
               P, S, L, K, notes, geo, tgt, err, errf):
    """G0 G1 G2 G3 (``wf`` = byte index of the F word)."""
    if have & (1 << SF):
        fv = vals[SF]
        if fv > 0:
            stf[_FEED] = fv * stf[_UNITS] / 60.0
        else:
            notes = note(notes, sti[_NN], W_FEED, line, sti[_NREC], wf, wf + 1, 0)
            sti[_NN] += 1
    units = stf[_UNITS]
    for ax in range(3):
        p = stf[_POS + ax]
        tgt[ax] = p
        if have & (1 << ax):
            if sti[_ABS] or sti[_KNOWN + ax]:
                tgt[ax] = _word_target(sti[_ABS], vals[ax], units, stf[_OFF + ax], p)
            else:
                err[0] = E_UNKNOWN_POS
                err[1] = line
                err[3] = ax
                return P, S, L, K, notes
    e_pos = stf[_E]
    e_new = e_pos
    if have & (1 << SE):
        e_new = _word_target(sti[_ABSE], vals[SE], units, stf[_EOFF], e_pos)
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
        P, S, L, K = reserve(P, S, L, K, nrec, 1)
        put(P, S, L, K, nrec, tgt[0], tgt[1], tgt[2], e_new, stf[_FEED], 0.0, line,
             MOTION if moved else E_ONLY, FLAG_VERTEX | (FLAG_G0 if code == 0 else 0))
        nrec += 1
    else:
        pos = stf[_POS:_POS + 3]
        nseg = arc_plan(pos, tgt, vals, have, units, code == 3, seg_mm, max_ang_rad, geo,
                         err, errf, line)
        if err[0]:
            return P, S, L, K, notes
        P, S, L, K = reserve(P, S, L, K, nrec, nseg)
        nrec = arc_emit(P, S, L, K, nrec, geo, nseg, pos, tgt, e_pos, e_new, stf[_FEED], line)
    sti[_NREC] = nrec
    for ax in range(3):
        stf[_POS + ax] = tgt[ax]
    stf[_E] = e_new
    return P, S, L, K, notes


@njit(cache=True)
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
                notes = note(notes, sti[_NN], W_WORD, line, sti[_NREC], wstart[sl],
                              wstart[sl] + 1, code)
                sti[_NN] += 1
        for q in range(n_oth):
            notes = note(notes, sti[_NN], W_WORD, line, sti[_NREC], oth_s[q], oth_e[q], code)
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
        P, S, L, K = reserve(P, S, L, K, nrec, 1)
        put(P, S, L, K, nrec, stf[_POS], stf[_POS + 1], stf[_POS + 2], stf[_E], stf[_FEED], d,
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
        P, S, L, K = reserve(P, S, L, K, nrec, 1)
        put(P, S, L, K, nrec, tgt[0], tgt[1], tgt[2], stf[_E], np.nan, 0.0, line, MOTION,
             FLAG_VERTEX | FLAG_G0)
        sti[_NREC] = nrec + 1
    return P, S, L, K, notes


@njit(cache=True)
def _fast_move(code, have, line, vals, stf, sti, P, S, L, K, tgt):
    """A G0/G1 once every axis is known, without unused words or a bad F: the common
    case, kept out of :func:`_execute` and its two dozen arguments."""
    units = stf[_UNITS]
    if have & (1 << SF):
        stf[_FEED] = vals[SF] * units / 60.0
    moved = False
    for ax in range(3):
        p = stf[_POS + ax]
        tgt[ax] = p
        if have & (1 << ax):
            tgt[ax] = _word_target(sti[_ABS], vals[ax], units, stf[_OFF + ax], p)
            moved = moved or tgt[ax] != p
    e_new = stf[_E]
    if have & (1 << SE):
        e_new = _word_target(sti[_ABSE], vals[SE], units, stf[_EOFF], e_new)
    if moved or e_new != stf[_E]:
        nrec = sti[_NREC]
        if nrec >= L.shape[0]:
            P, S, L, K = reserve(P, S, L, K, nrec, 1)
        put(P, S, L, K, nrec, tgt[0], tgt[1], tgt[2], e_new, stf[_FEED], 0.0, line,
            MOTION if moved else E_ONLY, FLAG_VERTEX | (FLAG_G0 if code == 0 else 0))
        sti[_NREC] = nrec + 1
        for ax in range(3):
            stf[_POS + ax] = tgt[ax]
        stf[_E] = e_new
    return P, S, L, K


@njit(cache=True)
def _event_notes(buf, ls, cs, k, le, line, letter, code, sub, cks, notes, sti):
    """A command that is not interpreted: kept as an event (its text without comment and
    checksum); an unknown G code or a bare G / M also warns."""
    ce = event_end(buf, ls, cs, le, cks)
    if cks[0]:
        notes = note(notes, sti[_NN], W_CHECKSUM, line, sti[_NREC], cks[1], cks[2], cks[3])
        sti[_NN] += 1
    if ce > cs:
        notes = note(notes, sti[_NN], N_EVENT, line, sti[_NREC], cs, ce, 0)
        sti[_NN] += 1
    if letter == 71:
        notes = note(notes, sti[_NN], W_UNKNOWN_G, line, sti[_NREC], cs, k,
                     code * 1000000 + sub + 1)
        sti[_NN] += 1
    elif letter == 0 and (upper(buf[cs]) == 71 or upper(buf[cs]) == 77) \
            and (cs + 1 >= le or (ends_number(buf, cs + 1, le) and not is_letter(buf[cs + 1]))):
        notes = note(notes, sti[_NN], W_BARE, line, sti[_NREC], cs, cs + 1, 0)
        sti[_NN] += 1
    return notes


@njit(cache=True)
def _line_end(buf, i, n):
    """(end of the line starting at ``i`` without its CR, index of the next line)."""
    j = i
    while j < n and buf[j] != 10:
        j += 1
    le = j
    if le > i and buf[le - 1] == 13:
        le -= 1
    return le, j + 1


def initial_state(home):
    """(stf, sti) of the modal machine at the start of a file: at ``home`` (3,) mm with
    nothing known, absolute, millimetres, no feedrate."""
    stf = np.zeros(13)
    stf[_POS:_POS + 3] = home
    stf[_START:_START + 3] = home
    stf[_UNITS] = 1.0
    stf[_FEED] = np.nan
    sti = np.zeros(8, np.int64)
    sti[_ABS] = 1
    sti[_ABSE] = 1
    return stf, sti


def started(sti) -> bool:
    """Whether a motion record has been made (the start position is then known)."""
    return bool(sti[_STARTED])


def position(stf) -> np.ndarray:
    """(3,) the machine's position in the state (mm)."""
    return stf[_POS:_POS + 3].copy()


@njit(cache=True, nogil=True)
def has_tag_lines(buf, first):
    """Whether the whole lines in ``buf`` (the file's first when ``first``: after its
    UTF-8 mark) hold a comment-only feature tag line, as parse_kernel reads them."""
    n = buf.shape[0]
    i = 3 if first and n >= 3 and buf[0] == 0xEF and buf[1] == 0xBB and buf[2] == 0xBF else 0
    while i < n:
        ls = i
        le, i = _line_end(buf, i, n)
        k = skip_blank(buf, ls, le)
        if k < le and buf[k] == 59 and tag_start(buf, k + 1, le) >= 0:
            return True
    return False


@njit(cache=True, nogil=True)
def parse_kernel(buf, home, seg_mm, max_ang_rad, cap, stf, sti, line):
    """Parse the buffer (read-only uint8: whole lines, the file's or the next of them),
    with room for ``cap`` records to start with, from the modal state (stf, sti) after
    ``line`` lines (initial_state at the file's start), which it carries on. Returns
    (P, S, L, K, n records, notes, n notes, start position, lines so far, err, errf), the
    record arrays and notes of this buffer as described in :mod:`.records`. Before the
    first motion the records hold the position so far (the caller puts them at the start
    position once it is known). ``err[0] != 0`` means an error at line ``err[1]`` (byte
    ``err[2]`` of the buffer, detail ``err[3]``, floats in ``errf``)."""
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
    sti[_NREC] = 0
    sti[_NN] = 0

    i = 3 if line == 0 and n >= 3 and buf[0] == 0xEF and buf[1] == 0xBB and buf[2] == 0xBF else 0
    while i < n:
        ls = i
        le, i = _line_end(buf, i, n)
        line += 1
        k = skip_blank(buf, ls, le)
        if k >= le:
            continue
        if buf[k] == 59:  # comment-only line: a feature tag?
            t = tag_start(buf, k + 1, le)
            if t >= 0:
                s2, e2 = strip_span(buf, t, le)
                notes = note(notes, sti[_NN], N_TAG, line, sti[_NREC], s2, e2,
                             tag_hash(buf, s2, e2))
                sti[_NN] += 1
            continue
        k = skip_line_number(buf, k, le)
        if k < 0:
            continue
        cs = k
        letter, code, sub, k = command_word(buf, k, le)
        interp = False
        if letter == 71 and sub <= 0:
            interp = code <= 4 or 17 <= code <= 21 or code == 28 or 90 <= code <= 92
        elif letter == 77 and sub <= 0:
            interp = code == 82 or code == 83
        if not interp:
            notes = _event_notes(buf, ls, cs, k, le, line, letter, code, sub, cks, notes, sti)
            continue

        # ---- interpreted command ----
        value_optional = not (letter == 71 and (code <= 4 or code == 92))
        have, n_oth, comment = read_words(buf, ls, k, le, line, value_optional, vals, wstart,
                                          oth_s, oth_e, cks, err)
        if err[0]:
            break
        if cks[0]:
            notes = note(notes, sti[_NN], W_CHECKSUM if cks[0] == 1 else W_BAD_CHECKSUM, line,
                         sti[_NREC], cks[1], cks[2], cks[3] if cks[0] == 1 else 0)
            sti[_NN] += 1
        if letter == 71 and code <= 3 and comment >= 0:
            # trailing comment on a move: maybe a Slic3r 1.3 style feature tag
            s2, e2 = strip_span(buf, comment + 1, le)
            if e2 > s2:
                notes = note(notes, sti[_NN], N_TRAIL, line, sti[_NREC], s2, e2,
                             tag_hash(buf, s2, e2))
                sti[_NN] += 1
        if letter == 71 and code <= 1 and sti[_STARTED] and n_oth == 0 and not (have & ~0b11111) \
                and (not (have & (1 << SF)) or vals[SF] > 0):
            P, S, L, K = _fast_move(code, have, line, vals, stf, sti, P, S, L, K, tgt)
            continue
        P, S, L, K, notes = _execute(letter, code, have, line, ls, le, vals, wstart, n_oth,
                                     oth_s, oth_e, stf, sti, home, seg_mm, max_ang_rad,
                                     P, S, L, K, notes, geo, tgt, err, errf)
        if err[0]:
            break

    start = np.empty(3)
    for ax in range(3):
        start[ax] = stf[_START + ax] if sti[_STARTED] else stf[_POS + ax]
    return P, S, L, K, sti[_NREC], notes, sti[_NN], start, line, err, errf
