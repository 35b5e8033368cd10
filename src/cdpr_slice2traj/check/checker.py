"""``cdpr-plan check``: an independent verifier of a written trajectory file.

It trusts nothing but the samples the controller will play: the time column and the cable
lengths (plus ``gcode_line``, only to say where a problem comes from, and the tensions when
the file has them). It shares no code with the planner, its kinematics or its writers: the
readers (read_csv, read_mcap), the forward kinematics (kinematics) and the finite
differences (readings) are written again from the file formats and the model.

Per sample k of the file the checker reads (readings.py has the definitions) speed,
acceleration, tangential jerk, jerk, cable speed / acceleration / jerk (worst cable), the
tensions per kg: three cables tau_k = M_k^-1 (g - a_k) (M_k = [e_1 e_2 e_3] at p_k) and the
static M_k^-1 g (the static workspace); more cables the best tension margin over every
tension that holds the motion, and at rest (kinematics.tension_margins), each cable against
its own band (Config.cable_tension_bounds_npkg); the position step |p_k - p_{k-1}| against
``v_max dt`` (|∫v dt| <= v_max dt) and the FK residual ``max_i | |p_k - a_i| - l_{k,i} |``
(cable lengths that no point fits: slack or over-stretched cables, a corrupted sample; its
noise floor for N > 3 cables is noise.py's). Gravity is ``cfg.gravity_z_mps2`` (its sign
from ``robot.frame``). A file with tension columns has them checked too: each in its band,
and Newton's law against the motion read from the positions (``_written_tensions``).

The tension limits bound tau_k, the force cable k exerts on the mover, all of its U_k strands
together (U = ``robot.mechanical_advantage``); spool radii and reeving otherwise only turn
lengths into motor positions, which the checker does not read. With
``robot.line_stiffness_n`` (EA of one strand, N) the written lengths are free lengths: the
checker needs the written tensions and reads the geometry as l (1 + tau / (U EA)).


Before the first sample and after the last the machine holds still: the samples are padded
with copies of the first and of the last, so a trajectory that does not start and end at
rest shows up as an acceleration spike at its ends.

Tolerances (``cfg.check``): a sample passes if its reading is within the limit times
``1 + jerk_rel_tol`` (the three jerks) or ``1 + rel_tol`` (the other limits), tensions
within ``tension_tol_npkg`` of their band, plus ``noise_sigmas`` times the sample's own
noise floor: the finite-difference noise of the file's written digits (noise.py), reported
with the result. A limit that is ``None`` is not checked (the value is still reported). The
minimum tension is always checked against ``tau_min`` (0 when the config has none: a slack
cable drops the end-effector).

Time grid: sample k must be at ``t_k = k dt`` (within 2 ns: the CSV has 9 decimals), from
t = 0. dt is 1 / rate with the rate from the MCAP metadata record ``cdpr`` (``rate_hz``) when
the file has one, else ``cfg.output.rate_hz``, else inferred from the t column (a note in the
report says so). In an MCAP file the time base is the first message (read_mcap.py). A gap,
a repeated or a jittered time stamp is an :class:`InputError` naming the file and the line
(CSV) or message (MCAP), as are missing columns and non-numbers.

The file is streamed in blocks of samples with a halo of 4h samples (h the jerk stride)
carried across block boundaries, so memory stays bounded and the differences are those of
the whole file.
"""
from __future__ import annotations

import json
import math
import os
import sys

import numpy as np

from ..config import Config
from ..errors import ConfigError, InputError, OutputError
from .block import Block, format_of
from .kinematics import (fk_columns, geometric_lengths, implied_accel, position_noise_gain,
                         tension_margins, tensions_from_motion)
from .noise import ONE_SIDED_JERK_NOISE, length_resolution_m, noise_scale
from .read_csv import CSV_CHUNK_BYTES, csv_blocks
from .read_mcap import MCAP_BATCH, mcap_blocks
from .readings import cable_rates, jerk_stride, motion
from .report import FK_RESIDUAL_TOL_M, CheckReport, Quantity, format_report
from .timegrid import GridError, decide_grid, time_tol_s

