"""The paper's case-study path (samples/make_paper_path.py, samples/paper_path.csv).

Checks the CSV as the planner will read it: 5.143 m long, one sharp corner (the only turn
above beta_max = 30 deg), a 0.1 m fillet in the xz projection, y = 0.5 cos(7 pi sigma / 2),
static tensions well inside 2..8 N/kg, and byte-identical regeneration.
"""
from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys

import numpy as np
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(REPO, "samples", "make_paper_path.py")
CSV = os.path.join(REPO, "samples", "paper_path.csv")
BENCH = os.path.join(REPO, "benchmarks", "toppra_reference.py")


def _load(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def mpp():
    return _load(SCRIPT, "_test_make_paper_path")


@pytest.fixture(scope="module")
def paper(mpp):
    return mpp.paper_path()


@pytest.fixture(scope="module")
def pts():
    with open(CSV) as fh:
        assert fh.readline() == "x,y,z\n"
    return np.loadtxt(CSV, delimiter=",", skiprows=1)


def _turns(p):
    d = np.diff(p, axis=0)
    c = np.einsum("ij,ij->i", d[:-1], d[1:]) / (
        np.linalg.norm(d[:-1], axis=1) * np.linalg.norm(d[1:], axis=1))
    return np.arccos(np.clip(c, -1.0, 1.0))


def test_csv_matches_the_analytic_sample(paper, pts):
    assert pts.shape == paper["points"].shape
    assert np.max(np.abs(pts - paper["points"])) <= 5.1e-13      # 12 decimals


def test_length(paper, pts):
    assert abs(paper["length_m"] - 5.143) < 1e-6
    poly = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert abs(poly.sum() - 5.143) < 1e-3
    assert abs(poly.sum() - 5.143) < 1e-6       # 0.5 mm chords lose well under 1 um
    # sampled every 0.5 mm of arc length, special points inserted, no tiny segments
    assert poly.max() <= 0.0005 + 2e-12          # 12-decimal rounding of the coordinates
    assert poly.min() >= 0.1 * 0.0005 - 2e-12


def test_one_sharp_corner(mpp, paper, pts):
    beta = _turns(pts)
    big = np.nonzero(beta > math.pi / 6)[0]
    assert len(big) == 1
    corner = pts[big[0] + 1]
    v2 = paper["vertices_xz"][mpp.CORNER_VERTEX]
    assert np.allclose(corner[[0, 2]], v2, atol=1e-12)
    assert math.degrees(beta[big[0]]) > 60.0     # a 1 mm resample cannot hide it
    others = np.delete(beta, big[0])
    assert math.degrees(others.max()) < 1.0      # the fillet turns < 1 deg per 0.5 mm


def test_fillet_radius_in_xz(mpp, paper, pts):
    xz = pts[:, [0, 2]]
    beta = _turns(xz)
    bent = np.nonzero(beta > 1e-6)[0] + 1        # interior points where the xz curve bends
    corner = int(np.argmax(beta)) + 1
    arc = bent[bent != corner]
    assert len(arc) > 100
    assert np.all(np.diff(arc) == 1)             # one contiguous round
    # the bent points run from tangent point t1 to tangent point t2 (both on the circle)
    assert np.allclose(xz[arc[0]], paper["fillet"]["t1"], atol=1e-12)
    assert np.allclose(xz[arc[-1]], paper["fillet"]["t2"], atol=1e-12)
    ring = xz[arc[0]:arc[-1] + 1]
    # algebraic circle fit: x^2 + z^2 + D x + E z + F = 0
    A = np.c_[ring, np.ones(len(ring))]
    rhs = -(ring ** 2).sum(axis=1)
    D, E, F = np.linalg.lstsq(A, rhs, rcond=None)[0]
    centre = -0.5 * np.array([D, E])
    r = math.sqrt(centre @ centre - F)
    assert abs(r - 0.1) < 1e-9
    assert np.max(np.abs(np.linalg.norm(ring - centre, axis=1) - 0.1)) < 1e-10
    assert np.allclose(centre, paper["fillet"]["centre"], atol=1e-10)
    # G1 at both tangent points: the lines are perpendicular to the radius there
    for i_line, i_t in ((arc[0] - 1, arc[0]), (arc[-1] + 1, arc[-1])):
        t = xz[i_t] - xz[i_line]
        radial = xz[i_t] - centre
        assert abs(t @ radial) / (np.linalg.norm(t) * 0.1) < 1e-8
    # and everything else in xz is straight
    straight = np.delete(beta, np.r_[arc - 1, corner - 1])
    assert straight.max() < 1e-7


def test_cosine_law_for_y(pts):
    xz = pts[:, [0, 2]]
    lxz = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xz, axis=0), axis=1))])
    sigma = lxz / lxz[-1]
    y_law = 0.5 * np.cos(7 * math.pi * sigma / 2)
    assert np.max(np.abs(pts[:, 1] - y_law)) < 2e-6
    assert pts[0, 1] == pytest.approx(0.5, abs=1e-12)
    assert pts[-1, 1] == pytest.approx(0.0, abs=1e-12)


