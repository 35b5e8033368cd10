"""What the MCAP file is made of: topics and frames, the protobuf schemas, the byte layout
of a ``/cdpr/trajectory`` Message record, and the time base of the samples."""
from __future__ import annotations

from fractions import Fraction
from functools import lru_cache

import numpy as np
from foxglove_schemas_protobuf import Vector3_pb2
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.opcode import Opcode

from ... import __version__
from ...errors import OutputError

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
TRAJECTORY_SCHEMA_NAME = "cdpr.TrajectorySample"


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
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(TRAJECTORY_SCHEMA_NAME))


def file_descriptor_set(cls) -> bytes:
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
MSG_HEAD_SIZE = 31          # opcode 1 + length 8 + channel 2 + sequence 4 + 2 times 8


def trajectory_layout(n_cables: int, motors: bool) -> tuple[np.dtype, np.ndarray]:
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
