"""MTTS on subpaths: the order of the planner's stages, in one place.

``plan_subpaths`` runs VCON -> ACON -> AREST -> JCON on every subpath (each from rest to
rest, independent of the others) and returns their final speed profiles, each stretched
so that its duration is a whole number of planner time steps (the paper's "always
rounded up": a stretched profile is slower everywhere, and a uniformly slower trajectory
keeps every tension limit because the tension set is convex and contains rest).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import acon as _acon
from . import arest as _arest
from . import jcon as _jcon
from . import vcon as _vcon
from .bounds import Bounds, build_bounds
from ..config import Config
from ..errors import PlanningError, WorkspaceError
from .geometry import Geometry, fit_geometry
from .pathsplit import Subpaths
from .profile import knot_times
from .timelaw import polyline
from ._plan_kernel import _checked, _safety_net, _to_quantum, _unbeatable_secondary, _use_secondary
from .sampled_jerk import SAMPLED_JERK_TOL
from .verify import CHECK_TOL, planning_bounds

STAGES = ("vcon", "acon", "arest", "jcon")


@dataclass(frozen=True)
class Plan:
    """Planned subpaths. Profiles are ragged (s, v) polylines with their knot times t, the
    time law's (profile.py): rows prof_off[j]:prof_off[j+1].

    duration_s (S,) per subpath (a whole number of steps); stages: per subpath a dict
    stage -> (s (K,), v (K,)) when asked for; unresolved_jerk: JCON windows left as is plus
    output samples still reading above the tangential-jerk limit (the safety net found no
    S-curve that reads within it); fallbacks: subpaths given the safety net's S-curve.
    """

    sub: Subpaths
    geom: Geometry
    bounds: Bounds
    prof_s: np.ndarray
    prof_v: np.ndarray
    prof_t: np.ndarray
    prof_off: np.ndarray
    duration_s: np.ndarray
    dt_s: float
    stages: list = field(default_factory=list)
    unresolved_jerk: int = 0
    repaired: int = 0           # re-plans after the planner's own check found an excess
    active: dict = field(default_factory=dict)   # path length each limit binds (streamed jobs)
    cpu_s: float = 0.0          # planning CPU time of the chunk (pipeline)
    fallbacks: int = 0          # subpaths whose samples read above the jerk limit: S-curve

    def profile(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """(s (K,), v (K,)) knots of subpath j."""
        a, b = self.prof_off[j], self.prof_off[j + 1]
        return self.prof_s[a:b], self.prof_v[a:b]

    def law(self, j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t (K,), s (K,), v (K,)) of subpath j's time law (timelaw.sample)."""
        a, b = self.prof_off[j], self.prof_off[j + 1]
        return self.prof_t[a:b], self.prof_s[a:b], self.prof_v[a:b]


def _workspace_error(sub: Subpaths, bounds: Bounds, bad: np.ndarray, cfg: Config) -> WorkspaceError:
    idx = np.flatnonzero(bad)
    i = idx[0]
    f = bounds.static_npkg[i]
    lo, hi = cfg.tension_bounds_npkg()
    margin = np.minimum(f - lo, hi - f)
    k = int(np.argmin(margin))
    side = "below the minimum" if f[k] - lo < hi - f[k] else "above the maximum"
    p = sub.points_m[i]
    lines = np.unique(sub.line[idx])
    shown = ", ".join(str(x) for x in lines[:5]) + (" ..." if len(lines) > 5 else "")
    return WorkspaceError(
        f"{len(idx)} path point(s) outside the static workspace: at ({p[0]:.4f}, {p[1]:.4f}, "
        f"{p[2]:.4f}) m cable {k + 1} needs {f[k] * cfg.robot.mass_kg:.3f} N ({f[k]:.3f} N/kg) "
        f"at rest, {side} ({lo:g}..{hi:g} N/kg); lines {shown}",
        line=int(sub.line[i]), where=f"point {int(i)}")


def _lifted(x: np.ndarray, env: np.ndarray) -> np.ndarray:
    """The sweeps' ceiling: the ACON bound with its resting end points replaced (AREST
    takes the ends)."""
    out = x.copy()
    if len(x) >= 3:
        out[0], out[-1] = x[1], x[-2]
    else:
        out[:] = env
    return np.minimum(out, env)


