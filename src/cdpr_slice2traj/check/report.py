"""What ``cdpr-plan check`` found: one :class:`Quantity` per checked quantity, the report
as a dict (JSON) and as a table."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

FK_RESIDUAL_TOL_M = 1e-6     # cable lengths inconsistent with any point by more than this fail


@dataclass
class Quantity:
    """One checked quantity: its limit, the tolerance applied and its worst sample.

    A sample passes if its reading is within ``slack`` (the limit with its relative or
    absolute slack) plus ``noise_sigmas`` times its own noise floor (check/noise.py).
    """

    key: str
    name: str
    unit: str
    kind: str                          # "max": value <= limit; "min": value >= limit
    limit: float | None                # None = not limited
    slack: float | None                # the limit with its relative / absolute slack
    tolerance: str = "-"               # the rule applied, e.g. "limit x 1.005 + 5 sigma"
    allowed: float | None = None       # slack + noise allowance at the worst sample
    noise_sigma: float | None = None   # noise floor at the worst sample (None: no noise)
    noise_sigma_max: float | None = None   # largest noise floor over the file
    worst: float | None = None         # worst value over the file (None: no samples)
    sample: int | None = None          # index of the worst sample
    t_s: float | None = None
    position_m: tuple[float, float, float] | None = None
    gcode_line: int | None = None      # from the file's gcode_line column (0 -> None)
    cable: int | None = None           # 1-based, for per-cable quantities
    n_over: int = 0                    # samples beyond their allowed value
    newtons_per: float | None = None   # mass (kg) for N/kg quantities, to report newtons

    @property
    def ok(self) -> bool:
        return self.n_over == 0 and (self.worst is None or not math.isnan(self.worst))

    @property
    def limited(self) -> bool:
        return self.limit is not None

    def to_dict(self) -> dict:
        d = {"key": self.key, "name": self.name, "unit": self.unit, "kind": self.kind,
             "limit": _jnum(self.limit), "tolerance": self.tolerance,
             "allowed": _jnum(self.allowed), "noise_sigma": _jnum(self.noise_sigma),
             "noise_sigma_max": _jnum(self.noise_sigma_max),
             "worst": _jnum(self.worst), "sample": self.sample, "t_s": self.t_s,
             "position_m": list(self.position_m) if self.position_m is not None else None,
             "gcode_line": self.gcode_line, "cable": self.cable, "n_over": self.n_over,
             "ok": self.ok}
        if self.newtons_per is not None:
            m = self.newtons_per
            d["worst_n"] = _jnum(None if self.worst is None else self.worst * m)
            d["limit_n"] = _jnum(None if self.limit is None else self.limit * m)
        return d


def _jnum(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else str(x)


@dataclass
class CheckReport:
    """What ``check_trajectory`` found: one :class:`Quantity` per checked quantity."""

    path: str
    format: str                        # "csv" | "mcap" | "arrays"
    n_samples: int
    n_cables: int
    dt_s: float
    rate_hz: float
    rate_source: str                   # "config" | "file metadata" | "file" (inferred from t)
    duration_s: float
    has_gcode_line: bool
    tolerances: dict                   # the config's tolerances and the noise model's inputs
    quantities: list[Quantity] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(q.ok for q in self.quantities)

    @property
    def failures(self) -> list[Quantity]:
        return [q for q in self.quantities if not q.ok]

    def quantity(self, key: str) -> Quantity:
        for q in self.quantities:
            if q.key == key:
                return q
        raise KeyError(key)

    def to_dict(self) -> dict:
        return {"path": self.path, "format": self.format, "ok": self.ok,
                "n_samples": self.n_samples, "n_cables": self.n_cables, "dt_s": self.dt_s,
                "rate_hz": self.rate_hz, "rate_source": self.rate_source,
                "duration_s": self.duration_s, "has_gcode_line": self.has_gcode_line,
                "tolerances": self.tolerances, "notes": list(self.notes),
                "quantities": [q.to_dict() for q in self.quantities]}


def _fmt(x: float | None) -> str:
    if x is None:
        return "-"
    if not math.isfinite(x):
        return str(x)
    return f"{x:.4g}"


def _row(q: Quantity) -> tuple[str, ...]:
    sc, unit = (1e3, "mm") if q.unit == "m" else (1.0, q.unit)   # lengths shown in mm
    lim = "-" if q.limit is None else ("<= " if q.kind == "max" else ">= ") + _fmt(q.limit * sc)
    worst = _fmt(None if q.worst is None else q.worst * sc)
    if q.newtons_per is not None and q.worst is not None and q.newtons_per != 1.0:
        worst += f" ({_fmt(q.worst * q.newtons_per)} N)"
        if q.limit is not None:
            lim += f" ({_fmt(q.limit * q.newtons_per)} N)"
    pos = "-" if q.position_m is None else "(" + ", ".join(f"{c:.4f}" for c in q.position_m) + ")"
    status = ("FAIL" if not q.ok else "ok") if q.limited else ("-" if q.ok else "FAIL")
    return (q.name, unit, lim, worst, _fmt(None if q.allowed is None else q.allowed * sc),
            _fmt(None if q.noise_sigma is None else q.noise_sigma * sc),
            "-" if q.t_s is None else f"{q.t_s:.3f}",
            "-" if q.sample is None else str(q.sample),
            "-" if q.gcode_line is None else str(q.gcode_line),
            "-" if q.cable is None else str(q.cable), pos, str(q.n_over), status)


def format_report(report: CheckReport) -> str:
    """A readable table: one row per quantity, worst value, its allowance and noise floor,
    where, and pass/fail; then the tolerance rule of each limited quantity."""
    r = report
    out = [f"check {r.path} ({r.format}): {r.n_samples} samples at {r.rate_hz:g} Hz "
           f"(rate from {r.rate_source}), {r.duration_s:.3f} s, {r.n_cables} cables"]
    rows = [("quantity", "unit", "limit", "worst", "allowed", "noise σ", "t [s]", "sample",
             "G-code", "cable", "position [m]", "over", "status")]
    rows += [_row(q) for q in r.quantities]
    widths = [max(len(row[c]) for row in rows) for c in range(len(rows[0]))]
    for k, row in enumerate(rows):
        out.append("  ".join(cell.ljust(widths[c]) for c, cell in enumerate(row)).rstrip())
        if k == 0:
            out.append("  ".join("-" * w for w in widths))
    tol = r.tolerances
    out.append(f"noise floor: lengths written to {tol['length_resolution_m']:.3g} m "
               f"(sigma {tol['length_sigma_m']:.3g} m); jerk read at a stride of "
               f"{tol['jerk_stride_samples']} sample(s); 'allowed' and 'noise σ' at the worst "
               f"sample")
    for q in r.quantities:
        if q.limited:
            out.append(f"tolerance: {q.name}: {q.tolerance}")
    for n in r.notes:
        out.append(f"note: {n}")
    if r.ok:
        out.append("result: OK, every limit holds within tolerance")
    else:
        out.append("result: FAIL, limits exceeded: " + ", ".join(q.name for q in r.failures))
        for q in r.failures:
            if q.key == "step":
                at = f"sample {q.sample}, t = {q.t_s:.3f} s" + (
                    f", G-code line {q.gcode_line}" if q.gcode_line is not None else "")
                out.append(f"  the trajectory jumps: a step of {q.worst * 1e3:.3g} mm in one "
                           f"sample ({at}), more than v_max*dt allows")
    return "\n".join(out)
