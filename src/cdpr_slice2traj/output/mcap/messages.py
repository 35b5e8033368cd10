"""The messages of a block: the ``/cdpr/trajectory`` records as a structured array, the
irregular messages (static transforms, paths, events) encoded by the protobuf classes, and
the templates of the periodic 3D messages (effector /tf, pose, cables).

The periodic messages differ only in their timestamp and effector position. Each is a
template serialized once by protobuf with the timestamp left out and the position set to a
sentinel; :mod:`.records` writes the timestamp field in front (timestamp is field 1 of
PoseInFrame, FrameTransform and SceneEntity, so it comes first), the outer length prefix
where the message is nested (FrameTransforms.transforms = 1, SceneUpdate.entities = 2), and
patches the position's 3 doubles.
"""
from __future__ import annotations

import functools
import struct
from typing import NamedTuple

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from ...errors import OutputError
from ...types import FEATURE_NAMES, SampleBlock
from .schema import (FRAME_EFFECTOR, FRAME_WORLD, TOPIC_CABLES, TOPIC_EVENTS, TOPIC_PATH,
                     TOPIC_POSE, TOPIC_TF)

# RGBA per feature code (boundary, fill, travel), and of the cables.
FEATURE_COLORS = ((0.90, 0.30, 0.20, 1.0), (0.20, 0.55, 0.95, 1.0), (0.60, 0.60, 0.60, 0.5))
CABLE_COLOR = (1.0, 0.85, 0.20, 1.0)

# Rank of each kind of message among those logged at the same sample, which is their order
# in the file: trajectory, static /tf (first sample), effector /tf, pose, cables, path, event.
_RANK_STATIC_TF, _RANK_PATH, _RANK_EVENT = 0, 4, 5


def fill_trajectory(arr: np.ndarray, block: SampleBlock, times: np.ndarray, channel: int,
                    seq: np.ndarray) -> None:
    """Write the block's samples into ``arr`` (a :func:`.schema.trajectory_layout` array
    of len(block) records) with sequence numbers from ``seq[channel]``, which advances."""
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