def _shape(bounds, s_all, a, b, ceiling, dt, jerk, env):
    """AREST then JCON (both techniques: the secondary where no profile can take fewer
    steps, where it is faster than the windows or where they left an excess) on one
    subpath under ``ceiling`` (x at its knots); ``env`` is the envelope (M,) the secondary
    technique keeps under. (The compiled loop skips the sweeps where the secondary is
    unbeatable; here they run for the stage curves, and the choice is the same.)"""
    s = s_all[a:b]
    e_s, e_v, tail = _arest.end_curve(bounds, s_all, a, b, s, np.sqrt(ceiling), dt, jerk)
    ms, mv = _arest.forward_curve(bounds, s_all, a, b, e_s, e_v, dt, jerk, splice_from_s=tail)
    js, jv, left = _jcon.jcon(ms, mv, dt, jerk, bounds=bounds, s_grid=s_all, rows=(a, b))
    if jerk is not None:
        B = bounds
        ss, sv, st, ok = _unbeatable_secondary(B.A, B.B, B.C, B.Q, B.R, s_all, a, b, env,
                                               float(jerk), dt)
        if ok:
            return ms, mv, ss, sv, st, 0
        return (ms, mv) + _use_secondary(B.A, B.B, B.C, B.Q, B.R, a, b, s_all[b - 1] - s_all[a],
                                         env, float(jerk), dt, js, jv, left)
    return ms, mv, js, jv, knot_times(js, jv), left


def _violations(geom, a, b, s_prof, v_prof, t_prof, dt, quantum, cfg, rel_tol):
    """Path positions (m) where the subpath's output profile (stretched to whole quanta)
    exceeds speed, acceleration or tension, and its samples whose tangential jerk reads
    above the limit (-1: not read); _plan_kernel._checked."""
    lo, hi = cfg.tension_bounds_npkg()
    lim = cfg.limits
    jerk = np.inf if lim.tangential_jerk_mps3 is None else lim.tangential_jerk_mps3
    _, _, _, bad_s, over = _checked(
        geom.points_m, geom.u_m, geom.s_m, geom.d2u, a, b, s_prof, v_prof, t_prof, dt, quantum,
        cfg.anchors(), cfg.robot.gravity_mps2, lo, hi,
        np.inf if lim.accel_mps2 is None else lim.accel_mps2,
        np.inf if lim.speed_mps is None else lim.speed_mps, rel_tol,
        jerk * (1.0 + SAMPLED_JERK_TOL))
    return bad_s, over


def _lower_near(s, env, bad_s, factor, current, reach_m=0.01):
    """Envelope (x) capped at ``factor`` x the planned speed^2 within ``reach_m`` of bad spots."""
    near = np.zeros(len(s), bool)
    idx = np.unique(np.minimum(np.searchsorted(s, bad_s), len(s) - 1))
    lo = np.searchsorted(s, s[idx] - reach_m)
    hi = np.searchsorted(s, s[idx] + reach_m, side="right")
    for l, h in zip(lo, hi):
        near[l:h] = True
    # near rest a lower envelope changes nothing (AREST shapes the ends): leave it
    near &= current > 1e-4
    out = env.copy()
    out[near] = np.minimum(out[near], np.maximum(factor * current[near], 0.2 * env[near]))
    return out


def _plan_compiled(sub, cfg, geom, bounds, x_env, x_ceil, quantum, repair_rounds, check):
    """The same stages in one compiled loop over all subpaths (no per-subpath Python)."""
    from ._plan_kernel import plan_all
    lo, hi = cfg.tension_bounds_npkg()
    lim = cfg.limits
    jerk = np.inf if lim.tangential_jerk_mps3 is None else lim.tangential_jerk_mps3
    prof_s, prof_v, prof_t, off, durations, unresolved, repaired, fallbacks = plan_all(
        bounds.A, bounds.B, bounds.C, bounds.Q, bounds.R, geom.points_m, geom.s_m, geom.u_m, geom.d2u,
        np.asarray(sub.offsets, np.int64), x_env, x_ceil, cfg.planner.time_step_s, quantum, jerk,
        cfg.anchors(), cfg.robot.gravity_mps2, lo, hi,
        np.inf if lim.accel_mps2 is None else lim.accel_mps2,
        np.inf if lim.speed_mps is None else lim.speed_mps, check, repair_rounds, _jcon.JCON_TOL)
    bad = np.flatnonzero(durations <= 0)
    if len(bad):
        j = int(bad[0])
        raise PlanningError(f"subpath {j} got no finite duration",
                            line=int(sub.line[sub.offsets[j]]))
    return Plan(sub, geom, bounds, prof_s, prof_v, prof_t, off, durations,
                cfg.planner.time_step_s, [], int(unresolved), int(repaired),
                fallbacks=int(fallbacks))


