"""Tests of ``cdpr-plan check``, the independent trajectory verifier.

Trajectories are built analytically here (inverse kinematics is |p - a_k|, written out in
this file) for the paper's robot, written as CSV (9 decimals, 1 kHz) and as MCAP (with a
protobuf class built at run time from a FileDescriptorProto), and checked.
"""
from __future__ import annotations

import importlib
import dataclasses
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from cdpr_slice2traj.check.checker import (CheckReport, check_arrays, check_main,
                                           check_trajectory, format_report)
from cdpr_slice2traj.check.kinematics import forward_kinematics
from cdpr_slice2traj.config import Limits, load_config
from cdpr_slice2traj.errors import InputError

CFG_PATH = Path(__file__).resolve().parents[2] / "configs" / "laval-3dof.yaml"
CFG = load_config(CFG_PATH)
A = CFG.anchors()
G = 9.81
RATE = 1000.0
P0, P1 = (-0.15, -0.1, 5.05), (0.15, 0.1, 4.95)     # the smooth reference move
D = float(np.linalg.norm(np.subtract(P1, P0)))


# ---------------------------------------------------------------------------- helpers

def ik(p, anchors=A):
    return np.linalg.norm(np.asarray(p)[:, None, :] - anchors[None], axis=2)


def minjerk(p0=P0, p1=P1, T=1.0, rate=RATE, rest=0.1):
    """Rest, a minimum-jerk straight move of duration T, rest. Returns t, positions."""
    n = int(round((T + 2 * rest) * rate)) + 1
    t = np.arange(n) / rate
    s = np.clip((t - rest) / T, 0.0, 1.0)
    s = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    return t, np.asarray(p0) + s[:, None] * (np.subtract(p1, p0))


def pulses(p0, u, a1, n1, a2, plateau=0, rate=RATE, rest=100):
    """Acceleration a1 along u (smooth sin^2 ramps, optional plateau of constant a1), then
    a smaller opposite pulse of peak a2 that brings the velocity back to exactly zero.
    Positions by double summation, so the central second difference is exactly a_k."""
    def shape(n, flat):
        r = np.sin(0.5 * np.pi * np.arange(n) / n) ** 2
        return np.concatenate([r, np.ones(flat), r[::-1]])
    s1 = a1 * shape(n1, plateau)
    s2 = shape(int(round(n1 * a1 / a2)), int(round(plateau * a1 / a2)))
    s2 *= -s1.sum() / s2.sum()
    acc = np.concatenate([np.zeros(rest), s1, s2, np.zeros(rest)])
    dt = 1.0 / rate
    vel = np.concatenate([[0.0], np.cumsum(acc[1:]) * dt])         # v_{k+1/2}
    pos = np.concatenate([[0.0], np.cumsum(vel[:-1]) * dt])
    p = np.asarray(p0) + pos[:, None] * np.asarray(u, float) / np.linalg.norm(u)
    return np.arange(len(p)) / rate, p, acc


def held_n(p, anchors=A, cfg=CFG):
    """The tensions (K, N) N that hold positions p (K, 3) on their second differences (at
    rest at both ends): the unique ones for three cables, least squares for more."""
    acc = np.zeros_like(p)
    acc[1:-1] = (p[2:] - 2 * p[1:-1] + p[:-2]) * RATE ** 2
    d = p[:, None, :] - anchors[None]
    M = np.transpose(d / np.linalg.norm(d, axis=2, keepdims=True), (0, 2, 1))
    w = np.array([0.0, 0.0, cfg.gravity_z_mps2]) - acc
    return np.stack([np.linalg.lstsq(M[k], w[k], rcond=None)[0] for k in range(len(p))]) \
        * cfg.robot.mass_kg


DEFAULT_COLS = ["t_s", "l1_m", "l2_m", "l3_m", "x_m", "y_m", "z_m", "e_mm"]


def write_csv(path, t, L, p=None, gline=None, columns=None):
    """CSV as the writer makes it: header with units, 9 decimals (ints for int columns)."""
    n = len(t)
    p = np.zeros((n, 3)) if p is None else p
    cols = {"t_s": t, "x_m": p[:, 0], "y_m": p[:, 1], "z_m": p[:, 2], "e_mm": np.zeros(n),
            "speed_mps": np.zeros(n), "feature": np.ones(n, dtype=np.int64),
            "gcode_line": np.zeros(n, np.int64) if gline is None else np.asarray(gline)}
    tau = held_n(p) if any(c.startswith("tension") for c in columns or ()) else None
    for k in range(L.shape[1]):
        cols[f"l{k + 1}_m"] = L[:, k]
        if tau is not None:
            cols[f"tension{k + 1}_n"] = tau[:, k]
        cols[f"motor{k + 1}_counts"] = np.round(L[:, k] * 1e4).astype(np.int64)
    names = columns or (["t_s"] + [f"l{k + 1}_m" for k in range(L.shape[1])] + DEFAULT_COLS[4:])
    fmts = ["%d" if cols[c].dtype.kind == "i" else "%.9f" for c in names]
    with open(path, "w") as fh:
        fh.write(",".join(names) + "\n")
        np.savetxt(fh, np.column_stack([cols[c] for c in names]), fmt=fmts, delimiter=",")
    return Path(path)


