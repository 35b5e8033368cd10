"""smooth_fill(): boundary/travel untouched, fill within the tolerance, ends exact."""
from __future__ import annotations

import importlib
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdpr_slice2traj.config import Bed, load_config_text
from cdpr_slice2traj.smooth.fill import smooth_fill
from cdpr_slice2traj.types import BOUNDARY, FILL, TRAVEL, Toolpaths

CFG_TEXT = """
robot:
  anchors_m: [[5.0655, -1.9978, -0.0652], [-5.1958, -2.3085, -0.0096], [0.1302, 4.3064, 0.0747]]
  mass_kg: 1.0
limits: {tension_min_npkg: 2.0, tension_max_npkg: 8.0}
"""
METHODS = ("blend", "moving_average", "spline")


def cfg_for(method, tolerance_mm=0.2, window=5):
    cfg = load_config_text(CFG_TEXT)
    sm = dataclasses.replace(cfg.gcode.smoothing, method=method, tolerance_mm=tolerance_mm,
                             window=window)
    return dataclasses.replace(cfg, gcode=dataclasses.replace(cfg.gcode, smoothing=sm))


def toolpaths(polylines, kinds, caps=None):
    pts = np.vstack(polylines)
    n = len(pts)
    off = np.concatenate([[0], np.cumsum([len(p) for p in polylines])]).astype(np.int64)
    cap = np.full(n, 0.08) if caps is None else np.concatenate(caps)
    exact = np.zeros(n, bool)
    exact[off[:-1]] = exact[off[1:] - 1] = True
    return Toolpaths(pts, off, np.array(kinds, np.int8), np.arange(n, dtype=float),
                     np.arange(1, n + 1, dtype=np.int64), cap, exact)


def path(tp, p):
    return tp.points_m[tp.offsets[p]:tp.offsets[p + 1]]


def _pt_poly(q, poly):
    """Distance of each point in q (K, 3) to the polyline poly (N, 3)."""
    a, b = poly[:-1], poly[1:]
    d = b - a
    l2 = np.einsum("ij,ij->i", d, d)
    w = q[:, None, :] - a[None]
    t = np.clip(np.einsum("kij,ij->ki", w, d) / np.where(l2 > 0, l2, 1.0), 0.0, 1.0)
    return np.linalg.norm(w - t[..., None] * d[None], axis=2).min(axis=1)


def hausdorff(p, q):
    return max(_pt_poly(q, p).max(), _pt_poly(p, q).max())


def zigzag(lengths_mm, turns_deg, z_m=5.0, origin=(0.1, -0.2)):
    """Polyline in the horizontal plane: segment lengths and signed turns at the vertices."""
    pts = [np.array([origin[0], origin[1], z_m])]
    heading = 0.3
    for i, length in enumerate(lengths_mm):
        if i:
            heading += math.radians(turns_deg[i - 1])
        step = length / 1000.0 * np.array([math.cos(heading), math.sin(heading), 0.0])
        pts.append(pts[-1] + step)
    return np.array(pts)


# --------------------------------------------------------------------------- unchanged

def test_none_changes_nothing():
    poly = zigzag([10, 10, 10], [90, -90])
    tp = toolpaths([poly], [FILL])
    out = smooth_fill(tp, cfg_for("none"))
    assert np.array_equal(out.points_m, tp.points_m) and out.smoothing_deviation_m == 0.0


@pytest.mark.parametrize("method", METHODS)
def test_boundary_and_travel_are_never_changed(method):
    polys = [zigzag([5, 8, 3, 6], [90, 120, -60]), zigzag([10, 10, 10], [90, -90]),
             zigzag([4, 4, 4, 4], [150, -150, 150]), zigzag([7, 2, 7], [-90, -90])]
    kinds = [BOUNDARY, FILL, TRAVEL, FILL]
    tp = toolpaths(polys, kinds)
    out = smooth_fill(tp, cfg_for(method))
    assert out.kind.tolist() == kinds
    for p in (0, 2):
        a, b = slice(tp.offsets[p], tp.offsets[p + 1]), slice(out.offsets[p], out.offsets[p + 1])
        assert np.array_equal(tp.points_m[a], out.points_m[b])
        for col in ("e_mm", "line", "speed_cap_mps", "exact"):
            assert np.array_equal(getattr(tp, col)[a], getattr(out, col)[b])
    for p in (1, 3):
        assert len(path(out, p)) > len(path(tp, p))           # fill corners were rounded
    assert 0 < out.smoothing_deviation_m <= 0.2e-3
    assert out.dwells is tp.dwells and out.events is tp.events


