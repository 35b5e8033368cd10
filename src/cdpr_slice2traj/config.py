"""Robot config: frozen dataclasses loaded strictly from YAML.

Every section and key is named below. An unknown key is an error naming its dotted path;
a missing required key likewise. An optional limit that is absent (or ``null``) means
"not limited" and is stored as ``None``. Units are in the key names (SI, except G-code
quantities that users think of in millimetres, which say ``_mm``).
"""
from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .errors import ConfigError

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Motor:
    """Spool drive, for motor positions in the output (all optional)."""

    gear_ratio: float = 1.0            # motor turns per spool turn
    counts_per_rev: float = 1.0        # encoder counts (or steps) per motor turn
    zero_offset_counts: float = 0.0    # counts at zero cable length


@dataclass(frozen=True)
class Robot:
    """The mechanism. Robot frame: origin at the anchors' centroid, z pointing DOWN."""

    anchors_m: tuple[Vec3, ...]        # spool attachment points a_k, (N, 3)
    mass_kg: float                     # end-effector mass
    spool_radius_m: float | None = None
    motor_torque_max_nm: float | None = None   # becomes a tension limit T/r (paper 2.2)
    motor: Motor = field(default_factory=Motor)
    gravity_mps2: float = 9.81
    # z_down: gravity (0, 0, +g) (the paper); z_up: gravity (0, 0, -g) (Hangprinter, RRF)
    frame: str = "z_down"
    # per-cable spool radii (N,) and line reeving for the motor positions; with these
    # set, motor turns = length * mechanical_advantage / (2 pi radius) (RRF M666 R, U, O)
    spool_radii_m: tuple[float, ...] | None = None
    mechanical_advantage: tuple[float, ...] | None = None

    def __post_init__(self):
        if self.frame not in ("z_down", "z_up"):
            raise ConfigError(f"'robot.frame' must be z_down or z_up, got {self.frame!r}")
        n = len(self.anchors_m)
        for key in ("spool_radii_m", "mechanical_advantage"):
            v = getattr(self, key)
            if v is not None and (len(v) != n or min(v) <= 0):
                raise ConfigError(f"'robot.{key}' needs {n} positive entries (one per anchor), "
                                  f"got {list(v)}")


@dataclass(frozen=True)
class Limits:
    """Limits on the trajectory. ``None`` = not limited.

    Tensions can be given in newtons (``*_n``) or per unit end-effector mass (``*_npkg``,
    N/kg as in the paper), not both.
    """

    speed_mps: float | None = None
    accel_mps2: float | None = None            # total (vector) acceleration |p''|
    tangential_jerk_mps3: float | None = None  # d^3 s / dt^3
    total_jerk_mps3: float | None = None       # |p'''| from path geometry (VCON)
    cable_speed_mps: float | None = None
    cable_accel_mps2: float | None = None
    cable_jerk_mps3: float | None = None
    tension_min_n: float | None = None
    tension_max_n: float | None = None
    tension_min_npkg: float | None = None
    tension_max_npkg: float | None = None
    # per-cable limits (N entries, newtons), in place of the common ones for those cables
    cable_tension_min_n: tuple[float, ...] | None = None
    cable_tension_max_n: tuple[float, ...] | None = None
    # the pretension the tension distribution aims at (RRF M666 T), newtons; default: the
    # middle of each cable's limits, or its minimum + m g without an upper limit
    tension_target_n: float | None = None


@dataclass(frozen=True)
class Planner:
    beta_max_deg: float = 30.0          # split subpaths where the turn exceeds this
    segment_length_m: float = 0.001     # PATHSPLIT resampling length
    time_step_s: float = 0.001          # planner's equal-time grid (AREST, JCON, output)


@dataclass(frozen=True)
class Bed:
    """Where the G-code's bed frame (mm, z up) sits in the robot frame (m, z down)."""

    origin_m: Vec3 = (0.0, 0.0, 5.5)    # robot-frame point of the G-code origin
    rotation_deg: float = 0.0           # about the vertical, G-code x towards robot x
    flip_z: bool = True                 # G-code z up -> robot z down


@dataclass(frozen=True)
class Smoothing:
    method: str = "none"                # none | moving_average | spline | blend
    tolerance_mm: float = 0.2           # max distance from the G-code polyline
    window: int = 5                     # moving average window (points)


