"""segment(): tagging, path breaks, dwells, events, speed caps, exact flags, bed frame."""
from __future__ import annotations

import importlib
import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import pytest

from cdpr_slice2traj.frontend import segment as seg
from cdpr_slice2traj.config import Bed, load_config_text
from cdpr_slice2traj.frontend.segment import (DWELL, E_ONLY, FLAG_ARC, FLAG_G0, FLAG_VERTEX, MOTION,
                                     bed_matrix, bed_to_robot, robot_to_bed, robot_to_bed_vector,
                                     segment)
from cdpr_slice2traj.types import BOUNDARY, FILL, TRAVEL

from cdpr_slice2traj.frontend.gcode import Moves, parse_gcode_file
from shared_data import shared_gcode_dir

CFG_TEXT = """
robot:
  anchors_m: [[5.0655, -1.9978, -0.0652], [-5.1958, -2.3085, -0.0096], [0.1302, 4.3064, 0.0747]]
  mass_kg: 1.0
limits: {tension_min_npkg: 2.0, tension_max_npkg: 8.0}
gcode:
  bed: {origin_m: [0.0, 0.0, 5.0], rotation_deg: 0.0, flip_z: true}
"""


def cfg_with(**gcode):
    cfg = load_config_text(CFG_TEXT)
    return dataclasses.replace(cfg, gcode=dataclasses.replace(cfg.gcode, **gcode))


def make_moves(records, names=(), start=(0.0, 0.0, 0.0), start_e=0.0, events=(), warnings=()):
    """records: dicts with x, y, z, e, f (mm/s), kind, flags, dwell, feat; line = 10 * (i + 1).

    Missing x/y/z/e repeat the previous value; events: (before_record, line, text).
    """
    pos, e, feed, line, kind, flags, dwell, feat = [], [], [], [], [], [], [], []
    p, ee, f = list(start), start_e, math.nan
    for i, r in enumerate(records):
        p = [r.get("x", p[0]), r.get("y", p[1]), r.get("z", p[2])]
        ee = r.get("e", ee)
        f = r.get("f", f)
        pos.append(p)
        e.append(ee)
        feed.append(f)
        line.append(r.get("line", 10 * (i + 1)))
        kind.append(r.get("kind", MOTION))
        flags.append(r.get("flags", FLAG_VERTEX))
        dwell.append(r.get("dwell", 0.0))
        feat.append(r.get("feat", -1))
    ev = list(events)
    return Moves(
        pos_mm=np.array(pos, float).reshape(-1, 3), e_mm=np.array(e, float),
        feed_mmps=np.array(feed, float), line=np.array(line, np.int64),
        kind=np.array(kind, np.int8), flags=np.array(flags, np.uint8),
        dwell_s=np.array(dwell, float), feature=np.array(feat, np.int32),
        feature_names=tuple(names), start_mm=np.array(start, float), start_e_mm=float(start_e),
        event_before=np.array([a for a, _, _ in ev], np.int64),
        event_line=np.array([b for _, b, _ in ev], np.int64),
        event_text=tuple(c for _, _, c in ev), n_lines=10 * (len(records) + 1),
        warnings=tuple(warnings))


def paths(tp):
    return [tp.points_m[a:b] for a, b in zip(tp.offsets[:-1], tp.offsets[1:])]


# --------------------------------------------------------------------------- bed frame

def test_flip_maps_xyz_to_x_minus_y_minus_z():
    bed = Bed(origin_m=(0.0, 0.0, 0.0), rotation_deg=0.0, flip_z=True)
    got = bed_to_robot(np.array([[1000.0, 2000.0, 3000.0]]), bed)
    assert np.allclose(got, [[1.0, -2.0, -3.0]])
    bed = Bed(origin_m=(0.1, -0.2, 5.5), rotation_deg=0.0, flip_z=True)
    got = bed_to_robot(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 200.0]]), bed)
    assert np.allclose(got, [[0.1, -0.2, 5.5], [0.1, -0.2, 5.3]])   # z = origin_z - z_mm / 1000


