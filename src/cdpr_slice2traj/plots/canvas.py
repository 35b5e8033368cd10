"""Shared pieces of the figures: a matplotlib Figure on an Agg canvas (no pyplot, no global
state; matplotlib is imported inside the functions, so the package imports without it),
saving, styles and number formatting."""
from __future__ import annotations

import math
import os

from ..types import BOUNDARY, FILL, TRAVEL

MAX_LINE_POINTS = 200_000     # points per drawn path line at most

# the paper's Fig. 11 styles
STAGE_STYLES = {
    "vcon": dict(ls=":", color="tab:blue", lw=1.6, label="VCON (speed envelope)"),
    "acon": dict(ls="--", color="tab:green", lw=1.4, label="ACON"),
    "arest": dict(ls="-.", color="tab:purple", lw=1.4, label="AREST"),
    "jcon": dict(ls="-", color="tab:red", lw=1.6, label="JCON (final)"),
}
FEATURE_STYLES = {
    BOUNDARY: dict(color="tab:blue", lw=1.0, ls="-", label="boundary"),
    FILL: dict(color="tab:orange", lw=0.7, ls="-", label="fill"),
    TRAVEL: dict(color="0.55", lw=0.6, ls=":", label="travel"),
}
LIMIT_STYLE = dict(ls="--", color="black", lw=1.0, alpha=0.8)


def new_figure(figsize):
    """A matplotlib Figure on an Agg canvas (no pyplot, no backend switching)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_png(fig, path) -> str:
    path = str(path)
    parent = os.path.dirname(path)
    if parent:
        os.makedirs(parent, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def limit_line(ax, y, label):
    if y is not None and math.isfinite(y):
        ax.axhline(y, label=label, **LIMIT_STYLE)


def g4(x: float) -> str:
    return f"{x:.4g}"

