"""Figures of any problem's results, drawn from what the problem describes about itself.

Matplotlib's object API (Figure + Agg), never pyplot: the worker and the command line render
without global state. :func:`figures_for` returns every figure of a result: for a study its
convergence plot, for a run the figures its problem lists in ``describe(case).plots``
(:class:`engine.problems.PlotSpec`: particle maps, profiles along an axis, radial profiles, each
with the problem's exact solution where it has one). Nothing here knows a problem by name.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from engine import problems as registry

_MARKERS = ["o", "s", "^", "v", "D", "P", "X", "*", "<", ">", "h", "p"]
# line styles of the convergence curves: a dashed curve on top of a solid one shows the one
# below through its gaps, so coinciding curves (equal errors) all stay visible
_DASHES = ["-", (0, (6, 2)), (0, (1, 1.5)), (0, (5, 2, 1, 2)), (0, (3, 1)), (0, (1, 3))]


def new_figure(figsize=(6.0, 4.5)) -> Figure:
    fig = Figure(figsize=figsize, dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def run_label(case: Any) -> str:
    """The scheme's label for flow cases (``RSPH WENO, Eulerian``), else the case's name."""
    label = getattr(case, "label", None)
    return label() if callable(label) else case.name


def describe(case: Any):
    return registry.get(case.problem).describe(case)


# ---- studies ----------------------------------------------------------------------------------


def convergence(result: Any, reference_order: float | None = None) -> Figure:
    """Log-log error per series against the resolution (or dx), observed orders annotated.

    Fig. 2 (reconstruction: error vs dx) and Fig. 5 (vortex: error vs R/dx) style; the axis and
    the labels come from the base problem's description. Coinciding curves stay visible: each
    later curve is drawn thinner, with a smaller hollow marker and its own dash pattern, so the
    earlier (wider) ones show around it and through its gaps.
    """
    study = result.case
    key = result.summary["error"]
    base = registry.get(study.base["problem"])
    desc = base.describe(study.expand()[0][2])
    by_res = desc.convergence_axis == "resolution"
    fig = new_figure()
    ax = fig.add_subplot()
    labels = study.labels()
    for k, label in enumerate(labels):
        rows = [r for r in result.table if r["series"] == label]
        xs = np.array([r[study.parameter] if by_res else r["dx"] for r in rows], float)
        es = np.array([np.nan if r.get(key) is None else r[key] for r in rows], float)
        ps = [r["order"] for r in rows[1:]]
        txt = ", ".join("-" if p is None or not math.isfinite(p) else f"{p:.2f}" for p in ps)
        ax.loglog(
            xs,
            es,
            marker=_MARKERS[k % len(_MARKERS)],
            mfc="none",
            mew=1.2,
            ls=_DASHES[k % len(_DASHES)],
            lw=max(1.0, 3.6 - 0.45 * k),
            ms=max(4.0, 11.0 - 1.2 * k),
            label=f"{label}  (orders {txt})",
        )
    order = reference_order if reference_order is not None else desc.reference_order
    _reference_slope(ax, result, study, key, by_res, order)
    if by_res:
        from matplotlib.ticker import NullFormatter

        ax.set_xticks(list(study.values), [str(v) for v in study.values])
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(desc.resolution_label)
    norm = " (RMS)" if key.endswith("rms") else ""
    ax.set_ylabel(desc.error_label + norm if key == base.norms.get(study.norm) else key)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(study.name, fontsize=9)
    return fig


def _reference_slope(ax, result, study, key, by_res: bool, order: float) -> None:
    """A dashed reference line of the given order through the coarsest point of the best series."""
    rows = [r for r in result.table if r.get(key) is not None and r[key] > 0]
    if not rows:
        return
    xs = sorted({r[study.parameter] if by_res else r["dx"] for r in rows})
    coarse = xs[0] if by_res else xs[-1]
    e0 = min(r[key] for r in rows if (r[study.parameter] if by_res else r["dx"]) == coarse)
    x = np.array([xs[0], xs[-1]], float)
    if by_res:
        y = e0 * (x / x[0]) ** -order
    else:
        y = e0 * (x / x[-1]) ** order
    ax.loglog(x, 0.5 * y, "k--", lw=0.8, label=f"order {order:g}")


# ---- single runs ------------------------------------------------------------------------------


def line_points(case: Any, snap: Any, field: str, axis: str = "x"):
    """Coordinate and field of fluid particles within half a spacing of the other axis = 0."""
    f = snap.fields
    fluid = f["kind"] == 0 if "kind" in f else np.ones(f[field].shape, bool)
    other = f["z"] if axis == "x" else f["x"]
    sel = fluid & (np.abs(other) <= 0.5 * case.dx)
    coord = f[axis][sel]
    order = np.argsort(coord)
    return coord[order], f[field][sel][order]


def line_profile(
    runs: list[tuple[str, Any, Any]], field: str, label: str, axis: str = "x", title: str = ""
) -> Figure:
    """``field`` along ``axis`` for several runs (label, case, snapshot), with the exact one."""
    fig = new_figure((6.4, 4.4))
    ax = fig.add_subplot()
    case0, snap0 = runs[0][1], runs[0][2]
    problem = registry.get(case0.problem)
    desc = problem.describe(case0)
    L = desc.length_scale
    lo, hi = (desc.extent[0], desc.extent[2]) if axis == "x" else (desc.extent[1], desc.extent[3])
    s = np.linspace(lo, hi, 1401)
    zero = np.zeros_like(s)
    ex = (
        problem.exact(case0, s, zero, snap0.time)
        if axis == "x"
        else problem.exact(case0, zero, s, snap0.time)
    )
    if field in ex:
        inside = _inside_fluid(case0, snap0, s, axis)
        ax.plot(s[inside] / L, ex[field][inside], "k-", lw=1.2, label="exact")
    for lab, case, snap in runs:
        c, v = line_points(case, snap, field, axis)
        ax.plot(c / L, v, marker=".", ms=3, lw=0.8, label=lab or run_label(case))
    ax.set_xlabel(rf"${_tex(desc.length_label, axis)}$")
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(
        title
        or f"{field} on {'z' if axis == 'x' else 'x'} = 0 at {desc.time_label} = "
        f"{snap0.t_hat:g}, {case0.problem} {_resolution(case0)}",
        fontsize=9,
    )
    return fig


def _inside_fluid(case, snap, s, axis) -> np.ndarray:
    """Points of the line within the fluid's extent along it (the exact curve stops there)."""
    f = snap.fields
    fluid = f["kind"] == 0 if "kind" in f else np.ones(f[axis].shape, bool)
    c = f[axis][fluid]
    if c.size == 0:
        return np.ones(s.shape, bool)
    return (s >= c.min() - 0.5 * case.dx) & (s <= c.max() + 0.5 * case.dx)


