"""Figures in the style of the paper, drawn with matplotlib's object API (Figure + Agg).

Never pyplot: the worker and the CLI render without global state. The single entry point for
writers is :func:`figures_for`, which returns every figure that belongs to a result.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

_MARKERS = ["o", "s", "^", "v", "D", "P", "X", "*", "<", ">", "h", "p"]


def _new(figsize=(6.0, 4.5)) -> Figure:
    fig = Figure(figsize=figsize, dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def convergence(result: Any) -> Figure:
    """Log-log error vs dx per series, with the observed order annotated on each segment.

    Fig. 2 (reconstruction: L2 error vs dx) and Fig. 5 (vortex: L2 p_hat error vs R/dx) style.
    """
    study = result.case
    key = result.summary["error"]
    fig = _new()
    ax = fig.add_subplot()
    vortex = study.base["problem"] == "vortex"
    for k, label in enumerate(study.labels()):
        rows = [r for r in result.table if r["series"] == label]
        xs = np.array([r[study.parameter] if vortex else r["dx"] for r in rows], float)
        es = np.array([r[key] for r in rows], float)
        ps = [r["order"] for r in rows[1:]]
        txt = ", ".join("-" if p is None or not math.isfinite(p) else f"{p:.2f}" for p in ps)
        ax.loglog(xs, es, marker=_MARKERS[k % len(_MARKERS)], label=f"{label}  (orders {txt})")
    _reference_slope(ax, result, study, key, vortex)
    if vortex:
        from matplotlib.ticker import NullFormatter

        ax.set_xticks(list(study.values), [str(v) for v in study.values])
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(r"$R/\Delta x$")
        ax.set_ylabel(r"$\|err\ \hat p\|_2$" + (" (RMS)" if key.endswith("rms") else ""))
    else:
        ax.set_xlabel(r"$\Delta x$")
        ax.set_ylabel(r"$L_2$ error of the reconstruction")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(study.name, fontsize=9)
    return fig


def reconstruction_error(result: Any) -> Figure:
    """Map of the reconstruction error of one reconstruction run, with its norms in the title."""
    snap = result.snapshots[0]
    fig = _new((5.5, 4.8))
    ax = fig.add_subplot()
    sc = ax.scatter(
        snap.fields["x"],
        snap.fields["z"],
        c=snap.fields["error"],
        s=4,
        cmap="coolwarm",
        linewidths=0,
    )
    fig.colorbar(sc, ax=ax, label="P_i(p_i) - f(p_i)")
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    s = result.summary
    ax.set_title(
        f"{result.case.fit}, {result.case.layout}, n = {result.case.n}: "
        f"L2 = {s['l2']:.3e}, Linf = {s['linf']:.3e}",
        fontsize=9,
    )
    return fig


def _reference_slope(ax, result, study, key, vortex: bool) -> None:
    """A dashed third-order reference line through the first point of the best series."""
    rows = result.table
    if not rows:
        return
    xs = sorted({r[study.parameter] if vortex else r["dx"] for r in rows})
    e0 = min(
        r[key]
        for r in rows
        if (r[study.parameter] if vortex else r["dx"]) == xs[0 if vortex else -1]
    )
    x = np.array([xs[0], xs[-1]], float)
    if vortex:
        y = e0 * (x / x[0]) ** -3.0
    else:
        y = e0 * (x / x[-1]) ** 3.0
    ax.loglog(x, 0.5 * y, "k--", lw=0.8, label="order 3")


def figures_for(result: Any) -> dict[str, Figure]:
    """Every figure of a result, by file stem (``<stem>.png``)."""
    problem = result.case.problem
    if problem == "study":
        return {"convergence": convergence(result)}
    if problem == "reconstruction":
        return {"error_map": reconstruction_error(result)}
    if problem == "vortex":
        from .vortex_plots import vortex_figures

        return vortex_figures(result)
    return {}
