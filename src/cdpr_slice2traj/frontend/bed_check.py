"""The bed must lie where the robot can hold the mover: a config error otherwise.

A point is usable only if some tension within every cable's limits holds the mover at rest
there against gravity in the configured frame (the wrench-feasible workspace; for three
cables the static tensions inside the limits). If no point of the bed's plane over the
anchors' extent is usable, nothing placed on the bed can be printed, whatever the G-code:
``cdpr-plan`` and ``check-config`` refuse the config (exit status 2) naming
``gcode.bed.origin_m`` and what is wrong: the bed in the plane of the anchors (there the
cables cannot pull out of that plane: M(p) has rank 2), the heights at which the workspace
does exist, that the other ``robot.frame`` would hold it, or that the tension limits hold
the mover nowhere.
"""
from __future__ import annotations

import numpy as np

from ..config import Config
from ..errors import ConfigError
from ..mtts import wrench

BED_GRID_M = 0.02           # the bed's plane is searched on this grid ...
SCAN_GRID_M = 0.1           # ... and the heights of the vertical scan on this one
SCAN_LEVELS = 41


def _margins(cfg: Config, pts: np.ndarray, g_z: float) -> np.ndarray:
    """Static margins (N/kg, > 0 usable; -inf in the anchors' plane and at an anchor,
    where a cable has no direction) of the points (K, 3)."""
    an = cfg.anchors()
    at = np.min(np.linalg.norm(pts[:, None] - an[None], axis=2), axis=1) <= 1e-9
    ten = wrench.tension_of(cfg)
    out = np.full(len(pts), -np.inf)
    out[~at] = wrench.static_margin_npkg(pts[~at], an, g_z, ten.tau_min, ten.tau_max)
    return out


def _plane(cfg: Config, z_m: float, h: float, g_z: float) -> np.ndarray:
    """_margins on a grid of horizontal spacing h over the anchors' extent at robot
    height z_m (at least half their span wide each way: anchors in a vertical plane have
    no extent across it)."""
    an = cfg.anchors()
    c = 0.5 * (an[:, :2].min(axis=0) + an[:, :2].max(axis=0))
    half = np.maximum(0.5 * np.ptp(an[:, :2], axis=0), 0.25 * float(np.ptp(an, axis=0).max()))
    xs = np.arange(c[0] - half[0], c[0] + half[0] + 0.5 * h, h)
    ys = np.arange(c[1] - half[1], c[1] + half[1] + 0.5 * h, h)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return _margins(cfg, np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, float(z_m))]),
                    g_z)


def _heights(cfg: Config, g_z: float) -> np.ndarray:
    """The robot heights (on the scan's levels, from a span below the lowest anchor to a
    span above the highest) at which some point holds the mover."""
    an = cfg.anchors()
    span = float(np.ptp(an, axis=0).max())
    zs = np.linspace(an[:, 2].min() - span, an[:, 2].max() + span, SCAN_LEVELS)
    return np.array([z for z in zs if np.max(_plane(cfg, z, SCAN_GRID_M, g_z)) > 0])


def check_bed_workspace(cfg: Config) -> None:
    """Raise :class:`ConfigError` if no point of the bed's plane can hold the mover at rest."""
    bed = np.asarray(cfg.gcode.bed.origin_m, float)
    z_bed = float(bed[2])
    g_z = cfg.gravity_z_mps2
    # the G-code origin and the point under the anchors' centroid answer most configs
    quick = np.array([bed, [*cfg.anchors()[:, :2].mean(axis=0), z_bed]])
    if np.max(_margins(cfg, quick, g_z)) > 0:
        return
    m = _plane(cfg, z_bed, BED_GRID_M, g_z)
    if np.max(m) > 0:
        return
    head = (f"'gcode.bed.origin_m': no point of the bed's plane (robot z = {z_bed:g} m, over "
            f"the anchors' extent) can hold the mover at rest with tensions within the limits")
    if not np.isfinite(m).any():
        raise ConfigError(f"{head}: the bed lies in the plane of the anchors ('robot.anchors_m'), "
                          "where the cables cannot pull out of it; put the bed off that plane")
    other = "z_down" if cfg.robot.frame == "z_up" else "z_up"
    flipped = np.max(_plane(cfg, z_bed, BED_GRID_M, -g_z)) > 0
    frame = (f"; with 'robot.frame: {other}' (gravity the other way) the bed would be inside"
             if flipped else "")
    ok = _heights(cfg, g_z)
    if len(ok):
        raise ConfigError(f"{head} (best margin {np.max(m):.3g} N/kg); the workspace is at "
                          f"robot z {ok.min():.2f} .. {ok.max():.2f} m: move the bed there"
                          f"{frame}")
    if flipped:
        raise ConfigError(f"{head}, nor any other point in frame {cfg.robot.frame}{frame}")
    raise ConfigError(f"{head}, nor any other point (scanned from a span below the anchors "
                      "to a span above them): widen the tension limits ('limits') or move "
                      "the anchors ('robot.anchors_m')")