def _tex(label: str, axis: str) -> str:
    if label.endswith("_hat"):
        return r"\hat " + (axis if label.startswith("x") else label[:-4])
    return axis


def _resolution(case) -> str:
    key = registry.get(case.problem).resolution_key
    return f"{key} = {getattr(case, key)}"


def history_plot(runs: list[tuple[str, Any]], spec: Any, title: str = "") -> Figure:
    """The probe ``spec.field`` against time for several runs (label, result), with the
    problem's reference data (experiments) as markers."""
    fig = new_figure((6.4, 4.2))
    ax = fig.add_subplot()
    case0 = runs[0][1].case
    problem = registry.get(case0.problem)
    desc = problem.describe(case0)
    for lab, r in runs:
        h = r.history
        if spec.field in h:
            ax.plot(h["t_hat"], np.asarray(h[spec.field]) * spec.scale, lw=1.0, label=lab)
    for k, (lab, t, v) in enumerate(problem.references(case0).get(spec.field, [])):
        # a curve (a theory) as a dashed line, measurements as markers
        style = "k--" if len(t) > 100 else _MARKERS[k % len(_MARKERS)]
        ax.plot(t, np.asarray(v) * spec.scale, style, ms=3.5, mfc="none", lw=1.0, label=lab)
    ax.set_xlabel(rf"${_tex(desc.time_label, 't')}$")
    ax.set_ylabel(spec.label)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"{spec.field}, {_resolution(case0)}", fontsize=9)
    return fig