_CLS = None


def sample_class():
    """cdpr.TrajectorySample built from a FileDescriptorProto at run time (no protoc)."""
    global _CLS
    if _CLS is not None:
        return _CLS
    from foxglove_schemas_protobuf import Vector3_pb2
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    vec = descriptor_pb2.FileDescriptorProto()
    Vector3_pb2.DESCRIPTOR.CopyToProto(vec)
    pool.Add(vec)
    fd = descriptor_pb2.FileDescriptorProto(name="cdpr/TrajectorySample.proto", package="cdpr",
                                            syntax="proto3", dependency=[vec.name])
    en = fd.enum_type.add(name="Feature")
    for i, name in enumerate(["FEATURE_UNSPECIFIED", "BOUNDARY", "FILL", "TRAVEL"]):
        en.value.add(name=name, number=i)
    msg = fd.message_type.add(name="TrajectorySample")
    F = descriptor_pb2.FieldDescriptorProto
    for name, num, typ, lab, tname in [
            ("t", 1, F.TYPE_DOUBLE, F.LABEL_OPTIONAL, None),
            ("cable_length", 2, F.TYPE_DOUBLE, F.LABEL_REPEATED, None),
            ("cable_tension", 3, F.TYPE_DOUBLE, F.LABEL_REPEATED, None),
            ("position", 4, F.TYPE_MESSAGE, F.LABEL_OPTIONAL, ".foxglove.Vector3"),
            ("speed", 5, F.TYPE_DOUBLE, F.LABEL_OPTIONAL, None),
            ("e", 6, F.TYPE_DOUBLE, F.LABEL_OPTIONAL, None),
            ("feature", 7, F.TYPE_ENUM, F.LABEL_OPTIONAL, ".cdpr.Feature"),
            ("gcode_line", 8, F.TYPE_FIXED32, F.LABEL_OPTIONAL, None)]:
        f = msg.field.add(name=name, number=num, type=typ, label=lab)
        if tname:
            f.type_name = tname
    pool.Add(fd)
    _CLS = message_factory.GetMessageClass(pool.FindMessageTypeByName("cdpr.TrajectorySample"))
    return _CLS


def write_mcap(path, t, L, p=None, gline=None, compression=None, topic="/cdpr/trajectory",
               cls=None):
    from mcap.writer import CompressionType
    from mcap_protobuf.writer import Writer

    cls = cls or sample_class()
    comp = CompressionType.ZSTD if compression is None else compression
    tau = np.zeros((len(t), 0)) if p is None else held_n(p)
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=1 << 14, compression=comp)
        for k in range(len(t)):
            m = cls(t=float(t[k]), cable_length=[float(x) for x in L[k]],
                    cable_tension=[float(x) for x in tau[k]], speed=0.0, e=0.0, feature=2)
            if p is not None:
                m.position.x, m.position.y, m.position.z = (float(c) for c in p[k])
            if gline is not None:
                m.gcode_line = int(gline[k])
            ns = int(round(t[k] * 1e9))
            w.write_message(topic, m, log_time=ns, publish_time=ns)
        w.finish()
    return Path(path)


def with_limits(cfg=CFG, **kw):
    return dataclasses.replace(cfg, limits=dataclasses.replace(cfg.limits, **kw))


def failing(report: CheckReport) -> set[str]:
    return {q.key for q in report.failures}


@pytest.fixture(scope="module")
def smooth():
    t, p = minjerk()
    return t, p, np.round(ik(p), 9)


# ---------------------------------------------------------------------------- FK

def test_fk_ik_round_trip_three_cables():
    rng = np.random.default_rng(3)
    p = np.column_stack([rng.uniform(-1.5, 1.5, 20000), rng.uniform(-1.5, 1.5, 20000),
                         rng.uniform(0.5, 8.0, 20000)])
    q, resid = forward_kinematics(ik(p), A)
    assert np.max(np.abs(q - p)) < 1e-9
    assert np.max(resid) < 1e-9


def test_fk_picks_the_solution_below_the_anchors():
    p = np.array([[0.2, -0.3, 5.0], [0.0, 0.0, 0.5]])
    q, _ = forward_kinematics(ik(p), A)
    assert np.allclose(q, p, atol=1e-9)          # not the mirror image above the anchors


