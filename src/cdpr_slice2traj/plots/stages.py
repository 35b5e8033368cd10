"""``stages.png``: the s-ṡ curve after each MTTS stage, one axes per chosen subpath (the
paper's Fig. 11: VCON envelope dotted, ACON dashed, AREST dash-dot, JCON solid)."""
from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..types import FEATURE_NAMES
from .canvas import MAX_LINE_POINTS, STAGE_STYLES, g4, new_figure, save_png


def _thin(x, y, n_max=MAX_LINE_POINTS):
    if len(x) <= n_max:
        return x, y
    k = int(math.ceil(len(x) / n_max))
    sel = np.unique(np.concatenate([np.arange(0, len(x), k), [len(x) - 1]]))
    return x[sel], y[sel]


def _subpath_stages(job, j: int):
    """(plan, local index) of global subpath ``j``."""
    n_total = int(sum(p.sub.n for p in job.plans))
    if not 0 <= j < n_total:
        raise InputError(f"subpath {j} does not exist: the job has {n_total} subpaths "
                         f"(0..{n_total - 1})")
    base = 0
    for plan in job.plans:
        if j < base + plan.sub.n:
            if not plan.stages:
                raise InputError("the job was planned without its stages (keep_stages=True)")
            return plan, j - base
        base += plan.sub.n
    raise AssertionError("unreachable")  # pragma: no cover


def plot_stages(job, subpaths, path) -> str:
    """The s-ṡ curve after each MTTS stage for the chosen subpaths (paper Fig. 11).

    ``job`` must have been planned with ``keep_stages=True``; ``subpaths`` are global
    subpath indices (0-based, in print order). One axes per subpath. Returns ``path``.
    """
    chosen = list(dict.fromkeys(int(j) for j in (subpaths or [0])))
    if len(chosen) > 36:
        raise InputError(f"at most 36 subpaths per stage figure, got {len(chosen)}")
    found = [(j, *_subpath_stages(job, j)) for j in chosen]
    n = len(found)
    ncols = min(n, 2 if n == 4 else 3)
    nrows = int(math.ceil(n / ncols))
    fig = new_figure((5.6 * ncols + 1.0, 4.0 * nrows + 0.6))
    axs = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    vmax = job.cfg.limits.speed_mps
    for ax, (j, plan, jl) in zip(axs, found):
        st = plan.stages[jl]
        for key in ("vcon", "acon", "arest", "jcon"):
            if key in st:
                s, v = _thin(*st[key])
                ax.plot(s, v, **STAGE_STYLES[key])
        if vmax is not None:
            ax.axhline(vmax, ls="--", color="0.5", lw=0.8, label=f"speed limit {g4(vmax)} m/s")
        kind = FEATURE_NAMES[int(plan.sub.kind[jl])]
        a, b = int(plan.sub.offsets[jl]), int(plan.sub.offsets[jl + 1])
        length = float(plan.geom.s_m[b - 1] - plan.geom.s_m[a]) if b > a else 0.0
        line = int(plan.sub.line[a]) if b > a else 0
        ax.set_title(f"subpath {j}: {kind}, path {int(plan.sub.path_index[jl])}, "
                     f"{length:.3f} m, {float(plan.duration_s[jl]):.3f} s"
                     + (f" (from line {line})" if line else ""), fontsize=9)
        ax.set_xlabel("s [m]")
        ax.set_ylabel("ṡ [m/s]")
        ax.set_ylim(bottom=0.0)
        ax.set_xlim(0.0, max(length, 1e-9))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="lower center")
    for ax in axs[n:]:
        ax.set_visible(False)
    fig.suptitle(f"MTTS stages (s-ṡ curves): {job.name}")
    return save_png(fig, path)


