"""MCAP output for Foxglove: the full-rate trajectory plus lower-rate 3D topics.

Topics (all protobuf, one time base; see shared/research/output-formats.md):

==========================  ==========================  =====================================
topic                       schema                      rate
==========================  ==========================  =====================================
``/cdpr/trajectory``        ``cdpr.TrajectorySample``   every sample (``cdpr.proto``)
``/cdpr/end_effector/pose`` ``foxglove.PoseInFrame``    ``viz_rate_hz`` (frame ``world``)
``/tf``                     ``foxglove.FrameTransforms`` world->anchor_i once at the first
                                                        sample, world->end_effector at
                                                        ``viz_rate_hz``
``/cdpr/cables/markers``    ``foxglove.SceneUpdate``    ``marker_rate_hz``: entity ``cables``,
                                                        a LINE_LIST anchor -> effector
``/cdpr/path``              ``foxglove.SceneUpdate``    one entity ``path/<id>`` per
                                                        :class:`PathMarker`, at its start
``/cdpr/events``            ``foxglove.Log``            one per :class:`EventMarker`
==========================  ==========================  =====================================

Sample k is logged at ``start_time_ns + round(k * 1e9 / rate_hz)`` (integer arithmetic,
ties to even) as log time, publish time and every in-message timestamp. The low rates are
decimations: every ``round(rate_hz / viz_rate_hz)``-th sample counted from sample 0.
Frame ``world`` is the robot frame (z down). A metadata record ``cdpr`` carries the caller's
dictionary.

Speed: ``/cdpr/trajectory`` is the bulk of the file, so its records (MCAP Message records
holding a fixed-length protobuf encoding, every field always present) are built for a whole
block with one numpy structured array, and this module writes the chunks, message indexes
and summary itself, using the record classes of the ``mcap`` package for everything but
the hot path. The periodic 3D messages (effector /tf, pose, cables) are protobuf-serialized
once as templates and stamped per sample by a numba kernel, which also interleaves all
records in time order (the output is byte-identical to the protobuf classes' own, a test
checks); paths, events and the static transforms use the protobuf classes. Chunks are
1 MiB uncompressed, zstd level 3 (as the ``mcap`` writer), compressed on worker threads.
Memory does not depend on the length of the trajectory: blocks are streamed, and only
per-chunk index entries (a few dozen bytes per MiB) are kept for the summary.
"""
from __future__ import annotations

import struct
import threading
import zlib
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from fractions import Fraction
from functools import lru_cache
from typing import BinaryIO, Iterable, NamedTuple

import numpy as np
import zstandard
from numba import njit
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf import Vector3_pb2
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, ChunkIndex, DataEnd, Footer, Header, Metadata,
                          MetadataIndex, Schema, Statistics, SummaryOffset)
from mcap.writer import MCAP0_MAGIC

from .. import __version__
from ..errors import OutputError
from ..types import FEATURE_NAMES, SampleBlock

TOPIC_TRAJECTORY = "/cdpr/trajectory"
TOPIC_POSE = "/cdpr/end_effector/pose"
TOPIC_TF = "/tf"
TOPIC_CABLES = "/cdpr/cables/markers"
TOPIC_PATH = "/cdpr/path"
TOPIC_EVENTS = "/cdpr/events"
TOPICS = (TOPIC_TRAJECTORY, TOPIC_POSE, TOPIC_TF, TOPIC_CABLES, TOPIC_PATH, TOPIC_EVENTS)

FRAME_WORLD = "world"
FRAME_EFFECTOR = "end_effector"
LIBRARY = f"cdpr-plan/{__version__}"

# RGBA per feature code (boundary, fill, travel), and of the cables.
FEATURE_COLORS = ((0.90, 0.30, 0.20, 1.0), (0.20, 0.55, 0.95, 1.0), (0.60, 0.60, 0.60, 0.5))
CABLE_COLOR = (1.0, 0.85, 0.20, 1.0)


# ------------------------------------------------------------------ the protobuf schema