def plan_subpaths(sub: Subpaths, cfg: Config, *, keep_stages: bool = False,
                  quantum_s: float | None = None, repair_rounds: int = 3,
                  check: float = CHECK_TOL) -> Plan:
    """Plan every subpath of ``sub`` under the limits of ``cfg``.

    Each duration is rounded up to a whole number of ``quantum_s`` (default: the planner
    step; the pipeline passes the output period so every subpath starts on a sample).
    """
    if cfg.n_cables != 3:
        raise PlanningError(f"the planner handles exactly 3 cables (a point-mass end-effector); "
                            f"the config has {cfg.n_cables}")
    dt = cfg.planner.time_step_s
    jerk = cfg.limits.tangential_jerk_mps3
    geom = fit_geometry(sub.points_m, sub.offsets)
    bounds = planning_bounds(build_bounds(geom, sub.speed_cap_mps, cfg), cfg.n_cables)
    x_env, bad = _vcon.vcon(bounds, sub.offsets)
    if bad.any():
        raise _workspace_error(sub, bounds, bad, cfg)
    # acceleration-level ACON; the jerk is limited at time resolution by the AREST
    # sweeps and JCON (the grid-level jerk ramp of acon() is too coarse near rest).
    # The sweeps' ceiling is ACON's curve (both passes): where the envelope allows only a
    # nonzero tangential acceleration, the backward bound alone can be flat, which no
    # motion can follow there
    x_acon, x_back = _acon.acon(bounds, x_env, geom.s_m, sub.offsets, None)
    if not keep_stages:
        return _plan_compiled(sub, cfg, geom, bounds, x_env, x_acon, quantum_s or dt,
                              repair_rounds, check)
    out_s, out_v, out_t, durations, stages = [], [], [], np.zeros(sub.n), []
    unresolved = 0
    repaired = 0
    fallbacks = 0
    for j in range(sub.n):
        a, b = int(sub.offsets[j]), int(sub.offsets[j + 1])
        s = geom.s_m[a:b]
        ceiling = _lifted(x_acon[a:b], x_env[a:b])
        env = x_env
        q = quantum_s or dt
        over = -1
        for attempt in range(repair_rounds + 1):
            ms, mv, js, jv, jt, left = _shape(bounds, geom.s_m, a, b, ceiling, dt, jerk, env)
            if attempt == repair_rounds or not math.isfinite(jt[-1]):
                break       # the last re-plan is not checked here (nor in the kernel)
            bad_s, over = _violations(geom, a, b, js, jv, jt, dt, q, cfg, check)
            if len(bad_s) == 0:
                break
            over = -1
            # lower the envelope there and redo the backward bound, which keeps the
            # ceiling one that can always be braked from
            if env is x_env:
                env = x_env.copy()
            cur = np.minimum(env[a:b], np.interp(s, js, jv * jv))
            env[a:b] = _vcon._neighbour_min(_lower_near(s, env[a:b], bad_s, 0.9, cur),
                                            np.array([0, b - a], np.int64))
            ceiling = _lifted(_acon.acon_one(bounds, env, geom.s_m, a, b), env[a:b])
            repaired += 1
        T = jt[-1]
        if not math.isfinite(T) or T <= 0:
            raise PlanningError(f"subpath {j} got no finite duration", line=int(sub.line[a]))
        sv, st, dur = _to_quantum(jv, jt, q)
        # the output's own reading of the tangential jerk; the S-curve where it exceeds
        lo, hi = cfg.tension_bounds_npkg()
        lim = cfg.limits
        fs, fv, ft, dur, over, fell = _safety_net(
            bounds.A, bounds.B, bounds.C, bounds.Q, bounds.R, geom.points_m, geom.u_m, geom.s_m,
            geom.d2u, a, b, env, ceiling, np.inf if jerk is None else float(jerk), dt, q, _jcon.JCON_TOL,
            cfg.anchors(), cfg.robot.gravity_mps2, lo, hi,
            np.inf if lim.accel_mps2 is None else lim.accel_mps2,
            np.inf if lim.speed_mps is None else lim.speed_mps, check, js, sv, st, dur, over)
        unresolved += 0 if fell else left + over
        fallbacks += int(fell)
        out_s.append(fs)
        out_v.append(fv)
        out_t.append(ft)
        durations[j] = dur
        if keep_stages:
            stages.append({"vcon": (s, np.sqrt(x_env[a:b])), "acon": (s, np.sqrt(x_acon[a:b])),
                           "arest": (ms, mv), "jcon": _stage_curve(ft, fs, fv, dt)})
    counts = np.array([len(x) for x in out_s], np.int64)
    off = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return Plan(sub, geom, bounds, _cat(out_s), _cat(out_v), _cat(out_t), off, durations, dt,
                stages, unresolved, repaired, fallbacks=fallbacks)


def _stage_curve(t, s, v, dt):
    """The final law as a curve in the stages' convention (x linear in s between knots):
    its own knots, or where its times are not theirs (the S-curve's phase ends, constant
    jerk between) samples of it every dt / 8 as well."""
    if np.allclose(t, knot_times(s, v), rtol=1e-9, atol=1e-12):
        return s, v
    return polyline(t, s, v, dt / 8)


def _cat(parts: list) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0)
