"""Static tension workspace (paper eq. 22).

A point is usable only if its static tensions ``f = W g`` (``W = M^-1``) satisfy
``tau_min < f_k < tau_max`` for every cable, strictly. A path point outside cannot be
followed at any speed, so it is reported before planning, with the G-code lines, the worst
cable and how far the whole print would have to move to fit.

Point-mass robots with exactly three cables (as :mod:`.kinematics`); more cables:
:mod:`.wrench_workspace`.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..config import Config
from ..errors import WorkspaceError
from ..mtts.kinematics import static_tensions_npkg
from .segment import robot_to_bed, robot_to_bed_vector
from ..types import Toolpaths

_LISTED_RUNS = 5          # G-code line ranges named in the message
_REP_DIRECTIONS = 96      # support directions for the part's representative points
_COARSE = 24              # coarse translation grid per axis
_FIT_MARGIN = 1e-6        # N/kg kept inside the bounds by a suggested translation
_BLOCK_POINTS = 1 << 16   # points whose static tensions are checked together


def _static(points_m: np.ndarray, anchors_m: np.ndarray, g: float) -> np.ndarray:
    try:
        return static_tensions_npkg(points_m, anchors_m, g)
    except (np.linalg.LinAlgError, ZeroDivisionError):
        # a singular point somewhere (level with the anchors, or on one): solve by Cramer
        return _cramer(np.ascontiguousarray(points_m, float),
                       np.ascontiguousarray(anchors_m, float), g)


@nb.njit(cache=True, inline="always")
def _direction(qx, qy, qz, an, k):
    """The unit vector from anchor k to the point, and whether there is one (not on it)."""
    dx, dy, dz = qx - an[k, 0], qy - an[k, 1], qz - an[k, 2]
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    if not n > 0:
        return 0.0, 0.0, 0.0, False
    return dx / n, dy / n, dz / n, True


@nb.njit(cache=True)
def _f_at(qx, qy, qz, an, g):
    """Static tensions (f1, f2, f3) at one point, Cramer's rule on M f = (0, 0, g); nan if
    singular. Scalars, not an array: it runs once per grid point."""
    nan = (np.nan, np.nan, np.nan)
    ax, ay, az, ok0 = _direction(qx, qy, qz, an, 0)
    bx, by, bz, ok1 = _direction(qx, qy, qz, an, 1)
    cx, cy, cz, ok2 = _direction(qx, qy, qz, an, 2)
    if not (ok0 and ok1 and ok2):                       # on an anchor: no cable direction
        return nan
    c0 = bx * cy - by * cx                              # (e2 x e3)_z
    c1 = cx * ay - cy * ax                              # (e3 x e1)_z
    c2 = ax * by - ay * bx                              # (e1 x e2)_z
    det = (ax * (by * cz - bz * cy)
           - ay * (bx * cz - bz * cx)
           + az * (bx * cy - by * cx))
    if abs(det) < 1e-14:
        return nan
    return g * c0 / det, g * c1 / det, g * c2 / det


@nb.njit(cache=True)
def _cramer(points, an, g):
    f = np.empty((len(points), 3))
    for i in range(len(points)):
        f[i, 0], f[i, 1], f[i, 2] = _f_at(points[i, 0], points[i, 1], points[i, 2], an, g)
    return f


@nb.njit(cache=True)
def _min_margin(rep, an, cand, lo, hi, g):
    """Per candidate translation: the smallest tension margin over all rep points and cables."""
    out = np.empty(len(cand))
    for c in range(len(cand)):
        m = np.inf
        for r in range(len(rep)):
            f = _f_at(rep[r, 0] + cand[c, 0], rep[r, 1] + cand[c, 1], rep[r, 2] + cand[c, 2], an, g)
            for k in range(3):
                v = min(f[k] - lo, hi - f[k])
                if not v == v:
                    v = -np.inf
                m = min(m, v)
        out[c] = m
    return out


def static_workspace_violations(points_m, anchors_m, tau_min_npkg: float, tau_max_npkg: float,
                                g: float = 9.81):
    """Which points are outside the static workspace.

    Returns ``bad`` (K,) bool: some static tension is not strictly inside
    (tau_min, tau_max) (or undefined, on a singular point); ``cable`` (K,) int64 the worst
    cable (0-based; for a good point the one with the least margin); ``tension`` (K,) that
    cable's static tension in N/kg (nan where undefined).
    """
    p = np.asarray(points_m, dtype=float).reshape(-1, 3)
    an = np.asarray(anchors_m, float)
    bad, cable, tension = np.empty(len(p), bool), np.empty(len(p), np.int64), np.empty(len(p))
    # a block of points at a time: a whole print's tensions and margins held at once
    # would be the front end's largest arrays
    for i in range(0, len(p), _BLOCK_POINTS):
        f = _static(p[i:i + _BLOCK_POINTS], an, g)
        with np.errstate(invalid="ignore"):
            margin = np.minimum(f - tau_min_npkg, tau_max_npkg - f)
        margin = np.where(np.isnan(margin), -np.inf, margin)
        worst = np.argmin(margin, axis=1)
        rows = np.arange(len(f))
        bad[i:i + len(f)] = ~(margin[rows, worst] > 0)
        cable[i:i + len(f)] = worst
        tension[i:i + len(f)] = f[rows, worst]
    return bad, cable, tension


def _margins(points_m, anchors_m, lo, hi, g) -> np.ndarray:
    """Least tension margin per point (N/kg, > 0 inside, -inf where singular); the same
    f = W g, in numba."""
    return _least_margins(np.ascontiguousarray(points_m, float),
                          np.ascontiguousarray(anchors_m, float), float(lo), float(hi), g)


@nb.njit(cache=True)
def _least_margins(points, an, lo, hi, g):
    """_margins' kernel: per point (K,), the least of f_k - lo and hi - f_k."""
    out = np.empty(len(points))
    for i in range(len(points)):
        f0, f1, f2 = _f_at(points[i, 0], points[i, 1], points[i, 2], an, g)
        m = min(min(f0 - lo, hi - f0), min(f1 - lo, hi - f1), min(f2 - lo, hi - f2))
        out[i] = m if m == m else -np.inf
    return out