@pytest.mark.parametrize("flip", [True, False])
@pytest.mark.parametrize("deg", [0.0, 30.0, 90.0, -135.0, 271.0])
def test_bed_transform_is_a_right_handed_rotation_and_round_trips(flip, deg):
    bed = Bed(origin_m=(0.3, -0.7, 5.2), rotation_deg=deg, flip_z=flip)
    a = bed_matrix(bed)
    assert np.allclose(a @ a.T, np.eye(3))
    assert np.isclose(np.linalg.det(a), 1.0)
    assert np.allclose(np.cross(a[:, 0], a[:, 1]), a[:, 2])     # x × y = z survives
    rng = np.random.default_rng(7)
    p = rng.uniform(-300, 300, (50, 3))
    assert np.allclose(robot_to_bed(bed_to_robot(p, bed), bed), p, atol=1e-9)
    d = rng.uniform(-100, 100, 3)
    moved = bed_to_robot(p + d, bed) - bed_to_robot(p, bed)
    assert np.allclose(robot_to_bed_vector(moved[0], bed), d)


def test_rotation_is_counter_clockwise_seen_from_above_the_bed():
    base = Bed(origin_m=(0.0, 0.0, 5.0), rotation_deg=0.0, flip_z=True)
    turned = dataclasses.replace(base, rotation_deg=90.0)
    # +90 deg takes the part's +x to where its +y was (the slicer's view, z up)
    assert np.allclose(bed_to_robot([[100.0, 0.0, 0.0]], turned), bed_to_robot([[0.0, 100.0, 0.0]], base))
    # in the robot frame (z down) G-code +y is robot -y, so G-code +x goes to robot -y
    assert np.allclose(bed_to_robot([[100.0, 0.0, 0.0]], turned), [[0.0, -0.1, 5.0]])


def test_segment_converts_to_metres_in_the_configured_frame():
    cfg = cfg_with(bed=Bed(origin_m=(-0.1, 0.2, 5.0), rotation_deg=0.0, flip_z=True))
    mv = make_moves([dict(x=10, y=20, z=0.3, e=1.0, f=30.0)], start=(0.0, 0.0, 0.3))
    tp = segment(mv, cfg)
    assert np.allclose(tp.points_m, [[-0.1, 0.2, 4.9997], [-0.09, 0.18, 4.9997]])


# --------------------------------------------------------------------------- tagging

SLICER_TAGS = {
    # PrusaSlicer / SuperSlicer / Orca ;TYPE:
    "external perimeter": BOUNDARY, "perimeter": BOUNDARY, "overhang perimeter": BOUNDARY,
    "internal infill": FILL, "solid infill": FILL, "top solid infill": FILL,
    "bridge infill": FILL, "gap fill": FILL, "skirt/brim": FILL, "custom": BOUNDARY,
    "outer wall": BOUNDARY, "sparse infill": FILL,
    # Cura ;TYPE: (the parser lower-cases; upper case here checks the lookup normalises)
    "WALL-OUTER": BOUNDARY, "wall-inner": BOUNDARY, "skin": FILL, "fill": FILL, "skirt": FILL,
    "support-infill": FILL,
    # Simplify3D "; feature ..."
    "outer perimeter": BOUNDARY, "inner perimeter": BOUNDARY, "solid layer": FILL,
    "dense support": FILL,
    # Slic3r trailing comments (G1 X.. E.. ; perimeter)
    "infill": FILL, "support material": FILL, " skirt ": FILL,
}