def coordinate_profile(
    runs: list[tuple[str, Any, Any]], field: str, label: str, axis: str = "z", title: str = ""
) -> Figure:
    """``field`` of every fluid particle against its ``axis`` coordinate (the field on the
    horizontal axis, the coordinate upwards for ``z``), for several runs, with the exact
    solution along the middle of the problem's extent."""
    fig = new_figure((5.2, 4.8))
    ax = fig.add_subplot()
    case0, snap0 = runs[0][1], runs[0][2]
    problem = registry.get(case0.problem)
    desc = problem.describe(case0)
    L = desc.length_scale
    lo = hi = 0.0
    for k, (lab, case, snap) in enumerate(runs):
        f = snap.fields
        fluid = f["kind"] == 0 if "kind" in f else np.ones(f[field].shape, bool)
        c = f[axis][fluid]
        if c.size:
            lo, hi = (
                (min(lo, float(c.min())), max(hi, float(c.max())))
                if k
                else (float(c.min()), float(c.max()))
            )
        ax.plot(
            f[field][fluid],
            c / L,
            _MARKERS[k % len(_MARKERS)],
            ms=1.5,
            alpha=0.5,
            mec="none",
            label=lab or run_label(case),
        )
    cc = np.linspace(lo, hi, 401)
    x0, z0, x1, z1 = desc.extent
    other = np.full_like(cc, 0.5 * (x0 + x1) if axis == "z" else 0.5 * (z0 + z1))
    ex = (
        problem.exact(case0, other, cc, snap0.time)
        if axis == "z"
        else problem.exact(case0, cc, other, snap0.time)
    )
    if field in ex:
        ax.plot(ex[field], cc / L, "k-", lw=1.0, label="exact")
    ax.set_xlabel(label)
    ax.set_ylabel(rf"${_tex(desc.length_label, axis)}$")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, markerscale=4)
    ax.set_title(
        title
        or f"{field} against {axis} at {desc.time_label} = {snap0.t_hat:g}, {_resolution(case0)}",
        fontsize=9,
    )
    return fig


def radial_profile(
    runs: list[tuple[str, Any, Any]],
    field: str,
    label: str,
    title: str = "",
    binned: bool = False,
) -> Figure:
    """``field`` of every fluid particle against its radius, for several runs, with the exact.

    ``binned``: each run as a line through its means over radial bins one spacing wide (many
    runs on one figure stay readable), instead of one dot per particle.
    """
    fig = new_figure((6.4, 4.4))
    ax = fig.add_subplot()
    case0, snap0 = runs[0][1], runs[0][2]
    problem = registry.get(case0.problem)
    desc = problem.describe(case0)
    L = desc.length_scale
    rmax = 0.0
    for k, (lab, case, snap) in enumerate(runs):
        f = snap.fields
        fluid = f["kind"] == 0 if "kind" in f else np.ones(f[field].shape, bool)
        r = np.hypot(f["x"][fluid], f["z"][fluid])
        rmax = max(rmax, float(r.max()) if r.size else 0.0)
        v = f[field][fluid]
        if binned:
            edges = np.arange(0.0, r.max() + case.dx, case.dx)
            which = np.digitize(r, edges)
            cnt = np.bincount(which, minlength=edges.size + 1)
            ok = cnt > 0
            mean_v = np.bincount(which, weights=v, minlength=edges.size + 1)[ok] / cnt[ok]
            mean_r = np.bincount(which, weights=r, minlength=edges.size + 1)[ok] / cnt[ok]
            ax.plot(mean_r / L, mean_v, lw=1.0, label=lab or run_label(case))
        else:
            ax.plot(
                r / L,
                v,
                _MARKERS[k % len(_MARKERS)],
                ms=1.5,
                alpha=0.5,
                mec="none",
                label=lab or run_label(case),
            )
    rr = np.linspace(0.0, rmax, 1201)
    ex = problem.exact(case0, rr, np.zeros_like(rr), snap0.time)
    if field in ex:
        ax.plot(rr / L, ex[field], "k-", lw=1.0, label="exact")
        # show where the exact solution lives (a pulse fills a small part of its box)
        big = np.flatnonzero(np.abs(ex[field]) > 1e-3 * np.abs(ex[field]).max())
        if big.size and rr[big[-1]] < 0.8 * rmax:
            ax.set_xlim(0.0, 1.25 * rr[big[-1]] / L)
    ax.set_xlabel("r" if L == 1.0 else f"r / {L:g}")
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, markerscale=4)
    ax.set_title(
        title or f"{field} against r at {desc.time_label} = {snap0.t_hat:g}, {_resolution(case0)}",
        fontsize=9,
    )
    return fig


