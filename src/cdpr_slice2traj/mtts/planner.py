"""MTTS on subpaths: the planner's entry point, ``plan_subpaths``, and its result, ``Plan``.

Every subpath is planned from rest to rest, independently of the others:

    fit_geometry (geometry.py) -> build_bounds (bounds.py: every limit as per-point rows)
    -> VCON (vcon.py) -> ACON (acon.py) on the whole chunk, here;
    -> AREST (shape.py, arest.py) -> JCON (jcon.py) -> secondary technique (secondary.py)
    -> the planner's check and repairs -> rounding up to whole quanta -> safety net
    (safety_net.py, verify.py, sampled_jerk.py), per subpath in one compiled loop
    (driver.py), which also records the stage curves when asked.

Each final profile is stretched so that its duration is a whole number of quanta (the
paper's "always rounded up": a stretched profile is slower everywhere, and a uniformly
slower trajectory keeps every tension limit because the tension set is convex and
contains rest).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import Config
from ..errors import PlanningError, WorkspaceError
from .acon import acon
from .bounds import Bounds, build_bounds, static_tensions_npkg
from .driver import plan_all
from .geometry import Geometry, fit_geometry
from .jcon import JCON_TOL
from . import wrench
from .kernel_args import Steps, geom_of, physics_of, rows_of
from .pathsplit import Subpaths
from .profile import knot_times
from .timelaw import polyline
from .vcon import vcon
from .verify import CHECK_TOL, planning_bounds

STAGES = ("vcon", "acon", "arest", "jcon")


@dataclass(frozen=True)
class Plan:
    """Planned subpaths. Profiles are ragged (s, v) polylines with their knot times t, the
    time law's (profile.py): rows prof_off[j]:prof_off[j+1].

    geom: the subpaths' arcs; duration_s (S,) per subpath (a whole
    number of steps); stages: per subpath a dict
    stage -> (s (K,), v (K,)) when asked for; unresolved_jerk: output samples still reading
    above the tangential-jerk limit (the safety net found no candidate that reads within
    it); jcon_windows_left: JCON windows left as they were where the output samples read
    within the limit all the same; fallbacks: subpaths the safety net gave another law (a
    stretch, a re-plan, an S-curve).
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
    fallbacks: int = 0          # subpaths the safety net gave another law
    jcon_windows_left: int = 0

    def profile(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """(s (K,), v (K,)) knots of subpath j."""
        a, b = self.prof_off[j], self.prof_off[j + 1]
        return self.prof_s[a:b], self.prof_v[a:b]

    def law(self, j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t (K,), s (K,), v (K,)) of subpath j's time law (timelaw.sample)."""
        a, b = self.prof_off[j], self.prof_off[j + 1]
        return self.prof_t[a:b], self.prof_s[a:b], self.prof_v[a:b]


def _workspace_error(sub: Subpaths, bad: np.ndarray, cfg: Config) -> WorkspaceError:
    idx = np.flatnonzero(bad)
    i = idx[0]
    f = static_tensions_npkg(sub.points_m[i:i + 1], cfg)[0]
    lo_k, hi_k = cfg.cable_tension_bounds_npkg()
    margin = np.minimum(f - lo_k, hi_k - f)
    k = int(np.argmin(margin))
    lo, hi = lo_k[k], hi_k[k]
    side = "below the minimum" if f[k] - lo < hi - f[k] else "above the maximum"
    p = sub.points_m[i]
    lines = np.unique(sub.line[idx])
    shown = ", ".join(str(x) for x in lines[:5]) + (" ..." if len(lines) > 5 else "")
    mass = cfg.robot.mass_kg
    if cfg.n_cables > 3:
        # f is the distribution, within the limits by construction: say how far gravity is
        # from what the cables can hold, and which cable the nearest tensions hold at a limit
        ten = wrench.tension_of(cfg)
        out = -wrench.static_margin_npkg(p[None], cfg.anchors(), cfg.gravity_z_mps2,
                                         ten.tau_min, ten.tau_max)[0]
        at = "its minimum" if f[k] - lo <= hi - f[k] else "its maximum"
        gap = (f"{out:.3g} N/kg outside" if out > 0 else
               f"only {-out:.3g} N/kg inside (less than the planner's margin)")
        why = (f"no tensions within the limits hold the mover at rest (gravity {gap} the "
               f"wrenches the cables can make; the nearest hold cable {k + 1} at {at}, "
               f"{f[k] * mass:.3f} N, {lo:g}..{hi:g} N/kg)")
    else:
        why = (f"cable {k + 1} needs {f[k] * mass:.3f} N ({f[k]:.3f} N/kg) at rest, {side} "
               f"({lo:g}..{hi:g} N/kg)")
    return WorkspaceError(
        f"{len(idx)} path point(s) outside the static workspace: at ({p[0]:.4f}, {p[1]:.4f}, "
        f"{p[2]:.4f}) m {why}; lines {shown}",
        line=int(sub.line[i]), where=f"point {int(i)}")


def _stages(sub, geom, x_env, x_acon, law, arest, dt):
    """Plan.stages: per subpath {stage: (s (K,), v (K,))}; ``law`` (t, s, v, offsets) the
    final laws, ``arest`` (s, v, offsets) the driver's recorded AREST curves."""
    t, s, v, off = law
    ms, mv, m_off = arest
    out = []
    for j in range(sub.n):
        a, b = int(sub.offsets[j]), int(sub.offsets[j + 1])
        p, q = off[j], off[j + 1]
        g = geom.s_m[a:b]
        out.append({"vcon": (g, np.sqrt(x_env[a:b])), "acon": (g, np.sqrt(x_acon[a:b])),
                    "arest": (ms[m_off[j]:m_off[j + 1]], mv[m_off[j]:m_off[j + 1]]),
                    "jcon": _stage_curve(t[p:q], s[p:q], v[p:q], dt)})
    return out


def plan_subpaths(sub: Subpaths, cfg: Config, *, keep_stages: bool = False,
                  quantum_s: float | None = None, repair_rounds: int = 3,
                  check: float = CHECK_TOL) -> Plan:
    """Plan every subpath of ``sub`` under the limits of ``cfg``: VCON and ACON on the
    whole chunk here, then every later stage in the compiled driver (driver.plan_all).

    Each duration is rounded up to a whole number of ``quantum_s`` (default: the planner
    step; the pipeline passes the output period so every subpath starts on a sample).
    ``check``: the relative slack of the planner's own check; ``repair_rounds``: re-plans
    of a subpath it finds an excess in; ``keep_stages``: fill ``Plan.stages``.
    """
    dt = cfg.planner.time_step_s
    geom = fit_geometry(sub.points_m, sub.offsets)
    bounds = planning_bounds(build_bounds(geom, sub.speed_cap_mps, cfg))
    x_env, bad = vcon(bounds, sub.offsets)
    if bad.any():
        raise _workspace_error(sub, bad, cfg)
    # acceleration-level ACON; the jerk is limited at time resolution by the AREST
    # sweeps and JCON (the grid-level jerk ramp of acon() is too coarse near rest).
    # The sweeps' ceiling is ACON's curve (both passes): where the envelope allows only a
    # nonzero tangential acceleration, the backward bound alone can be flat, which no
    # motion can follow there
    x_acon, _ = acon(bounds, x_env, geom.s_m, sub.offsets, None)
    offsets = np.asarray(sub.offsets, np.int64)
    steps = Steps(float(dt), float(quantum_s or dt), JCON_TOL, int(repair_rounds))
    (prof_s, prof_v, prof_t, off, durations, windows_left, jerk_over, repaired, fallbacks,
     arest_s, arest_v, arest_off) = plan_all(rows_of(bounds), geom_of(geom),
                                             physics_of(cfg, check), steps, offsets, x_env,
                                             x_acon, bool(keep_stages))
    bad = np.flatnonzero(durations <= 0)
    if len(bad):
        j = int(bad[0])
        raise PlanningError(f"subpath {j} got no finite duration",
                            line=int(sub.line[sub.offsets[j]]))
    stages = (_stages(sub, geom, x_env, x_acon, (prof_t, prof_s, prof_v, off),
                      (arest_s, arest_v, arest_off), dt) if keep_stages else [])
    return Plan(sub, geom, bounds, prof_s, prof_v, prof_t, off, durations, dt, stages,
                int(jerk_over), int(repaired), fallbacks=int(fallbacks),
                jcon_windows_left=int(windows_left))


def _stage_curve(t, s, v, dt):
    """The final law as a curve in the stages' convention (x linear in s between knots):
    its own knots, or where its times are not theirs (the S-curve's phase ends, constant
    jerk between) samples of it every dt / 8 as well."""
    if np.allclose(t, knot_times(s, v), rtol=1e-9, atol=1e-12):
        return s, v
    return polyline(t, s, v, dt / 8)