def test_feature_tags_of_common_slicers():
    names = list(SLICER_TAGS)
    recs = [dict(x=10.0 * (i + 1), y=5.0 * (i % 2), e=float(i + 1), f=20.0, feat=i)
            for i in range(len(names))]
    tp = segment(make_moves(recs, names=names), cfg_with())
    # each record is one extruding move; kind changes or repeats as the table says
    kinds = np.full(len(names), -1)
    for p in range(tp.n_paths):
        for ln in tp.line[tp.offsets[p] + 1:tp.offsets[p + 1]]:
            kinds[ln // 10 - 1] = tp.kind[p]
    assert kinds.tolist() == [SLICER_TAGS[n] for n in names]
    assert tp.warnings == ()


def test_unknown_and_missing_tags_are_boundary_with_one_warning_each():
    names = ("mystery", "infill")
    recs = [dict(x=10, e=1, f=20, feat=0), dict(x=20, e=2, feat=0), dict(x=30, e=3, feat=1),
            dict(x=40, e=4, feat=0), dict(x=50, e=5, feat=-1), dict(x=60, e=6, feat=-1)]
    tp = segment(make_moves(recs, names=names, warnings=("parser said so",)), cfg_with(), "a.gcode")
    assert tp.kind.tolist() == [BOUNDARY, FILL, BOUNDARY]
    assert tp.warnings[0] == "parser said so"
    mine = tp.warnings[1:]
    assert len(mine) == 2
    assert "'mystery'" in mine[0] and "3 moves" in mine[0] and "line 10" in mine[0]
    assert "no feature tag" in mine[1] and "line 50" in mine[1]


def test_config_features_override_and_travel_ignores_tags():
    cfg = cfg_with(features={**cfg_with().gcode.features, "perimeter": "fill"})
    recs = [dict(x=10, e=1, f=20, feat=0),
            dict(x=20, e=1, feat=0),                        # no extrusion: travel
            dict(x=30, e=2, feat=0, flags=FLAG_VERTEX | FLAG_G0)]   # G0: travel even with E
    tp = segment(make_moves(recs, names=("perimeter",)), cfg)
    assert tp.kind.tolist() == [FILL, TRAVEL]
    assert tp.offsets.tolist() == [0, 2, 5]


# --------------------------------------------------------------------------- path breaks

def test_paths_break_at_kind_change_travel_retraction_and_dwell():
    names = ("perimeter", "infill")
    recs = [
        dict(x=10, y=0, f=100.0),                            # 10 travel
        dict(x=20, e=1, f=30.0, feat=0),                     # 20 boundary
        dict(x=20, y=10, e=2, feat=0),                       # 30 boundary
        dict(x=10, y=10, e=3, feat=1),                       # 40 fill (kind change)
        dict(x=10, y=20, e=4, feat=1),                       # 50 fill
        dict(e=2.0, kind=E_ONLY, f=40.0),                    # 60 retract (0.05 s)
        dict(x=30, y=20, f=100.0),                           # 70 travel
        dict(e=4.0, kind=E_ONLY, f=float("nan")),            # 80 prime, no usable feed
        dict(x=30, y=30, e=5, f=30.0, feat=1),               # 90 fill
        dict(kind=DWELL, dwell=1.5),                         # 100 G4
        dict(x=30, y=40, e=6, feat=1),                       # 110 fill
        dict(x=30, y=50, e=7, feat=1),                       # 120 fill
    ]
    tp = segment(make_moves(recs, names=names), cfg_with(), "b.gcode")
    assert tp.kind.tolist() == [TRAVEL, BOUNDARY, FILL, TRAVEL, FILL, FILL]
    assert np.diff(tp.offsets).tolist() == [2, 3, 3, 2, 2, 3]
    ps = paths(tp)
    for a, b in zip(ps[:-1], ps[1:]):                        # consecutive paths share a point
        assert np.array_equal(a[-1], b[0])
    assert tp.dwells.after_path.tolist() == [3, 4, 5]
    assert np.allclose(tp.dwells.duration_s, [2.0 / 40.0, 2.0 / 25.0, 1.5])
    assert tp.dwells.e_start_mm.tolist() == [4.0, 2.0, 5.0]
    assert tp.dwells.e_end_mm.tolist() == [2.0, 4.0, 5.0]
    assert tp.dwells.line.tolist() == [60, 80, 100]
    assert any("E-only" in w and "line 80" in w for w in tp.warnings)
    # line per vertex: the record's; a path's first point takes its first move's line
    assert tp.line[tp.offsets[1]:tp.offsets[2]].tolist() == [20, 20, 30]
    assert tp.e_mm[tp.offsets[2]:tp.offsets[3]].tolist() == [2, 3, 4]


def test_events_do_not_break_paths_and_count_completed_paths():
    recs = [dict(x=10, f=50.0), dict(x=20, e=1, feat=0), dict(x=30, e=2, feat=0),
            dict(x=40, e=2), dict(x=50, e=3, feat=0)]
    events = [(0, 5, "M104 S200"), (2, 25, "M106 S255"), (3, 35, "M107"), (5, 55, "M84")]
    tp = segment(make_moves(recs, names=("perimeter",), events=events), cfg_with())
    assert tp.kind.tolist() == [TRAVEL, BOUNDARY, TRAVEL, BOUNDARY]
    assert np.diff(tp.offsets).tolist() == [2, 3, 2, 2]      # M106 mid-path did not split it
    assert tp.events.after_path.tolist() == [0, 1, 2, 4]
    assert tp.events.text == ("M104 S200", "M106 S255", "M107", "M84")
    assert tp.events.line.tolist() == [5, 25, 35, 55]


def test_zero_length_moves_are_dropped_and_e_change_at_rest_is_a_dwell():
    recs = [dict(x=10, e=1, f=20.0, feat=0), dict(x=10, e=1, feat=0),   # duplicate point
            dict(x=20, e=2, feat=0), dict(x=20, e=1.5, feat=0),          # retract, no motion
            dict(x=30, e=2.5, feat=0), dict(x=30 + 1e-8, e=2.5)]          # sub-nm move
    tp = segment(make_moves(recs, names=("perimeter",)), cfg_with())
    assert np.diff(tp.offsets).tolist() == [3, 2]
    assert len(tp.dwells.duration_s) == 1 and tp.dwells.after_path.tolist() == [1]
    assert np.isclose(tp.dwells.duration_s[0], 0.5 / 20.0)
    for p in paths(tp):
        assert np.all(np.linalg.norm(np.diff(p, axis=0), axis=1) > 0)


def test_empty_moves():
    tp = segment(make_moves([]), cfg_with())
    assert tp.n_paths == 0 and tp.points_m.shape == (0, 3) and tp.offsets.tolist() == [0]


# --------------------------------------------------------------------------- caps, exact

@pytest.mark.parametrize("mode,scale,expect", [
    ("honour", 1.0, [0.05, 0.05, 0.02, math.inf]),
    ("scale", 0.5, [0.025, 0.025, 0.01, math.inf]),
    ("ignore", 1.0, [math.inf] * 4),
])
def test_speed_caps_per_feedrate_mode(mode, scale, expect):
    recs = [dict(x=10, e=1, f=50.0, feat=0), dict(x=20, e=2, f=20.0, feat=0)]
    mv = make_moves(recs, names=("perimeter",))
    tp = segment(mv, cfg_with(feedrate=mode, feedrate_scale=scale))
    assert np.allclose(tp.speed_cap_mps, expect[:3])
    nofeed = make_moves([dict(x=10, e=1, feat=0)], names=("perimeter",))
    assert segment(nofeed, cfg_with(feedrate=mode, feedrate_scale=scale)).speed_cap_mps.tolist() == [expect[3]] * 2


def test_exact_flags():
    names = ("perimeter", "infill")
    recs = [dict(x=10, e=1, f=20.0, feat=0, flags=FLAG_VERTEX),
            dict(x=11, y=1, e=1.1, feat=0, flags=FLAG_ARC),
            dict(x=12, y=3, e=1.2, feat=0, flags=FLAG_ARC | FLAG_VERTEX),
            dict(x=13, y=5, e=1.3, feat=0, flags=0),            # not a G-code vertex
            dict(x=14, y=9, e=1.4, feat=0, flags=FLAG_VERTEX),
            dict(x=20, y=9, e=2.0, feat=1), dict(x=20, y=19, e=3.0, feat=1),
            dict(x=30, y=19, e=4.0, feat=1)]
    tp = segment(make_moves(recs, names=names), cfg_with())
    assert tp.kind.tolist() == [BOUNDARY, FILL]
    assert tp.exact.tolist() == [True, True, True, True, False, True,    # boundary
                                 True, False, False, True]               # fill: ends only


# --------------------------------------------------------------------------- real files

def test_the_toolpaths_do_not_depend_on_the_block_size(monkeypatch):
    """segment makes its per-record temporaries BLOCK_ROWS rows at a time: blocks of three
    rows, across which steps, path heads and dwells fall, give what one block gives."""
    mv = parse_gcode_file(Path(__file__).resolve().parents[1] / "data" / "cura_excerpt.gcode")
    cfg = cfg_with(bed=Bed(origin_m=(-0.1, -0.1, 5.0), rotation_deg=30.0, flip_z=True))
    whole = segment(mv, cfg, "excerpt")
    assert len(mv) > 300 and whole.n_paths > 10 and len(whole.dwells.duration_s) > 10
    monkeypatch.setattr(seg, "BLOCK_ROWS", 3)
    small = segment(mv, cfg, "excerpt")
    for name in ("points_m", "offsets", "kind", "e_mm", "line", "speed_cap_mps", "exact"):
        a, b = getattr(whole, name), getattr(small, name)
        assert a.dtype == b.dtype and np.array_equal(a, b), name
    for name in ("after_path", "duration_s", "e_start_mm", "e_end_mm", "line"):
        assert np.array_equal(getattr(whole.dwells, name), getattr(small.dwells, name)), name
    assert np.array_equal(whole.events.after_path, small.events.after_path)
    assert whole.warnings == small.warnings


def _piece(mv, r0, r1):
    """Records r0:r1 as their own Moves: the record before them as their start, the events
    before each of them (after the last one, the events at the end too)."""
    ev = np.asarray(mv.event_before)
    take = np.flatnonzero((ev >= r0) & ((ev < r1) | (r1 == len(mv))))
    start = (mv.start_mm, mv.start_e_mm) if r0 == 0 else (mv.pos_mm[r0 - 1], float(mv.e_mm[r0 - 1]))
    return Moves(mv.pos_mm[r0:r1], mv.e_mm[r0:r1], mv.feed_mmps[r0:r1], mv.line[r0:r1],
                 mv.kind[r0:r1], mv.flags[r0:r1], mv.dwell_s[r0:r1], mv.feature[r0:r1],
                 mv.feature_names, *start, ev[take] - r0, np.asarray(mv.event_line)[take],
                 tuple(mv.event_text[i] for i in take), mv.n_lines, ())


def _piece_files():
    yield Path(__file__).resolve().parents[1] / "data" / "cura_excerpt.gcode", 1
    d = shared_gcode_dir()
    for name in ("puzzle_all.gcode", "vase_slic3r-1.3.gcode"):   # many breaks; nearly none
        if d is not None and (d / name).exists():
            yield d / name, 5


def test_pieces_cut_at_paths_or_breaks_join_to_the_whole_file():
    """A path depends on its own records and the record before them alone: the records cut
    where a path starts or after a break, each piece segmented on its own, give the whole
    file's toolpaths (path, dwell and event numbers counted on), the warnings aside."""
    cfg = cfg_with(bed=Bed(origin_m=(-0.1, -0.1, 5.0), rotation_deg=30.0, flip_z=True))
    for path, stride in _piece_files():
        mv = parse_gcode_file(path)
        whole = segment(mv, cfg, path.name)
        cuts = seg.piece_starts(mv, cfg)[::stride]
        assert len(cuts) >= whole.n_paths // stride > 10, path.name
        edges = np.union1d(cuts, [0, len(mv)])
        parts = [segment(_piece(mv, int(a), int(b)), cfg, path.name)
                 for a, b in zip(edges[:-1], edges[1:])]
        n_paths = np.cumsum([0] + [p.n_paths for p in parts])
        n_pts = np.cumsum([0] + [len(p.points_m) for p in parts])
        offsets = np.concatenate([[0]] + [p.offsets[1:] + n for p, n in zip(parts, n_pts)])
        assert np.array_equal(offsets, whole.offsets), path.name
        for name in ("points_m", "kind", "e_mm", "line", "speed_cap_mps", "exact"):
            joined = np.concatenate([getattr(p, name) for p in parts])
            assert np.array_equal(joined, getattr(whole, name)), (path.name, name)
        for name in ("duration_s", "e_start_mm", "e_end_mm", "line"):
            joined = np.concatenate([getattr(p.dwells, name) for p in parts])
            assert np.array_equal(joined, getattr(whole.dwells, name)), (path.name, name)
        for group, attr in (("dwells", "after_path"), ("events", "after_path")):
            joined = np.concatenate([getattr(getattr(p, group), attr) + n
                                     for p, n in zip(parts, n_paths)])
            assert np.array_equal(joined, getattr(getattr(whole, group), attr)), (path.name, group)
        assert sum((p.events.text for p in parts), ()) == whole.events.text


def test_constants_match_the_parser():
    gcode = importlib.import_module("cdpr_slice2traj.frontend.gcode")
    assert (gcode.MOTION, gcode.E_ONLY, gcode.DWELL) == (MOTION, E_ONLY, DWELL)
    assert (gcode.FLAG_VERTEX, gcode.FLAG_ARC, gcode.FLAG_G0) == (seg.FLAG_VERTEX, seg.FLAG_ARC, seg.FLAG_G0)


EXPECT = {  # file: (boundary, fill, travel) path counts must all be > 0 where True
    "cura_slicer.gcode": (True, True, True),
    "puzzle_all.gcode": (True, True, True),
    "screw.gcode": (True, True, True),
    "benchy arcs.gcode": (True, False, True),      # no ;TYPE: tags: everything boundary
    "move.gcode": (True, False, True),
}


@pytest.mark.parametrize("fname", sorted(EXPECT))
def test_real_gcode_files_segment_sanely(fname):
    d = shared_gcode_dir()
    if d is None or not (d / fname).exists():
        pytest.skip("shared G-code samples not present")
    mv = parse_gcode_file(d / fname)
    cfg = cfg_with(bed=Bed(origin_m=(-0.1, -0.1, 5.0), rotation_deg=0.0, flip_z=True))
    segment(mv, cfg, fname)
    t = min(_timed(segment, mv, cfg, fname) for _ in range(3))
    tp = segment(mv, cfg, fname)
    counts = np.bincount(tp.kind, minlength=3)
    assert [bool(c) for c in counts] == list(EXPECT[fname])
    n = np.diff(tp.offsets)
    assert np.all(n >= 2)
    moving = int(np.count_nonzero(mv.kind == MOTION))
    assert len(tp.points_m) == moving + tp.n_paths            # no motion lost, none invented
    assert np.all(np.isfinite(tp.points_m))
    # travel paths alternate with extruding ones; consecutive paths share their junction
    ends, heads = tp.offsets[1:-1] - 1, tp.offsets[1:-1]
    shared = np.all(tp.points_m[ends] == tp.points_m[heads], axis=1)
    assert shared.all()
    assert np.all(np.diff(tp.dwells.after_path) >= 0) and np.all(tp.dwells.duration_s >= 0)
    assert np.all(np.diff(tp.events.after_path) >= 0)
    assert np.all(tp.exact[tp.offsets[:-1]]) and np.all(tp.exact[tp.offsets[1:] - 1])
    lo = tp.points_m.min(axis=0)
    assert 4.5 < lo[2] < 5.01                                  # bed at z = 5 m, part above
    assert t < 0.1, f"segment took {t:.3f} s"


def _timed(f, *a):
    t = time.perf_counter()
    f(*a)
    return time.perf_counter() - t
