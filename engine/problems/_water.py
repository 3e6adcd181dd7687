"""What the problems of water in a tank share: their keys, the hydrostatic state, the probes and
the mechanical energy budget.

Water here is the weakly compressible fluid of eq. (7), p = c0^2 (rho - rho0), with c0 a multiple
of the problem's gravity-wave speed sqrt(g H) (10 by default: density varies by about 1 %, the
usual choice of SPH for free-surface flow, Monaghan 1994), under gravity g, inside the solid walls
of a rectangular tank (:class:`engine.geometry.Tank`: free-slip or no-slip, Adami et al. 2012).

The hydrostatic state of a layer of depth H (surface at z = H) solves dp/dz = -rho g with the
equation of state exactly: rho(z) = rho0 exp(g (H - z) / c0^2), p = c0^2 (rho - rho0) =
rho0 g (H - z) (1 + O(g H / c0^2)): the start of still water that stays still (the linear
profile p = rho0 g (H - z) differs by 0.5 % at the bottom at c0 = 10 sqrt(g H) and starts an
oscillation of that size).

Probes (Shepard averages over the fluid within the kernel support of the probe point, each
fluid pressure carried to the probe with the hydrostatic gradient as the wall particles' is,
Adami et al. 2012 eq. 27): pressure at a point; the free-surface elevation at an abscissa, the
top of the fluid there (the highest particle within dx of it, plus dx / 2).

The mechanical energy (per unit span, J/m): kinetic K = sum m v^2 / 2, potential P = sum m g z
(the mass's height), compressive C = sum m e(rho), e(rho) = c0^2 (ln(rho / rho0) + rho0 / rho
- 1) the specific elastic energy of eq. (7) (de = p / rho^2 drho); the dissipated energy is
E(0) - (K + P + C) (artificial and physical viscosity, the Riemann solver's dissipation, and at
the walls the work of the wall force on moving walls, zero here).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from ..form import ui
from ..geometry import wall_layers
from ..numerics.kernel import H_OVER_DX, w_array
from ..particles import Fluid
from ..spec import FlowCase, step_estimate

G_EARTH = 9.81


class WaterCase(FlowCase):
    """Keys of every water-in-a-tank case: gravity, density, sound speed ratio and the walls."""

    gravity: float = Field(
        G_EARTH,
        ge=1e-3,
        le=1e3,
        description="g, the acceleration of gravity (along -z), m/s^2",
        title="Gravity g",
        json_schema_extra=ui("problem", unit="m/s^2"),
    )
    rho0: float = Field(
        1000.0,
        ge=1e-3,
        le=1e5,
        description="reference density of the water, kg/m^2 (per unit span)",
        title="Reference density rho0",
        json_schema_extra=ui("problem", unit="kg/m^2"),
    )
    sound_speed_ratio: float = Field(
        10.0,
        ge=2.0,
        le=100.0,
        description="c0 / sqrt(g H), H the problem's depth: 10 keeps density variations near 1 % "
        "(the usual weakly compressible choice)",
        title="Sound speed c0 / sqrt(g H)",
        json_schema_extra=ui("problem"),
    )
    slip: Literal["free", "no"] = Field(
        "free",
        description="wall condition: free-slip or no-slip (Adami et al. 2012)",
        title="Wall condition",
        json_schema_extra=ui("problem"),
    )
    h_over_dx: float = Field(
        H_OVER_DX,
        ge=1.3,
        le=2.0,
        description="smoothing length over particle spacing, h / dx: 2 (the paper's; about 50 "
        "neighbours within the support 2h) by default; 1.41 is DualSPHysics's default (about 25)",
        title="Smoothing length h / dx",
        json_schema_extra=ui("advanced"),
    )

    @property
    def depth(self) -> float:
        """The depth H whose wave speed sqrt(g H) sets c0 (the problem's own)."""
        raise NotImplementedError

    @property
    def c0(self) -> float:
        return self.sound_speed_ratio * math.sqrt(self.gravity * self.depth)

    def fluid(self) -> Fluid:
        return Fluid(self.c0, self.rho0, self.viscosity)

    @property
    def h(self) -> float:
        """The smoothing length, h_over_dx spacings."""
        return self.h_over_dx * self.dx

    def layers(self) -> int:
        """Wall layers that fill the scheme's rows (the kernel support, or WENO's 4h)."""
        return wall_layers(self.row_factor() * self.h, self.dx)


def hydrostatic_density(case: WaterCase, z: np.ndarray, surface: float) -> np.ndarray:
    """rho(z) = rho0 exp(g (surface - z) / c0^2): the exact hydrostatic state (module docstring)."""
    return case.rho0 * np.exp(
        case.gravity * (surface - np.asarray(z, dtype=np.float64)) / case.c0**2
    )


def hydrostatic_pressure(case: WaterCase, z: np.ndarray, surface: float) -> np.ndarray:
    return case.c0**2 * (hydrostatic_density(case, z, surface) - case.rho0)


def probe_pressure(
    x: np.ndarray, z: np.ndarray, p: np.ndarray, rho: np.ndarray, g: float, h: float, px, pz
) -> np.ndarray:
    """Pressure at the probe points (px, pz): the Shepard average over the fluid within 2h of
    each, of p_f + rho_f g (z_f - z_probe) (the fluid's pressure carried to the probe's height);
    NaN where no fluid is near (a probe the water has left)."""
    px = np.atleast_1d(np.asarray(px, dtype=np.float64))
    pz = np.atleast_1d(np.asarray(pz, dtype=np.float64))
    out = np.full(px.shape, np.nan)
    for k in range(px.size):
        r = np.hypot(x - px[k], z - pz[k])
        near = r < 2.0 * h
        if not near.any():
            continue
        wk = w_array(r[near], h)
        sw = wk.sum()
        if sw > 0.0:
            out[k] = float(np.sum(wk * (p[near] + rho[near] * g * (z[near] - pz[k]))) / sw)
    return out


def surface_elevation(
    x: np.ndarray, z: np.ndarray, dx: float, px, half_width: float | None = None
) -> np.ndarray:
    """The top of the fluid at each abscissa px: the highest fluid particle with x in [px - w,
    px + w), w = ``half_width`` (default dx), plus dx / 2 (a particle stands for its cell); NaN
    where none is. One sort of the particles, then a maximum over each window."""
    px = np.atleast_1d(np.asarray(px, dtype=np.float64))
    w = dx if half_width is None else half_width
    order = np.argsort(x, kind="stable")
    xs = x[order]
    zs = np.append(z[order], -np.inf)  # reduceat's indices may reach the end
    lo = np.searchsorted(xs, px - w, side="left")
    hi = np.searchsorted(xs, px + w, side="left")
    # maximum.reduceat over the pairs (lo_k, hi_k): the even results are the windows' maxima
    top = np.maximum.reduceat(zs, np.column_stack([lo, hi]).ravel())[::2]
    return np.where(hi > lo, top + 0.5 * dx, np.nan)


def surface_field(v, dx: float) -> np.ndarray:
    """The ``free_surface`` field of a view: 1 for the fluid's free-surface particles, 0 for the
    others, NaN for the walls (engine.numerics.surface on fresh rows of the kernel support; the
    scan length SCAN_SPACINGS particle spacings dx)."""
    from ..numerics.surface import SCAN_SPACINGS
    from ..particles import surface_now

    p = v.particles
    field = np.full(p.n, np.nan)
    field[: p.nf] = surface_now(p, SCAN_SPACINGS * dx).flag
    return field


#: the field every water problem writes beside its own
SURFACE_FIELD = {"free_surface": "1 on the free surface (Marrone et al. 2010), 0 inside, NaN walls"}


def tank_size(
    case: WaterCase, fluid: int, t_end: float, nu: float, margin: float = 1.0
) -> dict[str, int]:
    """The size of a run in ``case.tank()``: its ``fluid`` particles and the wall particles
    (the layers beyond the sides and the bottom), and the steps to ``t_end`` at the acoustic
    step (times ``margin``) or, if smaller, the viscous one of viscosity ``nu``."""
    tank = case.tank()
    nxw, nzw = tank.cells
    L = tank.layers
    walls = (nxw + 2 * L) * (nzw + L) - nxw * nzw
    dt = margin * case.cfl * case.h / case.c0
    if nu > 0.0:
        dt = min(dt, 0.125 * case.h**2 / nu)
    return {"particles": fluid + walls, "fluid": fluid, "steps": step_estimate(t_end, dt)}


def energies(case: WaterCase, m, z, rho, vx, vz) -> dict[str, float]:
    """Kinetic, potential and compressive energy of the fluid (module docstring), J/m."""
    c2 = case.c0**2
    r = rho / case.rho0
    return {
        "kinetic": float(0.5 * np.sum(m * (vx * vx + vz * vz))),
        "potential": float(case.gravity * np.sum(m * z)),
        "compressive": float(c2 * np.sum(m * (np.log(r) + 1.0 / r - 1.0))),
    }


__all__ = [
    "SURFACE_FIELD",
    "surface_field",
    "G_EARTH",
    "WaterCase",
    "energies",
    "hydrostatic_density",
    "hydrostatic_pressure",
    "probe_pressure",
    "surface_elevation",
    "tank_size",
]