def _trajectory_file_descriptor() -> descriptor_pb2.FileDescriptorProto:
    """``cdpr.proto`` as a descriptor (kept in step with the .proto file by a test)."""
    F = descriptor_pb2.FieldDescriptorProto
    fdp = descriptor_pb2.FileDescriptorProto(name="cdpr.proto", package="cdpr",
                                             syntax="proto3",
                                             dependency=["foxglove/Vector3.proto"])
    enum = fdp.enum_type.add(name="Feature")
    for i, name in enumerate(("FEATURE_UNSPECIFIED", "BOUNDARY", "FILL", "TRAVEL")):
        enum.value.add(name=name, number=i)
    msg = fdp.message_type.add(name="TrajectorySample")
    opt, rep = F.LABEL_OPTIONAL, F.LABEL_REPEATED
    for name, number, label, typ, type_name in (
            ("t", 1, opt, F.TYPE_DOUBLE, None),
            ("cable_length", 2, rep, F.TYPE_DOUBLE, None),
            ("cable_tension", 3, rep, F.TYPE_DOUBLE, None),
            ("position", 4, opt, F.TYPE_MESSAGE, ".foxglove.Vector3"),
            ("speed", 5, opt, F.TYPE_DOUBLE, None),
            ("e", 6, opt, F.TYPE_DOUBLE, None),
            ("feature", 7, opt, F.TYPE_ENUM, ".cdpr.Feature"),
            ("gcode_line", 8, opt, F.TYPE_FIXED32, None),
            ("motor_counts", 9, rep, F.TYPE_DOUBLE, None)):
        field = msg.field.add(name=name, number=number, label=label, type=typ,
                              json_name=_json_name(name))
        if type_name:
            field.type_name = type_name
    return fdp


def _json_name(name: str) -> str:
    head, *rest = name.split("_")
    return head + "".join(w.capitalize() for w in rest)


@lru_cache(maxsize=None)
def trajectory_schema() -> bytes:
    """The FileDescriptorSet (Vector3 and cdpr.proto) registered for ``/cdpr/trajectory``."""
    vec = descriptor_pb2.FileDescriptorProto()
    Vector3_pb2.DESCRIPTOR.CopyToProto(vec)
    return descriptor_pb2.FileDescriptorSet(file=[vec, _trajectory_file_descriptor()]) \
        .SerializeToString()