@pytest.mark.parametrize("anchors", [
    np.array([[4.0, 4.0, 0.0], [-4.0, 4.0, 0.0], [-4.0, -4.0, 0.0], [4.0, -4.0, 0.0]]),
    np.array([[4.0, 4.0, 0.3], [-4.0, 4.0, -0.2], [-4.0, -4.0, 0.0], [4.0, -4.0, 1.0],
              [0.0, 5.0, 0.5]])])
def test_fk_ik_round_trip_more_cables(anchors):
    rng = np.random.default_rng(4)
    p = np.column_stack([rng.uniform(-2, 2, 5000), rng.uniform(-2, 2, 5000),
                         rng.uniform(2.0, 7.0, 5000)])
    q, resid = forward_kinematics(ik(p, anchors), anchors)
    assert np.max(np.abs(q - p)) < 1e-9
    assert np.max(resid) < 1e-9


def test_fk_residual_flags_inconsistent_lengths():
    anchors = np.array([[4.0, 4.0, 0.0], [-4.0, 4.0, 0.0], [-4.0, -4.0, 0.0], [4.0, -4.0, 0.0]])
    L = ik(np.array([[0.1, 0.2, 5.0]]), anchors)
    L[0, 2] += 0.01                               # one cable 10 mm too long
    assert forward_kinematics(L, anchors)[1][0] > 1e-3
    L3 = ik(np.array([[0.1, 0.2, 5.0]]))
    L3[0, 0] = 1.0                                # spheres that do not meet
    assert forward_kinematics(L3, A)[1][0] > 0.1


# ---------------------------------------------------------------------------- passing

def test_smooth_move_passes_csv(tmp_path, smooth):
    t, p, L = smooth
    gl = 10 + np.arange(len(t)) // 100
    path = write_csv(tmp_path / "ok.csv", t, L, p, gl,
                     columns=DEFAULT_COLS + ["speed_mps", "tension1_n", "tension2_n", "tension3_n",
                                             "feature", "gcode_line", "motor1_counts"])
    r = check_trajectory(path, CFG)
    assert r.ok, format_report(r)
    assert r.n_samples == len(t) and r.rate_hz == RATE and r.rate_source == "config"
    sp = r.quantity("speed")
    assert sp.worst == pytest.approx(1.875 * D, rel=1e-4)            # min-jerk peak speed
    assert sp.t_s == pytest.approx(0.6, abs=0.002)
    assert sp.gcode_line == 10 + sp.sample // 100
    assert sp.position_m == pytest.approx((np.add(P0, P1) / 2).tolist(), abs=1e-4)
    assert r.quantity("accel").worst == pytest.approx(10 / math.sqrt(3) * D, rel=1e-3)
    jt = r.quantity("tangential_jerk")
    assert jt.worst == pytest.approx(60 * D, abs=3.0)          # jerk at the start or the end
    assert min(abs(jt.t_s - 0.1), abs(jt.t_s - 1.1)) < 0.01
    assert r.quantity("fk_residual").worst < 1e-8
    assert 2.0 < r.quantity("tension_min").worst < r.quantity("tension_max").worst < 8.0


def test_smooth_move_passes_mcap_and_agrees_with_csv(tmp_path, smooth):
    t, p, L = smooth
    gl = 10 + np.arange(len(t)) // 100
    rc = check_trajectory(write_csv(tmp_path / "a.csv", t, L, p, gl,
                                    columns=DEFAULT_COLS + ["gcode_line"]), CFG)
    rm = check_trajectory(write_mcap(tmp_path / "a.mcap", t, L, p, gl), CFG)
    assert rm.ok and rm.format == "mcap", format_report(rm)
    assert {q.key for q in rm.quantities} - {q.key for q in rc.quantities} == {
        "written_tension_margin", "written_tension_force"}        # the MCAP carries tensions
    for qc in rc.quantities:
        qm = rm.quantity(qc.key)
        assert qm.worst == pytest.approx(qc.worst, rel=1e-6, abs=1e-9), qc.key
        assert qm.gcode_line == qc.gcode_line