def _fibonacci_dirs(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    r = np.sqrt(1 - z * z)
    phi = i * math.pi * (3 - math.sqrt(5))
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def fitting_translation(points_m, anchors_m, tau_min_npkg: float, tau_max_npkg: float,
                        g: float = 9.81, vertical: bool = True):
    """Smallest robot-frame translation t (3,) m with every ``points_m + t`` feasible, or None.

    ``vertical=False`` keeps the height (t_z = 0).

    The part is represented by its support points in many directions (plus any point that
    fails the final check); candidate translations are searched on a coarse grid over the
    region below the anchors, then pulled towards zero along the ray and polished with
    SLSQP (minimise |t| subject to every margin > 0). The answer is checked on all points.
    """
    from scipy.optimize import minimize

    p = np.ascontiguousarray(points_m, float).reshape(-1, 3)
    an = np.ascontiguousarray(anchors_m, float)
    lo_t, hi_t = float(tau_min_npkg), float(tau_max_npkg)
    span = float(np.ptp(an[:, :2], axis=0).max())
    q_lo = np.array([an[:, 0].min(), an[:, 1].min(), an[:, 2].max() + 1e-3 * span])
    q_hi = np.array([an[:, 0].max(), an[:, 1].max(), an[:, 2].max() + 2.0 * span])
    t_lo, t_hi = q_lo - p.min(axis=0), q_hi - p.max(axis=0)
    if not vertical:
        if not t_lo[2] <= 0.0 <= t_hi[2]:
            return None
        t_lo[2] = t_hi[2] = 0.0
    if np.any(t_lo > t_hi):
        return None
    bounds = [(None, None), (None, None), (None, None) if vertical else (0.0, 0.0)]
    dirs = _fibonacci_dirs(_REP_DIRECTIONS)
    rep_idx = np.unique(np.argmax(p @ dirs.T, axis=0))
    rep = np.ascontiguousarray(p[rep_idx])

    def margin_of(t, pts):
        return _min_margin(pts, an, np.ascontiguousarray(np.atleast_2d(t), float), lo_t, hi_t, g)

    for _ in range(4):
        axes = [np.linspace(t_lo[k], t_hi[k], _COARSE if t_hi[k] > t_lo[k] else 1)
                for k in range(3)]
        cand = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        cand = np.vstack([np.clip(np.zeros(3), t_lo, t_hi), cand])
        m = margin_of(cand, rep)
        ok = m > _FIT_MARGIN
        if ok.any():
            t = cand[ok][np.argmin(np.einsum("ij,ij->i", cand[ok], cand[ok]))]
        else:
            best = cand[np.argmax(m)]
            res = minimize(lambda x: -float(margin_of(x, rep)[0]), best, method="Nelder-Mead",
                           bounds=None if vertical else [(None, None), (None, None), (0.0, 0.0)],
                           options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 2000})
            if not margin_of(res.x, rep)[0] > _FIT_MARGIN:
                return None
            t = res.x
        # pull towards zero along the ray, then polish the minimum-norm point
        a, b = 0.0, 1.0
        for _ in range(40):
            mid = 0.5 * (a + b)
            if margin_of(mid * t, rep)[0] > _FIT_MARGIN:
                b = mid
            else:
                a = mid
        t = b * t
        cons = {"type": "ineq",
                "fun": lambda x: _margins(rep + x, an, lo_t, hi_t, g) - 2 * _FIT_MARGIN}
        res = minimize(lambda x: float(x @ x), t, jac=lambda x: 2 * x, constraints=[cons],
                       bounds=bounds, method="SLSQP", options={"maxiter": 200, "ftol": 1e-12})
        if res.success and margin_of(res.x, rep)[0] > _FIT_MARGIN and res.x @ res.x < t @ t:
            t = res.x
        # the whole part must fit, not just its representatives
        mall = _margins(p + t, an, lo_t, hi_t, g)
        if np.all(mall > 0):
            return t
        worst = np.argsort(mall)[:16]
        rep = np.ascontiguousarray(np.vstack([rep, p[worst]]))
    return None


