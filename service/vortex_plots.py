"""Vortex figures: pressure profile on z_hat = 0 (Fig. 3) and particle maps (Figs. 4 and 6)."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from engine.exact import pressure_np
from engine.problems.vortex import pressure_scale

from .plots import _new


def _label(case: Any) -> str:
    if case.scheme == "sph":
        return f"standard SPH (alpha = {case.alpha:g})"
    rec = {"constant": "constant", "muscl": "MUSCL", "weno": "WENO"}[case.reconstruction]
    tr = "" if case.transport == "lagrangian" else ", Eulerian"
    return f"RSPH {rec}{tr}"


def profile_points(case: Any, snap: Any) -> tuple[np.ndarray, np.ndarray]:
    """x_hat and p_hat of fluid particles with |z| <= dx/2, sorted by x (SPEC 2, Fig. 3)."""
    f = snap.fields
    fluid = f["kind"] == 0
    sel = fluid & (np.abs(f["z"]) <= 0.5 * case.dx)
    order = np.argsort(f["x"][sel])
    return f["x"][sel][order] / case.r0, f["p_hat"][sel][order]


def pressure_profile(runs: list[tuple[str, Any, Any]], title: str = "") -> Figure:
    """p_hat along z_hat = 0 for several runs (label, case, snapshot), with the exact solution."""
    fig = _new((6.4, 4.4))
    ax = fig.add_subplot()
    case0 = runs[0][1]
    xs = np.linspace(-case0.radius, case0.radius, 1401)
    exact = pressure_np(np.abs(xs), case0.c0, case0.rho0, case0.rho_max, case0.r0)
    ax.plot(xs / case0.r0, exact / pressure_scale(case0), "k-", lw=1.2, label="exact")
    for label, case, snap in runs:
        x, p = profile_points(case, snap)
        ax.plot(x, p, marker=".", ms=3, lw=0.8, label=label or _label(case))
    ax.set_xlabel(r"$\hat x$")
    ax.set_ylabel(r"$\hat p$")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    t = runs[0][2].t_hat
    ax.set_title(
        title or rf"$\hat p$ on $\hat z = 0$ at $\hat t$ = {t:g}, R/dx = {case0.resolution}",
        fontsize=9,
    )
    return fig


def particle_map(
    case: Any,
    snap: Any,
    field: str,
    label: str,
    cmap: str = "viridis",
    symmetric: bool = False,
    percent: bool = False,
) -> Figure:
    """Fluid particles at their positions coloured by ``field`` (Figs. 4 and 6 style)."""
    f = snap.fields
    fluid = f["kind"] == 0
    v = f[field][fluid] * (100.0 if percent else 1.0)
    fig = _new((5.6, 4.8))
    ax = fig.add_subplot()
    kw = {}
    if symmetric:
        m = float(np.nanmax(np.abs(v))) or 1.0
        kw = {"vmin": -m, "vmax": m}
    size = max(0.3, 1200.0 / max(case.resolution, 1) ** 1.2)
    sc = ax.scatter(
        f["x"][fluid] / case.r0, f["z"][fluid] / case.r0, c=v, s=size, cmap=cmap, linewidths=0, **kw
    )
    fig.colorbar(sc, ax=ax, label=label)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$\hat x$")
    ax.set_ylabel(r"$\hat z$")
    ax.set_title(
        f"{_label(case)}, R/dx = {case.resolution}, " + rf"$\hat t$ = {snap.t_hat:g}", fontsize=9
    )
    return fig


def gradc_map(case: Any, snap: Any) -> Figure:
    """|grad C| r0, eq. (24) (Fig. 4)."""
    return particle_map(case, snap, "grad_c", r"$|\nabla C|\, r_0$", cmap="viridis")


def volume_map(case: Any, snap: Any) -> Figure:
    """(V - dx^2) / dx^2 in percent, eq. (25) (Fig. 6)."""
    return particle_map(
        case,
        snap,
        "dvol",
        r"$(V - \Delta x^2)/\Delta x^2$ [%]",
        cmap="coolwarm",
        symmetric=True,
        percent=True,
    )


def vortex_figures(result: Any) -> dict[str, Figure]:
    """The figures of one vortex run at its last output time."""
    case = result.case
    snap = result.snapshots[-1]
    return {
        "pressure_profile": pressure_profile([(_label(case), case, snap)]),
        "grad_c": gradc_map(case, snap),
        "volume_variation": volume_map(case, snap),
    }