@pytest.mark.parametrize("comp", ["NONE", "LZ4"])
def test_mcap_compression_and_reader_against_the_mcap_library(tmp_path, smooth, comp):
    from mcap.reader import make_reader
    from mcap.writer import CompressionType
    from mcap_protobuf.decoder import DecoderFactory

    t, p, L = smooth
    t, L = t[:300], L[:300]
    gl = np.arange(300) % 7                       # 0 = none: field left out by protobuf
    path = write_mcap(tmp_path / "c.mcap", t, L, gline=gl, compression=getattr(CompressionType, comp))
    with open(path, "rb") as fh:
        ref = [(m.t, list(m.cable_length), m.gcode_line) for _, _, _, m in
               make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    from cdpr_slice2traj.check.read_mcap import mcap_blocks
    blocks = list(mcap_blocks(str(path), 3, 64))
    got_t = np.concatenate([b.t for b in blocks])
    got_l = np.concatenate([b.lengths for b in blocks], axis=1).T
    got_g = np.concatenate([b.gcode_line for b in blocks])
    assert np.array_equal(got_t, [r[0] for r in ref])
    assert np.array_equal(got_l, [r[1] for r in ref])
    assert np.array_equal(got_g, [r[2] for r in ref])


def test_streaming_blocks_give_the_same_answer(tmp_path, smooth):
    t, p, L = smooth
    L = L.copy()
    L[500] = np.round(ik(p[500:501] + [0.0, 0.0, 0.005])[0], 9)   # a jump: failures too
    path = write_csv(tmp_path / "s.csv", t, L)
    whole = check_trajectory(path, CFG)
    mpath = write_mcap(tmp_path / "s.mcap", t, L)
    for r in (check_trajectory(path, CFG, chunk_bytes=997), check_trajectory(path, CFG, chunk_bytes=80),
              check_trajectory(mpath, CFG, mcap_batch=5), check_arrays(t, L, CFG, block=7)):
        for a, b in zip(whole.quantities, r.quantities):
            assert a.worst == pytest.approx(b.worst, rel=1e-12), a.key
            assert (a.sample, a.n_over, a.cable) == (b.sample, b.n_over, b.cable), a.key


def test_rate_taken_from_the_file(tmp_path):
    t, p = minjerk(T=1.5, rate=62.5, rest=0.2)
    r = check_trajectory(write_csv(tmp_path / "r.csv", t, np.round(ik(p), 9)), CFG)
    assert r.ok, format_report(r)
    assert r.rate_source == "file" and r.rate_hz == pytest.approx(62.5, rel=1e-12)
    assert any("62.5 Hz" in n for n in r.notes)


# ---------------------------------------------------------------------------- failing

def test_too_fast(tmp_path):
    t, p = minjerk(T=1.0 / 3.2)
    r = check_trajectory(write_csv(tmp_path / "f.csv", t, np.round(ik(p), 9)), CFG)
    assert "speed" in failing(r)
    assert r.quantity("speed").worst == pytest.approx(3.2 * 1.875 * D, rel=1e-3)
    assert check_main(tmp_path / "f.csv", CFG, stream=io.StringIO()) == 1


def test_too_much_acceleration_only(tmp_path):
    t, p = minjerk((-0.3, 0, 5.0), (0.3, 0, 5.0), T=0.9)
    r = check_trajectory(write_csv(tmp_path / "a.csv", t, np.round(ik(p), 9)), CFG)
    assert failing(r) == {"accel"}, format_report(r)
    assert r.quantity("accel").worst == pytest.approx(10 / math.sqrt(3) * 0.6 / 0.81, rel=1e-3)


def test_jerk_violation_only(tmp_path):
    t, p = minjerk((0, 0, 5.0), (0.1, 0, 5.0), T=0.45)
    r = check_trajectory(write_csv(tmp_path / "j.csv", t, np.round(ik(p), 9)), CFG)
    assert failing(r) == {"tangential_jerk"}, format_report(r)
    assert r.quantity("tangential_jerk").worst == pytest.approx(60 * 0.1 / 0.45 ** 3, rel=0.05)


@pytest.mark.parametrize("a1", [6.5, 9.5, 12.0])
def test_slack_cable_from_downward_acceleration(tmp_path, a1):
    # +z is down: accelerating downward unloads the cables (tau = W (g - a)); near g, slack
    t, p, acc = pulses((0, 0, 4.9), (0, 0, 1), a1, 60, 1.5)
    r = check_trajectory(write_csv(tmp_path / "slack.csv", t, np.round(ik(p), 9)), CFG)
    q = r.quantity("tension_min")
    assert not q.ok and "tension_max" not in failing(r)
    assert q.worst < 2.0 and q.cable is not None
    assert acc[q.sample] > 0.9 * a1                   # found during the downward push
    assert q.to_dict()["worst_n"] == pytest.approx(q.worst * CFG.robot.mass_kg)


def test_overloaded_cable_from_upward_acceleration(tmp_path):
    # accelerating upward (-z, towards the spools) loads the cables
    t, p, acc = pulses((0, 0, 5.1), (0, 0, -1), 7.0, 60, 1.5)
    r = check_trajectory(write_csv(tmp_path / "over.csv", t, np.round(ik(p), 9)), CFG)
    q = r.quantity("tension_max")
    assert not q.ok and r.quantity("tension_min").ok
    assert q.worst > 8.05 and acc[q.sample] > 6.3


def test_heavier_end_effector_reports_newtons():
    cfg = dataclasses.replace(CFG, robot=dataclasses.replace(CFG.robot, mass_kg=2.5))
    t, p = minjerk()
    r = check_arrays(t, ik(p), cfg)
    q = r.quantity("tension_max")
    assert q.to_dict()["worst_n"] == pytest.approx(2.5 * q.worst)
    assert "N)" in format_report(r)


@pytest.mark.parametrize("at", [500, 40])          # mid-move, and at rest
def test_position_jump_is_reported_as_a_jump(tmp_path, smooth, at):
    t, p, L = smooth
    p = p.copy()
    p[at] += np.array([0.003, 0.0, 0.004])           # one sample displaced by 5 mm
    r = check_trajectory(write_csv(tmp_path / "jump.csv", t, np.round(ik(p), 9)), CFG)
    assert {"speed", "accel", "step"} <= failing(r)
    step = r.quantity("step")
    assert step.sample in (at, at + 1) and step.worst > 0.0045
    assert r.quantity("accel").worst > 5000          # 2 * 5 mm / dt^2
    assert r.quantity("accel").sample == at
    assert "jump" in format_report(r)


def test_not_starting_at_rest_shows_at_the_start(tmp_path):
    t, p = minjerk(rest=0.0)
    t, p = t[300:] - t[300], p[300:]                 # cut in the middle of the move
    r = check_arrays(t, ik(p), CFG)
    assert r.quantity("accel").sample == 0 and not r.ok


# ---------------------------------------------------------------------------- tensions

@pytest.mark.parametrize("u", [(0, 0, 1), (1, 1, 0), (1, -0.5, -0.7)])
def test_tension_agrees_with_analytic_at_constant_acceleration(tmp_path, u):
    a0 = 2.5
    t, p, acc = pulses((-0.1, 0.05, 5.0), u, a0, 40, 1.0, plateau=300)
    uu = np.asarray(u, float) / np.linalg.norm(u)
    # analytic tau = M^-1 (g - a), solved here with numpy.linalg
    E = p[:, None, :] - A[None]
    E = E / np.linalg.norm(E, axis=2, keepdims=True)
    rhs = np.array([0, 0, G])[None, :] - acc[:, None] * uu[None, :]
    tau = np.linalg.solve(np.transpose(E, (0, 2, 1)), rhs[:, :, None])[:, :, 0]
    flat = np.flatnonzero(np.abs(acc - a0) < 1e-12)
    assert len(flat) == 300
    exact = check_arrays(t, ik(p), CFG)               # lengths in full precision
    tmin, tmax = exact.quantity("tension_min"), exact.quantity("tension_max")
    assert tmin.worst == pytest.approx(tau.min(), abs=1e-6)
    assert tmax.worst == pytest.approx(tau.max(), abs=1e-6)
    k = tmin.sample
    assert tmin.worst == pytest.approx(tau[k].min(), abs=1e-6) and tmin.cable == tau[k].argmin() + 1
    if u == (0, 0, 1):                                # vertical: tau = (1 - a/g) M^-1 g
        f = np.linalg.solve(np.transpose(E[flat], (0, 2, 1)), np.tile([0, 0, G], (len(flat), 1))[:, :, None])[:, :, 0]
        assert tau[flat] == pytest.approx((1 - a0 / G) * f, abs=1e-12)
        assert k in flat
    # the same through a CSV written with 9 decimals at 1 kHz
    r = check_trajectory(write_csv(tmp_path / "c.csv", t, np.round(ik(p), 9)), CFG)
    assert r.quantity("tension_min").worst == pytest.approx(tau.min(), abs=5e-3)
    assert r.quantity("tension_max").worst == pytest.approx(tau.max(), abs=5e-3)
    assert r.quantity("accel").worst == pytest.approx(a0, abs=0.02)


def test_static_workspace_and_tension_tolerance():
    t = np.arange(200) / RATE
    p = np.tile([0.9, -0.9, 4.5], (200, 1))
    f = np.linalg.solve(np.transpose((p[0] - A) / np.linalg.norm(p[0] - A, axis=1)[:, None]),
                        [0, 0, G])
    r = check_arrays(t, ik(p), CFG)
    assert r.quantity("static_tension_min").worst == pytest.approx(f.min(), abs=1e-9)
    tol = CFG.check.tension_tol_npkg
    assert check_arrays(t, ik(p), with_limits(tension_min_npkg=f.min() + 0.8 * tol)).ok
    bad = check_arrays(t, ik(p), with_limits(tension_min_npkg=f.min() + 1.2 * tol))
    assert failing(bad) == {"tension_min", "static_tension_min"}
    assert bad.quantity("static_tension_min").n_over == 200


def test_relative_tolerance_on_a_limit():
    t, p = minjerk((-0.1, 0, 5.0), (0.1, 0, 5.0), T=1.0)
    v = 1.875 * 0.2
    tol = CFG.check.rel_tol
    only = dataclasses.replace(CFG, limits=Limits(speed_mps=v / (1 + 0.9 * tol)))
    assert check_arrays(t, ik(p), only).ok
    only = dataclasses.replace(CFG, limits=Limits(speed_mps=v / (1 + 1.1 * tol)))
    # the per-sample step |dp| ~ v dt is held to v_max dt as well
    assert failing(check_arrays(t, ik(p), only)) == {"speed", "step"}


def test_cable_limits_from_the_lengths(smooth):
    t, p, L = smooth
    ls = np.abs(np.gradient(L, 1 / RATE, axis=0)).max()
    r = check_arrays(t, L, with_limits(cable_speed_mps=0.9 * ls, cable_accel_mps2=100.0,
                                       cable_jerk_mps3=1000.0))
    assert failing(r) == {"cable_speed"}
    assert r.quantity("cable_speed").worst == pytest.approx(ls, rel=1e-3)
    assert r.quantity("cable_speed").cable == int(np.abs(np.diff(L, axis=0)).max(axis=0).argmax()) + 1


def test_four_cables(tmp_path):
    anchors = [[4.0, 4.0, 0.0], [-4.0, 4.0, 0.0], [-4.0, -4.0, 0.0], [4.0, -4.0, 0.0]]
    cfg = dataclasses.replace(CFG, robot=dataclasses.replace(CFG.robot, anchors_m=tuple(
        tuple(a) for a in anchors)), limits=dataclasses.replace(CFG.limits, tension_min_npkg=0.5))
    t, p = minjerk((-0.2, 0.1, 5.0), (0.2, -0.1, 5.1))
    L = np.round(ik(p, np.array(anchors)), 9)
    r = check_trajectory(write_csv(tmp_path / "4.csv", t, L), cfg)
    assert r.ok and r.n_cables == 4, format_report(r)
    assert any("tension margin is the best" in n for n in r.notes)
    L[600, 1] += 0.002                               # one cable 2 mm off: no point fits
    bad = check_trajectory(write_csv(tmp_path / "4b.csv", t, L), cfg)
    assert "fk_residual" in failing(bad) and bad.quantity("fk_residual").sample == 600


# ---------------------------------------------------------------------------- bad files

def _raises(path, match, line=None, cfg=CFG):
    with pytest.raises(InputError, match=match) as ei:
        check_trajectory(path, cfg)
    assert ei.value.file == str(path)
    if line is not None:
        assert ei.value.line == line
    return ei.value


@pytest.mark.parametrize("row", [500, 1100])       # before and after the grid is decided
def test_non_uniform_time(tmp_path, smooth, row):
    t, p, L = smooth
    for name, tt, LL in [("gap", np.delete(t, row), np.delete(L, row, axis=0)),
                         ("dup", np.insert(t, row, t[row - 1]), np.insert(L, row, L[row - 1], axis=0)),
                         ("jitter", t + np.where(np.arange(len(t)) == row, 1e-6, 0.0), L)]:
        path = write_csv(tmp_path / f"{name}.csv", tt, LL)
        err = _raises(path, "non-uniform time", line=row + 2)
        assert f"sample {row}" in str(err) and str(err).startswith(f"{path}:{row + 2}:")
    path = write_mcap(tmp_path / "gap.mcap", np.delete(t, row), np.delete(L, row, axis=0))
    assert f"message {row}" in str(_raises(path, "non-uniform time"))


def test_time_must_start_at_zero(tmp_path, smooth):
    t, p, L = smooth
    _raises(write_csv(tmp_path / "t0.csv", t + 0.5, L), "start at 0", line=2)


def test_bad_csv_files(tmp_path, smooth):
    t, p, L = smooth
    path = write_csv(tmp_path / "ok.csv", t, L)
    lines = path.read_text().splitlines()
    cases = {
        "nocol": ([lines[0].replace("l3_m", "l3")] + lines[1:], "missing column.*l3_m", 1),
        "nonnum": (lines[:10] + [lines[10].replace(lines[10].split(",")[2], "abc", 1)] + lines[11:],
                   "sample 9: column 'l2_m' is not a number", 11),
        "nan": (lines[:5] + ["nan" + lines[5][lines[5].index(","):]] + lines[6:],
                "column 't_s' is not a number", 6),
        "short": (lines[:20] + [",".join(lines[20].split(",")[:-1])] + lines[21:], "fields", 21),
        "long": (lines[:20] + [lines[20] + ",1.0"] + lines[21:], "more than", 21),
        "empty": ([], "empty file", None),
        "header": (lines[:1], "no samples", None),
        "dup": ([lines[0].replace("x_m", "l1_m")] + lines[1:], "twice", 1),
        "morecables": ([lines[0].replace("e_mm", "l4_m")] + lines[1:], "config has 3 cables", 1),
    }
    for name, (text, match, line) in cases.items():
        f = tmp_path / f"{name}.csv"
        f.write_text("\n".join(text) + ("\n" if text else ""))
        _raises(f, match, line)
    _raises(tmp_path / "missing.csv", "cannot read")
    # comments, blank lines, CRLF and a missing final newline are fine
    f = tmp_path / "crlf.csv"
    f.write_bytes(("# made by a test\r\n" + "\r\n".join(lines[:50] + [""] + lines[50:])).encode())
    r = check_trajectory(f, CFG)
    assert r.ok and r.n_samples == len(t)


def test_bad_mcap_files(tmp_path, smooth):
    t, p, L = smooth
    t, L = t[:200], L[:200]
    _raises(write_mcap(tmp_path / "n.mcap", t, L[:, :2]), "has 2 cable lengths")
    path = write_mcap(tmp_path / "w.mcap", t, L, topic="/other")
    _raises(path, "no samples")
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
    from mcap_protobuf.writer import Writer
    with open(tmp_path / "s.mcap", "wb") as fh:
        w = Writer(fh)
        w.write_message("/cdpr/trajectory", Vector3(x=1.0), log_time=0, publish_time=0)
        w.finish()
    _raises(tmp_path / "s.mcap", "expected protobuf cdpr.TrajectorySample")
    (tmp_path / "x.mcap").write_bytes(b"not an mcap file at all")
    _raises(tmp_path / "x.mcap", "not a valid MCAP")
    good = write_mcap(tmp_path / "g.mcap", t, L).read_bytes()
    (tmp_path / "cut.mcap").write_bytes(good[:len(good) // 2])
    _raises(tmp_path / "cut.mcap", "truncated")


# ---------------------------------------------------------------------------- report

def test_report_dict_table_and_main(tmp_path, smooth):
    t, p, L = smooth
    path = write_csv(tmp_path / "m.csv", t, L)
    out = io.StringIO()
    assert check_main(path, CFG, json_out=tmp_path / "r.json", stream=out) == 0
    d = json.loads((tmp_path / "r.json").read_text())
    assert d["ok"] is True and d["n_samples"] == len(t)
    keys = [q["key"] for q in d["quantities"]]
    assert {"speed", "accel", "tangential_jerk", "tension_min", "tension_max",
            "static_tension_min", "step", "fk_residual"} <= set(keys)
    tm = next(q for q in d["quantities"] if q["key"] == "tension_max")
    assert tm["limit_n"] == 8.0 and tm["ok"] is True and len(tm["position_m"]) == 3
    text = out.getvalue()
    assert "speed |v|" in text and "result: OK" in text and "tangential jerk" in text
    r = check_trajectory(path, with_limits(accel_mps2=1.0))
    assert "result: FAIL" in format_report(r) and "acceleration" in format_report(r)
    assert json.dumps(r.to_dict())                     # JSON-safe (no inf / nan floats)


# ---------------------------------------------------------------------------- the writers

def test_reads_what_the_project_writers_write(tmp_path, smooth):
    """The checker (check/) shares no code with the writers; here the test alone uses them,
    to pin the formats: the writers' CSV (all extra columns) and MCAP (other topics,
    metadata record, a non-zero start time) check like the hand-written files."""
    out_csv = importlib.import_module("cdpr_slice2traj.output.csvfile")
    out_mcap = importlib.import_module("cdpr_slice2traj.output.mcap")
    from cdpr_slice2traj.types import SampleBlock

    t, p, L = smooth
    n = len(t)
    gl = 10 + np.arange(n) // 100

    def blocks():
        for s in range(0, n, 500):
            sl = slice(s, s + 500)
            k = len(t[sl])
            yield SampleBlock(index=np.arange(s, s + k), t_s=np.arange(s, s + k) / RATE,
                              position_m=p[sl], length_m=ik(p[sl]), e_mm=np.zeros(k),
                              feature=np.ones(k, np.int8), gcode_line=gl[sl],
                              speed_mps=np.zeros(k), tension_n=tau[sl],
                              motor_counts=np.round(ik(p[sl]) * 1e4))
    tau = held_n(p)
    ref = check_arrays(t, ik(p), CFG, gcode_line=gl, tensions=tau)   # the doubles written
    with open(tmp_path / "w.csv", "wb") as fh:
        out_csv.write_csv(fh, blocks(), n_cables=3,
                          columns=("speed", "tension", "feature", "gcode_line", "motor"))
    with open(tmp_path / "w.mcap", "wb") as fh:
        out_mcap.write_mcap(fh, blocks(), n_cables=3, anchors_m=A, rate_hz=RATE,
                            metadata={"rate_hz": repr(RATE), "config_yaml": CFG.source},
                            start_time_ns=1_700_000_000_000_000_000, chunk_size=1 << 15)
    rounded = check_arrays(t, np.round(ik(p), 9), CFG, gcode_line=gl, tensions=np.round(tau, 9))
    for name, src, want, rel in (("w.csv", "config", rounded, 2e-3),
                                 ("w.mcap", "file metadata", ref, 1e-9)):
        r = check_trajectory(tmp_path / name, CFG)
        assert r.ok and r.n_samples == n and r.rate_source == src, format_report(r)
        assert not any("another robot config" in x for x in r.notes)
        for a, b in zip(want.quantities, r.quantities):
            assert b.worst == pytest.approx(a.worst, rel=rel, abs=1e-8), (name, a.key)
            assert b.gcode_line == a.gcode_line or a.key in ("tangential_jerk", "jerk")


# ---------------------------------------------------------------------------- MCAP time base

def _write_mcap_times(path, t_field, log_ns, L, cls=None):
    """An MCAP of cdpr.TrajectorySample with the given t fields and log times (ns)."""
    from mcap.writer import CompressionType
    from mcap_protobuf.writer import Writer

    cls = cls or sample_class()
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=1 << 14, compression=CompressionType.ZSTD)
        for k in range(len(L)):
            m = cls(cable_length=[float(x) for x in L[k]])
            if t_field is not None:
                m.t = float(t_field[k])
            w.write_message("/cdpr/trajectory", m, log_time=int(log_ns[k]),
                            publish_time=int(log_ns[k]))
        w.finish()
    return Path(path)


MCAP_STARTS = {
    # name: (offset of the t field in s, offset of log_time in ns, t fields written)
    "log_time_at_the_epoch": (0.0, 1_700_000_000_000_000_000, True),
    "t_starts_at_12.5_s": (12.5, 12_500_000_000, True),
    "t_and_log_time_at_the_epoch": (1.7e9, 1_700_000_000_000_000_000, True),
    "t_offset_log_time_zero": (3.0, 0, True),
    "no_t_fields": (0.0, 5_000_000_000, False),
}


@pytest.mark.parametrize("case", sorted(MCAP_STARTS))
def test_mcap_time_base_is_the_first_message(tmp_path, smooth, case):
    """A file that does not start at time 0 (log_time or t, or both) checks exactly like one
    that does: the time base is the first message."""
    t, p, L = smooth
    dt_s, dt_ns, with_t = MCAP_STARTS[case]
    ns = np.round(t * 1e9).astype(np.int64)
    ref = check_trajectory(_write_mcap_times(tmp_path / "ref.mcap", t, ns, L), CFG)
    path = _write_mcap_times(tmp_path / "x.mcap", t + dt_s if with_t else None, ns + dt_ns, L)
    r = check_trajectory(path, CFG)
    assert r.n_samples == len(t) and r.dt_s == pytest.approx(1 / RATE, rel=1e-12)
    assert r.duration_s == pytest.approx(ref.duration_s, abs=1e-12)
    for a, b in zip(ref.quantities, r.quantities):
        assert (b.key, b.worst, b.sample, b.n_over) == (a.key, a.worst, a.sample, a.n_over)
    if dt_s or not with_t:
        assert any("first message" in n or "no t field" in n for n in r.notes), r.notes
    # and through the command line
    from click.testing import CliRunner
    from cdpr_slice2traj.cli import main
    res = CliRunner().invoke(main, ["check", str(path), "-c", str(CFG_PATH)])
    assert res.exit_code == (0 if ref.ok else 1), res.output
    assert "Traceback" not in res.output and "samples at 1000 Hz" in res.output


def test_mcap_t_and_log_time_that_disagree_are_refused(tmp_path, smooth):
    t, p, L = smooth
    ns = np.round(t * 1e9).astype(np.int64) + 7_000_000_000
    tf = t + 2.0
    tf[300:] += 0.004                       # t jumps 4 ms, log_time does not
    err = _raises(_write_mcap_times(tmp_path / "d.mcap", tf, ns, L), "disagrees with")
    assert "message 300" in str(err)
