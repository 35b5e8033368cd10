"""Figures: each renders to a non-empty PNG; the streamed derivatives and decimation."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
from matplotlib.image import imread  # noqa: E402
from click.testing import CliRunner  # noqa: E402

from cdpr_slice2traj import pipeline
from cdpr_slice2traj.plots import figures, paths, series, stages, timeseries  # noqa: E402
from cdpr_slice2traj.cli import main  # noqa: E402
from cdpr_slice2traj.config import load_config  # noqa: E402
from cdpr_slice2traj.errors import InputError  # noqa: E402
from cdpr_slice2traj.types import BOUNDARY, FILL, TRAVEL, Toolpaths  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
CFG_PATH = str(ROOT / "configs" / "laval-3dof.yaml")
PAPER = str(ROOT / "samples" / "paper_path.csv")

TINY_GCODE = """\
G28
G90
M83
G1 Z0.2 F3000
;TYPE:WALL-OUTER
G1 X10 Y10 F3000
G1 X30 Y10 E1 F1800
G1 X30 Y30 E1
G1 X10 Y30 E1
G1 X10 Y10 E1
;TYPE:FILL
G1 X30 Y30 E1.4
G0 X10 Y10 Z5
"""


@pytest.fixture(scope="module")
def cfg():
    return load_config(CFG_PATH)


@pytest.fixture(scope="module")
def job(cfg):
    return pipeline.plan_file(PAPER, cfg, keep_stages=True)


@pytest.fixture(scope="module")
def samples(job):
    blocks = list(pipeline.iter_samples(job))
    cat = lambda k: np.concatenate([getattr(b, k) for b in blocks])  # noqa: E731
    return {k: cat(k) for k in ("t_s", "position_m", "speed_mps", "gcode_line", "tension_n")}


def assert_png(path):
    path = Path(path)
    assert path.is_file() and path.stat().st_size > 5000, path
    img = imread(str(path))
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200, img.shape
    assert float(img[..., :3].std()) > 0.01           # not a blank canvas
    return img


# ------------------------------------------------------------------ import without matplotlib

def test_the_package_imports_without_matplotlib():
    code = ("import sys; sys.modules['matplotlib'] = None\n"
            "import cdpr_slice2traj.plots.figures, cdpr_slice2traj.cli, cdpr_slice2traj.preflight\n"
            "import cdpr_slice2traj.pipeline\n"
            "assert 'matplotlib.pyplot' not in sys.modules\n"
            "try:\n"
            "    cdpr_slice2traj.plots.figures.plot_main('x.gcode', None, 'out')\n"
            "except ImportError:\n"
            "    print('import error as expected')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "import error as expected" in out.stdout


# ------------------------------------------------------------------ numerics

def test_series_matches_analytic_derivatives(cfg):
    """A circle at constant angular acceleration: speed, |a|, a_t, jerk_t and tension."""
    dt = 1e-3
    t = np.arange(0, 2.0 + dt / 2, dt)
    r, al = 0.3, 2.0                              # phi = al t^2 / 2
    phi = 0.5 * al * t * t
    c = np.array([0.0, 0.1, 4.5])
    p = c + r * np.column_stack([np.cos(phi), np.sin(phi), np.zeros_like(t)])
    ser = series.Series(dt, cfg, buckets=10**6)
    ser.feed(t, p)
    ser.finish()
    inner = slice(5, -5)                          # away from the padded (rest) ends
    tt, sp = ser.line("speed")
    assert np.allclose(tt, t)
    assert np.allclose(sp[inner], r * al * t[inner], atol=1e-6)
    _, at = ser.line("accel_t")
    assert np.allclose(at[inner], r * al, atol=1e-5)
    _, jt = ser.line("jerk_t")
    assert np.abs(jt[inner]).max() < 1e-3
    _, acc = ser.line("accel")
    w = al * t
    assert np.allclose(acc[inner], r * np.hypot(al, w * w)[inner], rtol=1e-5, atol=1e-5)
    # tensions: M tau = g - a at every sample
    from cdpr_slice2traj.mtts.kinematics import tensions_npkg
    a = r * np.column_stack([-al * np.sin(phi) - w * w * np.cos(phi),
                             al * np.cos(phi) - w * w * np.sin(phi), np.zeros_like(t)])
    tau = tensions_npkg(p, a, cfg.anchors()) * cfg.robot.mass_kg
    for k in range(3):
        _, tk = ser.line(f"tension{k + 1}")
        assert np.allclose(tk[inner], tau[inner, k], atol=1e-4)
    # the ends are padded with rest: speed 0 at t = 0 from the centred difference
    assert sp[0] < sp[1]


def test_streamed_blocks_equal_one_block(cfg, samples):
    t, p, g = samples["t_s"], samples["position_m"], samples["gcode_line"]
    one = series.Series(1e-3, cfg, buckets=300)
    one.feed(t, p, g)
    one.finish()
    many = series.Series(1e-3, cfg, buckets=300)
    cuts = np.unique(np.r_[0, np.random.default_rng(1).integers(0, len(t), 25), 1, 2, 3, len(t)])
    for a, b in zip(cuts[:-1], cuts[1:]):
        many.feed(t[a:b], p[a:b], g[a:b])
    many.finish()
    assert one.count == many.count == len(t)
    for name in one.names:
        ea, eb = one.ext[name], many.ext[name]
        assert ea.hi[0] == pytest.approx(eb.hi[0], abs=1e-9) and ea.hi[1:] == eb.hi[1:]
        assert ea.lo[0] == pytest.approx(eb.lo[0], abs=1e-9)
        ta, va = one.line(name)
        tb, vb = many.line(name)
        assert len(va) <= 4 * 300 + 4
        assert va.max() == pytest.approx(ea.hi[0]) and va.min() == pytest.approx(ea.lo[0])
        # both keep each bucket's true extremes, so both have the global ones
        assert vb.max() == pytest.approx(ea.hi[0]) and vb.min() == pytest.approx(ea.lo[0])


def test_planner_speed_agrees_with_the_differences(cfg, samples):
    ser = series.Series(1e-3, cfg)
    ser.feed(samples["t_s"], samples["position_m"])
    ser.finish()
    _, sp = ser.line("speed")
    assert len(sp) == len(samples["speed_mps"])          # no decimation at 5k samples
    assert np.abs(sp[2:-2] - samples["speed_mps"][2:-2]).max() < 2e-3
    for k in range(3):
        _, tk = ser.line(f"tension{k + 1}")
        d = np.abs(tk - samples["tension_n"][:, k])
        # equal but at the few samples where the acceleration jumps (the second difference
        # averages a jump over two samples): subpath joins at rest, jerk-limit corners
        assert np.median(d) < 0.005 and np.percentile(d, 99) < 0.05 and d.max() < 0.5


def test_decimator_keeps_extremes_in_order():
    rng = np.random.default_rng(0)
    v = np.cumsum(rng.normal(size=1_000_000))
    v[123_457] = 1e6
    v[876_543] = -1e6
    d = series._Decimator(buckets=1000)
    for a in range(0, len(v), 77_777):
        d.add(np.arange(a, min(a + 77_777, len(v))), v[a:a + 77_777])
    i, x = d.result()
    assert 1000 <= len(i) <= 4 * 1000 + 2
    assert np.all(np.diff(i) > 0)
    assert np.array_equal(x, v[i])
    assert 123_457 in i and 876_543 in i
    assert x.max() == 1e6 and x.min() == -1e6


def test_non_uniform_time_grid_is_refused(cfg):
    t = np.array([0.0, 0.001, 0.002, 0.0035, 0.004])
    with pytest.raises(InputError, match="uniform"):
        timeseries.plot_timeseries(t, np.zeros((5, 3)) + [0, 0, 4.5], cfg, "/nonexistent/x.png")


def test_feature_lines_are_thinned_and_broken_between_paths():
    n = 600_000
    pts = np.column_stack([np.linspace(0, 1, n), np.zeros(n), np.full(n, 4.5)])
    off = np.array([0, 200_000, 200_010, 400_000, n], np.int64)
    kinds = np.array([FILL, TRAVEL, FILL, BOUNDARY], np.int8)
    tp = Toolpaths(pts, off, kinds, np.zeros(n), np.arange(n), np.full(n, np.inf), np.zeros(n, bool))
    fill = paths._feature_lines(tp, FILL, n_max=50_000)
    assert len(fill) <= 50_000 + 10
    assert np.isnan(fill[:, 0]).sum() == 1                  # one break between the two fill paths
    finite = fill[~np.isnan(fill[:, 0])]
    assert finite[0, 0] == 0.0 and finite[-1, 0] == pts[399_999, 0]   # path ends kept
    trav = paths._feature_lines(tp, TRAVEL)
    assert len(trav) == 10 and not np.isnan(trav).any()


# ------------------------------------------------------------------ figures

def test_plot_stages(job, tmp_path):
    out = stages.plot_stages(job, [0, 1], tmp_path / "stages.png")
    assert_png(out)
    with pytest.raises(InputError, match="subpath 7 does not exist"):
        stages.plot_stages(job, [7], tmp_path / "bad.png")


def test_plot_timeseries_with_window(cfg, samples, tmp_path):
    full = timeseries.plot_timeseries(samples["t_s"], samples["position_m"], cfg, tmp_path / "ts.png",
                                 gcode_line=samples["gcode_line"])
    win = timeseries.plot_timeseries(samples["t_s"], samples["position_m"], cfg, tmp_path / "tsw.png",
                                window=(1.0, 2.0))
    a, b = assert_png(full), assert_png(win)
    assert a.shape == b.shape and not np.array_equal(a, b)
    with pytest.raises(InputError, match="no samples in the time window"):
        timeseries.plot_timeseries(samples["t_s"], samples["position_m"], cfg, tmp_path / "x.png",
                              window=(50.0, 60.0))


def test_window_restricts_the_series(cfg, samples):
    ser = series.Series(1e-3, cfg, window=(1.0, 2.0))
    ser.feed(samples["t_s"], samples["position_m"])
    ser.finish()
    t, _ = ser.line("speed")
    assert t.min() == pytest.approx(1.0) and t.max() == pytest.approx(2.0)
    assert ser.kept == 1001


def test_plot_path_job_and_toolpaths(job, cfg, tmp_path):
    out = paths.plot_path(job, cfg, tmp_path / "path_feature.png")
    assert [Path(p).name for p in out] == ["path_feature.png", "path_speed.png"]
    for p in out:
        assert_png(p)
    only = paths.plot_path(job.toolpaths, cfg, tmp_path / "tp.png")
    assert len(only) == 1
    assert_png(only[0])


def test_workspace_section_boundary(cfg):
    xs, ys, m = paths.workspace_section(cfg, 4.25, n=101)
    assert m.shape == (101, 101)
    inside = m > 0
    assert 0.2 < inside.mean() < 0.8
    j, i = np.argmin(np.abs(ys)), np.argmin(np.abs(xs))
    assert inside[j, i]                                     # the middle is inside
    assert not inside[0, 0] and not inside[-1, -1]          # the box corners are not


def test_plot_main_paper_path(cfg, tmp_path):
    out = figures.plot_main(PAPER, cfg, tmp_path / "figs", subpaths=[0, 1])
    names = [Path(p).name for p in out]
    assert names == ["stages.png", "timeseries.png", "path_feature.png", "path_speed.png"]
    for p in out:
        assert_png(p)


@pytest.mark.parametrize("suffix", ["csv", "mcap"])
def test_plot_main_of_a_written_trajectory(cfg, samples, tmp_path, suffix):
    traj = tmp_path / f"traj.{suffix}"
    res = CliRunner().invoke(main, [PAPER, "-c", CFG_PATH, "-o", str(traj), "-q"])
    assert res.exit_code == 0, res.output
    assert figures._is_trajectory(str(traj))
    out = figures.plot_main(str(traj), cfg, tmp_path / "figs", window=(0.5, 4.5))
    assert [Path(p).name for p in out] == ["timeseries.png"]
    assert_png(out[0])
    # the positions rebuilt from the cable lengths give the planner's speeds
    ser = figures._trajectory_series(str(traj), cfg, None)
    assert ser.dt == pytest.approx(1e-3) and ser.count == len(samples["t_s"])
    assert ser.ext["speed"].hi[0] == pytest.approx(2.0, abs=0.01)
    assert ser.ext["tension3"].lo[0] == pytest.approx(2.0, abs=0.05)


def test_path_csv_is_not_a_trajectory(tmp_path):
    assert not figures._is_trajectory(PAPER)
    g = tmp_path / "part.gcode"
    g.write_text(TINY_GCODE)
    assert not figures._is_trajectory(str(g))


# ------------------------------------------------------------------ CLI

def test_cli_plot_gcode(tmp_path):
    g = tmp_path / "part.gcode"
    g.write_text(TINY_GCODE)
    out = tmp_path / "figs"
    res = CliRunner().invoke(main, ["plot", str(g), "-c", CFG_PATH, "-o", str(out),
                                    "--subpaths", "0,1,2,3", "--window", "0.5", "3.0"])
    assert res.exit_code == 0, res.output
    written = res.output.split()
    assert [Path(p).name for p in written] == ["stages.png", "timeseries.png",
                                               "path_feature.png", "path_speed.png"]
    for p in written:
        assert_png(p)


def test_cli_plot_bad_subpath(tmp_path):
    res = CliRunner().invoke(main, ["plot", PAPER, "-c", CFG_PATH, "-o", str(tmp_path),
                                    "--subpaths", "5"])
    assert res.exit_code == InputError.exit_code
    assert "subpath 5 does not exist" in res.output


# ------------------------------------------------------------------ four cables, z up

HANG = str(ROOT / "configs" / "hangprinter-4.yaml")


@pytest.fixture(scope="module")
def hang():
    cfg = load_config(HANG)
    s = np.linspace(0.0, 2 * np.pi, 400)
    pts = np.column_stack([0.05 * np.cos(s) - 0.05, 0.05 * np.sin(s), 0.3 + 0.01 * s])
    job = pipeline.plan_toolpaths(pipeline.toolpaths_from_points(pts), cfg, rate_hz=1000.0)
    blocks = list(pipeline.iter_samples(job))
    return cfg, {k: np.concatenate([getattr(b, k) for b in blocks])
                 for k in ("t_s", "position_m", "length_m", "tension_n")}


def test_four_cable_series_shows_each_written_tension(hang):
    cfg, out = hang
    ser = series.Series(1e-3, cfg, written_tensions=True)
    ser.feed(out["t_s"], out["position_m"], None, out["tension_n"])
    ser.finish()
    assert [n for n in ser.names if n.startswith("tension")] == [f"tension{k}" for k in range(1, 5)]
    for k in range(4):
        assert ser.ext[f"tension{k + 1}"].lo[0] == pytest.approx(out["tension_n"][:, k].min())
    rebuilt = series.Series(1e-3, cfg)                      # no tensions: the margin
    rebuilt.feed(out["t_s"], out["position_m"])
    rebuilt.finish()
    lo = cfg.cable_tension_bounds_npkg()[0] * cfg.robot.mass_kg
    least = min(out["tension_n"][:, k].min() - lo[k] for k in range(4))
    assert rebuilt.names[-1] == "tension_margin"
    assert 0.0 < least <= rebuilt.ext["tension_margin"].lo[0] + 0.05   # the best >= the written


def test_z_up_workspace_and_views(hang, tmp_path):
    cfg, out = hang
    xs, ys, m = paths.workspace_section(cfg, 0.3, n=81)
    j, i = np.argmin(np.abs(ys)), np.argmin(np.abs(xs))
    assert m[j, i] > 0 and not (m[0, 0] > 0)               # the axis inside, a corner out
    traj = tmp_path / "hang.csv"
    head = ",".join(["t_s"] + [f"l{k}_m" for k in range(1, 5)] + [f"t{k}_n" for k in range(1, 5)])
    np.savetxt(traj, np.column_stack([out["t_s"], out["length_m"], out["tension_n"]]),
               fmt="%.9f", delimiter=",", header=head, comments="")
    ser = figures._trajectory_series(str(traj), cfg, None)
    assert ser.written
    assert ser.ext["tension4"].hi[0] == pytest.approx(out["tension_n"][:, 3].max(), abs=1e-8)
    # the speed of the positions rebuilt from the four lengths is the planned one
    assert ser.ext["speed"].hi[0] == pytest.approx(
        np.linalg.norm(np.diff(out["position_m"], axis=0), axis=1).max() * 1e3, rel=0.02)
    p = timeseries.plot_timeseries(out["t_s"], out["position_m"], cfg, tmp_path / "ts.png",
                                   tension_n=out["tension_n"])
    assert_png(p)
