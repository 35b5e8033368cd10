"""The MCAP reader of ``cdpr-plan check``, written from the MCAP specification: records,
chunks (zstd, lz4 or none) and the protobuf wire format of ``cdpr.TrajectorySample`` are
parsed here, so that a bug in the writers or in the ``mcap`` package cannot hide itself.

A file is whole or it is refused: the end magic, the footer, the summary section's record
structure and its CRC are verified before any sample is read, the data section's CRC (when
the writer gave one) and every chunk's CRC as they are read, and the message count of the
statistics record (when there is one) at the end. A file with its end cut off fails here.
"""
from __future__ import annotations

import os
import zlib
from typing import Iterator

import numba
import numpy as np

from ..errors import InputError
from .block import Block, open_input

TOPIC = "/cdpr/trajectory"
SCHEMA_NAME = "cdpr.TrajectorySample"
MCAP_BATCH = 1 << 16         # messages decoded per block

_MAGIC = b"\x89MCAP0\r\n"
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 2, 3, 4, 5, 6
_OP_STATISTICS, _OP_METADATA, _OP_DATA_END = 11, 12, 15
_FOOTER_LEN = 9 + 20                          # opcode, length, 2 x u64, u32


@numba.njit(cache=True, nogil=True, inline="always")
def _varint(buf, i, end):
    """A protobuf varint at buf[i]: (value, next i, ok)."""
    v = 0
    shift = 0
    while True:
        if i >= end or shift > 63:
            return 0, i, False
        b = buf[i]
        i += 1
        v |= (np.int64(b) & 0x7F) << shift
        shift += 7
        if b < 0x80:
            return v, i, True