def _line_runs(bad: np.ndarray, line: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) G-code line of each run of consecutive bad points, by first line."""
    idx = np.flatnonzero(bad)
    brk = np.flatnonzero(np.diff(idx) != 1) + 1
    runs = []
    for r in np.split(idx, brk):
        ln = line[r]
        runs.append((int(ln.min()), int(ln.max())))
    runs.sort()
    merged: list[list[int]] = []
    for a, b in runs:
        if merged and a <= merged[-1][1] + 1:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return [(a, b) for a, b in merged]


def _fmt_runs(runs) -> str:
    txt = ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in runs[:_LISTED_RUNS])
    if len(runs) > _LISTED_RUNS:
        txt += f" and {len(runs) - _LISTED_RUNS} more ranges"
    return txt


def _move_text(t, bed) -> str:
    d = robot_to_bed_vector(t, bed)
    d = np.where(np.abs(d) < 0.05, 0.0, d)
    new = np.asarray(bed.origin_m, float) + t
    return (f"({d[0]:+.1f}, {d[1]:+.1f}, {d[2]:+.1f}) mm in the G-code frame, i.e. "
            f"gcode.bed.origin_m += ({t[0]:+.4f}, {t[1]:+.4f}, {t[2]:+.4f}) m "
            f"-> [{new[0]:.4f}, {new[1]:.4f}, {new[2]:.4f}]")


def _fix_text(pts, an, lo, hi, g, bed) -> str:
    t = fitting_translation(pts, an, lo, hi, g)
    if t is None:
        return ("no translation of the part fits it in the workspace (the part is larger than "
                "the workspace at these tension limits)")
    fix = f"move the part by {_move_text(t, bed)}"
    if abs(t[2]) > 1e-4:
        th = fitting_translation(pts, an, lo, hi, g, vertical=False)
        fix += (f"; at its present height: move it by {_move_text(th, bed)}" if th is not None
                else "; no horizontal move alone fits it")
    return fix


def _fix_rows_text(pts, an, lo, hi, g) -> str:
    """The fix for a path file: the translation in the robot frame (it has no bed)."""
    t = fitting_translation(pts, an, lo, hi, g)
    if t is None:
        return "no translation of the path fits it in the workspace"
    return f"moving every point by ({t[0]:+.4f}, {t[1]:+.4f}, {t[2]:+.4f}) m fits it"


def check_toolpaths_workspace(tp: Toolpaths, cfg: Config, name: str = "<gcode>",
                              rows: bool = False) -> None:
    """Raise :class:`WorkspaceError` if any path point is outside the static workspace.

    The message names how many points fail, their G-code lines (``rows``: the rows of a
    path file), the worst point's cable and tension (N and N/kg) and the smallest
    translation of the whole print that fits (in the G-code frame, and as the change of
    ``gcode.bed.origin_m``), or says that none does. The error's ``line`` (``row``) is the
    first failing one.
    """
    if cfg.n_cables != 3:
        from .wrench_workspace import check_toolpaths_wrench_workspace
        return check_toolpaths_wrench_workspace(tp, cfg, name)
    pts = np.asarray(tp.points_m, float)
    if len(pts) == 0:
        return
    an = cfg.anchors()
    lo, hi = cfg.tension_bounds_npkg()
    g = cfg.gravity_z_mps2
    bad, cable, tension = static_workspace_violations(pts, an, lo, hi, g)
    if not bad.any():
        return
    f = _static(pts[bad], an, g)
    with np.errstate(invalid="ignore"):
        viol = np.maximum(lo - f, f - hi).max(axis=1)
    viol = np.where(np.isnan(viol), np.inf, viol)
    w = np.flatnonzero(bad)[int(np.argmax(viol))]
    mass = cfg.robot.mass_kg
    bed = cfg.gcode.bed
    k = int(cable[w])
    t_w = float(tension[w])
    pg = robot_to_bed(pts[w][None], bed)[0]
    if math.isnan(t_w):
        worst = f"cable {k + 1} tension is undefined (the point is level with the anchors)"
    else:
        side = "below the minimum" if t_w <= lo else "above the maximum"
        worst = (f"cable {k + 1} needs {t_w * mass:.3g} N ({t_w:.3g} N/kg), {side}")
    lim = f"({lo:g}, {hi:g}) N/kg" if math.isfinite(hi) else f"above {lo:g} N/kg"
    unit = "row" if rows else "line"
    at = (f"({pts[w, 0]:.4g}, {pts[w, 1]:.4g}, {pts[w, 2]:.4g}) m" if rows else
          f"G-code ({pg[0]:.1f}, {pg[1]:.1f}, {pg[2]:.1f}) mm")
    head = (f"{int(bad.sum())} of {len(pts)} path points are outside the static workspace "
            f"(static cable tensions must stay within {lim}): {'' if rows else 'G-code '}{unit}s "
            f"{_fmt_runs(_line_runs(bad, np.asarray(tp.line)))}; worst at {unit} {int(tp.line[w])}, "
            f"{at}: {worst}")
    fix = _fix_text(pts, an, lo, hi, g, bed) if not rows else _fix_rows_text(pts, an, lo, hi, g)
    first = int(tp.line[np.flatnonzero(bad)[0]])
    raise WorkspaceError(f"{head}; {fix}", file=name, **({"row": first} if rows else {"line": first}))


def workspace_extent(cfg: Config, z_robot_m: float, resolution_m: float = 0.01) -> dict:
    """The static workspace's horizontal section at robot height ``z_robot_m`` (z down).

    Samples the anchors' bounding box on a square grid. Returns a dict: z_m, resolution_m,
    feasible (any point inside), x_min_m, x_max_m, y_min_m, y_max_m, area_m2 (cells inside
    times cell area), centre_m (centroid of the section), tension_centre_npkg (static
    tensions there, per cable), margin_centre_npkg (least distance of those to the
    bounds; > 0 inside), best_m and margin_best_npkg (the point of the section farthest
    inside the bounds). Extents and centre are nan when the section is empty.
    """
    an = cfg.anchors()
    lo, hi = cfg.tension_bounds_npkg()
    g = cfg.gravity_z_mps2
    h = float(resolution_m)
    xs = np.arange(an[:, 0].min(), an[:, 0].max() + 0.5 * h, h)
    ys = np.arange(an[:, 1].min(), an[:, 1].max() + 0.5 * h, h)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, float(z_robot_m))])
    m = _margins(pts, an, lo, hi, g)
    inside = m > 0
    nan = float("nan")
    out = {"z_m": float(z_robot_m), "resolution_m": h, "feasible": bool(inside.any()),
           "x_min_m": nan, "x_max_m": nan, "y_min_m": nan, "y_max_m": nan,
           "area_m2": float(inside.sum()) * h * h, "centre_m": (nan, nan, float(z_robot_m)),
           "tension_centre_npkg": (nan,) * len(an), "margin_centre_npkg": nan,
           "best_m": (nan, nan, float(z_robot_m)),
           "margin_best_npkg": float(m.max()) if len(m) else nan}
    if not inside.any():
        return out
    q = pts[inside]
    c = q.mean(axis=0)
    fc = _static(c[None], an, g)[0]
    b = pts[int(np.argmax(m))]
    out.update(x_min_m=float(q[:, 0].min()), x_max_m=float(q[:, 0].max()),
               y_min_m=float(q[:, 1].min()), y_max_m=float(q[:, 1].max()),
               centre_m=tuple(float(v) for v in c),
               tension_centre_npkg=tuple(float(v) for v in fc),
               margin_centre_npkg=float(min(np.min(fc - lo), np.min(hi - fc))),
               best_m=tuple(float(v) for v in b))
    return out


__all__ = ["static_workspace_violations", "check_toolpaths_workspace", "workspace_extent",
           "fitting_translation"]