_GRID_SAMPLES = 1024         # samples looked at before the time grid is decided

__all__ = ["check_trajectory", "check_arrays", "check_main", "CheckReport", "format_report"]


def _specs(cfg: Config, dt: float, has_tau: bool):
    """(key, name, unit, kind, limit, tolerance mode) for every checked quantity."""
    lim = cfg.limits
    lo, hi = cfg.tension_bounds_npkg()
    hi = None if math.isinf(hi) else hi
    step = None if lim.speed_mps is None else lim.speed_mps * dt
    if cfg.n_cables == 3:
        tension = [
            ("tension_min", "tension min", "N/kg", "min", lo, "tension"),
            ("tension_max", "tension max", "N/kg", "max", hi, "tension"),
            ("static_tension_min", "static tension min (workspace)", "N/kg", "min", lo, "tension"),
            ("static_tension_max", "static tension max (workspace)", "N/kg", "max", hi, "tension")]
    else:
        tension = [
            ("tension_margin", "tension margin (best tensions)", "N/kg", "min", 0.0, "tension"),
            ("static_tension_margin", "static tension margin (workspace)", "N/kg", "min", 0.0,
             "tension")]
    if has_tau:
        tension += [
            ("written_tension_margin", "written tensions in their bands", "N/kg", "min", 0.0,
             "tension"),
            ("written_tension_force", "written tensions vs motion |M tau - (g - a)|", "N/kg",
             "max", 0.0, "tension")]
    return [
        ("speed", "speed |v|", "m/s", "max", lim.speed_mps, "rel"),
        ("accel", "acceleration |a|", "m/s^2", "max", lim.accel_mps2, "rel"),
        ("tangential_jerk", "tangential jerk |d3s/dt3|", "m/s^3", "max",
         lim.tangential_jerk_mps3, "jerk"),
        ("jerk", "jerk |p'''|", "m/s^3", "max", lim.total_jerk_mps3, "jerk"),
        ("cable_speed", "cable speed |l'|", "m/s", "max", lim.cable_speed_mps, "rel"),
        ("cable_accel", "cable acceleration |l''|", "m/s^2", "max", lim.cable_accel_mps2, "rel"),
        ("cable_jerk", "cable jerk |l'''|", "m/s^3", "max", lim.cable_jerk_mps3, "jerk"),
    ] + tension + [
        ("step", "position step |dp| (jumps)", "m", "max", step, "rel"),
        ("fk_residual", "FK residual (lengths consistent)", "m", "max", FK_RESIDUAL_TOL_M, "abs"),
    ]


def _slack(cfg: Config, kind: str, limit: float, mode: str, noisy: bool):
    """(the limit with its slack, the rule in words) of one quantity."""
    tol = cfg.check
    noise = f" {'+' if kind == 'max' else '-'} {tol.noise_sigmas:g} sigma" if noisy else \
        " (read from single samples: no difference noise)"
    if mode in ("rel", "jerk"):
        rel = tol.rel_tol if mode == "rel" else tol.jerk_rel_tol
        return limit * (1 + rel), f"limit x {1 + rel:g}{noise}"
    if mode == "tension":
        sign = 1.0 if kind == "max" else -1.0
        return limit + sign * tol.tension_tol_npkg, \
            f"limit {'+' if kind == 'max' else '-'} {tol.tension_tol_npkg:g} N/kg{noise}"
    return limit, "limit" + (noise if noisy else ", no slack")