def observable_plot(result: Any, key: str, label: str, log: bool = False) -> Figure:
    """An observable of a study's last output against the resolution, one curve per series."""
    study = result.case
    fig = new_figure()
    ax = fig.add_subplot()
    for k, lab in enumerate(study.labels()):
        rows = [r for r in result.table if r["series"] == lab]
        xs = [r[study.parameter] for r in rows]
        ys = [np.nan if r.get(key) is None else r[key] for r in rows]
        ax.plot(xs, ys, marker=_MARKERS[k % len(_MARKERS)], mfc="none", label=lab)
    ax.set_xscale("log")
    if log:
        ax.set_yscale("log")
    from matplotlib.ticker import NullFormatter

    ax.set_xticks(list(study.values), [str(v) for v in study.values])
    ax.xaxis.set_minor_formatter(NullFormatter())
    base = registry.get(study.base["problem"])
    ax.set_xlabel(base.describe(study.expand()[0][2]).resolution_label)
    ax.set_ylabel(label)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(study.name, fontsize=9)
    return fig


def particle_map(case: Any, snap: Any, spec: Any) -> Figure:
    """Fluid particles at their positions coloured by ``spec.field`` (Figs. 4 and 6 style)."""
    desc = describe(case)
    f = snap.fields
    fluid = f["kind"] == 0 if "kind" in f else np.ones(f[spec.field].shape, bool)
    v = f[spec.field][fluid] * spec.scale
    fig = new_figure((5.6, 4.8))
    ax = fig.add_subplot()
    kw = {}
    if spec.symmetric:
        m = float(np.nanmax(np.abs(v))) if v.size else 1.0
        m = m if m > 0 and math.isfinite(m) else 1.0
        kw = {"vmin": -m, "vmax": m}
    n = max(int(np.count_nonzero(fluid)), 1)
    size = max(0.3, min(8.0, 2.0e4 / n))
    L = desc.length_scale
    sc = ax.scatter(
        f["x"][fluid] / L, f["z"][fluid] / L, c=v, s=size, cmap=spec.cmap, linewidths=0, **kw
    )
    fig.colorbar(sc, ax=ax, label=spec.label)
    ax.set_aspect("equal")
    ax.set_xlabel(rf"${_tex(desc.length_label, 'x')}$")
    ax.set_ylabel(rf"${_tex(desc.length_label, 'z')}$")
    title = f"{run_label(case)}, {_resolution(case)}, {desc.time_label} = {snap.t_hat:g}"
    extra = getattr(snap, "observables", {}) or {}
    if "l2" in extra and "linf" in extra:
        title += f": L2 = {extra['l2']:.3e}, Linf = {extra['linf']:.3e}"
    ax.set_title(title, fontsize=9)
    return fig


def figure(case: Any, snap: Any, spec: Any) -> Figure:
    """One :class:`engine.problems.PlotSpec` of one snapshot."""
    if spec.kind == "map":
        return particle_map(case, snap, spec)
    if spec.kind == "line":
        return line_profile([(run_label(case), case, snap)], spec.field, spec.label, spec.axis)
    if spec.kind == "radial":
        return radial_profile([(run_label(case), case, snap)], spec.field, spec.label)
    if spec.kind == "profile":
        return coordinate_profile(
            [(run_label(case), case, snap)], spec.field, spec.label, spec.axis
        )
    raise ValueError(f"unknown plot kind {spec.kind!r}")


def figures_for(result: Any) -> dict[str, Figure]:
    """Every figure of a result, by file stem (``<stem>.png``): a study's convergence plot;
    a run's figures at every output time, ``<stem>`` at the last and ``<stem>_t<k>`` at each
    earlier one (k counts the output times from 0)."""
    return dict(iter_figures(result))


def iter_figures(result: Any) -> Iterator[tuple[str, Figure]]:
    """:func:`figures_for` one figure at a time (a writer can save and drop each)."""
    if result.case.problem == registry.STUDY:
        yield "convergence", convergence(result)
        return
    snaps = list(result.snapshots)
    for k, snap in enumerate(snaps):
        suffix = "" if k == len(snaps) - 1 else f"_t{k}"
        for spec in describe(result.case).plots:
            if spec.kind == "history":
                if k == len(snaps) - 1 and getattr(result, "history", None):
                    yield spec.stem, history_plot([(run_label(result.case), result)], spec)
                continue
            yield f"{spec.stem}{suffix}", figure(result.case, snap, spec)