@lru_cache(maxsize=None)
def trajectory_message_class():
    """The protobuf class of ``cdpr.TrajectorySample`` (its own descriptor pool)."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(trajectory_schema())
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("cdpr.TrajectorySample"))


def _file_descriptor_set(cls) -> bytes:
    """The serialized FileDescriptorSet of a generated message class: its file and every
    file it imports, dependencies first (what Foxglove and mcap_protobuf expect)."""
    fds = descriptor_pb2.FileDescriptorSet()
    seen = set()

    def add(fd):
        for dep in fd.dependencies:
            if dep.name not in seen:
                seen.add(dep.name)
                add(dep)
        fd.CopyToProto(fds.file.add())

    add(cls.DESCRIPTOR.file)
    return fds.SerializeToString()


def _varint(n: int) -> list[int]:
    out = []
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return out


_MSG_HEAD = [("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("seq", "<u4"),
             ("lt", "<u8"), ("pt", "<u8")]
_MSG_HEAD_SIZE = 31          # opcode 1 + length 8 + channel 2 + sequence 4 + 2 times 8


def _trajectory_layout(n_cables: int, motors: bool) -> tuple[np.dtype, np.ndarray]:
    """Structured dtype of one whole MCAP Message record of ``/cdpr/trajectory`` and a
    one-record template holding its constant bytes (opcode, length, protobuf tags).

    Every field is written, so every record has the same length: proto3 parsers accept
    zeros that are present on the wire. ``feature`` (1..3) is a one-byte varint.
    """
    packed = [0x00] + _varint(8 * n_cables)            # tag byte filled in below
    fields = list(_MSG_HEAD) + [
        ("k1", "u1"), ("t", "<f8"),
        ("k2", "u1", (len(packed),)), ("cable_length", "<f8", (n_cables,)),
        ("k3", "u1", (len(packed),)), ("cable_tension", "<f8", (n_cables,)),
        ("k4", "u1", (2,)), ("kx", "u1"), ("x", "<f8"), ("ky", "u1"), ("y", "<f8"),
        ("kz", "u1"), ("z", "<f8"),
        ("k5", "u1"), ("speed", "<f8"), ("k6", "u1"), ("e", "<f8"),
        ("k7", "u1"), ("feature", "u1"), ("k8", "u1"), ("gcode_line", "<u4")]
    if motors:
        fields += [("k9", "u1", (len(packed),)), ("motor_counts", "<f8", (n_cables,))]
    dt = np.dtype(fields)
    tpl = np.zeros(1, dt)
    tpl["op"] = Opcode.MESSAGE
    tpl["len"] = dt.itemsize - 9
    tpl["k1"] = 0x09                          # field 1, wire type 1 (64-bit)
    tpl["k2"] = [0x12] + packed[1:]           # field 2, wire type 2 (length-delimited)
    tpl["k3"] = [0x1A] + packed[1:]
    tpl["k4"] = [0x22, 27]                    # Vector3: three tagged doubles
    tpl["kx"], tpl["ky"], tpl["kz"] = 0x09, 0x11, 0x19
    tpl["k5"], tpl["k6"] = 0x29, 0x31
    tpl["k7"] = 0x38                          # field 7, varint
    tpl["k8"] = 0x45                          # field 8, wire type 5 (32-bit)
    if motors:
        tpl["k9"] = [0x4A] + packed[1:]
    return dt, tpl


# ------------------------------------------------------------------ time base

def sample_times_ns(index: np.ndarray, rate_hz: float, start_time_ns: int = 0) -> np.ndarray:
    """``start_time_ns + round(index * 1e9 / rate_hz)`` exactly (ties to even), uint64."""
    rate = Fraction(rate_hz)
    k = np.asarray(index, np.int64)
    if rate.denominator == 1 and rate.numerator < 2**31 and (len(k) == 0 or (
            k.min() >= 0 and k.max() < 2**63 // 10**9)):
        den = rate.numerator
        q, r = np.divmod(k * 10**9, den)
        q += (2 * r > den) | ((2 * r == den) & (q % 2 == 1))
        top = int(q.max()) if len(q) else 0
        low = int(q.min()) if len(q) else 0
    else:
        q = [round(int(i) * 10**9 / rate) for i in k.tolist()]
        top, low = max(q, default=0), min(q, default=0)
    if start_time_ns + low < 0 or start_time_ns + top >= 2**64:
        raise OutputError("sample times do not fit the MCAP 64-bit nanosecond clock")
    return np.asarray(q, np.uint64) + np.uint64(start_time_ns)


# ------------------------------------------------------------------ the writer

class _Chunks:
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


def write_mcap(stream: BinaryIO, blocks: Iterable[SampleBlock], *, n_cables: int,
               anchors_m, rate_hz: float, metadata: dict[str, str],
               start_time_ns: int = 0, viz_rate_hz: float = 50.0,
               marker_rate_hz: float = 30.0, chunk_size: int = 1 << 20,
               compression_level: int = 3, compression_threads: int = 2) -> dict[str, int]:
    """Write ``blocks`` to the binary ``stream`` as one MCAP file; return messages per topic.

    anchors_m: (n_cables, 3) spool points, robot frame. rate_hz: the sample rate (sample k
    is at k / rate_hz s). metadata: the ``cdpr`` metadata record (str -> str).
    start_time_ns: log time of sample 0. viz_rate_hz, marker_rate_hz: rates of the pose /
    effector transform and of the cable markers (decimations of the sample rate).
    compression_level: zstd level. compression_threads: chunks compressed at once on worker
    threads (0: in this thread); the bytes written are the same either way.
    """
    anchors = np.asarray(anchors_m, dtype=float)
    if anchors.shape != (n_cables, 3):
        raise OutputError(f"anchors_m has shape {anchors.shape}, expected ({n_cables}, 3)")
    if not rate_hz > 0 or not viz_rate_hz > 0 or not marker_rate_hz > 0:
        raise OutputError("rates must be > 0")
    if not all(isinstance(k, str) and isinstance(v, str) for k, v in metadata.items()):
        raise OutputError("MCAP metadata keys and values must be strings")
    if not 0 <= start_time_ns < 2**64:
        raise OutputError(f"start time {start_time_ns} ns is outside the MCAP clock")
    every = (max(1, round(rate_hz / viz_rate_hz)), max(1, round(rate_hz / marker_rate_hz)))
    out = _Chunks(stream, chunk_size, compression_level, compression_threads)
    try:
        stats = _write(out, blocks, n_cables, anchors, rate_hz, metadata, start_time_ns, *every)
    except BaseException:
        out.abort()
        raise
    return stats


def _write(out: _Chunks, blocks, n_cables, anchors, rate_hz, metadata, start_time_ns,
           viz_every, marker_every) -> dict[str, int]:
    out.start()
    sid_traj = out.schema("cdpr.TrajectorySample", trajectory_schema())
    sids = {cls: out.schema(cls.DESCRIPTOR.full_name, _file_descriptor_set(cls))
            for cls in (PoseInFrame, FrameTransforms, SceneUpdate, Log)}
    ch = {TOPIC_TRAJECTORY: out.channel(TOPIC_TRAJECTORY, sid_traj),
          TOPIC_POSE: out.channel(TOPIC_POSE, sids[PoseInFrame]),
          TOPIC_TF: out.channel(TOPIC_TF, sids[FrameTransforms]),
          TOPIC_CABLES: out.channel(TOPIC_CABLES, sids[SceneUpdate]),
          TOPIC_PATH: out.channel(TOPIC_PATH, sids[SceneUpdate]),
          TOPIC_EVENTS: out.channel(TOPIC_EVENTS, sids[Log])}
    out.metadata("cdpr", dict(metadata))
    periodic = _periodic_templates(anchors, ch)
    motors = None
    arr = None
    seq = np.zeros(len(ch) + 1, np.int64)       # next sequence number per channel id
    last_index = None
    for block in blocks:
        k = len(block)
        if k == 0:
            continue
        _check_block(block, n_cables, last_index)
        first = last_index is None
        last_index = int(block.index[-1])
        if motors is None:
            motors = block.motor_counts is not None
        elif motors != (block.motor_counts is not None):
            raise OutputError("motor_counts present in some blocks and not in others")
        times = sample_times_ns(block.index, rate_hz, start_time_ns)
        if arr is None or len(arr) != k:
            arr = np.repeat(_trajectory_layout(n_cables, motors)[1], k)
        _fill_trajectory(arr, block, times, ch[TOPIC_TRAJECTORY], seq)
        rare = _rare_messages(block, times, ch, anchors if first else None)
        out.add_block(*_assemble(arr, block.index, times, block.position_m, viz_every,
                                 marker_every, periodic, rare, seq))
    out.finish()
    return {topic: out.counts[c] for topic, c in ch.items()}


def _check_block(block: SampleBlock, n_cables: int, last_index: int | None) -> None:
    k = len(block)
    motors = ("motor_counts",) if block.motor_counts is not None else ()
    for name in ("length_m", "tension_n") + motors:
        a = getattr(block, name)
        if a.shape != (k, n_cables):
            raise OutputError(f"SampleBlock.{name} has shape {a.shape}, expected ({k}, {n_cables})")
    if block.position_m.shape != (k, 3):
        raise OutputError(f"SampleBlock.position_m has shape {block.position_m.shape}")
    idx = block.index
    if (last_index is not None and idx[0] <= last_index) or (k > 1 and np.any(np.diff(idx) <= 0)):
        raise OutputError("sample indices must increase", where=f"sample {int(idx[0])}")
    if idx[0] < 0:
        raise OutputError("sample indices must be >= 0", where=f"sample {int(idx[0])}")
    for name in ("t_s", "position_m", "length_m", "tension_n", "speed_mps", "e_mm") + motors:
        a = getattr(block, name)
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            row_ok = np.isfinite(a.reshape(k, -1)).all(axis=1)
            bad = int(np.flatnonzero(~row_ok)[0])
            raise OutputError(f"SampleBlock.{name} is not finite", where=f"sample {int(idx[bad])}")
    f = block.feature
    if f.min() < 0 or f.max() >= len(FEATURE_NAMES):
        raise OutputError(f"feature codes must be 0..{len(FEATURE_NAMES) - 1}")
    g = block.gcode_line
    if g.min() < 0 or g.max() >= 2**32:
        raise OutputError("G-code line numbers must fit 32 bits")


def _fill_trajectory(arr: np.ndarray, block: SampleBlock, times: np.ndarray, channel: int,
                     seq: np.ndarray) -> None:
    k = len(block)
    n0 = seq[channel]
    arr["ch"] = channel
    arr["seq"] = np.arange(n0, n0 + k, dtype=np.int64) & 0xFFFFFFFF
    seq[channel] = n0 + k
    arr["lt"] = times
    arr["pt"] = times
    arr["t"] = block.t_s
    arr["cable_length"] = block.length_m
    arr["cable_tension"] = block.tension_n
    p = block.position_m
    arr["x"], arr["y"], arr["z"] = p[:, 0], p[:, 1], p[:, 2]
    arr["speed"] = block.speed_mps
    arr["e"] = block.e_mm
    arr["feature"] = block.feature + 1
    arr["gcode_line"] = block.gcode_line
    if block.motor_counts is not None:
        arr["motor_counts"] = block.motor_counts


def _stamp(ts, ns: int) -> None:
    ts.seconds, ts.nanos = divmod(ns, 1_000_000_000)


# Rank of each kind of message among those logged at the same sample, which is their order
# in the file: trajectory, static /tf (first sample), effector /tf, pose, cables, path, event.
_RANK_STATIC_TF, _RANK_PATH, _RANK_EVENT = 0, 4, 5


def _rare_messages(block: SampleBlock, times: np.ndarray, ch: dict[str, int],
                   anchors: np.ndarray | None) -> list[tuple[int, int, int, bytes]]:
    """The irregular messages of a block, encoded with the protobuf classes: the static
    anchor transforms (if ``anchors`` is given), paths and events, as
    (position in block, rank, channel, payload) sorted by position and rank."""
    idx = block.index
    out = []
    if anchors is not None:
        msg = FrameTransforms()
        for a, anchor in enumerate(anchors.tolist(), 1):
            tr = msg.transforms.add(parent_frame_id=FRAME_WORLD, child_frame_id=f"anchor_{a}")
            _stamp(tr.timestamp, int(times[0]))
            tr.translation.x, tr.translation.y, tr.translation.z = anchor
            tr.rotation.w = 1.0
        out.append((0, _RANK_STATIC_TF, ch[TOPIC_TF], msg.SerializeToString()))
    for path in block.paths:
        i = _position(idx, path.start_index, "path")
        scene = SceneUpdate()
        ent = scene.entities.add(frame_id=FRAME_WORLD, id=f"path/{path.path_id}")
        _stamp(ent.timestamp, int(times[i]))
        kind = int(path.kind)
        pts = np.asarray(path.points_m, float)
        if not 0 <= kind < len(FEATURE_NAMES) or pts.ndim != 2 or pts.shape[1] != 3:
            raise OutputError(f"path {path.path_id}: kind {kind} or points of shape "
                              f"{pts.shape} not understood")
        ent.metadata.add(key="feature", value=FEATURE_NAMES[kind])
        line = ent.lines.add(type=LinePrimitive.LINE_STRIP, thickness=1.5, scale_invariant=True)
        line.pose.orientation.w = 1.0
        line.color.r, line.color.g, line.color.b, line.color.a = FEATURE_COLORS[kind]
        for x, y, z in pts.tolist():
            line.points.add(x=x, y=y, z=z)
        out.append((i, _RANK_PATH, ch[TOPIC_PATH], scene.SerializeToString()))
    for ev in block.events:
        i = _position(idx, ev.index, "event")
        msg = Log(level=int(ev.level), message=str(ev.text), name="gcode", line=int(ev.line))
        _stamp(msg.timestamp, int(times[i]))
        out.append((i, _RANK_EVENT, ch[TOPIC_EVENTS], msg.SerializeToString()))
    out.sort(key=lambda m: (m[0], m[1]))
    return out


def _position(index: np.ndarray, sample: int, what: str) -> int:
    i = int(np.searchsorted(index, sample))
    if i >= len(index) or index[i] != sample:
        raise OutputError(f"{what} at sample {sample} is not in its block "
                          f"(samples {int(index[0])}..{int(index[-1])})")
    return i


# The periodic messages (effector /tf, pose, cables) differ only in their timestamp and
# effector position. Each is a template serialized once by protobuf with the timestamp
# left out and the position set to a sentinel; the numba kernel writes the timestamp field
# in front (timestamp is field 1 of PoseInFrame, FrameTransform and SceneEntity, so it
# comes first), the outer length prefix where the message is nested (FrameTransforms
# .transforms = 1, SceneUpdate.entities = 2), and patches the position's 3 doubles.

_SENTINEL = (1.25, -2.5, 3.75)
_SENTINEL_BYTES = b"".join(bytes([tag]) + struct.pack("<d", v)
                           for tag, v in zip((0x09, 0x11, 0x19), _SENTINEL))


class _Template(NamedTuple):
    channel: int
    outer_tag: int          # tag byte of the field holding the stamped message, -1 = none
    const: bytes            # the message after its timestamp field
    vec_offsets: tuple      # offsets in const of the sentinel x/y/z triples


def _template(message, channel: int, outer_tag: int) -> _Template:
    const = message.SerializeToString()
    offsets, o = [], const.find(_SENTINEL_BYTES)
    while o >= 0:
        offsets.append(o)
        o = const.find(_SENTINEL_BYTES, o + 1)
    return _Template(channel, outer_tag, const, tuple(offsets))


def _periodic_messages(anchors: np.ndarray):
    """The protobuf messages behind the templates (effector at the sentinel, no timestamp):
    (FrameTransform, PoseInFrame, SceneEntity) and the messages that wrap the first and
    the last (FrameTransforms, SceneUpdate)."""
    tf = FrameTransforms()
    tr = tf.transforms.add(parent_frame_id=FRAME_WORLD, child_frame_id=FRAME_EFFECTOR)
    tr.translation.x, tr.translation.y, tr.translation.z = _SENTINEL
    tr.rotation.w = 1.0
    pose = PoseInFrame(frame_id=FRAME_WORLD)
    pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = _SENTINEL
    pose.pose.orientation.w = 1.0
    scene = SceneUpdate()
    ent = scene.entities.add(frame_id=FRAME_WORLD, id="cables")
    line = ent.lines.add(type=LinePrimitive.LINE_LIST, thickness=2.0, scale_invariant=True)
    line.pose.orientation.w = 1.0
    line.color.r, line.color.g, line.color.b, line.color.a = CABLE_COLOR
    for a in anchors.tolist():
        line.points.add(x=a[0], y=a[1], z=a[2])
        line.points.add(x=_SENTINEL[0], y=_SENTINEL[1], z=_SENTINEL[2])
    return tf, pose, scene


def _periodic_templates(anchors: np.ndarray, ch: dict[str, int]) -> tuple[_Template, ...]:
    """Templates of (effector /tf, pose, cables), in their order at a sample."""
    tf, pose, scene = _periodic_messages(anchors)
    tpl = (_template(tf.transforms[0], ch[TOPIC_TF], 0x0A),
           _template(pose, ch[TOPIC_POSE], -1),
           _template(scene.entities[0], ch[TOPIC_CABLES], 0x12))
    if [len(t.vec_offsets) for t in tpl] != [1, 1, len(anchors)]:
        raise RuntimeError("protobuf template layout not understood")  # pragma: no cover
    return tpl


def _assemble(arr: np.ndarray, index: np.ndarray, times: np.ndarray, position: np.ndarray,
              viz_every: int, marker_every: int, periodic: tuple[_Template, ...], rare,
              seq: np.ndarray):
    """The block's records in file order, as add_block wants them: the bytes, the end of
    each sample's group of records, and per channel (log times, offsets)."""
    k = len(arr)
    rec = arr.dtype.itemsize
    viz = (index % viz_every == 0)
    mk = (index % marker_every == 0)
    tpl_bytes = np.frombuffer(b"".join(t.const for t in periodic), np.uint8)
    tpl_len = np.array([len(t.const) for t in periodic], np.int64)
    tpl_start = np.concatenate([[0], np.cumsum(tpl_len)[:-1]]).astype(np.int64)
    vec = [o for t in periodic for o in t.vec_offsets]
    tpl_vec = np.array(vec, np.int64)
    tpl_nvec = np.array([len(t.vec_offsets) for t in periodic], np.int64)
    tpl_outer = np.array([t.outer_tag for t in periodic], np.int64)
    tpl_ch = np.array([t.channel for t in periodic], np.int64)
    rare_buf = np.frombuffer(b"".join(r[3] for r in rare) or b"\0", np.uint8)
    rare_len = np.array([len(r[3]) for r in rare], np.int64)
    rare_start = np.concatenate([[0], np.cumsum(rare_len)[:-1]]).astype(np.int64)
    rare_pos = np.array([r[0] for r in rare], np.int64)
    rare_rank = np.array([r[1] for r in rare], np.int64)
    rare_ch = np.array([r[2] for r in rare], np.int64)
    per_msg = 31 + 6 + 14                    # record head, outer prefix, timestamp field
    n_msgs = 2 * int(viz.sum()) + int(mk.sum()) + len(rare)
    size = (k * rec + int(viz.sum()) * (2 * per_msg + tpl_len[0] + tpl_len[1])
            + int(mk.sum()) * (per_msg + tpl_len[2]) + int(rare_len.sum()) + len(rare) * per_msg)
    out = np.empty(size, np.uint8)
    group_end = np.empty(k, np.int64)
    msg_ch = np.empty(n_msgs, np.int64)
    msg_off = np.empty(n_msgs, np.int64)
    msg_i = np.empty(n_msgs, np.int64)
    sec, nsec = np.divmod(times, np.uint64(1_000_000_000))
    n = _build_block(arr.view(np.uint8).reshape(k, rec), times.view(np.int64),
                     sec.astype(np.int64), nsec.astype(np.int64),
                     np.ascontiguousarray(position, np.float64).view(np.int64), viz, mk,
                     tpl_bytes, tpl_start, tpl_len, tpl_outer, tpl_vec, tpl_nvec, tpl_ch,
                     rare_buf, rare_start, rare_len, rare_pos, rare_rank, rare_ch,
                     seq, out, group_end, msg_ch, msg_off, msg_i)
    traj_off = np.empty(k, np.int64)         # each group starts with the trajectory record
    traj_off[0] = 0
    traj_off[1:] = group_end[:-1]
    entries = {int(arr["ch"][0]): (times, traj_off)}
    for c in np.unique(msg_ch).tolist():
        sel = msg_ch == c
        entries[c] = (times[msg_i[sel]], msg_off[sel])
    return memoryview(out[:n]), group_end, entries