class _Checker:
    """Streaming accumulator: feed blocks of samples in file order, then finish()."""

    def __init__(self, cfg: Config, path: str, fmt: str, info: dict | None = None):
        self.info = {} if info is None else info      # filled by the reader (metadata)
        self.cfg = cfg
        self.path = path
        self.fmt = fmt
        self.A = cfg.anchors()
        self.N = len(self.A)
        self.down = 1.0 if cfg.gravity_z_mps2 >= 0 else -1.0
        self.lo_k, self.hi_k = cfg.cable_tension_bounds_npkg()
        self.has_tau = False
        self.pending: list[Block] = []
        self.n_pending = 0
        self.dt: float | None = None
        self.dt_eps = 0.0
        self.rate_source = "config"
        self.h = 1                   # jerk stride (samples)
        self.q_m = 0.0               # resolution of the written lengths
        self.n = 0
        self.has_g = False
        self.buf = None              # halo: (P, L, T, G, idx, resid) of the last <= 4h samples
        self.q: list[Quantity] = []
        self.scale: dict[str, tuple[float, int]] = {}   # noise floor = scale * G^power
        self.notes: list[str] = []
        self.t_last = 0.0

    def _err(self, blk: Block, r: int, msg: str) -> InputError:
        k = blk.first + r
        if blk.lines is not None:
            return InputError(f"sample {k}: {msg}", file=self.path, line=int(blk.lines[r]))
        return InputError(f"message {k}: {msg}", file=self.path)

    def _file_meta(self) -> dict:
        return self.info.get("metadata", {}).get("cdpr", {})

    # -- time grid -----------------------------------------------------------------------
    def _check_grid(self, blk: Block):
        k = blk.first + np.arange(len(blk.t), dtype=float)
        dev = np.abs(blk.t - k * self.dt)
        bad = np.flatnonzero(dev > time_tol_s(blk.t) + k * self.dt_eps)
        if len(bad):
            r = int(bad[0])
            prev = blk.t[r - 1] if r > 0 else self.t_last
            raise self._err(blk, r, f"non-uniform time: t = {blk.t[r]:.9f} s, expected "
                                    f"k/rate = {k[r] * self.dt:.9f} s (previous sample {prev:.9f} s, "
                                    f"rate {1 / self.dt:g} Hz)")
        self.t_last = float(blk.t[-1])

    # -- streaming -----------------------------------------------------------------------
    def feed(self, blk: Block):
        if not len(blk.t):
            return
        fin = np.isfinite(blk.t) & np.all(np.isfinite(blk.lengths), axis=0)
        if not fin.all():
            raise self._err(blk, int(np.flatnonzero(~fin)[0]), "t or a cable length is not finite")
        if blk.gcode_line is not None:
            self.has_g = True
        if (blk.tensions is not None) != self.has_tau and (self.dt is not None or self.pending):
            raise self._err(blk, 0, "tension columns in some samples and not in others")
        self.has_tau = blk.tensions is not None
        if self.cfg.robot.line_stiffness_n is not None and not self.has_tau:
            raise ConfigError("'robot.line_stiffness_n' is set (flex compensation: the lengths "
                              "are free lengths under the written tension), but the file has no "
                              "tensions (t1_n .. tN_n, MCAP cable_tension) to undo it with",
                              file=self.path)
        if self.dt is None:
            self.pending.append(blk)
            self.n_pending += len(blk.t)
            if self.n_pending >= _GRID_SAMPLES:
                self._flush_pending()
            return
        self._process(blk)

    def _flush_pending(self):
        t = np.concatenate([b.t for b in self.pending])
        try:
            rate_meta = float(self._file_meta().get("rate_hz", "nan"))
        except ValueError:
            rate_meta = math.nan
        try:
            self.dt, self.dt_eps, self.rate_source, notes = decide_grid(
                t, self.cfg.output.rate_hz, rate_meta)
        except GridError as exc:
            b = next(b for b in self.pending if exc.at < b.first + len(b.t))
            raise self._err(b, exc.at - b.first, exc.message) from None
        self.notes.extend(notes)
        self.h = jerk_stride(1.0 / self.dt)
        self.q_m = length_resolution_m(np.concatenate([b.lengths for b in self.pending], axis=1))
        self._init_quantities()
        blocks, self.pending = self.pending, []
        for b in blocks:
            self._process(b)

    def _init_quantities(self):
        sigma_l = self.q_m / math.sqrt(12.0)
        for key, name, unit, kind, limit, mode in _specs(self.cfg, self.dt, self.has_tau):
            scale = noise_scale(key, sigma_l, self.dt, self.h, self.N)
            if scale is not None:
                self.scale[key] = scale
            slack, rule = (None, "-") if limit is None else \
                _slack(self.cfg, kind, limit, mode, scale is not None)
            if key == "written_tension_force":
                rule += (" + |a_(k+1) - a_(k-1)| / 2 + max |p'''| of k-1..k+1 dt / 2 "
                         "(the acceleration's change across the stencil) + |a_(k+1) - 2 a_k + "
                         "a_(k-1)| / 3 of the read accelerations (a velocity change within one "
                         "sample)")

            self.q.append(Quantity(key, name, unit, kind, limit, slack, rule,
                                   newtons_per=self.cfg.robot.mass_kg if unit == "N/kg" else None))
        self._q = {q.key: q for q in self.q}

    def _process(self, blk: Block):
        self._check_grid(blk)
        L = np.ascontiguousarray(blk.lengths)
        n = len(blk.t)
        T = np.zeros((self.N, n)) if blk.tensions is None else blk.tensions
        rob = self.cfg.robot
        if rob.line_stiffness_n is not None:
            L = geometric_lengths(L, T, rob.line_stiffness_n,
                                  1.0 if rob.mechanical_advantage is None else rob.mechanical_advantage)
        P, resid = fk_columns(L, self.A, self.down)
        T = T / rob.mass_kg
        G = blk.gcode_line if blk.gcode_line is not None else np.zeros(n, dtype=np.int64)
        idx = np.arange(blk.first, blk.first + n)
        if self.buf is None:                       # at rest before the first sample
            pad = 2 * self.h
            P = np.concatenate([np.repeat(P[:, :1], pad, axis=1), P], axis=1)
            L = np.concatenate([np.repeat(L[:, :1], pad, axis=1), L], axis=1)
            T = np.concatenate([np.repeat(T[:, :1], pad, axis=1), T], axis=1)
            G = np.concatenate([np.repeat(G[:1], pad), G])
            idx = np.concatenate([np.arange(-pad, 0), idx])
            resid = np.concatenate([np.zeros(pad), resid])
        else:
            P0, L0, T0, G0, I0, R0 = self.buf
            P, L = np.concatenate([P0, P], axis=1), np.concatenate([L0, L], axis=1)
            T = np.concatenate([T0, T], axis=1)
            G, idx, resid = np.concatenate([G0, G]), np.concatenate([I0, idx]), np.concatenate([R0, resid])
        self.n = blk.first + n
        self._window(P, L, T, G, idx, resid)

    def _window(self, P, L, T, G, I, R):
        """Evaluate the samples 2h .. m-2h-1 of the window; keep the last 4h as the halo."""
        m = P.shape[1]
        h = self.h
        if m > 4 * h:
            c = slice(2 * h, m - 2 * h)
            self._evaluate(P, L, T, G[c], I[c], R[c])
            s = m - 4 * h
            self.buf = (P[:, s:].copy(), L[:, s:].copy(), T[:, s:].copy(), G[s:], I[s:], R[s:])
        else:
            self.buf = (P, L, T, G, I, R)

    def finish(self) -> CheckReport:
        if self.dt is None:
            if not self.pending:
                raise InputError("no samples", file=self.path)
            self._flush_pending()
        P, L, T, G, I, R = self.buf
        pad = 2 * self.h                          # at rest after the last sample
        P = np.concatenate([P, np.repeat(P[:, -1:], pad, axis=1)], axis=1)
        L = np.concatenate([L, np.repeat(L[:, -1:], pad, axis=1)], axis=1)
        T = np.concatenate([T, np.repeat(T[:, -1:], pad, axis=1)], axis=1)
        G = np.concatenate([G, np.repeat(G[-1:], pad)])
        I = np.concatenate([I, np.full(pad, -3)])
        R = np.concatenate([R, np.zeros(pad)])
        self._window(P, L, T, G, I, R)
        return self._report()

    def _report(self) -> CheckReport:
        tol = self.cfg.check
        self.notes.extend(self.info.get("notes", ()))
        planned = self._file_meta().get("config_yaml")
        if planned and self.cfg.source and planned.strip() != self.cfg.source.strip():
            self.notes.append("the file was planned with another robot config than the one it "
                              "is checked against (metadata config_yaml differs)")
        if self.N > 3:
            self.notes.append(f"{self.N} cables: the tension margin is the best over every "
                              "tension that holds the motion, max_tau min_k min(tau_k - lo_k, "
                              "hi_k - tau_k), >= 0 where some tension within the bands holds it")
        if self.cfg.robot.line_stiffness_n is not None:
            self.notes.append("flex compensation: the written lengths are free lengths, the "
                              "geometry is l (1 + tau / (U EA)) with the written tensions")
        self.notes.append(f"tangential jerk = rate of the tangential acceleration v.a/|v| "
                          f"(d^3 s/dt^3) read at a stride of {self.h} sample(s), |p'''| below "
                          f"1 mm/s, one-sided next to it; the machine is taken at rest "
                          f"before and after the file")
        for q in self.q:
            if q.limited and q.noise_sigma is not None and q.limit and \
                    tol.noise_sigmas * q.noise_sigma > 0.05 * abs(q.limit):
                self.notes.append(f"the written digits resolve {q.name} only to "
                                  f"{tol.noise_sigmas * q.noise_sigma:.3g} {q.unit} "
                                  f"({100 * tol.noise_sigmas * q.noise_sigma / abs(q.limit):.2g} % "
                                  f"of its limit)")
        return CheckReport(
            path=self.path, format=self.fmt, n_samples=self.n, n_cables=self.N, dt_s=self.dt,
            rate_hz=1.0 / self.dt, rate_source=self.rate_source,
            duration_s=(self.n - 1) * self.dt, has_gcode_line=self.has_g,
            tolerances={"rel_tol": tol.rel_tol, "jerk_rel_tol": tol.jerk_rel_tol,
                        "tension_tol_npkg": tol.tension_tol_npkg, "noise_sigmas": tol.noise_sigmas,
                        "length_resolution_m": self.q_m,
                        "length_sigma_m": self.q_m / math.sqrt(12.0),
                        "jerk_stride_samples": self.h},
            quantities=self.q, notes=self.notes)

    def _evaluate(self, P, L, T, G, I, R):
        """Every quantity at the window's samples 2h .. m-2h-1 (P (3, m), L (N, m), T (N, m)
        the written tensions per kg)."""
        mo = motion(P, self.dt, self.h)
        ls, la, lj = cable_rates(L, self.dt, self.h)
        p0 = mo.pos_m
        gz = self.cfg.gravity_z_mps2
        gain = position_noise_gain(p0, self.A)
        q = self._q
        up = self._update
        where = (p0, G, I, gain)
        up(q["speed"], mo.speed_mps, None, where)
        up(q["accel"], np.sqrt(np.einsum("ij,ij->j", mo.accel_mps2, mo.accel_mps2)), None, where)
        up(q["tangential_jerk"], np.abs(mo.jerk_t_mps3), None, where,
           noise=np.where(mo.jerk_t_one_sided, ONE_SIDED_JERK_NOISE, 1.0))
        up(q["jerk"], mo.jerk_mps3, None, where)
        up(q["cable_speed"], ls.max(axis=0), ls, where)
        up(q["cable_accel"], la.max(axis=0), la, where)
        up(q["cable_jerk"], lj.max(axis=0), lj, where)
        if self.N == 3:
            tau, tau_s = tensions_from_motion(p0, mo.accel_mps2, self.A, gz)
            up(q["tension_min"], tau.min(axis=0), tau, where)
            up(q["tension_max"], tau.max(axis=0), tau, where)
            up(q["static_tension_min"], tau_s.min(axis=0), tau_s, where)
            up(q["static_tension_max"], tau_s.max(axis=0), tau_s, where)
        else:
            for key, acc in (("tension_margin", mo.accel_mps2), ("static_tension_margin",
                                                                  np.zeros_like(p0))):
                t, per = tension_margins(p0, acc, self.A, gz, self.lo_k, self.hi_k)
                up(q[key], t, per, where)
        if self.has_tau:
            self._written_tensions(P, T, mo.accel_mps2, mo.jerk_mps3, where)
        up(q["step"], mo.step_m, None, where)
        up(q["fk_residual"], R, None, where)

    def _written_tensions(self, P, T, acc, jerk, where):
        """The file's tensions: in their bands, and holding the motion read from the
        positions. The second difference of positions is the acceleration averaged over
        t_(k-1) .. t_(k+1) with a triangular kernel: for an acceleration linear between
        samples that is (a_(k-1) + 4 a_k + a_(k+1)) / 6, so that is what it is compared with
        (a_j = g - M tau_j from the written tensions). Where the acceleration steps between
        two samples (a corner of the path) the average moves by up to a third of the step,
        and tensions timed up to half a sample off the positions read a quarter of
        |a_(k+1) - a_(k-1)|: half of that change is allowed on top. It leaves a_k itself
        out, so one wrong tension is not excused by its own jump. A jerk j that turns within
        an interval bends the acceleration off the line by up to |dj| dt / 4 <= j dt / 2:
        that is allowed too, j the largest of the checker's jerk readings |p'''| at the
        sample and its two neighbours (a jerk that turns within an interval, a short bend
        of the path passed at speed, reads small at the sample between its two halves). A
        velocity change within one sample (a bend a few microns long) cannot be resolved
        at all: the written tension is its mean over the sample, the positions read it
        spread over three samples, and the two differ by up to a third of the second
        difference of the read accelerations |a_(k+1) - 2 a_k + a_(k-1)| (zero to the
        jerk's change wherever the motion is resolved): allowed too."""
        c = slice(2 * self.h, P.shape[1] - 2 * self.h)
        q = self._q
        Tc = T[:, c]
        per = np.minimum(Tc - self.lo_k[:, None], self.hi_k[:, None] - Tc)
        self._update(q["written_tension_margin"], per.min(axis=0), per, where)
        s = slice(c.start - 1, c.stop + 1)
        a = implied_accel(P[:, s], self.A, self.cfg.gravity_z_mps2, T[:, s])
        r = acc - (a[:, :-2] + 4.0 * a[:, 1:-1] + a[:, 2:]) * (1.0 / 6.0)
        span = a[:, 2:] - a[:, :-2]
        near = jerk.copy()
        np.maximum(near[1:], jerk[:-1], out=near[1:])
        np.maximum(near[:-1], jerk[1:], out=near[:-1])
        w = slice(c.start - 2, c.stop + 2)
        read = np.diff(P[:, w], 2, axis=1) / (self.dt * self.dt)
        bend = np.diff(read, 2, axis=1)
        extra = (0.5 * (np.sqrt(np.einsum("ij,ij->j", span, span)) + self.dt * near)
                 + np.sqrt(np.einsum("ij,ij->j", bend, bend)) / 3.0)
        self._update(q["written_tension_force"], np.sqrt(np.einsum("ij,ij->j", r, r)), None,
                     where, extra=extra)

    def _update(self, q: Quantity, vals, per, where, extra=None, noise=None):
        """Fold one window into the quantity's worst value and count of samples over
        (``extra``: an allowance per sample on top of the slack and the noise; ``noise``:
        per sample, the stencil's noise over the one noise.py gives)."""
        p0, G, I, gain = where
        hi = q.kind == "max"
        sig = None
        if q.key in self.scale:
            s, power = self.scale[q.key]
            sig = s * gain ** power if power else np.full(len(vals), s)
            if noise is not None:
                sig = sig * noise
            top = float(np.max(sig)) if len(sig) else 0.0
            q.noise_sigma_max = top if q.noise_sigma_max is None else max(q.noise_sigma_max, top)
        k = int(np.argmax(vals) if hi else np.argmin(vals))   # a nan, if any, comes first
        if np.isnan(vals[k]):                                  # (singular M): fails
            nan = np.isnan(vals)
            q.n_over += int(np.count_nonzero(nan))
            vals = np.where(nan, np.inf if hi else -np.inf, vals)
            k = int(np.argmax(vals) if hi else np.argmin(vals))
        if q.slack is not None:
            allow = q.slack if sig is None else \
                q.slack + (1.0 if hi else -1.0) * self.cfg.check.noise_sigmas * sig
            if extra is not None:
                allow = allow + extra
            q.n_over += int(np.count_nonzero(vals > allow if hi else vals < allow))
        v = float(vals[k])
        if q.worst is None or (v > q.worst if hi else v < q.worst):
            q.worst = v
            q.sample = int(I[k])
            q.t_s = q.sample * self.dt
            q.position_m = (float(p0[0, k]), float(p0[1, k]), float(p0[2, k]))
            gl = int(G[k]) if self.has_g else 0
            q.gcode_line = gl if gl > 0 else None
            q.noise_sigma = None if sig is None else float(sig[k])
            if q.slack is not None:
                q.allowed = float(allow) if sig is None else float(allow[k])
            if per is not None:
                col = per[:, k]
                q.cable = None if np.isnan(col).all() else \
                    int(np.nanargmax(col) if hi else np.nanargmin(col)) + 1


