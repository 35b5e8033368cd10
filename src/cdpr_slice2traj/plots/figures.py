"""Figures of a planned job or a written trajectory (``cdpr-plan plot``).

Four PNG figures, drawn with matplotlib's Agg canvas:

``stages.png``        the s-ṡ curve after each MTTS stage per chosen subpath (stages.py)
``timeseries.png``    speed, accelerations, tangential jerk and cable tensions against time,
                      with the limits, as ``cdpr-plan check`` reads them (timeseries.py)
``path_feature.png``  the path in 3D and plan view by feature, with the static workspace
``path_speed.png``    the samples in 3D and plan view coloured by speed (paths.py)

Large prints are streamed: samples are never all held in memory.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..check.block import format_of
from ..check.kinematics import forward_kinematics, geometric_lengths
from ..check.read_csv import csv_blocks
from ..check.read_mcap import mcap_blocks
from ..config import Config
from ..errors import ConfigError, InputError
from .paths import PathSamples, expected_samples, plot_path
from .series import Series
from .stages import plot_stages
from .timeseries import check_window, draw_timeseries, ts_title

# the figures of a G-code or path input, and of a written trajectory, in plot_main's order
GCODE_FIGURES = ("stages.png", "timeseries.png", "path_feature.png", "path_speed.png")
TRAJECTORY_FIGURES = ("timeseries.png",)


def _is_trajectory(path: str) -> bool:
    """A trajectory written by the tool (.mcap, or .csv whose header starts with t_s)."""
    suf = Path(path).suffix.lower()
    if suf == ".mcap":
        return True
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError as exc:
        raise InputError(f"cannot read input: {exc.strerror}", file=str(path)) from None
    if head.startswith(b"\x89MCAP"):
        return True
    if suf in (".csv", ".txt"):
        for raw in head.splitlines():
            text = raw.decode("utf-8", errors="replace").lstrip("\ufeff").strip()
            if not text or text.startswith("#"):
                continue
            return text.split(",")[0].strip() == "t_s"
    return False


def _grid_dt(t: np.ndarray, cfg: Config) -> float:
    """The sample period of a written trajectory from its first time stamps: the config's
    rate if they follow it, else the file's own (rounded to a rate of 1 µHz)."""
    k = np.arange(len(t), dtype=float)
    cands = [1.0 / cfg.output.rate_hz]
    if len(t) > 1:
        est = (t[-1] - t[0]) / (len(t) - 1)
        if est > 0:
            cands += [1.0 / round(1.0 / est, 6), est]
    for dt in cands:
        if np.all(np.abs(t - t[0] - k * dt) <= 2e-9 + 1e-3 * dt):
            return dt
    return cands[-1]


def _trajectory_series(path: str, cfg: Config, window) -> Series:
    """Stream a written trajectory (the checker's readers), positions by forward kinematics."""
    blocks = mcap_blocks(path, cfg.n_cables) if format_of(path) == "mcap" else \
        csv_blocks(path, cfg.n_cables)
    an = cfg.anchors()
    rob = cfg.robot
    down = 1.0 if cfg.gravity_z_mps2 >= 0 else -1.0
    ser = None
    pending: list = []

    def feed(b):
        L = b.lengths
        if rob.line_stiffness_n is not None:
            if b.tensions is None:
                raise ConfigError("'robot.line_stiffness_n' is set (flex compensation), but the "
                                  "file has no tensions to undo it with", file=path)
            L = geometric_lengths(L, b.tensions, rob.line_stiffness_n,
                                  1.0 if rob.mechanical_advantage is None else rob.mechanical_advantage)
        pos, _ = forward_kinematics(L.T, an, down)
        ser.feed(b.t, pos, b.gcode_line, None if b.tensions is None else b.tensions.T)

    def series(t, first):
        return Series(_grid_dt(t, cfg), cfg, window,
                      written_tensions=cfg.n_cables > 3 and first.tensions is not None)

    for blk in blocks:
        if ser is None:
            pending.append(blk)
            t = np.concatenate([b.t for b in pending])
            if len(t) < 64:
                continue
            ser = series(t, pending[0])
            for b in pending:
                feed(b)
            pending = []
        else:
            feed(blk)
    if ser is None:
        t = np.concatenate([b.t for b in pending]) if pending else np.zeros(0)
        if not len(t):
            raise InputError("the trajectory has no samples", file=path)
        ser = series(t, pending[0])
        for b in pending:
            feed(b)
    ser.finish()
    return ser


def figure_names(input) -> tuple[str, ...]:
    """The files ``plot_main`` writes for ``input``: TRAJECTORY_FIGURES for a written
    trajectory, else GCODE_FIGURES (known before anything is planned or drawn)."""
    name = str(input)
    return TRAJECTORY_FIGURES if name != "-" and _is_trajectory(name) else GCODE_FIGURES


def plot_main(input, cfg: Config, outdir, window=None, subpaths=(0,)) -> list[str]:
    """``cdpr-plan plot``: write the figures of ``input`` into ``outdir``; their paths.

    ``input``: a G-code file or an xyz path .csv (planned with its stages kept): writes
    ``stages.png`` (for ``subpaths``), ``timeseries.png`` (restricted to ``window`` (t0,
    t1) s if given), ``path_feature.png`` and ``path_speed.png``. A written trajectory
    (.csv with a ``t_s,...`` header, or .mcap): only ``timeseries.png``, from the
    positions rebuilt from its cable lengths by forward kinematics (what the controller
    will play).
    """
    import matplotlib  # noqa: F401  (fail before planning when it is missing)

    from .. import pipeline

    window = check_window(window)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    name = str(input)
    if figure_names(name) == TRAJECTORY_FIGURES:
        ser = _trajectory_series(name, cfg, window)
        return [draw_timeseries(ser, cfg, outdir / TRAJECTORY_FIGURES[0], ts_title(name, ser))]

    stages, timeseries, feature, speed = (outdir / f for f in GCODE_FIGURES)
    data = None
    if name == "-":
        from ..frontend.encoding import read_input
        data, name = read_input("-", "G-code")
    job = pipeline.plan_file(name, cfg, keep_stages=True, jobs=pipeline.default_jobs(), data=data)
    out = [plot_stages(job, list(subpaths) if subpaths else [0], stages)]
    ser = Series(1.0 / job.rate_hz, cfg, window, written_tensions=cfg.n_cables > 3)
    coll = PathSamples(expected_samples(job))
    for blk in pipeline.iter_samples(job):
        ser.feed(blk.t_s, blk.position_m, blk.gcode_line, blk.tension_n)

        coll.add(blk.position_m, blk.speed_mps)
    ser.finish()
    out.append(draw_timeseries(ser, cfg, timeseries, ts_title(job.name, ser)))
    out.extend(plot_path(job, cfg, feature, speed_path=speed, samples=coll.result()))
    return out
