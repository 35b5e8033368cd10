"""write_mcap: the file, block by block (schemas, channels and metadata first, the
summary last), from the streamed :class:`SampleBlock` s."""
from __future__ import annotations

import dataclasses
from typing import BinaryIO, Iterable

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from ...errors import OutputError
from ...types import FEATURE_NAMES, SampleBlock
from .chunks import ChunkWriter
from .messages import fill_trajectory, periodic_templates, rare_messages
from .records import block_records, pack_templates
from .schema import (TOPIC_CABLES, TOPIC_EVENTS, TOPIC_PATH, TOPIC_POSE, TOPIC_TF,
                     TOPIC_TRAJECTORY, TRAJECTORY_SCHEMA_NAME, file_descriptor_set,
                     sample_times_ns, trajectory_layout, trajectory_schema)


# samples whose records are made at once: the records of a block (about 160 B a sample,
# twice over while they are made) are held until their chunks are written
RECORD_BLOCK = 1 << 14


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
    out = ChunkWriter(stream, chunk_size, compression_level, compression_threads)
    try:
        stats = _write(out, blocks, n_cables, anchors, rate_hz, metadata, start_time_ns, *every)
    except BaseException:
        out.abort()
        raise
    return stats


def _write(out: ChunkWriter, blocks, n_cables, anchors, rate_hz, metadata, start_time_ns,
           viz_every, marker_every) -> dict[str, int]:
    out.start()
    sid_traj = out.schema(TRAJECTORY_SCHEMA_NAME, trajectory_schema())
    sids = {cls: out.schema(cls.DESCRIPTOR.full_name, file_descriptor_set(cls))
            for cls in (PoseInFrame, FrameTransforms, SceneUpdate, Log)}
    ch = {TOPIC_TRAJECTORY: out.channel(TOPIC_TRAJECTORY, sid_traj),
          TOPIC_POSE: out.channel(TOPIC_POSE, sids[PoseInFrame]),
          TOPIC_TF: out.channel(TOPIC_TF, sids[FrameTransforms]),
          TOPIC_CABLES: out.channel(TOPIC_CABLES, sids[SceneUpdate]),
          TOPIC_PATH: out.channel(TOPIC_PATH, sids[SceneUpdate]),
          TOPIC_EVENTS: out.channel(TOPIC_EVENTS, sids[Log])}
    out.metadata("cdpr", dict(metadata))
    periodic = pack_templates(periodic_templates(anchors, ch))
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
        for lo in range(0, k, RECORD_BLOCK):
            part = _part(block, lo, lo + RECORD_BLOCK)
            times = sample_times_ns(part.index, rate_hz, start_time_ns)
            if arr is None or len(arr) != len(part):
                arr = np.repeat(trajectory_layout(n_cables, motors)[1], len(part))
            fill_trajectory(arr, part, times, ch[TOPIC_TRAJECTORY], seq)
            rare = rare_messages(part, times, ch, anchors if first and lo == 0 else None)
            out.add_block(*block_records(arr, part.index, times, part.position_m, viz_every,
                                         marker_every, periodic, rare, seq))
    out.finish()
    return {topic: out.counts[c] for topic, c in ch.items()}


def _part(block: SampleBlock, lo: int, hi: int) -> SampleBlock:
    """The samples lo .. hi-1 of the block, with their paths and events."""
    if lo == 0 and hi >= len(block):
        return block
    first, last = int(block.index[lo]), int(block.index[min(hi, len(block)) - 1])
    return SampleBlock(
        **{name: getattr(block, name)[lo:hi] for name in _SAMPLE_COLUMNS},
        motor_counts=None if block.motor_counts is None else block.motor_counts[lo:hi],
        events=tuple(e for e in block.events if first <= e.index <= last),
        paths=tuple(p for p in block.paths if first <= p.start_index <= last))


# the per-sample arrays every block has (motor_counts may be None; events and paths are
# markers)
_SAMPLE_COLUMNS = tuple(f.name for f in dataclasses.fields(SampleBlock)
                        if f.name not in ("motor_counts", "events", "paths"))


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