def test_static_workspace_margin(mpp, paper, pts):
    for p in (pts, mpp.sample(20000, paper)):
        f = mpp.static_tensions(p)
        assert f.min() > 2.0 + 0.3 and f.max() < 8.0 - 0.3
    # the tensions are those of M f = (0, 0, g), e_k from spool k to the point
    a = mpp.ANCHORS_M
    p = pts[::997]
    f = mpp.static_tensions(p)
    for pk, fk in zip(p, f):
        e = (pk - a) / np.linalg.norm(pk - a, axis=1)[:, None]
        assert np.allclose(e.T @ fk, [0.0, 0.0, 9.81], atol=1e-12)


def test_one_mm_resample_reproduces_geometry(mpp, paper, pts):
    """Linear resampling at 1 mm (what the planner does) stays within 0.5 um of the curve.

    The 1 mm points are placed at several phases relative to the 0.5 mm CSV points, so that
    some land mid-chord (the worst case: the sagitta, about kappa h^2 / 8 = 0.34 um on the
    fillet). Each resampled point is compared with the exact curve point at the linearly
    interpolated parameter, an upper bound of its distance to the curve.
    """
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    worst = 0.0
    for phase in (0.0, 0.25e-3, 0.5e-3, 0.77e-3):
        t = np.arange(phase, s[-1], 0.001)
        q = np.stack([np.interp(t, s, pts[:, k]) for k in range(3)], axis=1)
        lq = np.interp(t, s, paper["l"])
        ref = mpp.evaluate(paper, lq, 0)
        worst = max(worst, float(np.linalg.norm(q - ref, axis=1).max()))
    assert worst < 0.5e-6, worst
    assert worst > 0.1e-6      # the test does probe mid-chord points


def test_analytic_derivatives(mpp, paper):
    l = np.linspace(0.003, paper["xz_length_m"] - 0.003, 997)
    joins = np.array([pc["l0"] for pc in paper["pieces"][1:]])
    l = l[np.min(np.abs(l[:, None] - joins[None, :]), axis=1) > 1e-4]
    h = 1e-5
    for order in (1, 2):
        fd = (mpp.evaluate(paper, l + h, order - 1) - mpp.evaluate(paper, l - h, order - 1)) / (2 * h)
        assert np.max(np.abs(fd - mpp.evaluate(paper, l, order))) < 1e-6
    # 3D arc length: ds/dl = |p'(l)|
    ds = (mpp.arc_length_3d(paper, l + h) - mpp.arc_length_3d(paper, l - h)) / (2 * h)
    assert np.allclose(ds, np.linalg.norm(mpp.evaluate(paper, l, 1), axis=1), atol=1e-8)


def test_script_regenerates_identical_bytes(tmp_path):
    out = tmp_path / "paper_path.csv"
    subprocess.run([sys.executable, SCRIPT, "--out", str(out), "--quiet"], check=True,
                   cwd=str(tmp_path))
    with open(CSV, "rb") as fh:
        ref = fh.read()
    assert out.read_bytes() == ref


# --- benchmarks/toppra_reference.py ----------------------------------------------------------
def test_benchmark_imports_without_toppra():
    code = ("import sys, importlib.util as u; s = u.spec_from_file_location('b', %r); "
            "m = u.module_from_spec(s); s.loader.exec_module(m); "
            "assert 'toppra' not in sys.modules; print('ok')" % BENCH)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok"


def test_benchmark_split_and_min_time(pts):
    bench = _load(BENCH, "_test_toppra_reference")
    subs = bench.split_at_corners(pts, math.pi / 6)
    assert len(subs) == 2 and np.array_equal(subs[0][-1], subs[1][0])
    pytest.importorskip("toppra")
    exact = bench.toppra_min_time(bench.paper_analytic_subpaths(), bench._load_paper_module()
                                  .ANCHORS_M, 2.0, 2.0, 8.0, gridpoints=1500)
    spline = bench.toppra_min_time([bench.resample_polyline(s) for s in subs],
                                   bench._load_paper_module().ANCHORS_M, 2.0, 2.0, 8.0,
                                   gridpoints="knots")
    assert 4.4 < exact["duration_s"] < 4.7
    assert 1.0 < spline["duration_s"] / exact["duration_s"] < 1.01
    for r in (exact, spline):
        for sp in r["per_subpath"]:
            assert sp["max_speed_mps"] <= 2.0 + 1e-9
            assert sp["max_tension_violation_npkg"] < 1e-6
