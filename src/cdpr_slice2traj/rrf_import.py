"""A robot config (YAML) from a RepRapFirmware Hangprinter ``config.g``.

``cdpr-plan import-config config.g > robot.yaml``. Reads the motion settings the planner
models and names, in the YAML's comments, every setting it used and every one it ignored
(with why). Used:

* ``M669 K6`` (Hangprinter kinematics: required), ``M669 A.. B.. C.. D.. [E..]`` anchors
  (mm, X:Y:Z, relative to the homed mover; RRF's frame, z up);
* ``M666 R`` spool radii, ``U`` mechanical advantage, ``L`` / ``H`` motor / spool gear
  teeth (motor turns per spool turn H / L), ``J`` full steps per motor turn, ``W`` mover
  mass (kg), ``I`` / ``X`` min / max planned force (N), ``T`` target pretension (N),
  ``Q`` spool buildup (mm) with ``O`` lines per spool (``robot.spool_buildup_m`` = Q O, in
  metres), ``S`` line stiffness (N: ``robot.line_stiffness_n``, flex compensation);
* ``M201`` max accelerations and ``M203`` max speeds: the least of X, Y, Z.

A minimum force of 0 N (RRF's default) is raised to MIN_FORCE_N: a line at 0 N is slack.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .errors import ConfigError

MIN_FORCE_N = 2.0
ANCHOR_LETTERS = "ABCDE"          # RRF: 4 or 5 anchors
# the M666 / M669 parameters read, and those deliberately not modelled (why)
USED = {"M669": set("KABCDE"), "M666": set("RULHJWIXTQOS"), "M201": set("XYZ"),
        "M203": set("XYZ")}
NOT_MODELLED = {
    ("M666", "Y"): "guy wire lengths: their stretch is not modelled",
    ("M666", "C"): "motor torque constants: force readout, not planning",
    ("M669", "P"): "printable radius: unused by Hangprinters",
    ("M669", "S"): "segments per second: the planner samples at output.rate_hz",
    ("M669", "T"): "minimum segment length: the planner samples at output.rate_hz",
}

# why other motion commands are not read
CODE_WHY = {
    "M204": "print/travel accelerations: the planner has one limit, read from M201",
    "M566": "instant speed changes: the planner limits the jerk instead",
    "M208": "axis limits: the planner checks the wrench-feasible workspace",
    "M584": "drive mapping", "M569": "drive directions", "M350": "microstepping",
}


@dataclass
class _Read:
    params: dict = field(default_factory=dict)     # (code, letter) -> (value text, line)
    ignored: list = field(default_factory=list)     # (line, text, why)


def _parse(text: str) -> _Read:
    out = _Read()
    for no, raw in enumerate(text.splitlines(), 1):
        line = raw.split(";", 1)[0].strip()
        if not line:
            continue
        words = line.split()
        code = words[0].upper()
        if code not in USED:
            out.ignored.append((no, line, CODE_WHY.get(code, "not a setting the planner models")))
            continue
        for w in words[1:]:
            letter, value = w[0].upper(), w[1:]
            if letter in USED[code]:
                out.params[(code, letter)] = (value, no)
            else:
                why = NOT_MODELLED.get((code, letter), "not a setting the planner models")
                out.ignored.append((no, f"{code} {w}", why))
    return out


def _floats(value: str, key: str) -> list[float]:
    try:
        return [float(v) for v in value.split(":")]
    except ValueError:
        raise ConfigError(f"'{key}' must be numbers separated by ':', got {value!r}") from None


def _num(x: float) -> str:
    """A float YAML reads as one (PyYAML takes '1e-05' for a string): fixed point."""
    t = f"{x + 0.0:.9f}".rstrip("0")
    return t + "0" if t.endswith(".") else t


def _yaml_list(v) -> str:
    return "[" + ", ".join(_num(x) for x in v) + "]"


def import_rrf(text: str, name: str = "config.g") -> str:
    """The YAML text of a robot config from the text of a Hangprinter ``config.g``."""
    r = _parse(text)
    p = r.params
    used = []

    def get(code, letter, count=None):
        if (code, letter) not in p:
            return None
        value, no = p[(code, letter)]
        v = _floats(value, f"{code} {letter}")
        if count is not None and len(v) != count:
            raise ConfigError(f"'{code} {letter}' needs {count} values, got {len(v)}",
                              file=name, line=no)
        used.append((no, f"{code} {letter}{value}"))
        return v

    k = get("M669", "K")
    if k is None or k[0] != 6:
        raise ConfigError("not a Hangprinter config: no 'M669 K6'", file=name)
    anchors = [get("M669", a, 3) for a in ANCHOR_LETTERS]
    anchors = [a for a in anchors if a is not None]
    if len(anchors) < 4:
        raise ConfigError(f"M669 gives {len(anchors)} anchors; a Hangprinter has 4 or 5",
                          file=name)
    n = len(anchors)
    lines = [f"# Imported from {name} by cdpr-plan import-config (RepRapFirmware Hangprinter).",
             "# RRF's frame: z up, origin at the homed mover; G-code coordinates are robot ones.",
             "robot:", "  frame: z_up", "  anchors_m:"]
    lines += [f"    - {_yaml_list([c / 1000.0 for c in a])}" for a in anchors]
    mass = get("M666", "W")
    lines.append(f"  mass_kg: {mass[0]:g}" if mass and mass[0] > 0 else
                 "  mass_kg: 1.0          # M666 W absent or 0: set the mover's mass")
    radii = get("M666", "R", n)
    if radii:
        lines.append(f"  spool_radii_m: {_yaml_list([x / 1000.0 for x in radii])}")
    ma = get("M666", "U", n)
    if ma:
        lines.append(f"  mechanical_advantage: {_yaml_list(ma)}")
    flex_on = bool(mass and mass[0] > 0)          # RRF: W0 turns flex compensation off
    lines += _line_model(get("M666", "Q"), get("M666", "O", n), get("M666", "S"), n, flex_on)
    motor = _motor(get("M666", "L", n), get("M666", "H", n), get("M666", "J", n))
    lines += motor
    lines += _limits(get("M666", "I", n), get("M666", "X", n), get("M666", "T"),
                     get("M201", "X"), get("M201", "Y"), get("M201", "Z"),
                     get("M203", "X"), get("M203", "Y"), get("M203", "Z"))
    lines += ["gcode:", "  bed:", "    origin_m: [0.0, 0.0, 0.0]", "    flip_z: false"]
    lines.append("# used:")
    lines += [f"#   line {no}: {t}" for no, t in sorted(used)]
    lines.append("# ignored:")
    lines += [f"#   line {no}: {t}  ({why})" for no, t, why in r.ignored]
    return "\n".join(lines) + "\n"


def _line_model(buildup, per_spool, stiffness, n, flex_on):
    """Spool buildup (Q mm per line, O lines per spool: Q O / 1000 m) and line stiffness
    (S, N; only with a mover mass, as RRF); one value where all cables share it."""
    out = []
    if buildup and buildup[0] > 0:
        q = [buildup[0] * o / 1000.0 for o in (per_spool or [1.0] * n)]
        out.append(f"  spool_buildup_m: {_num(q[0]) if len(set(q)) == 1 else _yaml_list(q)}")
    if stiffness and stiffness[0] > 0:
        out.append(f"  line_stiffness_n: {_num(stiffness[0])}" if flex_on else
                   "  # M666 S without a mover mass (W0): RRF compensates no flex, nor does this")
    return out


def _motor(motor_teeth, spool_teeth, steps):
    """The motor section: one gear ratio and step count (RRF's are per axis: the first
    if they differ, said in a comment)."""
    out = []
    if motor_teeth and spool_teeth:
        ratios = [h / m for m, h in zip(motor_teeth, spool_teeth)]
        note = "" if len(set(ratios)) == 1 else "  # per-axis ratios differ: the first"
        out.append(f"    gear_ratio: {ratios[0]:g}{note}")
    if steps:
        note = "" if len(set(steps)) == 1 else "  # per-axis steps differ: the first"
        out.append(f"    counts_per_rev: {steps[0]:g}{note}")
    return ["  motor:"] + out if out else []


def _limits(fmin, fmax, target, ax, ay, az, vx, vy, vz):
    out = ["limits:"]
    acc = [v[0] for v in (ax, ay, az) if v]
    if acc:
        out.append(f"  accel_mps2: {min(acc) / 1000.0:g}")
    spd = [v[0] for v in (vx, vy, vz) if v]
    if spd:
        out.append(f"  speed_mps: {min(spd) / 60000.0:g}")
    out.append("  tangential_jerk_mps3: 50.0   # not in config.g (RRF's M566 is an instant "
               "speed change): choose your own")
    lo = [MIN_FORCE_N]
    if fmin is not None:
        lo = [max(v, MIN_FORCE_N) for v in fmin]
        note = f"   # M666 I {_yaml_list(fmin)}: raised to {MIN_FORCE_N:g} N, a line at 0 N is slack" \
            if min(fmin) < MIN_FORCE_N else ""
        out.append(f"  tension_min_n: {lo[0]:g}{note}" if len(set(lo)) == 1 else
                   f"  cable_tension_min_n: {_yaml_list(lo)}{note}")
    else:
        out.append(f"  tension_min_n: {MIN_FORCE_N:g}   # no M666 I: a positive minimum")
    if fmax is not None:
        out.append(f"  tension_max_n: {fmax[0]:g}" if len(set(fmax)) == 1 else
                   f"  cable_tension_max_n: {_yaml_list(fmax)}")
    if target is not None:
        out.append(_target_line(target[0], max(lo), min(fmax) if fmax else None))
    return out


def _target_line(target_n: float, lo_n: float, hi_n: float | None) -> str:
    """M666 T, moved into every cable's band (the config refuses a target outside one):
    a 0 N minimum raised to MIN_FORCE_N can leave RRF's target below it."""
    t = max(target_n, lo_n) if hi_n is None else min(max(target_n, lo_n), hi_n)
    note = "" if t == target_n else f"   # M666 T{target_n:g}: moved into the band"
    return f"  tension_target_n: {t:g}{note}"

