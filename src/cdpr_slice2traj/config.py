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

from .errors import ConfigError, brief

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
    # EA of one line strand (N), common or per cable: the written lengths are then the free
    # lengths L / (1 + tau / (U EA)) under the written tension tau (U = mechanical advantage
    # strands share it); None = rigid lines, no flex compensation
    line_stiffness_n: float | tuple[float, ...] | None = None

    def __post_init__(self):
        if self.frame not in ("z_down", "z_up"):
            raise ConfigError(f"'robot.frame' must be z_down or z_up, got {self.frame!r}")
        n = len(self.anchors_m)
        for key in ("spool_radii_m", "mechanical_advantage"):
            v = getattr(self, key)
            if v is not None and (len(v) != n or min(v) <= 0):
                raise ConfigError(f"'robot.{key}' needs {n} positive entries (one per anchor), "
                                  f"got {list(v)}")
        ea = self.line_stiffness_n
        if isinstance(ea, tuple) and (len(ea) != n or min(ea) <= 0):
            raise ConfigError(f"'robot.line_stiffness_n' needs one number > 0 or {n} (one per "
                              f"anchor), got {list(ea)}")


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
    """Tolerances of ``cdpr-plan check``.

    A sample passes a limit if its reading is within the limit with its slack below, plus
    ``noise_sigmas`` times the sample's noise floor: the finite-difference noise of the
    file's written digits, which the check measures and reports (check/noise.py).
    """

    rel_tol: float = 0.002              # speed, acceleration, cable speed and acceleration,
                                        # position step: relative excess over the limit
    jerk_rel_tol: float = 0.005         # tangential, total and cable jerk: relative excess
    tension_tol_npkg: float = 0.002     # tensions: absolute excess over the band, N/kg
    noise_sigmas: float = 5.0           # allowance for the rounding noise, in noise floors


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
        kinds = [a for a in typing.get_args(tp) if a is not type(None)]
        # a scalar or a list (float | tuple[...]): the value's own shape picks the kind
        tp = next((a for a in kinds if (typing.get_origin(a) is tuple)
                   == isinstance(value, (list, tuple))), kinds[0])
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, key)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"'{key}' must be a number, got {brief(value)}{_float_hint(value)}")
        if not math.isfinite(value):
            raise ConfigError(f"'{key}' must be finite, got {brief(value)}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"'{key}' must be an integer, got {brief(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"'{key}' must be true or false, got {brief(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"'{key}' must be a string, got {brief(value)}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"'{key}' must be a list, got {brief(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"'{key}' must have {len(args)} entries, got {len(value)}")
        return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"'{key}' must be a mapping, got {brief(value)}")
        kt, vt = typing.get_args(tp)
        return {_coerce(k, kt, key): _coerce(v, vt, _join(key, k)) for k, v in value.items()}
    raise ConfigError(f"'{key}': unsupported type {tp}")  # pragma: no cover


def _float_hint(value) -> str:
    """YAML 1.1 reads ``1e3`` and ``1.0e9`` (no sign, or no dot, in the exponent) as text."""
    if isinstance(value, str) and len(value) < 40:
        try:
            float(value)
        except ValueError:
            return ""
        return " (YAML reads this as text: write the exponent with a sign and a dot, 1.0e+9)"
    return ""


def _build(cls, data, prefix: str):
    if not isinstance(data, dict):
        raise ConfigError(f"'{prefix or 'config'}' must be a mapping, got {brief(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
    for k in data:
        if k not in fields:
            near = [n for n in fields if _close(str(k)[:100], n)]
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
    name = str(name) if len(str(name)) <= 80 else str(name)[:80] + "..."
    return f"{prefix}.{name}" if prefix else name


def _close(a: str, b: str) -> bool:
    import difflib
    return difflib.SequenceMatcher(None, a, b).ratio() > 0.75


# What one run may allocate is bounded from its inputs: the output rate sets the samples
# per second of print, the segment length the path points per metre.
MAX_CONFIG_BYTES = 1 << 20                # a robot config is a few kB
RATE_HZ_RANGE = (1.0, 100_000.0)          # controller rates; 100 kHz is 10x the fastest in use
SEGMENT_LENGTH_RANGE_M = (1e-5, 0.1)      # PATHSPLIT resampling
TIME_STEP_RANGE_S = (1e-5, 0.1)           # planner grid


def check_rate_hz(rate_hz: float, what: str) -> None:
    """Raise :class:`ConfigError` unless ``rate_hz`` is within :data:`RATE_HZ_RANGE`."""
    lo, hi = RATE_HZ_RANGE
    if not lo <= rate_hz <= hi:
        raise ConfigError(f"{what} must be between {lo:g} and {hi:g} Hz, got {rate_hz:g} (each "
                          "second of print is that many samples, held and written)")


def _check_range(value: float, rng: tuple[float, float], key: str, unit: str) -> None:
    if not rng[0] <= value <= rng[1]:
        raise ConfigError(f"'{key}' must be between {rng[0]:g} and {rng[1]:g} {unit}, got {value:g}")


def _check_anchors(anchors) -> None:
    """Three to eight cables pulling a point mass, from anchors that do not all lie on one
    line (then every point is in a plane with all of them, and no tension holds it
    sideways)."""
    import numpy as np
    n = len(anchors)
    if n < 3:
        raise ConfigError(f"'robot.anchors_m' needs at least 3 anchors, got {n}")
    if n > 8:
        raise ConfigError(f"'robot.anchors_m' has {n} anchors; the planner handles 3 to 8")
    a = np.asarray(anchors, float)
    span = float(np.ptp(a, axis=0).max())
    d = a - a.mean(axis=0)
    if not span > 0 or np.linalg.svd(d, compute_uv=False)[1] <= 1e-9 * span:
        what = "coincide" if not span > 0 else "are on one line"
        raise ConfigError(f"'robot.anchors_m': the anchors {what}; no tension can hold "
                          "the end-effector sideways")


def _validate(cfg: Config) -> None:
    lim, rob = cfg.limits, cfg.robot
    _check_anchors(rob.anchors_m)
    check_rate_hz(cfg.output.rate_hz, "'output.rate_hz'")
    _check_range(cfg.planner.segment_length_m, SEGMENT_LENGTH_RANGE_M, "planner.segment_length_m", "m")
    _check_range(cfg.planner.time_step_s, TIME_STEP_RANGE_S, "planner.time_step_s", "s")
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
        raise ConfigError(f"'gcode.feedrate' must be honour, scale or ignore, got {brief(cfg.gcode.feedrate)}")
    if cfg.gcode.smoothing.method not in ("none", "moving_average", "spline", "blend"):
        raise ConfigError("'gcode.smoothing.method' must be none, moving_average, spline or blend, "
                          f"got {brief(cfg.gcode.smoothing.method)}")
    bad = {v for v in cfg.gcode.features.values()} - {"boundary", "fill", "travel"}
    if bad:
        raise ConfigError(f"'gcode.features' values must be boundary, fill or travel, got {brief(sorted(bad))}")


class _Loader(yaml.SafeLoader):
    """Safe YAML without aliases: ``*name`` can make a value of exponential size out of a
    few lines ("billion laughs"), and a robot config has no use for them."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise ConfigError(f"YAML aliases ({brief('*' + str(event.anchor))}) are not "
                              "allowed in a config; write the value out",
                              line=event.start_mark.line + 1)
        return super().compose_node(parent, index)


def load_config_text(text: str, name: str = "<config>") -> Config:
    """Parse YAML text into a validated :class:`Config`."""
    try:
        data = yaml.load(text, Loader=_Loader)
    except ConfigError as exc:
        raise exc.located(file=name) from None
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
    try:
        with open(Path(path), "rb") as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read config: {exc.strerror}", file=str(path)) from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f"larger than {MAX_CONFIG_BYTES >> 20} MiB: not a robot config",
                          file=str(path))
    return load_config_text(_decode(raw, str(path)), str(path))


def _decode(raw: bytes, name: str) -> str:
    """The config's text: UTF-8 (a UTF-8 BOM is allowed); anything else is named."""
    from .frontend.encoding import text_encoding_problem
    problem = text_encoding_problem(raw)
    if problem is not None:
        msg, line = problem
        raise ConfigError(f"{msg}; a config must be UTF-8 text", file=name, line=line)
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise ConfigError(f"not UTF-8 text: byte 0x{raw[exc.start]:02x} (Latin-1 or another "
                          "8-bit encoding?); save the config as UTF-8", file=name, line=line) from None