def test_boundary_paths_pass_through_every_gcode_vertex_after_smoothing():
    from cdpr_slice2traj.frontend.segment import bed_to_robot, segment
    from frontend.test_segment import cfg_with, make_moves

    square = [(0, 0), (20, 0), (20, 20), (0, 20), (0, 0)]
    recs = [dict(x=x, y=y, z=0.2, e=float(i), f=30.0, feat=0) for i, (x, y) in enumerate(square)]
    zz = [(2 + 2 * i, 2 + 16 * (i % 2)) for i in range(8)]
    recs += [dict(x=x, y=y, z=0.2, e=5.0 + i, feat=1) for i, (x, y) in enumerate(zz)]
    mv = make_moves(recs, names=("external perimeter", "solid infill"), start=(0, 0, 0.2))
    base = cfg_with(bed=Bed(origin_m=(-0.05, 0.03, 5.0), rotation_deg=20.0, flip_z=True))
    for method in METHODS:
        cfg = dataclasses.replace(base, gcode=dataclasses.replace(
            base.gcode, smoothing=cfg_for(method).gcode.smoothing))
        tp = smooth_fill(segment(mv, cfg), cfg)
        assert tp.kind[0] == BOUNDARY and tp.kind[1] == FILL
        verts = bed_to_robot(np.array([[x, y, 0.2] for x, y in square]), cfg.gcode.bed)
        got = path(tp, 0)
        d = np.linalg.norm(verts[:, None, :] - got[None], axis=2).min(axis=1)
        assert d.max() < 1e-6
        assert tp.exact[tp.offsets[0]:tp.offsets[1]].all()
        assert len(path(tp, 1)) > len(zz)


# --------------------------------------------------------------------------- tolerance

@st.composite
def zigzags(draw):
    n = draw(st.integers(2, 24))
    lengths = draw(st.lists(st.floats(0.05, 40.0), min_size=n, max_size=n))
    turns = draw(st.lists(st.one_of(st.floats(-179.9, 179.9), st.sampled_from([90.0, -90.0, 180.0, 0.0])),
                          min_size=n - 1, max_size=n - 1))
    tol = draw(st.sampled_from([0.2, 0.05, 0.5]))
    return zigzag(lengths, turns), tol


@pytest.mark.parametrize("method", METHODS)
@settings(derandomize=True, deadline=None, max_examples=100)
@given(case=zigzags())
def test_every_method_stays_within_tolerance_and_keeps_endpoints(method, case):
    poly, tol_mm = case
    tp = toolpaths([poly], [FILL])
    out = smooth_fill(tp, cfg_for(method, tolerance_mm=tol_mm))
    q = path(out, 0)
    tol = tol_mm * 1e-3
    assert np.array_equal(q[0], poly[0]) and np.array_equal(q[-1], poly[-1])
    h = hausdorff(poly, q)
    assert h <= tol * (1 + 1e-9)
    assert out.smoothing_deviation_m <= tol
    assert out.smoothing_deviation_m >= h - 1e-12             # the report is an upper bound
    assert np.all(np.linalg.norm(np.diff(q, axis=0), axis=1) > 0)
    assert np.all(np.diff(out.e_mm) >= -1e-12)                # e stays monotone
    assert out.exact[0] and out.exact[-1]
    if method == "blend":                                       # chords too, not only vertices
        t = np.linspace(0.0, 1.0, 7)[:, None, None]
        dense = (q[:-1] + t * (q[1:] - q[:-1])).reshape(-1, 3)
        assert _pt_poly(dense, poly).max() <= tol * (1 + 1e-9)


def test_blend_corner_is_circular_and_as_large_as_the_tolerance_allows():
    poly = zigzag([50, 50], [90.0])
    out = smooth_fill(toolpaths([poly], [FILL]), cfg_for("blend"))
    q = path(out, 0)
    assert np.isclose(hausdorff(poly, q), 0.2e-3, rtol=1e-4)
    arc = q[1:-1]
    d = 0.2e-3 / math.tan(math.radians(90.0) / 4)               # tangent length
    r = d / math.tan(math.radians(90.0) / 2)
    chord = np.linalg.norm(np.diff(arc, axis=0), axis=1)
    assert np.allclose(chord, chord[0])                         # equal angular steps
    assert np.isclose(chord.sum(), len(chord) * 2 * r * math.sin(math.pi / 4 / len(chord)))


def test_attributes_follow_the_original_segments():
    poly = zigzag([10, 10], [90.0])
    tp = toolpaths([poly], [FILL], caps=[np.array([0.1, 0.1, 0.05])])
    for method in METHODS:
        out = smooth_fill(tp, cfg_for(method))
        cap = out.speed_cap_mps[1:]
        assert cap[0] == 0.1 and cap[-1] == 0.05 and np.all(np.diff(cap) <= 0)
        assert set(out.line.tolist()) <= {1, 2, 3} and out.line[0] == 1 and out.line[-1] == 3
        assert out.e_mm[0] == 0.0 and out.e_mm[-1] == 2.0


