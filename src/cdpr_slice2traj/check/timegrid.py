"""The time grid of a trajectory file: sample k at t_k = k dt from t = 0, dt decided from the
file's first samples (the metadata's rate, the config's, or the t column's own)."""
from __future__ import annotations

import math

import numpy as np


class GridError(Exception):
    """The time stamps leave the grid at sample ``at`` (0-based in the file)."""

    def __init__(self, at: int, message: str):
        super().__init__(message)
        self.at = at
        self.message = message


def time_tol_s(t):
    """How far a time stamp may be off its grid point: the CSV's 9 decimals, doubles."""
    return 2e-9 + 4e-16 * np.abs(t)


def decide_grid(t: np.ndarray, rate_cfg_hz: float, rate_meta_hz: float):
    """(dt, dt_eps, rate source, notes) for the first time stamps ``t`` of a file.

    dt_eps: how much the period inferred from the t column may be off per sample. Raises
    GridError where the stamps are not on any uniform grid.
    """
    k = np.arange(len(t), dtype=float)
    tol = time_tol_s(t)
    if abs(t[0]) > tol[0]:
        raise GridError(0, f"t must start at 0 (samples at exactly k/rate), got {t[0]:.9f} s")
    dt_cfg = 1.0 / rate_cfg_hz
    cands = [(dt_cfg, "config")]
    if rate_meta_hz > 0 and math.isfinite(rate_meta_hz):
        cands.insert(0, (1.0 / rate_meta_hz, "file metadata"))
    for dt, src in cands:
        if np.all(np.abs(t - k * dt) <= tol):
            notes = []
            if src != "config" and dt != dt_cfg:
                notes.append(f"sample rate {1 / dt:g} Hz from the file's metadata; the config "
                             f"says output.rate_hz = {rate_cfg_hz:g}")
            elif src == "config" and len(cands) > 1:
                notes.append(f"the file's metadata says rate_hz = {rate_meta_hz:g} but its t "
                             f"column follows the config's {1 / dt:g} Hz")
            return dt, 0.0, src, notes
    if len(t) < 2:
        return cands[0][0], 0.0, cands[0][1], []
    dts = np.diff(t)
    med = float(np.median(dts))
    if not med > 0:
        raise grid_error(t, med)
    jumps = np.flatnonzero(np.abs(dts - med) > 2 * (tol[1:] + tol[:-1]))
    if len(jumps):
        raise grid_error(t, med, int(jumps[0]) + 1)
    dt_est = (t[-1] - t[0]) / (len(t) - 1)
    eps = 2 * (tol[0] + tol[-1]) / (len(t) - 1)
    for dt in (1.0 / round(1.0 / dt_est, 6), round(dt_est, 12), dt_est):
        if np.all(np.abs(t - k * dt) <= tol + k * eps):
            break
    return dt, eps, "file", [f"sample period {dt:.9g} s ({1 / dt:.6g} Hz) taken from the "
                             f"file's t column; the config says output.rate_hz = {rate_cfg_hz:g}"]


def grid_error(t, dt, at=None) -> GridError:
    if at is None:
        at = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
    return GridError(at, f"non-uniform time: t = {t[at]:.9f} s after {t[at - 1]:.9f} s "
                         f"(sample period {dt:.9g} s)")