DEFAULT_FEATURES: dict[str, str] = {
    # PrusaSlicer / Slic3r / SuperSlicer ;TYPE: (and Slic3r 1.3 trailing "; perimeter" ...)
    "external perimeter": "boundary", "perimeter": "boundary", "overhang perimeter": "boundary",
    "thin wall": "boundary",
    "internal infill": "fill", "solid infill": "fill", "top solid infill": "fill",
    "bridge infill": "fill", "internal bridge infill": "fill", "gap fill": "fill",
    "skirt": "fill", "skirt/brim": "fill", "brim": "fill", "support material": "fill",
    "support material interface": "fill", "ironing": "fill", "wipe tower": "fill",
    "infill": "fill", "custom": "boundary",
    # OrcaSlicer / Bambu Studio ;TYPE:
    "outer wall": "boundary", "inner wall": "boundary", "overhang wall": "boundary",
    "sparse infill": "fill", "internal solid infill": "fill", "top surface": "fill",
    "bottom surface": "fill", "bridge": "fill", "internal bridge": "fill", "gap infill": "fill",
    "support": "fill", "support interface": "fill", "support transition": "fill",
    "prime tower": "fill", "floating vertical shell": "fill",
    # Cura ;TYPE:
    "wall-outer": "boundary", "wall-inner": "boundary", "skin": "fill", "fill": "fill",
    "prime-tower": "fill", "support-interface": "fill", "support-infill": "fill",
    # Simplify3D "; feature ..."
    "outer perimeter": "boundary", "inner perimeter": "boundary", "solid layer": "fill",
    "dense support": "fill", "prime pillar": "fill", "ooze shield": "fill", "raft": "fill",
    "external single extrusion": "boundary", "internal single extrusion": "fill",
}


@dataclass(frozen=True)
class Gcode:
    bed: Bed = field(default_factory=Bed)
    home_mm: Vec3 = (0.0, 0.0, 0.0)     # where G28 goes, in G-code coordinates
    feedrate: str = "honour"            # honour | scale | ignore
    feedrate_scale: float = 1.0         # with feedrate: scale
    features: dict[str, str] = field(default_factory=lambda: dict(DEFAULT_FEATURES))
    smoothing: Smoothing = field(default_factory=Smoothing)


@dataclass(frozen=True)
class Output:
    rate_hz: float = 1000.0             # controller rate
    columns: tuple[str, ...] = ()       # extra CSV columns beyond the defaults


@dataclass(frozen=True)
class Check:
    """Tolerances of ``cdpr-plan check``: relative excess over a limit that still passes."""

    rel_tol: float = 0.02               # speed, acceleration, cable limits
    jerk_rel_tol: float = 0.10          # jerk (third differences are noisy)
    tension_tol_npkg: float = 0.05      # absolute, on tensions per kg