@njit(cache=True, inline="always")
def _put_varint(out, p: int, v: int) -> int:
    while v >= 128:
        out[p] = (v & 127) | 128
        v >>= 7
        p += 1
    out[p] = v
    return p + 1


@njit(cache=True, inline="always")
def _varint_size(v: int) -> int:
    n = 1
    while v >= 128:
        v >>= 7
        n += 1
    return n


@njit(cache=True, inline="always")
def _put_le(out, p: int, v: int, nbytes: int) -> int:
    for b in range(nbytes):
        out[p + b] = (v >> (8 * b)) & 255
    return p + nbytes


@njit(cache=True, inline="always")
def _put_head(out, p: int, payload: int, channel: int, seq: int, t: int) -> int:
    """MCAP Message record header: opcode, record length, channel, sequence, 2 times."""
    out[p] = 5
    p = _put_le(out, p + 1, 22 + payload, 8)
    p = _put_le(out, p, channel, 2)
    p = _put_le(out, p, seq & 0xFFFFFFFF, 4)
    p = _put_le(out, p, t, 8)
    return _put_le(out, p, t, 8)


@njit(cache=True)
def _build_block(traj, times, sec, nsec, pos, viz, mk, tpl_bytes, tpl_start, tpl_len, tpl_outer,
                 tpl_vec, tpl_nvec, tpl_ch, rare_buf, rare_start, rare_len, rare_pos, rare_rank,
                 rare_ch, seq, out, group_end, msg_ch, msg_off, msg_i) -> int:
    """Write the records of a block in file order; return the byte count. For each sample:
    its trajectory record, rare records of rank 0, the periodic ones (ranks 1-3), then rare
    records of higher rank. Fills group_end (end of each sample's records) and, for every
    non-trajectory message, its channel, offset and sample position."""
    k, rec = traj.shape
    p = 0
    m = 0
    j = 0
    n_rare = rare_pos.shape[0]
    vec0 = np.zeros(tpl_len.shape[0], np.int64)
    for q in range(1, tpl_len.shape[0]):
        vec0[q] = vec0[q - 1] + tpl_nvec[q - 1]
    for i in range(k):
        out[p:p + rec] = traj[i]
        p += rec
        t = times[i]
        for stage in range(2):
            # rare records: rank 0 before the periodic ones, the rest after
            while j < n_rare and rare_pos[j] == i and (stage == 1 or rare_rank[j] == 0):
                c = rare_ch[j]
                msg_ch[m], msg_off[m], msg_i[m] = c, p, i
                m += 1
                p = _put_head(out, p, rare_len[j], c, seq[c], t)
                seq[c] += 1
                out[p:p + rare_len[j]] = rare_buf[rare_start[j]:rare_start[j] + rare_len[j]]
                p += rare_len[j]
                j += 1
            if stage == 1:
                break
            for q in range(tpl_len.shape[0]):
                if not (mk[i] if q == 2 else viz[i]):
                    continue
                ts_inner = 0
                if sec[i] != 0:
                    ts_inner += 1 + _varint_size(sec[i])
                if nsec[i] != 0:
                    ts_inner += 1 + _varint_size(nsec[i])
                inner = 2 + ts_inner + tpl_len[q]
                payload = inner if tpl_outer[q] < 0 else 1 + _varint_size(inner) + inner
                c = tpl_ch[q]
                msg_ch[m], msg_off[m], msg_i[m] = c, p, i
                m += 1
                p = _put_head(out, p, payload, c, seq[c], t)
                seq[c] += 1
                if tpl_outer[q] >= 0:
                    out[p] = tpl_outer[q]
                    p = _put_varint(out, p + 1, inner)
                out[p] = 0x0A                    # field 1: timestamp
                out[p + 1] = ts_inner
                p += 2
                if sec[i] != 0:
                    out[p] = 0x08
                    p = _put_varint(out, p + 1, sec[i])
                if nsec[i] != 0:
                    out[p] = 0x10
                    p = _put_varint(out, p + 1, nsec[i])
                base = p
                s0 = tpl_start[q]
                out[p:p + tpl_len[q]] = tpl_bytes[s0:s0 + tpl_len[q]]
                p += tpl_len[q]
                for v in range(tpl_nvec[q]):
                    o = base + tpl_vec[vec0[q] + v]
                    for d in range(3):
                        _put_le(out, o + 1 + 9 * d, pos[i, d], 8)
        group_end[i] = p
    return p
