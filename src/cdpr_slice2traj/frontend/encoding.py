"""Is an input file text at all? UTF-16/32 and binary files named before parsing.

A G-code, path or config file is ASCII or UTF-8 text. Read as bytes, a UTF-16 file is
every other byte NUL, so a parser would see no command it knows (and call the file "no
motion"); a binary file is noise. Both are told apart here by their first bytes and the
first NUL byte, which no text file has.
"""
from __future__ import annotations

import os
import stat
import sys
import tempfile
from typing import Iterator

from ..errors import InputError

MAX_INPUT_BYTES = 1 << 31  # 2 GiB: a G-code or path file beyond it is not a print (/dev/zero)
_READ_CHUNK_BYTES = 1 << 22  # a pipe is read this much at a time

_BOMS = ((b"\xff\xfe\x00\x00", "UTF-32 text (little-endian byte order mark)"),
         (b"\x00\x00\xfe\xff", "UTF-32 text (big-endian byte order mark)"),
         (b"\xff\xfe", "UTF-16 text (little-endian byte order mark)"),
         (b"\xfe\xff", "UTF-16 text (big-endian byte order mark)"))
_MAGIC = ((b"GCDE", "binary G-code (Prusa .bgcode)"),
          (b"\x89PNG", "a PNG image"), (b"PK\x03\x04", "a zip archive"),
          (b"\x1f\x8b", "gzip-compressed data"), (b"\x89MCAP", "an MCAP file"))
_SNIFF = 4096              # bytes looked at for UTF-16 without a byte order mark