@dataclass(frozen=True)
class Config:
    robot: Robot
    limits: Limits = field(default_factory=Limits)
    planner: Planner = field(default_factory=Planner)
    gcode: Gcode = field(default_factory=Gcode)
    output: Output = field(default_factory=Output)
    check: Check = field(default_factory=Check)
    source: str = ""                    # the YAML text it was loaded from (for metadata)

    @property
    def n_cables(self) -> int:
        return len(self.robot.anchors_m)

    def anchors(self):
        import numpy as np
        return np.asarray(self.robot.anchors_m, dtype=float)

    def __post_init__(self):
        lim, n = self.limits, self.n_cables
        if n > 8:
            raise ConfigError(f"'robot.anchors_m' has {n} anchors; the planner handles 3 to 8")
        if n >= 3:
            import numpy as np
            d = self.anchors() - self.anchors().mean(axis=0)
            if np.linalg.svd(d, compute_uv=False)[1] <= 1e-9 * max(np.abs(d).max(), 1e-300):
                raise ConfigError("'robot.anchors_m' are on one line: every point is in a plane "
                                  "with all of them, no tension can hold it")
        for key in ("cable_tension_min_n", "cable_tension_max_n"):
            v = getattr(lim, key)
            if v is not None and (len(v) != n or min(v) < 0):
                raise ConfigError(f"'limits.{key}' needs {n} entries >= 0 (one per anchor), "
                                  f"got {list(v)}")
        if n >= 3 and (lim.cable_tension_min_n is not None or lim.cable_tension_max_n is not None):
            lo, hi = self.cable_tension_bounds_npkg()
            bad = [k + 1 for k in range(n) if not lo[k] < hi[k]]
            if bad:
                raise ConfigError(f"'limits.cable_tension_min_n' / 'limits.cable_tension_max_n': "
                                  f"empty tension limits for cable(s) {bad}")

    @property
    def gravity_z_mps2(self) -> float:
        """Gravity's z component in the robot frame (+g z down, -g z up)."""
        g = self.robot.gravity_mps2
        return g if self.robot.frame == "z_down" else -g

    def cable_tension_bounds_npkg(self):
        """(tau_min (N,), tau_max (N,)) per unit mass, per cable: the per-cable limits
        where given, else the common ones (tension_bounds_npkg, the motor torque folded
        in either way)."""
        import numpy as np
        lim, m, n = self.limits, self.robot.mass_kg, self.n_cables
        lo, hi = self._common_bounds_npkg()
        lo_k = np.full(n, lo) if lim.cable_tension_min_n is None else \
            np.asarray(lim.cable_tension_min_n, float) / m
        hi_k = np.full(n, hi) if lim.cable_tension_max_n is None else \
            np.minimum(np.asarray(lim.cable_tension_max_n, float) / m, self._torque_cap_npkg())
        return lo_k, hi_k

    def tension_target_npkg(self):
        """The tension distribution's target (N,) per unit mass (Limits.tension_target_n)."""
        import numpy as np
        lo, hi = self.cable_tension_bounds_npkg()
        if self.limits.tension_target_n is not None:
            return np.full(self.n_cables, self.limits.tension_target_n / self.robot.mass_kg)
        return np.where(np.isfinite(hi), 0.5 * (lo + hi), lo + self.robot.gravity_mps2)

    def _torque_cap_npkg(self) -> float:
        rob = self.robot
        if rob.motor_torque_max_nm is not None and rob.spool_radius_m is not None:
            return rob.motor_torque_max_nm / rob.spool_radius_m / rob.mass_kg
        return math.inf

    def tension_bounds_npkg(self) -> tuple[float, float]:
        """(tau_min, tau_max) per unit mass, folding in the motor torque limit; with
        per-cable limits, their envelope (the least minimum, the largest maximum)."""
        if self.limits.cable_tension_min_n is None and self.limits.cable_tension_max_n is None:
            return self._common_bounds_npkg()
        lo, hi = self.cable_tension_bounds_npkg()
        return float(lo.min()), float(hi.max())

    def _common_bounds_npkg(self) -> tuple[float, float]:
        lim, rob = self.limits, self.robot
        lo = lim.tension_min_npkg if lim.tension_min_npkg is not None else (
            lim.tension_min_n / rob.mass_kg if lim.tension_min_n is not None else 0.0)
        hi = lim.tension_max_npkg if lim.tension_max_npkg is not None else (
            lim.tension_max_n / rob.mass_kg if lim.tension_max_n is not None else math.inf)
        if rob.motor_torque_max_nm is not None and rob.spool_radius_m is not None:
            hi = min(hi, rob.motor_torque_max_nm / rob.spool_radius_m / rob.mass_kg)
        return lo, hi


_NOT_NEGATIVE = {"tension_min_n", "tension_min_npkg", "zero_offset_counts"}
_ANY_SIGN = {"zero_offset_counts", "rotation_deg"}


def _is_optional(tp) -> bool:
    return typing.get_origin(tp) in (typing.Union, getattr(__import__("types"), "UnionType", ())) \
        and type(None) in typing.get_args(tp)


def _coerce(value, tp, key: str):
    """Check ``value`` against the annotation ``tp``; return it converted."""
    if _is_optional(tp):
        if value is None:
            return None
        tp = next(a for a in typing.get_args(tp) if a is not type(None))
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, key)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"'{key}' must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"'{key}' must be finite, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"'{key}' must be an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"'{key}' must be true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"'{key}' must be a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"'{key}' must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"'{key}' must have {len(args)} entries, got {len(value)}")
        return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"'{key}' must be a mapping, got {value!r}")
        kt, vt = typing.get_args(tp)
        return {_coerce(k, kt, key): _coerce(v, vt, f"{key}.{k}") for k, v in value.items()}
    raise ConfigError(f"'{key}': unsupported type {tp}")  # pragma: no cover