def check_arrays(t, lengths, cfg: Config, *, gcode_line=None, tensions=None,
                 name: str = "<arrays>", block: int = 1 << 18) -> CheckReport:
    """Check samples held in memory: t (K,) s, lengths (K, N) m, gcode_line (K,) or None,
    tensions (K, N) N or None."""
    t = np.asarray(t, dtype=float)
    L = np.asarray(lengths, dtype=float)
    if L.ndim != 2 or L.shape[0] != t.shape[0] or L.shape[1] != cfg.n_cables:
        raise InputError(f"lengths must be ({len(t)}, {cfg.n_cables}), got {L.shape}", file=name)
    L = np.ascontiguousarray(L.T)
    g = None if gcode_line is None else np.asarray(gcode_line, dtype=np.int64)
    F = None if tensions is None else np.ascontiguousarray(np.asarray(tensions, float).T)
    ch = _Checker(cfg, name, "arrays")
    for s in range(0, len(t), block):
        c = slice(s, s + block)
        ch.feed(Block(t[c], L[:, c], None if g is None else g[c], s,
                      tensions=None if F is None else F[:, c]))
    return ch.finish()


def check_trajectory(path, cfg: Config, *, chunk_bytes: int = CSV_CHUNK_BYTES,
                     mcap_batch: int = MCAP_BATCH) -> CheckReport:
    """Check a written trajectory file (CSV or MCAP) against every limit of ``cfg``.

    Reads t and the cable lengths only (and gcode_line, to locate problems), streaming.
    Raises InputError (naming the file and line / message) for a malformed file.
    """
    path = str(path)
    fmt = format_of(path)
    info: dict = {}
    ch = _Checker(cfg, path, fmt, info)
    blocks = mcap_blocks(path, cfg.n_cables, mcap_batch, info) if fmt == "mcap" else \
        csv_blocks(path, cfg.n_cables, chunk_bytes)
    for blk in blocks:
        ch.feed(blk)
    return ch.finish()


