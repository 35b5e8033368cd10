import io
import re
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

import cdpr_slice2traj
from cdpr_slice2traj.errors import OutputError
from cdpr_slice2traj.output.mcap import (TOPICS, sample_times_ns, trajectory_message_class,
                                         write_mcap)
from cdpr_slice2traj.output.mcap.schema import MSG_HEAD_SIZE, file_descriptor_set, trajectory_layout
from cdpr_slice2traj.types import EventMarker, PathMarker, SampleBlock

ANCHORS = np.array([[5.0655, -1.9978, -0.0652], [-5.1958, -2.3085, -0.0096],
                    [0.1302, 4.3064, 0.0747]])
START = 1_700_000_000_123_456_789


def make_blocks(n, block, rate=1000.0, motors=False, seed=1):
    """Random full-precision samples in blocks of ``block``; a path every 900 samples and an
    event every 1300."""
    rng = np.random.default_rng(seed)
    for s in range(0, n, block):
        k = min(block, n - s)
        idx = np.arange(s, s + k, dtype=np.int64)
        pos = rng.normal(0, 1, (k, 3)) + [0, 0, 5]
        paths = tuple(PathMarker(int(i), int(i), int(i // 900 % 3), pos[i - s:i - s + 5])
                      for i in idx[idx % 900 == 0])
        events = tuple(EventMarker(int(i), int(i) // 7, f"M106 S{i % 255}")
                       for i in idx[idx % 1300 == 5])
        yield SampleBlock(
            index=idx, t_s=idx / rate, position_m=pos,
            length_m=np.linalg.norm(pos[:, None] - ANCHORS[None], axis=2),
            e_mm=rng.uniform(0, 1e4, k), feature=rng.integers(0, 3, k).astype(np.int8),
            gcode_line=rng.integers(0, 2**32, k, dtype=np.int64), speed_mps=rng.uniform(0, 2, k),
            tension_n=rng.uniform(-1, 80, (k, 3)),
            motor_counts=rng.integers(-10**6, 10**6, (k, 3)).astype(float) if motors else None,
            events=events, paths=paths)


def write(blocks, **kw):
    buf = io.BytesIO()
    kw = {"n_cables": 3, "anchors_m": ANCHORS, "rate_hz": 1000.0,
          "metadata": {"config": "robot: {}\n", "units": "SI"}, "start_time_ns": START, **kw}
    stats = write_mcap(buf, blocks, **kw)
    return stats, buf.getvalue()


def concat(blocks):
    blocks = list(blocks)
    return {name: np.concatenate([getattr(b, name) for b in blocks])
            for name in ("index", "t_s", "position_m", "length_m", "e_mm", "feature",
                         "gcode_line", "speed_mps", "tension_n")} | {
        "motor_counts": (np.concatenate([b.motor_counts for b in blocks])
                         if blocks[0].motor_counts is not None else None),
        "paths": [p for b in blocks for p in b.paths],
        "events": [e for b in blocks for e in b.events]}


def expected_time(k, rate=1000.0, start=START):
    return start + round(Fraction(k) * 10**9 / Fraction(rate))


@pytest.fixture(scope="module")
def written():
    n = 23_456
    # odd block sizes and small chunks: chunks straddle blocks
    stats, data = write(make_blocks(n, 5_000, motors=True), chunk_size=64 * 1024)
    return n, concat(make_blocks(n, 5_000, motors=True)), stats, data


def test_summary_schemas_channels_and_counts(written):
    n, ref, stats, data = written
    reader = make_reader(io.BytesIO(data), validate_crcs=True)
    summary = reader.get_summary()
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert topics == {"/cdpr/trajectory": "cdpr.TrajectorySample",
                      "/cdpr/end_effector/pose": "foxglove.PoseInFrame",
                      "/tf": "foxglove.FrameTransforms",
                      "/cdpr/cables/markers": "foxglove.SceneUpdate",
                      "/cdpr/path": "foxglove.SceneUpdate", "/cdpr/events": "foxglove.Log"}
    n_viz, n_mk = len(range(0, n, 20)), len(range(0, n, 33))
    assert stats == {"/cdpr/trajectory": n, "/cdpr/end_effector/pose": n_viz,
                     "/tf": n_viz + 1, "/cdpr/cables/markers": n_mk,
                     "/cdpr/path": len(ref["paths"]), "/cdpr/events": len(ref["events"])}
    st = summary.statistics
    by_id = {c.id: c.topic for c in summary.channels.values()}
    assert {by_id[i]: c for i, c in st.channel_message_counts.items()} == stats
    assert st.message_count == sum(stats.values())
    assert st.message_start_time == START and st.message_end_time == expected_time(n - 1)
    assert st.chunk_count == len(summary.chunk_indexes) > 10
    counted = {}
    for _, channel, _ in reader.iter_messages():
        counted[channel.topic] = counted.get(channel.topic, 0) + 1
    assert counted == stats
    meta = list(reader.iter_metadata())
    assert [(m.name, m.metadata) for m in meta] == [
        ("cdpr", {"config": "robot: {}\n", "units": "SI"})]


def test_file_order_is_time_order_and_times_are_exact(written):
    n, ref, _, data = written
    reader = make_reader(io.BytesIO(data), validate_crcs=True)
    in_file = [(c.topic, m.log_time, m.publish_time, m.sequence)
               for _, c, m in reader.iter_messages(log_time_order=False)]
    times = [t for _, t, _, _ in in_file]
    assert times == sorted(times)
    assert all(t == p for _, t, p, _ in in_file)
    traj = [(t, s) for topic, t, _, s in in_file if topic == "/cdpr/trajectory"]
    assert traj == [(expected_time(k), k) for k in range(n)]
    assert in_file[0][0] == "/cdpr/trajectory" and in_file[1][0] == "/tf"


def test_decoded_values_equal_the_input(written):
    n, ref, _, data = written
    reader = make_reader(io.BytesIO(data), validate_crcs=True, decoder_factories=[DecoderFactory()])
    got = {t: [] for t in TOPICS}
    for _, channel, message, msg in reader.iter_decoded_messages():
        got[channel.topic].append((message.log_time, msg))
    traj = [m for _, m in got["/cdpr/trajectory"]]
    assert len(traj) == n
    np.testing.assert_array_equal([m.t for m in traj], ref["t_s"])
    np.testing.assert_array_equal([list(m.cable_length) for m in traj], ref["length_m"])
    np.testing.assert_array_equal([list(m.cable_tension) for m in traj], ref["tension_n"])
    np.testing.assert_array_equal([list(m.motor_counts) for m in traj], ref["motor_counts"])
    np.testing.assert_array_equal([(m.position.x, m.position.y, m.position.z) for m in traj],
                                  ref["position_m"])
    np.testing.assert_array_equal([m.speed for m in traj], ref["speed_mps"])
    np.testing.assert_array_equal([m.e for m in traj], ref["e_mm"])
    np.testing.assert_array_equal([m.feature for m in traj], ref["feature"] + 1)
    np.testing.assert_array_equal([m.gcode_line for m in traj], ref["gcode_line"])

    def stamp(ts):
        return ts.seconds * 10**9 + ts.nanos

    poses = got["/cdpr/end_effector/pose"]
    assert [t for t, _ in poses] == [expected_time(k) for k in range(0, n, 20)]
    for t, m in poses:
        assert stamp(m.timestamp) == t and m.frame_id == "world"
    np.testing.assert_array_equal([(m.pose.position.x, m.pose.position.y, m.pose.position.z)
                                   for _, m in poses], ref["position_m"][::20])

    (t0, anchors), *effector = got["/tf"]
    assert t0 == START
    assert [(tr.parent_frame_id, tr.child_frame_id, stamp(tr.timestamp)) for tr in
            anchors.transforms] == [("world", f"anchor_{i}", START) for i in (1, 2, 3)]
    np.testing.assert_array_equal([(tr.translation.x, tr.translation.y, tr.translation.z)
                                   for tr in anchors.transforms], ANCHORS)
    for t, m in effector:
        (tr,) = m.transforms
        assert (tr.child_frame_id, stamp(tr.timestamp)) == ("end_effector", t)

    cables = got["/cdpr/cables/markers"]
    assert [t for t, _ in cables] == [expected_time(k) for k in range(0, n, 33)]
    t, m = cables[5]
    (ent,) = m.entities
    assert (ent.id, stamp(ent.timestamp), ent.lines[0].type) == ("cables", t, 2)
    pts = np.array([(p.x, p.y, p.z) for p in ent.lines[0].points])
    np.testing.assert_array_equal(pts[0::2], ANCHORS)
    np.testing.assert_array_equal(pts[1::2], np.repeat(ref["position_m"][5 * 33][None], 3, 0))

    paths = got["/cdpr/path"]
    assert [t for t, _ in paths] == [expected_time(p.start_index) for p in ref["paths"]]
    for (t, m), p in zip(paths, ref["paths"]):
        (ent,) = m.entities
        assert ent.id == f"path/{p.path_id}" and stamp(ent.timestamp) == t
        assert ent.lifetime.seconds == ent.lifetime.nanos == 0 and ent.lines[0].type == 0
        np.testing.assert_array_equal([(q.x, q.y, q.z) for q in ent.lines[0].points], p.points_m)
    assert len({m.entities[0].id for _, m in paths}) == len(paths)

    events = got["/cdpr/events"]
    assert [(t, m.message, m.line, stamp(m.timestamp)) for t, m in events] == [
        (expected_time(e.index), e.text, e.line, expected_time(e.index)) for e in ref["events"]]


def test_fast_path_bytes_are_what_protobuf_writes():
    cls = trajectory_message_class()
    for motors in (False, True):
        b = next(make_blocks(3, 3, motors=motors))
        _, data = write([b])
        reader = make_reader(io.BytesIO(data))
        payloads = [m.data for _, c, m in reader.iter_messages(topics=["/cdpr/trajectory"])]
        dt, _ = trajectory_layout(3, motors)
        assert {len(p) for p in payloads} == {dt.itemsize - MSG_HEAD_SIZE}
        for r, payload in enumerate(payloads[1:], 1):      # row 0 has t = 0: proto3 omits it
            m = cls(t=b.t_s[r], cable_length=b.length_m[r], cable_tension=b.tension_n[r],
                    speed=b.speed_mps[r], e=b.e_mm[r], feature=int(b.feature[r]) + 1,
                    gcode_line=int(b.gcode_line[r]),
                    motor_counts=b.motor_counts[r] if motors else [])
            m.position.x, m.position.y, m.position.z = b.position_m[r]
            assert payload == m.SerializeToString()
            assert cls.FromString(payload) == m


@pytest.mark.parametrize("start", [0, START])
def test_periodic_messages_are_what_protobuf_writes(start):
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    b = next(make_blocks(1000, 1000))
    _, data = write([b], start_time_ns=start)
    got = {}
    for _, c, m in make_reader(io.BytesIO(data)).iter_messages():
        got.setdefault(c.topic, []).append((m.log_time, m.data))
    got["/tf"] = got["/tf"][1:]                            # the static anchors
    assert [len(got[t]) for t in ("/tf", "/cdpr/end_effector/pose", "/cdpr/cables/markers")] \
        == [50, 50, 31]

    def stamped(msg, t):
        msg.timestamp.seconds, msg.timestamp.nanos = divmod(t, 10**9)
        return msg
    for t, payload in got["/tf"]:
        x, y, z = b.position_m[(t - start) // 10**6]
        msg = FrameTransforms()
        tr = stamped(msg.transforms.add(parent_frame_id="world", child_frame_id="end_effector"), t)
        tr.translation.x, tr.translation.y, tr.translation.z = x, y, z
        tr.rotation.w = 1.0
        assert payload == msg.SerializeToString()
    for t, payload in got["/cdpr/end_effector/pose"]:
        msg = stamped(PoseInFrame(frame_id="world"), t)
        p = msg.pose.position
        p.x, p.y, p.z = b.position_m[(t - start) // 10**6]
        msg.pose.orientation.w = 1.0
        assert payload == msg.SerializeToString()
    for t, payload in got["/cdpr/cables/markers"]:
        x, y, z = b.position_m[(t - start) // 10**6]
        msg = SceneUpdate()
        ent = stamped(msg.entities.add(frame_id="world", id="cables"), t)
        line = ent.lines.add(type=2, thickness=2.0, scale_invariant=True)
        line.pose.orientation.w = 1.0
        line.color.r, line.color.g, line.color.b, line.color.a = (1.0, 0.85, 0.20, 1.0)
        for a in ANCHORS:
            line.points.add(x=a[0], y=a[1], z=a[2])
            line.points.add(x=x, y=y, z=z)
        assert payload == msg.SerializeToString()


def _protobuf_path_scene(path_id, kind, pts, t):
    from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from cdpr_slice2traj.output.mcap.messages import FEATURE_COLORS
    scene = SceneUpdate()
    ent = scene.entities.add(frame_id="world", id=f"path/{path_id}")
    ent.timestamp.seconds, ent.timestamp.nanos = divmod(t, 10**9)
    ent.metadata.add(key="feature", value=("boundary", "fill", "travel")[kind])
    line = ent.lines.add(type=LinePrimitive.LINE_STRIP, thickness=1.5, scale_invariant=True)
    line.pose.orientation.w = 1.0
    line.color.r, line.color.g, line.color.b, line.color.a = FEATURE_COLORS[kind]
    for x, y, z in pts.tolist():
        line.points.add(x=x, y=y, z=z)
    return scene.SerializeToString()


@pytest.mark.parametrize("n", [0, 1, 7, 40_000])
def test_path_messages_are_what_protobuf_writes(n):
    """Paths of every length (past the encoder's block of points), with coordinates that
    are +0.0 (which proto3 leaves out), -0.0 (which it writes) and of every size."""
    from cdpr_slice2traj.output.mcap.messages import path_scene
    rng = np.random.default_rng(n)
    pts = rng.normal(0, 1, (n, 3)) * 10.0 ** rng.integers(-12, 4, (n, 3))
    pts[rng.random((n, 3)) < 0.2] = 0.0
    pts[rng.random((n, 3)) < 0.05] = -0.0
    if n:
        pts[0] = 0.0
    for path_id, kind, t in ((0, 0, 0), (7, 1, 10**9), (123_456, 2, START)):
        assert path_scene(path_id, kind, pts, t) == _protobuf_path_scene(path_id, kind, pts, t)


def _repeated(field):
    return field.is_repeated if hasattr(field, "is_repeated") else field.label == 3


def test_proto_file_matches_the_runtime_descriptor():
    text = (Path(cdpr_slice2traj.__file__).parent / "output" / "mcap" / "cdpr.proto").read_text()
    fields = re.findall(r"^\s*(repeated )?([\w.]+) (\w+) = (\d+);", text, re.M)
    desc = trajectory_message_class().DESCRIPTOR
    types = {1: "double", 7: "fixed32", 11: desc.fields_by_name["position"].message_type.full_name,
             14: "Feature"}
    assert [(bool(r), t, n, int(num)) for r, t, n, num in fields if n != n.upper()] == [
        (_repeated(f), types[f.type], f.name, f.number) for f in desc.fields]
    values = re.findall(r"^\s*([A-Z_]+) = (\d+);", text, re.M)
    enum = desc.fields_by_name["feature"].enum_type
    assert [(n, int(v)) for n, v in values] == [(v.name, v.number) for v in enum.values]


def test_deterministic_and_independent_of_blocking_and_threads():
    a = write(make_blocks(9_000, 9_000), chunk_size=50_000)[1]
    b = write(make_blocks(9_000, 9_000), chunk_size=50_000)[1]
    c = write(make_blocks(9_000, 9_000), chunk_size=50_000, compression_threads=False)[1]
    assert a == b == c
    # the same samples split differently: same file
    whole = concat(make_blocks(9_000, 9_000))

    def cut(lo, hi):
        keep = {k: v[lo:hi] for k, v in whole.items() if isinstance(v, np.ndarray)}
        return SampleBlock(**keep,
                           paths=tuple(p for p in whole["paths"] if lo <= p.start_index < hi),
                           events=tuple(e for e in whole["events"] if lo <= e.index < hi))
    d = write([cut(0, 1), cut(1, 4321), cut(4321, 9000)], chunk_size=50_000)[1]
    assert d == a


def test_records_made_a_part_of_a_block_at_a_time(monkeypatch):
    """A block longer than the writer's record block (paths and events on its parts, the
    static transforms on the first) makes the same file."""
    from cdpr_slice2traj.output.mcap import writer
    whole = write(make_blocks(9_000, 9_000), chunk_size=50_000)[1]
    for size in (1_000, 899):
        monkeypatch.setattr(writer, "RECORD_BLOCK", size)
        assert write(make_blocks(9_000, 9_000), chunk_size=50_000)[1] == whole


def test_a_pending_chunk_holds_no_block():
    """The part of a block that a chunk still being filled takes is copied: the block's
    bytes are let go when add_block returns."""
    import weakref

    from cdpr_slice2traj.output.mcap.chunks import ChunkWriter
    out = ChunkWriter(io.BytesIO(), 1000, 3, 0)
    out.counts[1] = 0
    data = np.arange(2500, dtype=np.int64).astype(np.uint8)
    gone = weakref.ref(data)
    ends = np.arange(100, 2501, 100, dtype=np.int64)
    out.add_block(memoryview(data), ends, {1: (np.arange(25, dtype=np.uint64), ends - 100)})
    del data
    assert gone() is None
    assert out.size == 300 and len(out.chunk_indexes) == 2


def test_no_samples_still_makes_a_valid_file():
    stats, data = write([])
    assert stats == dict.fromkeys(TOPICS, 0)
    summary = make_reader(io.BytesIO(data), validate_crcs=True).get_summary()
    assert summary.statistics.message_count == 0 and len(summary.channels) == 6


def test_unseekable_stream():
    class Pipe:
        def __init__(self):
            self.parts = []

        def write(self, b):
            self.parts.append(bytes(b))
            return len(b)
    pipe = Pipe()
    write_mcap(pipe, make_blocks(3000, 1000), n_cables=3, anchors_m=ANCHORS, rate_hz=1000.0,
               metadata={}, start_time_ns=START)
    data = b"".join(pipe.parts)
    assert data == write(make_blocks(3000, 1000), metadata={})[1]
    assert make_reader(io.BytesIO(data), validate_crcs=True).get_summary().statistics.message_count


@pytest.mark.parametrize("rate", [1000.0, 1024.0, 333.3, 12.5, 7.0])
def test_sample_times(rate):
    k = np.array([0, 1, 2, 3, 5, 512, 1023, 10**6, 14_400_000, 10**9 + 7])
    assert sample_times_ns(k, rate, 5).tolist() == [expected_time(int(i), rate, 5) for i in k]


def test_non_integer_rate_file():
    stats, data = write(make_blocks(1000, 400, rate=333.3), rate_hz=333.3)
    times = [m.log_time for _, _, m in make_reader(io.BytesIO(data)).iter_messages(
        topics=["/cdpr/trajectory"])]
    assert times == [expected_time(k, 333.3) for k in range(1000)]
    assert stats["/cdpr/end_effector/pose"] == len(range(0, 1000, 7))   # round(333.3 / 50)


def _first_block():
    return next(make_blocks(100, 100))


@pytest.mark.parametrize("mutate, msg", [
    (lambda b: b.length_m.__setitem__((3, 1), np.nan), "length_m is not finite.*sample 3"),
    (lambda b: b.index.__setitem__(5, 4), "indices must increase"),
    (lambda b: b.feature.__setitem__(0, 3), "feature codes"),
])
def test_bad_blocks(mutate, msg):
    b = _first_block()
    mutate(b)
    with pytest.raises(OutputError, match=msg):
        write([b])


def test_markers_outside_their_block():
    b = _first_block()
    b = SampleBlock(**{**b.__dict__, "paths": (PathMarker(1, 500, 0, np.zeros((2, 3))),)})
    with pytest.raises(OutputError, match="path at sample 500 is not in its block"):
        write([b])


def test_blocks_must_follow_each_other():
    blocks = list(make_blocks(200, 100))
    with pytest.raises(OutputError, match="indices must increase"):
        write([blocks[1], blocks[0]])


def test_foxglove_schemas_match_mcap_protobuf():
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from mcap_protobuf.schema import build_file_descriptor_set

    assert file_descriptor_set(SceneUpdate) == \
        build_file_descriptor_set(SceneUpdate).SerializeToString()


# sha256 of the MCAP that test_planned_job_bytes writes; a deliberate change of the planner's
# or the writer's output (or of the version string in the header) changes it: the failure
# message prints the new value to record here
PLANNED_JOB_SHA256 = "9270957c8b723eecce0a5ed0e36b6d9d72c711193024113da4e1ab598022e311"


def test_planned_job_bytes():
    """The whole file of a small planned job (real G-code, spline-smoothed fill, motor
    counts, 100 Hz), byte for byte."""
    import hashlib

    from cdpr_slice2traj import pipeline
    from cdpr_slice2traj.config import load_config_text

    data_dir = Path(__file__).resolve().parents[1] / "data"
    text = (data_dir / "golden-robot.yaml").read_text()
    for key, extra in (("  mass_kg: 1.0\n", "  spool_radius_m: 0.02\n"
                        "  motor: {gear_ratio: 5.0, counts_per_rev: 4096.0}\n"),
                       ("gcode:\n", "  smoothing: {method: spline, tolerance_mm: 0.1}\n")):
        assert text.count(key) == 1
        text = text.replace(key, key + extra)
    cfg = load_config_text(text)
    job = pipeline.plan_file("cura_excerpt.gcode", cfg, rate_hz=100.0, jobs=1,
                             data=(data_dir / "cura_excerpt.gcode").read_bytes())
    buf = io.BytesIO()
    write_mcap(buf, pipeline.iter_samples(job), n_cables=cfg.n_cables, anchors_m=cfg.anchors(),
               rate_hz=job.rate_hz, metadata=pipeline.metadata(job))
    got = hashlib.sha256(buf.getvalue()).hexdigest()
    assert got == PLANNED_JOB_SHA256, f"MCAP of the planned job changed: sha256 {got}"


def _scene_and_samples(data):
    reader = make_reader(io.BytesIO(data), validate_crcs=True, decoder_factories=[DecoderFactory()])
    got = {t: [] for t in TOPICS}
    for _, channel, message, msg in reader.iter_decoded_messages():
        got[channel.topic].append((message.log_time, msg))
    return got


@pytest.mark.parametrize("n", [4, 5, 8])
def test_every_cable_is_drawn(n):
    """N anchors: the /tf anchors, one LINE_LIST segment anchor_k -> effector per cable, and
    N lengths and tensions in every trajectory record."""
    rng = np.random.default_rng(n)
    anchors = rng.normal(0, 2, (n, 3))
    k = 400
    pos = rng.normal(0, 0.3, (k, 3))
    idx = np.arange(k, dtype=np.int64)
    blk = SampleBlock(index=idx, t_s=idx / 1000.0, position_m=pos,
                      length_m=np.linalg.norm(pos[:, None] - anchors[None], axis=2),
                      e_mm=np.zeros(k), feature=np.zeros(k, np.int8),
                      gcode_line=np.ones(k, np.int64), speed_mps=np.zeros(k),
                      tension_n=rng.uniform(1, 50, (k, n)))
    _, data = write([blk], n_cables=n, anchors_m=anchors)
    got = _scene_and_samples(data)
    traj = [m for _, m in got["/cdpr/trajectory"]]
    np.testing.assert_array_equal([list(m.cable_tension) for m in traj], blk.tension_n)
    np.testing.assert_array_equal([list(m.cable_length) for m in traj], blk.length_m)
    assert [tr.child_frame_id for tr in got["/tf"][0][1].transforms] == [
        f"anchor_{i}" for i in range(1, n + 1)]
    for j, (_, m) in enumerate(got["/cdpr/cables/markers"]):
        pts = np.array([(p.x, p.y, p.z) for p in m.entities[0].lines[0].points])
        np.testing.assert_array_equal(pts[0::2], anchors)
        np.testing.assert_array_equal(pts[1::2], np.repeat(pos[33 * j][None], n, 0))


@pytest.mark.slow
def test_planned_four_cable_job():
    """configs/hangprinter-4.yaml (z up, flex compensated) planned on a short line: the
    decoded records carry the block's four lengths and tensions, the scene draws four
    cables to the written effector position, the metadata names the frame and the lengths."""
    from cdpr_slice2traj import pipeline
    from cdpr_slice2traj.config import load_config

    cfg = load_config(Path(__file__).resolve().parents[2] / "configs" / "hangprinter-4.yaml")
    pts = np.array([[0.0, 0.0, 0.3], [0.05, 0.0, 0.3], [0.05, 0.05, 0.35]])
    job = pipeline.plan_toolpaths(pipeline.toolpaths_from_points(pts), cfg, rate_hz=1000.0)
    blocks = list(pipeline.iter_samples(job))
    buf = io.BytesIO()
    write_mcap(buf, iter(blocks), n_cables=4, anchors_m=cfg.anchors(), rate_hz=1000.0,
               metadata=pipeline.metadata(job))
    ref = concat(blocks)
    got = _scene_and_samples(buf.getvalue())
    traj = [m for _, m in got["/cdpr/trajectory"]]
    np.testing.assert_array_equal([list(m.cable_tension) for m in traj], ref["tension_n"])
    np.testing.assert_array_equal([list(m.cable_length) for m in traj], ref["length_m"])
    assert ref["tension_n"].min() >= 2.0 - 1e-9
    cables = got["/cdpr/cables/markers"]
    assert len(cables) == len(range(0, len(traj), 33))
    for j, (_, m) in enumerate(cables):
        pts = np.array([(p.x, p.y, p.z) for p in m.entities[0].lines[0].points])
        assert pts.shape == (8, 3)
        np.testing.assert_array_equal(pts[0::2], cfg.anchors())
        np.testing.assert_array_equal(pts[1::2], np.repeat(ref["position_m"][33 * j][None], 4, 0))
    meta = next(make_reader(io.BytesIO(buf.getvalue())).iter_metadata())
    assert meta.metadata["frame"] == "robot frame, z up"
    assert "unstretched" in meta.metadata["cable_length"]