def _build(cls, data, prefix: str):
    if not isinstance(data, dict):
        raise ConfigError(f"'{prefix or 'config'}' must be a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
    for k in data:
        if k not in fields:
            near = [n for n in fields if _close(str(k), n)]
            hint = f"; did you mean '{_join(prefix, near[0])}'?" if near else ""
            raise ConfigError(f"unknown key '{_join(prefix, k)}'{hint}")
    kwargs = {}
    for name, f in fields.items():
        key = _join(prefix, name)
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"missing required key '{key}'")
            continue
        value = _coerce(data[name], hints[name], key)
        if isinstance(value, float) and name not in _ANY_SIGN and cls in (Limits, Robot, Planner,
                                                                          Smoothing, Output, Check, Motor):
            if name in _NOT_NEGATIVE:
                if value < 0:
                    raise ConfigError(f"'{key}' must be >= 0, got {value}")
            elif value <= 0:
                raise ConfigError(f"'{key}' must be > 0, got {value}")
        kwargs[name] = value
    if cls is Gcode and "features" in kwargs:
        merged = dict(DEFAULT_FEATURES)
        merged.update({k.lower(): v for k, v in kwargs["features"].items()})
        kwargs["features"] = merged
    return cls(**kwargs)


def _join(prefix: str, name) -> str:
    return f"{prefix}.{name}" if prefix else str(name)


def _close(a: str, b: str) -> bool:
    import difflib
    return difflib.SequenceMatcher(None, a, b).ratio() > 0.75


def _validate(cfg: Config) -> None:
    lim, rob = cfg.limits, cfg.robot
    if len(rob.anchors_m) < 3:
        raise ConfigError(f"'robot.anchors_m' needs at least 3 anchors, got {len(rob.anchors_m)}")
    for a, b in (("tension_min_n", "tension_min_npkg"), ("tension_max_n", "tension_max_npkg")):
        if getattr(lim, a) is not None and getattr(lim, b) is not None:
            raise ConfigError(f"give 'limits.{a}' or 'limits.{b}', not both")
    lo, hi = cfg.tension_bounds_npkg()
    if not lo < hi:
        raise ConfigError(f"tension limits are empty: min {lo:g} N/kg >= max {hi:g} N/kg")
    if (rob.motor_torque_max_nm is None) != (rob.spool_radius_m is None) and rob.motor_torque_max_nm:
        raise ConfigError("'robot.motor_torque_max_nm' needs 'robot.spool_radius_m'")
    if not 0 < cfg.planner.beta_max_deg < 180:
        raise ConfigError(f"'planner.beta_max_deg' must be in (0, 180), got {cfg.planner.beta_max_deg}")
    if cfg.gcode.feedrate not in ("honour", "scale", "ignore"):
        raise ConfigError(f"'gcode.feedrate' must be honour, scale or ignore, got {cfg.gcode.feedrate!r}")
    if cfg.gcode.smoothing.method not in ("none", "moving_average", "spline", "blend"):
        raise ConfigError("'gcode.smoothing.method' must be none, moving_average, spline or blend, "
                          f"got {cfg.gcode.smoothing.method!r}")
    bad = {v for v in cfg.gcode.features.values()} - {"boundary", "fill", "travel"}
    if bad:
        raise ConfigError(f"'gcode.features' values must be boundary, fill or travel, got {sorted(bad)}")


def load_config_text(text: str, name: str = "<config>") -> Config:
    """Parse YAML text into a validated :class:`Config`."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise ConfigError(f"not valid YAML: {getattr(exc, 'problem', exc)}", file=name,
                          line=mark.line + 1 if mark else None) from None
    try:
        cfg = _build(Config, data if data is not None else {}, "")
        _validate(cfg)
    except ConfigError as exc:
        raise exc.located(file=name)
    return dataclasses.replace(cfg, source=text)


def load_config(path: str | Path) -> Config:
    """Load a robot config file (YAML)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read config: {exc.strerror}", file=str(path)) from None
    return load_config_text(text, str(path))
