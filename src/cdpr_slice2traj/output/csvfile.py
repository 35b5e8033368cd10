"""CSV output: one row per controller sample, units in the column names.

Columns, in this order: the defaults ``t_s, l1_m .. lN_m, x_m, y_m, z_m, e_mm``, then the
extra columns asked for, in the order asked:

=============  ==================================  ==========================================
name           header                              content
=============  ==================================  ==========================================
``speed``      ``speed_mps``                       end-effector speed, m/s
``tension``    ``t1_n .. tN_n``                    cable tensions, N
``feature``    ``feature``                         integer code: 0 boundary, 1 fill, 2 travel
``gcode_line`` ``gcode_line``                      G-code line of the move (0 = none)
``motor``      ``motor1_counts .. motorN_counts``  motor positions (needs motor_counts)
=============  ==================================  ==========================================

With flex compensation (``robot.line_stiffness_n``) the lengths ``l1_m ..`` are the
unstretched ones, and the ``tension`` columns are written whether asked for or not
(:func:`with_flex_columns`): the tensions are what the correction was made with, so a reader
can undo it (the stretched length is l (1 + tau / (U EA))).

Floats are written in fixed point with 9 decimals (1 nm, 1 ns), the same text as Python's
``f"{v:.9f}"`` (correctly rounded, ties to even, ``-`` kept on negative values that round to
zero); integers as integers; ``\\n`` line ends. The output is a pure function of the input:
the same samples give the same bytes. NaN and infinity are refused (:class:`OutputError`),
and so are floats of magnitude 9.2e9 or more, which the fixed-point formatter cannot hold.
Motor counts are written as integers when ``motor_counts`` has an integer dtype, else with
9 decimals like the other floats.
"""
from __future__ import annotations

import math
import sys
from concurrent.futures import ThreadPoolExecutor
from typing import BinaryIO, Iterable, NamedTuple, Sequence

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from ..errors import OutputError
from ..types import SampleBlock

CSV_DEFAULT = ("t", "l", "x", "y", "z", "e")
CSV_EXTRA = ("speed", "tension", "feature", "gcode_line", "motor")

_MAX_ABS = 9.2e9            # round(|v| * 1e9) must fit an int64
_FLOAT_WIDTH = 22           # sign, 10 integer digits, '.', 9 decimals, separator
_INT_WIDTH = 21             # sign, 19 digits (int64), separator


def resolve_columns(columns: Sequence[str] = ()) -> tuple[str, ...]:
    """The column groups written: CSV_DEFAULT, then the extra names in the order given.

    Default names in ``columns`` are accepted and ignored; an unknown or repeated name is an
    :class:`OutputError`.
    """
    extra = []
    for c in columns:
        if c in CSV_DEFAULT:
            continue
        if c not in CSV_EXTRA:
            raise OutputError(f"unknown CSV column '{c}'; choose from {', '.join(CSV_EXTRA)}")
        if c in extra:
            raise OutputError(f"CSV column '{c}' given twice")
        extra.append(c)
    return CSV_DEFAULT + tuple(extra)


def with_flex_columns(columns: Sequence[str], cfg) -> tuple[str, ...]:
    """``columns`` with ``tension`` added at the end when the config compensates flex and
    it is not asked for already."""
    columns = tuple(columns)
    if cfg.robot.line_stiffness_n is None or "tension" in columns:
        return columns
    return columns + ("tension",)


def _group_names(group: str, n_cables: int) -> list[str]:
    per_cable = {"l": ("l", "_m"), "tension": ("t", "_n"), "motor": ("motor", "_counts")}
    if group in per_cable:
        head, unit = per_cable[group]
        return [f"{head}{i}{unit}" for i in range(1, n_cables + 1)]
    return [{"t": "t_s", "x": "x_m", "y": "y_m", "z": "z_m", "e": "e_mm",
             "speed": "speed_mps", "feature": "feature", "gcode_line": "gcode_line"}[group]]


def csv_header(n_cables: int, columns: Sequence[str] = ()) -> str:
    """The header line (with its ``\\n``) for ``n_cables`` cables and the extra ``columns``."""
    if n_cables < 1:
        raise OutputError(f"need at least one cable, got {n_cables}")
    names = [n for g in resolve_columns(columns) for n in _group_names(g, n_cables)]
    return ",".join(names) + "\n"


def write_csv(stream: BinaryIO, blocks: Iterable[SampleBlock], *, n_cables: int,
              columns: Sequence[str] = ()) -> int:
    """Write the header and one row per sample of ``blocks`` to the binary ``stream``.

    Returns the number of rows written (the header not counted).
    """
    groups = resolve_columns(columns)
    stream.write(csv_header(n_cables, columns).encode())
    rows = 0
    with _Writer(stream) as writer:
        for block in blocks:
            k = len(block)
            if k == 0:
                continue
            fcols, icols, order, names = _block_columns(block, groups, n_cables)
            fvals = np.empty((k, len(fcols)), np.float64)
            for j, col in enumerate(fcols):
                fvals[:, j] = col
            ivals = np.empty((k, len(icols)), np.int64)
            for j, col in enumerate(icols):
                ivals[:, j] = col
            writer.put(_Rows(fvals, ivals, order, names, block.index))
            rows += k
    return rows