def _same_file(a: str, b: str) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_main(path, cfg: Config, *, json_out=None, stream=None, overwrite: bool = False) -> int:
    """Run the check, print the table, optionally write the report as JSON.

    Returns 0 when every limit holds within tolerance, 1 when any is exceeded. A malformed
    file raises InputError (the CLI turns it into its exit code). ``json_out``: a path, or
    "-" for standard output (then the table goes to standard error); it is written
    atomically, never over an existing file without ``overwrite`` and never over the file
    being checked (an OutputError before anything is read).
    """
    from ..output.atomic import atomic_output

    if json_out is not None and str(json_out) != "-" and _same_file(str(json_out), str(path)):
        raise OutputError("is the trajectory being checked; the report must go elsewhere",
                          file=str(json_out))
    if json_out is not None and str(json_out) != "-" and not overwrite and os.path.lexists(json_out):
        raise OutputError("exists; use --overwrite", file=str(json_out))
    report = check_trajectory(path, cfg)
    out = stream if stream is not None else (sys.stderr if json_out == "-" else sys.stdout)
    print(format_report(report), file=out)
    if json_out is not None:
        with atomic_output(json_out, overwrite=overwrite, binary=False) as fh:
            fh.write(json.dumps(report.to_dict(), indent=2) + "\n")
    return 0 if report.ok else 1
