"""The MCAP records around the messages: header, schemas, channels, metadata, chunks
(zstd, CRC-32 of the uncompressed data) with their message indexes, and the summary.

Chunks are compressed on worker threads; the bytes written do not depend on the number of
threads. Memory does not depend on the length of the trajectory: only per-chunk index
entries (a few dozen bytes per MiB) are kept for the summary.
"""
from __future__ import annotations

import struct
import threading
import zlib
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from typing import BinaryIO

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, ChunkIndex, DataEnd, Footer, Header, Metadata,
                          MetadataIndex, Schema, Statistics, SummaryOffset)
from mcap.writer import MCAP0_MAGIC

from .schema import LIBRARY


class ChunkWriter:
    """MCAP data section writer: chunks of whole sample groups, their message indexes,
    and the summary. Byte offsets are counted here, so the stream need not be seekable."""

    def __init__(self, stream: BinaryIO, chunk_size: int, level: int, threads: int):
        self.stream = stream
        self.offset = 0
        self.chunk_size = chunk_size
        self.schemas: list[Schema] = []
        self.channels: list[Channel] = []
        self.chunk_indexes: list[ChunkIndex] = []
        self.metadata_indexes: list[MetadataIndex] = []
        self.counts: dict[int, int] = {}
        self.t_min: int | None = None
        self.t_max = 0
        # the chunk being filled: byte pieces, and per channel lists of (time, offset) arrays
        self.pieces: list = []
        self.size = 0
        self.entries: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        self.level = level
        self.local = threading.local()          # a compressor per thread
        self.threads = threads
        self.pool = ThreadPoolExecutor(threads) if threads else None
        self.queue: deque = deque()

    def write(self, data) -> None:
        self.stream.write(data)
        self.offset += len(data)

    def write_record(self, record) -> tuple[int, int]:
        """Write one non-chunk record; return its offset and length."""
        rb = RecordBuilder()
        record.write(rb)
        start = self.offset
        self.write(rb.end())
        return start, self.offset - start

    def start(self, profile: str = "") -> None:
        self.write(MCAP0_MAGIC)
        self.write_record(Header(profile=profile, library=LIBRARY))

    def schema(self, name: str, data: bytes) -> int:
        s = Schema(id=len(self.schemas) + 1, name=name, encoding="protobuf", data=data)
        self.schemas.append(s)
        self.write_record(s)
        return s.id

    def channel(self, topic: str, schema_id: int) -> int:
        c = Channel(id=len(self.channels) + 1, topic=topic, message_encoding="protobuf",
                    schema_id=schema_id, metadata={})
        self.channels.append(c)
        self.write_record(c)
        self.counts[c.id] = 0
        return c.id

    def metadata(self, name: str, data: dict[str, str]) -> None:
        offset, length = self.write_record(Metadata(name=name, metadata=data))
        self.metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    def add_block(self, data: memoryview, group_end: np.ndarray,
                  entries: dict[int, tuple[np.ndarray, np.ndarray]]) -> None:
        """Append a block's records. data: the bytes, made of groups (a sample's records)
        ending at ``group_end`` (increasing). entries: per channel (log times, offsets in
        ``data``), offsets increasing. Chunks are cut after the group that takes the chunk
        past ``chunk_size`` (as the ``mcap`` writer does after a message)."""
        for ch, (times, _) in entries.items():
            if len(times):
                self.counts[ch] += len(times)
                lo, hi = int(times.min()), int(times.max())
                self.t_min = lo if self.t_min is None else min(self.t_min, lo)
                self.t_max = max(self.t_max, hi)
        mv = memoryview(data)
        total = len(data)
        c = 0
        while c < total:
            i = int(np.searchsorted(group_end, c + self.chunk_size - self.size, side="right"))
            e = total if i >= len(group_end) else int(group_end[i])
            self._take(mv, c, e, entries)
            c = e
            if i < len(group_end):
                self._end_chunk()
        if self.pieces:
            # the chunk goes on in the next block: its piece of this one is copied, so the
            # block's bytes are not held until then
            self.pieces[-1] = bytes(self.pieces[-1])

    def _take(self, mv: memoryview, c: int, e: int, entries) -> None:
        self.pieces.append(mv[c:e])
        for ch, (times, offs) in entries.items():
            a, b = np.searchsorted(offs, [c, e])
            if b > a:
                self.entries.setdefault(ch, []).append(
                    (times[a:b], (offs[a:b] + (self.size - c)).astype(np.uint64)))
        self.size += e - c

    def _end_chunk(self) -> None:
        if not self.size:
            return
        data = b"".join(self.pieces)
        entries = {ch: (np.concatenate([t for t, _ in v]), np.concatenate([o for _, o in v]))
                   for ch, v in sorted(self.entries.items())}
        self.pieces, self.size, self.entries = [], 0, {}
        if self.pool is None:
            self._write_chunk(data, self._compress(data), entries)
            return
        self.queue.append((data, self.pool.submit(self._compress, data), entries))
        while len(self.queue) > self.threads + 1:
            self._write_chunk(*self._pop())

    def _pop(self):
        data, fut, entries = self.queue.popleft()
        return data, fut.result(), entries

    def _write_chunk(self, data: bytes, packed: tuple[bytes, int], entries) -> None:
        compressed, crc = packed
        t_lo = min(int(t.min()) for t, _ in entries.values())
        t_hi = max(int(t.max()) for t, _ in entries.values())
        comp = b"zstd"
        body = 8 + 8 + 8 + 4 + 4 + len(comp) + 8 + len(compressed)
        start = self.offset
        self.write(struct.pack("<BQQQQI", Opcode.CHUNK, body, t_lo, t_hi, len(data), crc)
                   + struct.pack("<I", len(comp)) + comp + struct.pack("<Q", len(compressed)))
        self.write(compressed)
        chunk_length = self.offset - start
        index_start = self.offset
        offsets = {}
        for ch, (times, offs) in entries.items():
            pairs = np.empty((len(times), 2), "<u8")
            pairs[:, 0] = times
            pairs[:, 1] = offs
            offsets[ch] = self.offset
            self.write(struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 6 + pairs.nbytes, ch,
                                   pairs.nbytes))
            self.write(pairs.tobytes())
        self.chunk_indexes.append(ChunkIndex(
            message_start_time=t_lo, message_end_time=t_hi, chunk_start_offset=start,
            chunk_length=chunk_length, message_index_offsets=offsets,
            message_index_length=self.offset - index_start, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(data)))

    def finish(self) -> None:
        self._end_chunk()
        while self.queue:
            self._write_chunk(*self._pop())
        if self.pool is not None:
            self.pool.shutdown()
        self.write_record(DataEnd(data_section_crc=0))
        summary_start = self.offset
        rb = RecordBuilder()
        groups = []

        def group(opcode, records):
            if not records:
                return
            g0 = rb.count
            for r in records:
                r.write(rb)
            groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + g0,
                                        group_length=rb.count - g0))

        group(Opcode.SCHEMA, self.schemas)
        group(Opcode.CHANNEL, self.channels)
        group(Opcode.STATISTICS, [Statistics(
            message_count=sum(self.counts.values()), schema_count=len(self.schemas),
            channel_count=len(self.channels), attachment_count=0,
            metadata_count=len(self.metadata_indexes), chunk_count=len(self.chunk_indexes),
            message_start_time=self.t_min or 0, message_end_time=self.t_max,
            channel_message_counts={ch: n for ch, n in self.counts.items() if n})])
        group(Opcode.CHUNK_INDEX, self.chunk_indexes)
        group(Opcode.METADATA_INDEX, self.metadata_indexes)
        offsets_start = summary_start + rb.count
        for g in groups:
            g.write(rb)
        summary = rb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offsets_start), crc)
        self.write(summary)
        self.write_record(Footer(summary_start=summary_start, summary_offset_start=offsets_start,
                                 summary_crc=crc))
        self.write(MCAP0_MAGIC)

    def _compress(self, data: bytes) -> tuple[bytes, int]:
        c = getattr(self.local, "zstd", None)
        if c is None:
            c = self.local.zstd = zstandard.ZstdCompressor(level=self.level)
        return c.compress(data), zlib.crc32(data)

    def abort(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)