@numba.njit(cache=True, nogil=True)
def _decode_samples(buf, starts, ends, ncab, t_out, l_out, g_out, f_out, nf_out):
    """Decode protobuf ``cdpr.TrajectorySample`` messages buf[starts[m]:ends[m]], only the
    fields t (1, double), cable_length (2), cable_tension (3; both packed or not) and
    gcode_line (8, fixed32); absent fields are proto3 defaults (0). nf_out[m]: the number
    of tensions message m carries (0: none).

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
        nf = 0
        gl = 0
        while i < end:
            key, i, ok = _varint(buf, i, end)
            if not ok:
                return m, 1, 0
            fno = key >> 3
            wt = key & 7
            if wt == 1:                                   # 64-bit
                if i + 8 > end:
                    return m, 1, 0
                if fno == 1 or fno == 2 or fno == 3:
                    for q in range(8):
                        tmp[q] = buf[i + q]
                    if fno == 1:
                        t = ftmp[0]
                    elif fno == 2:
                        if nl < ncab:
                            l_out[nl, m] = ftmp[0]
                        nl += 1
                    else:
                        if nf < ncab:
                            f_out[nf, m] = ftmp[0]
                        nf += 1
                i += 8
            elif wt == 2:                                 # length-delimited
                ln, i, ok = _varint(buf, i, end)
                if not ok or i + ln > end:
                    return m, 1, 0
                if fno == 2 or fno == 3:
                    if ln % 8:
                        return m, 1, 0
                    for s in range(ln // 8):
                        for q in range(8):
                            tmp[q] = buf[i + 8 * s + q]
                        if fno == 2:
                            if nl < ncab:
                                l_out[nl, m] = ftmp[0]
                            nl += 1
                        else:
                            if nf < ncab:
                                f_out[nf, m] = ftmp[0]
                            nf += 1
                i += ln
            elif wt == 0:                                 # varint
                _, i, ok = _varint(buf, i, end)
                if not ok:
                    return m, 1, 0
            elif wt == 5:                                 # 32-bit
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
        nf_out[m] = nf
    return nmsg, 0, 0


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


def _u64(b: bytes, o: int) -> int:
    return int.from_bytes(b[o:o + 8], "little")


def _string(b: bytes, o: int) -> tuple[str, int]:
    n = _u32(b, o)
    return b[o + 4:o + 4 + n].decode("utf-8", errors="replace"), o + 4 + n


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


def _records(buf: np.ndarray):
    """(opcodes, starts, ends) of the records that fill ``buf``; None if they do not."""
    cap = len(buf) // 9 + 1
    ops = np.empty(cap, dtype=np.uint8)
    starts = np.empty(cap, dtype=np.int64)
    ends = np.empty(cap, dtype=np.int64)
    n, trunc = _scan_records(buf, ops, starts, ends)
    return None if trunc else (ops[:n], starts[:n], ends[:n])


def _decompress(comp: str, data: bytes, usize: int) -> bytes:
    if comp == "zstd":
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
    if comp == "lz4":
        import lz4.frame
        return lz4.frame.decompress(data)
    return data


class _Reader:
    """One pass over an MCAP file: schemas and channels as they come, the samples of the
    channels on ``TOPIC`` collected into blocks of about ``batch`` messages."""

    def __init__(self, path: str, n_cables: int, info: dict):
        self.path = path
        self.n_cables = n_cables
        self.info = info
        self.schemas: dict[int, tuple[str, str]] = {}
        self.ours: set[int] = set()
        self.parts: list[tuple] = []     # (t, L, gcode_line, log_time, tensions or None)
        self.have = 0                # samples in parts
        self.first = 0               # samples already handed out
        self.n_messages = 0          # message records on any channel
        self.base: tuple[int, float, bool] | None = None   # first log_time, its t, no t fields

    def bad(self, msg: str) -> InputError:
        return InputError(f"not a valid MCAP file: {msg}", file=self.path)

    # -- records ---------------------------------------------------------------------------
    def meta_record(self, op: int, c: bytes):
        """A schema or channel record: remember schemas, find the channels of TOPIC."""
        if op == _OP_SCHEMA:
            name, o = _string(c, 2)
            enc, _ = _string(c, o)
            self.schemas[_u16(c, 0)] = (name, enc)
            return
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

    def run(self, buf: np.ndarray, raw: bytes):
        """All records of buf (a chunk's content or loose top-level records), in order."""
        recs = _records(buf)
        if recs is None:
            raise self.bad("truncated record inside a chunk")
        ops, starts, ends = recs
        lo = 0                                   # messages between metadata records
        for m in np.flatnonzero((ops == _OP_SCHEMA) | (ops == _OP_CHANNEL)):
            self.decode(buf, ops[lo:m], starts[lo:m], ends[lo:m])
            self.meta_record(int(ops[m]), raw[starts[m]:ends[m]])
            lo = m + 1
        self.decode(buf, ops[lo:], starts[lo:], ends[lo:])

    def decode(self, buf: np.ndarray, ops, starts, ends):
        """The samples of the message records among (ops, starts, ends) of buf."""
        msg = ops == _OP_MESSAGE
        s, e = starts[msg], ends[msg]
        self.n_messages += len(s)
        if not len(s):
            return
        if np.any(e - s < 22):
            raise self.bad("message record too short")
        cid = buf[s].astype(np.int64) | (buf[s + 1].astype(np.int64) << 8)
        mine = np.isin(cid, np.fromiter(self.ours, dtype=np.int64, count=len(self.ours)))
        s, e = s[mine], e[mine]
        if not len(s):
            return
        lt = np.zeros(len(s), dtype=np.uint64)
        for q in range(8):
            lt |= buf[s + 6 + q].astype(np.uint64) << np.uint64(8 * q)
        n = len(s)
        t, L, g = np.empty(n), np.empty((self.n_cables, n)), np.empty(n, dtype=np.int64)
        F, nf = np.empty((self.n_cables, n)), np.empty(n, dtype=np.int64)
        done, status, val = _decode_samples(buf, s + 22, e, self.n_cables, t, L, g, F, nf)
        k = self.first + self.have + done
        if status == 1:
            raise InputError(f"message {k} on {TOPIC} is not a valid {SCHEMA_NAME}", file=self.path)
        if status == 2:
            raise InputError(f"message {k} on {TOPIC} has {val} cable lengths, the config "
                             f"has {self.n_cables} cables", file=self.path)
        odd = np.flatnonzero(nf != nf[0]) if nf[0] in (0, self.n_cables) else [0]
        if len(odd):
            r = int(odd[0])
            raise InputError(f"message {self.first + self.have + r} on {TOPIC} has {int(nf[r])} "
                             f"cable tensions, expected none or {self.n_cables} like the others",
                             file=self.path)
        self.parts.append((t, L, g, lt.astype(np.int64), F if nf[0] else None))
        self.have += n

    def chunk(self, c: bytes):
        if len(c) < 40:
            raise self.bad("truncated chunk")
        usize = _u64(c, 16)
        crc = _u32(c, 24)
        comp, o = _string(c, 28)
        data = c[o + 8:o + 8 + _u64(c, o)]
        if comp not in ("", "zstd", "lz4"):
            raise self.bad(f"unsupported chunk compression {comp!r}")
        try:
            data = _decompress(comp, data, usize)
        except Exception as exc:          # zstd / lz4 errors
            raise self.bad(f"cannot decompress a chunk: {exc}") from None
        if crc and zlib.crc32(data) != crc:
            raise self.bad("chunk CRC mismatch (corrupted file)")
        self.run(np.frombuffer(data, dtype=np.uint8), data)

    # -- samples ---------------------------------------------------------------------------
    def flush(self) -> Block:
        """The collected samples as one block, timed from the first message."""
        t = np.concatenate([p[0] for p in self.parts])
        L = np.concatenate([p[1] for p in self.parts], axis=1)
        g = np.concatenate([p[2] for p in self.parts])
        lt = np.concatenate([p[3] for p in self.parts])
        has_f = {p[4] is not None for p in self.parts}
        if len(has_f) > 1:
            raise InputError(f"some messages on {TOPIC} carry cable tensions and some do not "
                             f"(near message {self.first})", file=self.path)
        F = np.concatenate([p[4] for p in self.parts], axis=1) if has_f == {True} else None
        self.parts.clear()
        if self.base is None:
            self._set_base(t, lt)
        lt0, t0, no_t = self.base
        # The time base is the first message: sample k is at (log_time_k - log_time_0) ns,
        # exact integers whatever the start time (a recording may start at the epoch). The
        # t field must tell the same time, counted from the first message's t.
        rel = lt - lt0
        if not no_t:
            off = np.flatnonzero(np.abs(rel - np.round((t - t0) * 1e9)) > 1000)
            if len(off):
                k = int(off[0])
                raise InputError(f"message {self.first + k}: log_time {lt[k]} ns disagrees with "
                                 f"t = {t[k]:.9f} s (first message: log_time {lt0} ns, "
                                 f"t = {t0:.9f} s)", file=self.path)
        t = rel * 1e-9 if (no_t or t0 != 0.0) else t
        blk = Block(t, L, g, self.first, tensions=F)
        self.first += len(t)
        self.have = 0
        return blk

    def _set_base(self, t, lt):
        # a writer that leaves t out (proto3 default 0): log_time is the only clock
        no_t = len(t) > 1 and not np.any(t) and bool(np.any(lt != lt[0]))
        self.base = (int(lt[0]), float(t[0]), no_t)
        if no_t:
            self.info.setdefault("notes", []).append(
                "the messages carry no t field: sample times are their log_time")
        elif t[0] != 0.0:
            self.info.setdefault("notes", []).append(
                f"times are relative to the first message (its log_time {int(lt[0])} ns, "
                f"t = {float(t[0]):.9f} s)")


def _summary(fh, size: int, bad) -> tuple[int, int | None]:
    """Verify the end of the file: end magic, footer, summary records and CRC.

    Returns (where the summary section or else the footer starts, the statistics record's
    message count or None).
    """
    if size < 8 + _FOOTER_LEN + 8:
        raise bad("truncated (too short for a footer and the end magic)")
    fh.seek(size - 8 - _FOOTER_LEN)
    tail = fh.read(8 + _FOOTER_LEN)
    if tail[-8:] != _MAGIC:
        raise bad("truncated (no end magic: the file is incomplete)")
    foot = tail[:_FOOTER_LEN]
    if foot[0] != _OP_FOOTER or _u64(foot, 1) != 20:
        raise bad("truncated (no footer record before the end magic)")
    footer_at = size - 8 - _FOOTER_LEN
    summary_start, offsets_start, crc = _u64(foot, 9), _u64(foot, 17), _u32(foot, 25)
    if summary_start == 0:
        return footer_at, None
    if not 8 <= summary_start <= footer_at or not (offsets_start == 0
                                                   or summary_start <= offsets_start <= footer_at):
        raise bad("the footer points outside the file")
    fh.seek(summary_start)
    data = fh.read(footer_at - summary_start)
    if crc and zlib.crc32(foot[:25], zlib.crc32(data)) != crc:
        raise bad("summary CRC mismatch (corrupted or truncated file)")
    recs = _records(np.frombuffer(data, dtype=np.uint8))
    if recs is None:
        raise bad("truncated record in the summary section")
    ops, starts, _ = recs
    stats = np.flatnonzero(ops == _OP_STATISTICS)
    count = _u64(data, int(starts[stats[0]])) if len(stats) else None
    return summary_start, count


def mcap_blocks(path: str, n_cables: int, batch: int = MCAP_BATCH,
                info: dict | None = None) -> Iterator[Block]:
    """Stream the samples of an MCAP file in file order.

    Metadata records met on the way are put in ``info["metadata"]`` (name -> dict), notes on
    the time base in ``info["notes"]``.
    """
    info = {} if info is None else info
    info.setdefault("metadata", {})
    rd = _Reader(path, n_cables, info)
    with open_input(path) as fh:
        if fh.read(8) != _MAGIC:
            raise rd.bad("no MCAP magic at the start")
        size = os.fstat(fh.fileno()).st_size
        data_end, count = _summary(fh, size, rd.bad)
        fh.seek(8)
        crc = zlib.crc32(_MAGIC)
        while True:
            head = fh.read(9)
            if len(head) < 9:
                raise rd.bad("truncated (no data-end record: the file is incomplete)")
            op, ln = head[0], _u64(head, 1)
            if fh.tell() + ln > data_end:
                raise rd.bad("truncated record (the file is incomplete)")
            c = fh.read(ln)
            if op == _OP_DATA_END:
                _data_end(rd, c, crc, fh.tell(), data_end)
                break
            crc = zlib.crc32(c, zlib.crc32(head, crc))
            if op == _OP_CHUNK:
                rd.chunk(c)
            elif op == _OP_METADATA:
                try:
                    name, md = _metadata_record(c)
                except (IndexError, ValueError):
                    raise rd.bad("malformed metadata record") from None
                info["metadata"][name] = md
            elif op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
                rec = head + c
                rd.run(np.frombuffer(rec, dtype=np.uint8), rec)
            elif op == _OP_FOOTER:
                raise rd.bad("footer before the data-end record")
            if rd.have >= batch:
                yield rd.flush()
        if count is not None and count != rd.n_messages:
            raise rd.bad(f"the statistics record counts {count} messages, the file has "
                         f"{rd.n_messages}")
        if rd.parts:
            yield rd.flush()


def _data_end(rd: _Reader, c: bytes, crc: int, at: int, data_end: int):
    """The data-end record: its CRC of the data section, and the summary right after it."""
    want = _u32(c, 0) if len(c) >= 4 else 0
    if want and (crc & 0xFFFFFFFF) != want:
        raise rd.bad("data section CRC mismatch (corrupted file)")
    if at != data_end:
        raise rd.bad("records between the data-end record and the summary")