class _Rows(NamedTuple):
    """A block's values to render: floats (K, F), ints (K, I), the interleaving order
    (_block_columns), the header names, the sample indices (K,)."""

    fvals: np.ndarray
    ivals: np.ndarray
    order: np.ndarray
    names: list
    index: np.ndarray


class _Writer:
    """Renders and writes each block in a thread of its own while the caller makes the
    next one (the formatter releases the GIL): where the planner's workers leave a core
    free, the text costs no wall time. Blocks are written in order, one at a time; an
    error in one (a value the formatter refuses, a failed write) is raised at the next
    ``put`` or at the end, and nothing after it is written."""

    def __init__(self, stream: BinaryIO):
        self._stream = stream
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="csv-writer")
        self._buf = np.empty(0, np.uint8)
        self._pending = None

    def put(self, rows: _Rows) -> None:
        self._wait()                # the last block is written: its buffer is free
        need = len(rows.index) * (rows.fvals.shape[1] * _FLOAT_WIDTH
                                  + rows.ivals.shape[1] * _INT_WIDTH)
        if len(self._buf) < need:
            self._buf = np.empty(need, np.uint8)
        self._pending = self._pool.submit(_render_and_write, self._stream, self._buf, rows)

    def _wait(self) -> None:
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def __enter__(self) -> "_Writer":
        return self

    def __exit__(self, etype, exc, tb) -> None:
        # on the caller's error (a planning error, Ctrl-C) that error is the one raised;
        # either way the block in hand is written whole before this returns, so nothing
        # writes to an output the caller then removes
        try:
            if etype is None:
                self._wait()
        finally:
            self._pool.shutdown(wait=True)


def _render_and_write(stream: BinaryIO, buf: np.ndarray, rows: _Rows) -> None:
    n = _render(rows.fvals, rows.ivals, rows.order, buf)
    if n < 0:
        row, col = divmod(-n - 1, len(rows.order))
        v = rows.fvals[row, rows.order[col]]
        why = "not a finite number" if not math.isfinite(v) else "too large for the CSV writer"
        raise OutputError(f"{rows.names[col]} = {v!r} is {why}",
                          where=f"sample {int(rows.index[row])}")
    stream.write(buf[:n].data)


# the groups of one column: (SampleBlock attribute, written as an integer)
_ONE_COLUMN = {"t": ("t_s", False), "e": ("e_mm", False), "speed": ("speed_mps", False),
               "feature": ("feature", True), "gcode_line": ("gcode_line", True)}


def _block_columns(block: SampleBlock, groups: tuple[str, ...], n_cables: int):
    """Split the block's columns into float and int sources, with the interleaving order
    (code j >= 0: float column j; code -j-1: int column j) and the header names."""
    for attr in ("length_m", "tension_n"):
        a = getattr(block, attr)
        if a.ndim != 2 or a.shape[1] != n_cables:
            raise OutputError(f"SampleBlock.{attr} has shape {a.shape}, expected (K, {n_cables})")
    fcols, icols, order, names = [], [], [], []

    def put(name, col, is_int):
        target = icols if is_int else fcols
        order.append(-len(target) - 1 if is_int else len(target))
        target.append(col)
        names.append(name)

    for g in groups:
        gnames = _group_names(g, n_cables)
        if g in _ONE_COLUMN:
            attr, is_int = _ONE_COLUMN[g]
            put(gnames[0], getattr(block, attr), is_int)
        elif g in ("l", "tension"):
            arr = block.length_m if g == "l" else block.tension_n
            for i, name in enumerate(gnames):
                put(name, arr[:, i], False)
        elif g in ("x", "y", "z"):
            put(gnames[0], block.position_m[:, "xyz".index(g)], False)
        elif g == "motor":
            mc = block.motor_counts
            if mc is None:
                raise OutputError("CSV column 'motor' needs motor positions, and this "
                                  "trajectory has none")
            if mc.ndim != 2 or mc.shape[1] != n_cables:
                raise OutputError(f"SampleBlock.motor_counts has shape {mc.shape}, "
                                  f"expected (K, {n_cables})")
            is_int = np.issubdtype(mc.dtype, np.integer)
            for i, name in enumerate(gnames):
                put(name, mc[:, i], is_int)
    return fcols, icols, np.array(order, np.int64), names


# ---------------------------------------------------------------------------------------
# The formatter. ``_scaled`` returns round-half-even(|v| * 1e9) computed exactly: the
# product is split into its rounded value p and exact error err (Dekker's two-product; 1e9
# has only 21 significant bits, so one split suffices), and the rounding decision looks at
# the fraction of p and, only at a tie, at the sign of err.