def test_moving_average_window():
    poly = zigzag([10, 10, 10], [90.0, 90.0])
    tp = toolpaths([poly], [FILL])
    one = smooth_fill(tp, cfg_for("moving_average", window=1))
    assert np.array_equal(one.points_m, tp.points_m)
    four = smooth_fill(tp, cfg_for("moving_average", window=4))
    five = smooth_fill(tp, cfg_for("moving_average", window=5))
    assert np.array_equal(four.points_m, five.points_m)          # even windows round up


def _excerpt_smoothed(name, method):
    """(toolpaths, config, smoothed toolpaths) of a G-code excerpt of tests/data whose fill
    the smoothing changes."""
    from pathlib import Path
    from cdpr_slice2traj.frontend.gcode import parse_gcode_file
    from cdpr_slice2traj.frontend.segment import segment

    mv = parse_gcode_file(Path(__file__).resolve().parents[1] / "data" / name)
    cfg = cfg_for(method)
    cfg = dataclasses.replace(cfg, gcode=dataclasses.replace(cfg.gcode, bed=Bed(origin_m=(-0.1, -0.1, 5.0))))
    tp = segment(mv, cfg)
    whole = smooth_fill(tp, cfg)
    assert whole.smoothing_deviation_m > 0 and len(whole.points_m) != len(tp.points_m)
    return tp, cfg, whole


@pytest.mark.shared_data
@pytest.mark.parametrize("method", METHODS)
def test_the_output_does_not_depend_on_the_copy_block(method, monkeypatch):
    """The smoothed paths' e, line and speed-cap columns are made PUT_BLOCK_ROWS rows at a
    time as they are copied out: blocks of 7 rows (a path longer than that is a block of
    its own) give what one block gives, on a real excerpt's fill."""
    from cdpr_slice2traj.smooth import fill

    tp, cfg, whole = _excerpt_smoothed("cura_excerpt.gcode", method)
    monkeypatch.setattr(fill, "PUT_BLOCK_ROWS", 7)
    small = smooth_fill(tp, cfg)
    for name in ("points_m", "offsets", "e_mm", "line", "speed_cap_mps", "exact"):
        assert np.array_equal(getattr(whole, name), getattr(small, name)), name
    assert small.smoothing_deviation_m == whole.smoothing_deviation_m


@pytest.mark.parametrize("method", METHODS)
def test_runs_of_paths_smoothed_apart_join_to_the_whole(method):
    """Each fill path is smoothed on its own: the toolpaths cut into runs of paths (of
    1, 2, 3, 1, ... paths), each smoothed apart, give the whole's points and columns, and
    its deviation as the largest of theirs."""
    tp, cfg, whole = _excerpt_smoothed("puzzle_excerpt.gcode", method)
    edges = np.minimum(np.concatenate([[0], np.cumsum(np.arange(tp.n_paths) % 3 + 1)]), tp.n_paths)
    edges = np.unique(edges)
    parts = [smooth_fill(tp.take(int(a), int(b)), cfg) for a, b in zip(edges[:-1], edges[1:])]
    assert len(parts) > 10
    n_pts = np.cumsum([0] + [len(p.points_m) for p in parts])
    offsets = np.concatenate([[0]] + [p.offsets[1:] + n for p, n in zip(parts, n_pts)])
    assert np.array_equal(offsets, whole.offsets)
    for name in ("points_m", "kind", "e_mm", "line", "speed_cap_mps", "exact"):
        assert np.array_equal(np.concatenate([getattr(p, name) for p in parts]),
                              getattr(whole, name)), name
    assert max(p.smoothing_deviation_m for p in parts) == whole.smoothing_deviation_m


def test_real_file_fill_within_tolerance():
    importlib.import_module("cdpr_slice2traj.frontend.gcode")
    from cdpr_slice2traj.frontend.gcode import parse_gcode_file
    from cdpr_slice2traj.frontend.segment import segment
    from shared_data import shared_gcode_dir

    d = shared_gcode_dir()
    if d is None or not (d / "cura_slicer.gcode").exists():
        pytest.skip("shared G-code samples not present")
    mv = parse_gcode_file(d / "cura_slicer.gcode")
    for method in METHODS:
        cfg = cfg_for(method)
        cfg = dataclasses.replace(cfg, gcode=dataclasses.replace(
            cfg.gcode, bed=Bed(origin_m=(-0.1, -0.1, 5.0))))
        tp = segment(mv, cfg)
        out = smooth_fill(tp, cfg)
        assert 0 < out.smoothing_deviation_m <= 0.2e-3
        fill = np.flatnonzero((tp.kind == FILL) & (np.diff(tp.offsets) < 60))
        for p in fill[::50]:
            assert hausdorff(path(tp, p), path(out, p)) <= 0.2e-3 * (1 + 1e-9)
        others = np.flatnonzero(tp.kind != FILL)
        for p in others[::25]:
            assert np.array_equal(path(tp, p), path(out, p))