def rare_messages(block: SampleBlock, times: np.ndarray, ch: dict[str, int],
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
        kind = int(path.kind)
        pts = np.asarray(path.points_m, float)
        if not 0 <= kind < len(FEATURE_NAMES) or pts.ndim != 2 or pts.shape[1] != 3:
            raise OutputError(f"path {path.path_id}: kind {kind} or points of shape "
                              f"{pts.shape} not understood")
        out.append((i, _RANK_PATH, ch[TOPIC_PATH], path_scene(path.path_id, kind, pts,
                                                              int(times[i]))))
    for ev in block.events:
        i = _position(idx, ev.index, "event")
        msg = Log(level=int(ev.level), message=str(ev.text), name="gcode", line=int(ev.line))
        _stamp(msg.timestamp, int(times[i]))
        out.append((i, _RANK_EVENT, ch[TOPIC_EVENTS], msg.SerializeToString()))
    out.sort(key=lambda m: (m[0], m[1]))
    return out


def path_scene(path_id: int, kind: int, points_m: np.ndarray, time_ns: int) -> bytes:
    """The serialized SceneUpdate of one path: a line strip through its points (K, 3), in
    its feature's colour. Byte for byte what protobuf writes for it; the points are encoded
    here from the array, since building them as protobuf objects takes about 250 B and
    3 us a point (a spiral vase is one path of 10^5..10^6 points)."""
    before, after = _line_around_points(kind)
    points = _point_pieces(points_m)
    ent = SceneEntity(frame_id=FRAME_WORLD, id=f"path/{path_id}")
    _stamp(ent.timestamp, time_ns)
    ent.metadata.add(key="feature", value=FEATURE_NAMES[kind])
    # lines is the entity's last field that is set: protobuf writes fields in number order
    head = ent.SerializeToString()
    n_line = len(before) + len(after) + sum(len(p) for p in points)
    lines = _LINES_TAG + _varint(n_line)
    n_entity = len(head) + len(lines) + n_line
    # joined once: the path's bytes are copied a single time
    return b"".join([_ENTITIES_TAG, _varint(n_entity), head, lines, before, *points, after])


@functools.cache
def _line_around_points(kind: int) -> tuple[bytes, bytes]:
    """A path's LinePrimitive of this feature kind serialized by protobuf with one
    sentinel point: its bytes before and after that point's field."""
    line = LinePrimitive(type=LinePrimitive.LINE_STRIP, thickness=1.5, scale_invariant=True)
    line.pose.orientation.w = 1.0
    line.color.r, line.color.g, line.color.b, line.color.a = FEATURE_COLORS[kind]
    line.points.add(x=_SENTINEL[0], y=_SENTINEL[1], z=_SENTINEL[2])
    marked = line.SerializeToString()
    one = _POINTS_TAG + bytes([len(_SENTINEL_BYTES)]) + _SENTINEL_BYTES
    at = marked.find(one)
    if at < 0 or marked.find(one, at + 1) >= 0:
        raise RuntimeError("protobuf line layout not understood")  # pragma: no cover
    return marked[:at], marked[at + len(one):]


# tags (field number << 3 | 2: length-delimited) of LinePrimitive.points,
# SceneEntity.lines and SceneUpdate.entities
_POINTS_TAG = bytes([LinePrimitive.DESCRIPTOR.fields_by_name["points"].number << 3 | 2])
_LINES_TAG = bytes([SceneEntity.DESCRIPTOR.fields_by_name["lines"].number << 3 | 2])
_ENTITIES_TAG = bytes([SceneUpdate.DESCRIPTOR.fields_by_name["entities"].number << 3 | 2])
# points encoded at once
_POINT_BLOCK = 1 << 15


def _varint(v: int) -> bytes:
    out = bytearray()
    while v >= 128:
        out.append(v & 127 | 128)
        v >>= 7
    out.append(v)
    return bytes(out)


def _point_pieces(points_m: np.ndarray) -> list[bytes]:
    """The repeated Point3 field of the points (K, 3), in pieces of _POINT_BLOCK points:
    per point its tag, length and the doubles x, y, z (fields 1..3, fixed64), each left
    out where it is +0.0 (proto3)."""
    pieces = []
    for lo in range(0, len(points_m), _POINT_BLOCK):
        p = np.ascontiguousarray(points_m[lo:lo + _POINT_BLOCK], "<f8")
        k = len(p)
        rec = np.empty((k, 29), np.uint8)
        keep = np.ones((k, 29), bool)
        rec[:, 0] = _POINTS_TAG[0]
        present = p.view("<u8") != 0
        rec[:, 1] = 9 * present.sum(axis=1)
        for d in range(3):
            c = 2 + 9 * d
            rec[:, c] = 8 * (d + 1) + 1             # field d + 1, wire type 1 (fixed64)
            rec[:, c + 1:c + 9] = p[:, d:d + 1].view(np.uint8)
            keep[:, c:c + 9] = present[:, d:d + 1]
        pieces.append(rec[keep].tobytes())
    return pieces


def _position(index: np.ndarray, sample: int, what: str) -> int:
    i = int(np.searchsorted(index, sample))
    if i >= len(index) or index[i] != sample:
        raise OutputError(f"{what} at sample {sample} is not in its block "
                          f"(samples {int(index[0])}..{int(index[-1])})")
    return i


_SENTINEL = (1.25, -2.5, 3.75)
_SENTINEL_BYTES = b"".join(bytes([tag]) + struct.pack("<d", v)
                           for tag, v in zip((0x09, 0x11, 0x19), _SENTINEL))


class Template(NamedTuple):
    """A periodic message without its timestamp, the effector position at the sentinel."""

    channel: int
    outer_tag: int          # tag byte of the field holding the stamped message, -1 = none
    const: bytes            # the message after its timestamp field
    vec_offsets: tuple      # offsets in const of the sentinel x/y/z triples


def _template(message, channel: int, outer_tag: int) -> Template:
    const = message.SerializeToString()
    offsets, o = [], const.find(_SENTINEL_BYTES)
    while o >= 0:
        offsets.append(o)
        o = const.find(_SENTINEL_BYTES, o + 1)
    return Template(channel, outer_tag, const, tuple(offsets))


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


def periodic_templates(anchors: np.ndarray, ch: dict[str, int]) -> tuple[Template, ...]:
    """Templates of (effector /tf, pose, cables), in their order at a sample."""
    tf, pose, scene = _periodic_messages(anchors)
    tpl = (_template(tf.transforms[0], ch[TOPIC_TF], 0x0A),
           _template(pose, ch[TOPIC_POSE], -1),
           _template(scene.entities[0], ch[TOPIC_CABLES], 0x12))
    if [len(t.vec_offsets) for t in tpl] != [1, 1, len(anchors)]:
        raise RuntimeError("protobuf template layout not understood")  # pragma: no cover
    return tpl