@njit(cache=True, inline="always")
def _scaled(a: float) -> int:
    p = a * 1e9
    big = a * 134217729.0            # Veltkamp split of a into 26 + 27 bits
    hi = big - (big - a)
    lo = a - hi
    err = (hi * 1e9 - p) + lo * 1e9  # a * 1e9 == p + err exactly
    fl = math.floor(p)
    frac = p - fl
    n = np.int64(fl)
    if frac == 0.0:                  # p is an integer (always so above 2**52): round err
        ef = math.floor(err)
        er = err - ef
        n += np.int64(ef)
        if er > 0.5 or (er == 0.5 and (n & 1) == 1):
            n += 1
        return n
    # without branches: a fraction above or below one half is as good as random, and a
    # branch on it mispredicts every other value
    up = (frac > 0.5) | ((frac == 0.5) & ((err > 0.0) | ((err == 0.0) & ((n & 1) == 1))))
    return n + np.int64(up)


@njit(cache=True, inline="always")
def _put_pair(out, pos: int, p) -> None:
    """The two digits of the uint32 0 <= p < 100 at out[pos], out[pos + 1]."""
    t = (p * np.uint32(205)) >> np.uint32(11)          # p // 10 for p < 1029
    out[pos] = np.uint8(48) + np.uint8(t)
    out[pos + 1] = np.uint8(48) + np.uint8(p - np.uint32(10) * t)


@njit(cache=True, inline="always")
def _put_uint(out, pos: int, u) -> int:
    """Write the decimal digits of the int64 u >= 0 at out[pos]; return the new pos."""
    # the digit count by comparisons (a chain of divisions is slower), then two digits a step
    nd = 1
    p10 = 10
    while u >= p10:
        nd += 1
        if nd == 19:
            break
        p10 *= 10
    i = pos + nd
    while u >= 100:
        q = u // 100
        _put_pair(out, i - 2, np.uint32(u - 100 * q))
        u = q
        i -= 2
    if u >= 10:
        _put_pair(out, i - 2, np.uint32(u))
    else:
        out[i - 1] = np.uint8(48) + np.uint8(u)
    return pos + nd


@intrinsic
def _store8(typingctx, out, pos, word):
    """Store the uint64 ``word`` at byte ``pos`` of the uint8 array ``out``, its least
    significant byte first (one unaligned store in place of eight)."""
    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        ptr = builder.bitcast(builder.gep(ary.data, [args[1]]), ir.IntType(64).as_pointer())
        value = builder.bswap(args[2]) if sys.byteorder == "big" else args[2]
        builder.store(value, ptr, align=1)
        return context.get_dummy_value()
    return types.void(out, types.int64, types.uint64), codegen


@njit(cache=True, inline="always")
def _put_fraction(out, pos: int, f) -> None:
    """The 9 digits of the int64 0 <= f < 10**9, zero-padded, at out[pos]: the first alone,
    the other eight in one 64-bit word, a byte per digit (their two 4-digit halves split
    into 2-digit lanes, then 1-digit ones, each by a multiply and shift that divides
    exactly below 10**4 and 10**2)."""
    d = f // 100000000
    out[pos] = np.uint8(48) + np.uint8(d)
    x = np.uint64(f - d * 100000000)
    hi = x // np.uint64(10000)
    v = hi | ((x - hi * np.uint64(10000)) << np.uint64(32))
    q = ((v * np.uint64(10486)) >> np.uint64(20)) & np.uint64(0x0000007F0000007F)
    v = q | ((v - q * np.uint64(100)) << np.uint64(16))
    t = ((v * np.uint64(103)) >> np.uint64(10)) & np.uint64(0x000F000F000F000F)
    v = t | ((v - t * np.uint64(10)) << np.uint64(8))
    _store8(out, pos + 1, v + np.uint64(0x3030303030303030))


@njit(cache=True, nogil=True)
def _render(fvals, ivals, order, out) -> int:
    """Render rows into ``out``; return the byte count, or -1 - (row * ncols + col) at the
    first float that is not finite or too large."""
    k = fvals.shape[0]
    nc = order.shape[0]
    pos = 0
    for r in range(k):
        for c in range(nc):
            code = order[c]
            if code >= 0:
                v = fvals[r, code]
                if not (abs(v) < _MAX_ABS):         # also catches NaN
                    return -1 - (r * nc + c)
                # '-' on a negative value or -0.0, kept without a branch (x, y, z change
                # sign as often as not)
                out[pos] = 45
                pos += np.int64(math.copysign(1.0, v) < 0.0)
                n = _scaled(abs(v))
                ip = n // 1000000000
                if ip < 10:                         # most values: one digit, no loop
                    out[pos] = np.uint8(48) + np.uint8(ip)
                    pos += 1
                else:
                    pos = _put_uint(out, pos, ip)
                out[pos] = 46                       # '.'
                _put_fraction(out, pos + 1, n - ip * 1000000000)
                pos += 10
            else:
                x = ivals[r, -code - 1]
                if x < 0:
                    out[pos] = 45
                    pos += 1
                    if x == -9223372036854775808:         # -x overflows: 9223372036854775808
                        pos = _put_uint(out, pos, np.int64(922337203685477580))
                        out[pos] = 56
                        pos += 1
                    else:
                        pos = _put_uint(out, pos, -x)
                else:
                    pos = _put_uint(out, pos, x)
            out[pos] = 10 if c == nc - 1 else 44    # '\n' or ','
            pos += 1
    return pos