# sha256 of every array smooth_fill returns for the two G-code excerpts of tests/data, per
# (method, tolerance_mm, window); a deliberate change of the smoothing changes them (the
# failure message prints the new values to record here)
EXCERPT_SHA256 = {
    "cura_excerpt.gcode blend 0.02 5": "1657c9fa5a8ad0dcfc11802842be8d94382d0d8ad07e40c29129139bc41b54f9",
    "cura_excerpt.gcode blend 0.2 5": "b426c2c1aa010cc4c063f9349c7eb2379e7b0f8672a948cd43ae414d280e9959",
    "cura_excerpt.gcode moving_average 0.05 4": "f47e1d69f4feb6b035b36444f5ea88ff53795f4ad82789c7b5324f68dc74181b",
    "cura_excerpt.gcode moving_average 0.2 5": "595f708494a285113614071e140f6f814d31fea2aadea42fd0e2b95dd67af533",
    "cura_excerpt.gcode spline 0.02 5": "11cc4918306f538030ebec5979ddf721330116ca85a1dc4177154ce47179636a",
    "cura_excerpt.gcode spline 0.2 5": "4929aa7325ce2826352fd144b7b269965c492a54bf24699430624a3102760f5b",
    "puzzle_excerpt.gcode blend 0.02 5": "33f9131bd653004417dad3947adbf31b483fa23df9a9bcf3b608391a76a17ff4",
    "puzzle_excerpt.gcode blend 0.2 5": "50d49d3d70edeebdb316c66a038baa64fbc57a8473f7b2eba34c5b02a658c6c8",
    "puzzle_excerpt.gcode moving_average 0.05 4": "6777888520d3425037c3ae8f39e2e8231ec152ff67771cbbdce56d27ac8efe6f",
    "puzzle_excerpt.gcode moving_average 0.2 5": "fb87cc1ac8ab7ac30ff0f4240d4bfa8ff8d0f105fe7fe95f56de30ba7708c887",
    "puzzle_excerpt.gcode spline 0.02 5": "30c659a0490e78e48a2b95d946f115a9983cb7c6e26ab26471028712679c0994",
    "puzzle_excerpt.gcode spline 0.2 5": "8ab8f406d1206984b9417b3710d5f695b5bcd08e5fade20dc2e9c69342e5aacd",
}


def _smoothed_excerpt_digests():
    import hashlib
    from pathlib import Path

    from cdpr_slice2traj.config import load_config
    from cdpr_slice2traj.frontend.gcode import parse_gcode
    from cdpr_slice2traj.frontend.segment import segment

    data = Path(__file__).resolve().parents[1] / "data"
    base = load_config(data / "golden-robot.yaml")
    out = {}
    for name in ("cura_excerpt.gcode", "puzzle_excerpt.gcode"):
        moves = parse_gcode((data / name).read_bytes(), name)
        for method, tol, window in (("blend", 0.2, 5), ("blend", 0.02, 5), ("moving_average", 0.2, 5),
                                    ("moving_average", 0.05, 4), ("spline", 0.2, 5),
                                    ("spline", 0.02, 5)):
            sm = dataclasses.replace(base.gcode.smoothing, method=method, tolerance_mm=tol,
                                     window=window)
            cfg = dataclasses.replace(base, gcode=dataclasses.replace(base.gcode, smoothing=sm))
            tp = smooth_fill(segment(moves, cfg, name), cfg)
            h = hashlib.sha256()
            for a in (tp.points_m, tp.offsets, tp.kind, tp.e_mm, tp.line, tp.speed_cap_mps, tp.exact,
                      np.float64(tp.smoothing_deviation_m)):
                a = np.ascontiguousarray(a)
                h.update(f"{a.dtype.str}{a.shape}".encode())
                h.update(a.tobytes())
            h.update("\n".join(tp.warnings).encode())
            out[f"{name} {method} {tol} {window}"] = h.hexdigest()
    return out


def test_smoothed_excerpts_bytes():
    """Every method on real G-code, bit for bit (points, offsets, attributes, deviation)."""
    got = _smoothed_excerpt_digests()
    assert got == EXCERPT_SHA256, f"smoothed excerpts changed: {got}"