def text_encoding_problem(data: bytes, offset: int = 0, lines: int = 0) -> tuple[str, int] | None:
    """``(what the file is, 1-based line of the evidence)`` if ``data`` is not ASCII /
    UTF-8 text, else None. Checks: byte order marks of UTF-16 and UTF-32, a few binary
    formats by their magic bytes, UTF-16 without a mark (NUL at every other byte), and
    any NUL byte. ``data`` may be a block of the file after ``offset`` bytes and ``lines``
    lines (the marks and the magic bytes are then not looked for: they open a file)."""
    if offset == 0:
        for mark, what in _BOMS:
            if data.startswith(mark):
                return f"is {what}, not UTF-8; convert it (iconv -f UTF-16 -t UTF-8)", 1
        for magic, what in _MAGIC:
            if data.startswith(magic):
                return f"is {what}, not text", 1
    nul = data.find(b"\x00")
    if nul < 0:
        return None
    head = data[:_SNIFF]
    if offset == 0 and len(head) >= 4 and (head[1::2].count(0) > 0.9 * (len(head) // 2)
                                           or head[0::2].count(0) > 0.9 * ((len(head) + 1) // 2)):
        return "looks like UTF-16 text (a NUL byte every other byte), not UTF-8; convert it", 1
    return (f"is not a text file (binary data: a NUL byte at offset {offset + nul})",
            lines + data.count(b"\n", 0, nul) + 1)


def line_blocks(data: bytes, size: int) -> Iterator[bytes]:
    """``data`` in blocks of whole lines, each of about ``size`` bytes or one line."""
    i, n = 0, len(data)
    while i < n:
        j = data.find(b"\n", i + size - 1) if i + size < n else n - 1
        end = n if j < 0 else j + 1
        yield data[i:end]
        i = end


class InputLines:
    """A text input read a block of whole lines at a time, as often as asked: bytes
    already read, standard input (``"-"``: copied to a temporary file as it is read), or
    a file, opened again for each pass and refused if it is not the file the first pass
    read (``what`` names it in errors)."""

    def __init__(self, source: bytes | str, what: str):
        self.what = what
        self._spool = None
        if isinstance(source, (bytes, bytearray)):
            self.data, self.path, self.name = bytes(source), None, "<stdin>"
            return
        if str(source) == "-":
            self.data, self.path, self.name = None, None, "<stdin>"
            self._spool = _spooled_stdin(what)
            return
        self.data, self.path, self.name = None, str(source), str(source)
        with _opened(self.path, self.name, what) as fh:
            st = os.fstat(fh.fileno())
            if not stat.S_ISREG(st.st_mode):
                # a pipe or a device cannot be read twice: read once, whole, as opened
                self.data = _read_whole(fh, self.name, what)
                return
        if st.st_size > MAX_INPUT_BYTES:
            raise _too_large(self.name, what)
        self._stat = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)

    def read(self) -> bytes:
        """The whole input."""
        return self.data if self.data is not None else b"".join(self.blocks(_READ_CHUNK_BYTES))

    def blocks(self, size: int) -> Iterator[bytes]:
        """The input in blocks of whole lines, each of about ``size`` bytes or one line."""
        if self.data is not None:
            yield from line_blocks(self.data, size)
            return
        if self._spool is not None:
            self._spool.seek(0)
            yield from self._lines_of(self._spool, size)
            return
        with _opened(self.path, self.name, self.what) as fh:
            st = os.fstat(fh.fileno())
            if (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns) != self._stat:
                raise InputError(f"the {self.what} changed while it was read", file=self.name)
            yield from self._lines_of(fh, size)

    def _lines_of(self, fh, size: int) -> Iterator[bytes]:
        """The open file's blocks of whole lines, from where it is."""
        rest = b""
        try:
            while chunk := fh.read(size):
                chunk = rest + chunk
                cut = chunk.rfind(b"\n") + 1
                if cut == 0:
                    rest = chunk
                    continue
                yield chunk[:cut]
                rest = chunk[cut:]
        except OSError as exc:
            raise InputError(f"cannot read {self.what}: {exc.strerror or exc}",
                             file=self.name) from None
        if rest:
            yield rest


def _spooled_stdin(what: str):
    """Standard input copied to an anonymous temporary file (at most MAX_INPUT_BYTES), a
    chunk at a time: a pipe can be read once, the file as often as a job's passes need."""
    stream, name = _stdin(), "<stdin>"
    spool = tempfile.TemporaryFile()
    total = 0
    try:
        while chunk := stream.read(_READ_CHUNK_BYTES):
            total += len(chunk)
            if total > MAX_INPUT_BYTES:
                raise _too_large(name, what)
            spool.write(chunk)
    except OSError as exc:
        spool.close()
        raise InputError(f"cannot read {what}: {exc.strerror or exc}", file=name) from None
    except InputError:
        spool.close()
        raise
    return spool


def read_input(path, what: str) -> tuple[bytes, str]:
    """(the bytes of ``path`` (``"-"`` = standard input), its name for messages), at most
    :data:`MAX_INPUT_BYTES`; ``what`` names it in errors ("G-code", "path file")."""
    if str(path) == "-":
        return _read_whole(_stdin(), "<stdin>", what), "<stdin>"
    name = str(path)
    with _opened(path, name, what) as stream:
        return _read_whole(stream, name, what), name


def _stdin():
    """Standard input's byte stream (an InputError where it is closed)."""
    if sys.stdin is None or getattr(sys.stdin, "closed", False):
        raise InputError("standard input is closed", file="<stdin>")
    return sys.stdin.buffer


def _opened(path, name: str, what: str):
    try:
        return open(path, "rb")
    except OSError as exc:
        raise InputError(f"cannot read {what}: {exc.strerror or exc}", file=name) from None


def _read_whole(stream, name: str, what: str) -> bytes:
    """The stream's bytes (at most MAX_INPUT_BYTES, else an InputError)."""
    try:
        data = _read_at_most(stream, MAX_INPUT_BYTES)
    except OSError as exc:
        raise InputError(f"cannot read {what}: {exc.strerror or exc}", file=name) from None
    if data is None:
        raise _too_large(name, what)
    return data


def _too_large(name: str, what: str) -> InputError:
    return InputError(f"the {what} is larger than {MAX_INPUT_BYTES / 2**30:g} GiB; split it",
                      file=name)


def _read_at_most(stream, limit: int) -> bytes | None:
    """The stream's bytes, or None if it holds more than ``limit``. A single
    read(limit + 1) would allocate the whole limit first (2 GiB: refused where memory is
    not overcommitted, or the address space is limited); a file is read at its size (one
    larger than the limit not at all), a pipe a chunk at a time, and none is kept whole
    beyond the limit."""
    try:
        size = os.fstat(stream.fileno()).st_size      # 0 for a pipe
    except (AttributeError, OSError, ValueError):
        size = 0
    if size > limit:
        return None
    parts = []
    total = 0
    want = max(size + 1, _READ_CHUNK_BYTES)
    while True:
        chunk = stream.read(min(want, limit + 1 - total))
        if not chunk:
            return b"".join(parts)
        total += len(chunk)
        if total > limit:
            return None
        parts.append(chunk)
        want = _READ_CHUNK_BYTES
