"""The G-code lexer, compiled: lines, comments, command words, numbers, checksums.

Everything here reads the raw byte buffer (uint8, read-only) between two indices and
returns indices and values; the modal machine (:mod:`.modal`) calls it line by line.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .records import BOOL, E_CHAR, E_MULTI_CMD, E_NUMBER, E_RANGE, E_REPEAT, I64, MAX_WORD_VALUE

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


@njit(BOOL(I64), cache=True)
def is_ws(c):
    return c == 32 or c == 9 or c == 13 or c == 11 or c == 12


@njit(cache=True)
def is_digit(c):
    return 48 <= c <= 57


@njit(BOOL(I64), cache=True)
def is_letter(c):
    return (65 <= c <= 90) or (97 <= c <= 122)


@njit(cache=True, inline="always")
def compare_checksum(buf, ls, star, end, given, cks):
    """XOR the line's bytes from ``ls`` up to the '*' at ``star``; a mismatch with the
    ``given`` number goes to ``cks`` (1, star, end of the number, computed * 1000 + given)."""
    x = 0
    for q in range(ls, star):
        x ^= np.int64(buf[q])
    if x != given:
        cks[0] = 1
        cks[1] = star
        cks[2] = end
        cks[3] = x * 1000 + min(given, 999)


@njit(cache=True)
def upper(c):
    if 97 <= c <= 122:
        return c - 32
    return c


@njit(cache=True)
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


@njit(cache=True)
def ends_number(buf, i, end):
    """A number must be followed by the end, a blank, a letter or one of ; ( *."""
    if i >= end:
        return True
    c = np.int64(buf[i])
    return is_ws(c) or is_letter(c) or c == 59 or c == 40 or c == 42


@njit(cache=True)
def tag_hash(buf, s, e):
    """FNV-1a of the ASCII-lower-cased bytes (wrapping int64 arithmetic)."""
    h = np.int64(-3750763034362895579)
    for k in range(s, e):
        c = np.int64(buf[k])
        if 65 <= c <= 90:
            c += 32
        h ^= c
        h *= np.int64(1099511628211)
    return h



@njit(cache=True)
def strip_span(buf, s, e):
    while s < e and is_ws(buf[s]):
        s += 1
    while e > s and is_ws(buf[e - 1]):
        e -= 1
    return s, e


@njit(cache=True)
def tag_start(buf, t, le):
    """Comment text at ``t``: start of the tag after ``TYPE:`` / ``FEATURE:`` /
    ``feature `` (any case), or -1 if the comment is not a feature tag."""
    while t < le and is_ws(buf[t]):
        t += 1
    if le - t >= 5 and upper(buf[t]) == 84 and upper(buf[t + 1]) == 89 \
            and upper(buf[t + 2]) == 80 and upper(buf[t + 3]) == 69 and buf[t + 4] == 58:
        return t + 5
    if le - t >= 8:
        word = (70, 69, 65, 84, 85, 82, 69)  # FEATURE
        for q in range(7):
            if upper(buf[t + q]) != word[q]:
                return -1
        c = buf[t + 7]
        if c == 58 or c == 32 or c == 9:
            return t + 8
    return -1


@njit(cache=True)
def event_end(buf, ls, cs, le, cks):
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
    while ce > cs and is_ws(buf[ce - 1]):
        ce -= 1
    cks[0] = 0
    t = ce
    while t > cs and is_digit(buf[t - 1]):
        t -= 1
    if cs < t < ce and buf[t - 1] == 42:
        star = t - 1
        given = 0
        for q in range(t, ce):
            given = min(given * 10 + (np.int64(buf[q]) - 48), 100000)
        compare_checksum(buf, ls, star, ce, given, cks)
        ce = star
        while ce > cs and is_ws(buf[ce - 1]):
            ce -= 1
    return ce


@njit(cache=True)
def read_words(buf, ls, t, le, line, value_optional, vals, wstart, oth_s, oth_e, cks, err):
    """Words of an interpreted command from ``t``: letter slots into ``vals``/``wstart``,
    other letters into ``oth_s``/``oth_e``. Returns (have mask, number of others, byte
    index of the ';' comment or -1). Checksum problems go to ``cks`` (1 mismatch,
    2 missing number), errors to ``err`` (a malformed number, one beyond
    ``MAX_WORD_VALUE``, a letter given twice, a second command)."""
    have = 0
    n_oth = 0
    comment = -1
    cks[0] = 0
    while True:
        while t < le and is_ws(buf[t]):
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
            while q < le and is_digit(buf[q]):
                given = min(given * 10 + (np.int64(buf[q]) - 48), 100000)
                q += 1
            if q == t:
                cks[0] = 2
                cks[1] = star
                cks[2] = t
            else:
                compare_checksum(buf, ls, star, q, given, cks)
            t = q
            while t < le and is_ws(buf[t]):
                t += 1
            if t < le and buf[t] == 59:
                comment = t
            elif t < le:
                err[0] = E_CHAR
                err[1] = line
                err[2] = t
            break
        if not is_letter(c):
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
        if t < le and (is_digit(buf[t]) or buf[t] == 46 or buf[t] == 43 or buf[t] == 45):
            v, t, ok = parse_number(buf, t, le)
            if not ok or not ends_number(buf, t, le):
                err[0] = E_NUMBER
                err[1] = line
                err[2] = w0
                break
            if not abs(v) <= MAX_WORD_VALUE:
                err[0] = E_RANGE
                err[1] = line
                err[2] = w0
                break
        elif not value_optional:
            err[0] = E_NUMBER
            err[1] = line
            err[2] = w0
            break
        if slot >= 0:
            if have & (1 << slot):
                err[0] = E_REPEAT
                err[1] = line
                err[2] = w0
                break
            vals[slot] = v
            wstart[slot] = w0
            have |= 1 << slot
        elif n_oth < oth_s.shape[0]:
            oth_s[n_oth] = w0
            oth_e[n_oth] = t
            n_oth += 1
    return have, n_oth, comment


@njit(cache=True)
def skip_blank(buf, k, le):
    """Index of the first byte of ``buf[k:le]`` after blanks and ``( )`` comments."""
    while k < le:
        c = buf[k]
        if is_ws(c):
            k += 1
        elif c == 40:
            while k < le and buf[k] != 41:
                k += 1
            k += 1
        else:
            break
    return k


@njit(cache=True)
def skip_line_number(buf, k, le):
    """After an ``N`` line number at ``k`` (if any) and the blanks behind it; -1 when
    nothing but a comment follows."""
    c = buf[k]
    if (c == 78 or c == 110) and k + 1 < le and is_digit(buf[k + 1]):
        k += 1
        while k < le and is_digit(buf[k]):
            k += 1
        while k < le and is_ws(buf[k]):
            k += 1
        if k >= le or buf[k] == 59:
            return -1
    return k


@njit(cache=True)
def command_word(buf, k, le):
    """The command word at ``k``: (letter G=71 / M=77 or 0 if none, code or -1, subcode
    or -1, index after it)."""
    cu = upper(buf[k])
    if not ((cu == 71 or cu == 77) and k + 1 < le and is_digit(buf[k + 1])):
        return 0, -1, -1, k
    t = k + 1
    code = 0
    sub = -1
    while t < le and is_digit(buf[t]) and code < 100000:
        code = code * 10 + (np.int64(buf[t]) - 48)
        t += 1
    if t + 1 < le and buf[t] == 46 and is_digit(buf[t + 1]):
        t += 1
        sub = 0
        while t < le and is_digit(buf[t]) and sub < 100000:
            sub = sub * 10 + (np.int64(buf[t]) - 48)
            t += 1
    if ends_number(buf, t, le):
        return cu, code, sub, t
    return 0, -1, -1, k
