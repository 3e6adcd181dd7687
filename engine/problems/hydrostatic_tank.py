"""Still water in a tank: the test that walls, gravity and the free surface keep it still.

A layer of water of depth H fills the bottom of a rectangular tank of width B = aspect H (walls
1.5 H high, free-slip or no-slip: :class:`engine.geometry.Tank`) under gravity, starting from the
exact hydrostatic state rho = rho0 exp(g (H - z) / c0^2) (:mod:`engine.problems._water`) at
rest. The exact solution is that state for all time; a scheme is judged by how far it strays
from it: spurious currents (the largest speed), the pressure (at the bottom, and everywhere
against depth), and the free surface's flatness and level.

Output times are t_hat = t sqrt(g / H). The test of the issue that asked for walls (run to
t_hat = 20 for every scheme at H / dx = 20, 40, 80, ``cases/hydrostatic_tank.toml``): the bottom
pressure within 1 % of rho0 g H after the start-up, the largest speed below 1 % of sqrt(g H),
the surface flat within dx / 10.

Fluid particles on the lattice ((i + 1/2) dx, (k + 1/2) dx) of [0, B] x [0, H]: the top row is
dx / 2 below the surface, which the elevation probes place at the top particle plus dx / 2.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from ..form import ui
from ..geometry import Tank, block
from ..numerics.norms import rms
from ..particles import Box
from ..setup import Setup
from ._water import (
    SURFACE_FIELD,
    WaterCase,
    energies,
    hydrostatic_density,
    hydrostatic_pressure,
    probe_pressure,
    surface_elevation,
    surface_field,
    tank_size,
)
from .base import Description, FlowProblem, FlowView, PlotSpec

#: the side walls' height over the depth
WALL_HEIGHT = 1.5


class HydrostaticTankCase(WaterCase):
    """Still water of depth H in a tank B = aspect H wide, under gravity, from the hydrostatic
    state at rest. Output times are t_hat = t sqrt(g / H)."""

    max_output: ClassVar[float] = 1000.0

    problem: Literal["hydrostatic_tank"]
    resolution: int = Field(
        ge=4,
        le=400,
        description="H / dx: particles across the depth",
        title="Resolution H/dx",
        json_schema_extra=ui("problem"),
    )
    water_depth: float = Field(
        1.0,
        ge=1e-3,
        le=1e3,
        description="H, the depth of the water, m",
        title="Depth H",
        json_schema_extra=ui("problem", unit="m"),
    )
    aspect: float = Field(
        2.0,
        ge=0.25,
        le=20.0,
        description="B / H, the tank's width over the depth (B / dx must be a whole number)",
        title="Width B/H",
        json_schema_extra=ui("problem"),
    )
    outputs: tuple[float, ...] = Field(
        (1.0, 5.0, 20.0),
        min_length=1,
        max_length=50,
        description="output times t_hat = t sqrt(g / H), strictly increasing",
        title="Output times",
        json_schema_extra=ui("outputs", unit="t_hat"),
    )

    def case_errors(self) -> list[tuple[str, str]]:
        cells = self.aspect * self.resolution
        if abs(cells - round(cells)) > 1e-9:
            return [
                ("aspect", f"aspect x resolution must be a whole number of cells, got {cells:g}")
            ]
        return []

    @property
    def depth(self) -> float:
        return self.water_depth

    @property
    def dx(self) -> float:
        return self.water_depth / self.resolution

    @property
    def width(self) -> float:
        return round(self.aspect * self.resolution) * self.dx

    def tank(self) -> Tank:
        nz = math.ceil(WALL_HEIGHT * self.resolution)
        return Tank(self.width, nz * self.dx, self.dx, self.layers())


class HydrostaticTank(FlowProblem):
    name = "hydrostatic_tank"
    title = "Hydrostatic tank: still water between walls under gravity"
    Case = HydrostaticTankCase
    resolution_key = "resolution"
    primary_error = "pressure_rms"
    norms = {"rms": "pressure_rms", "speed": "max_speed", "bottom": "bottom_pressure_error"}
    example = {"resolution": 10, "outputs": [0.0, 0.2]}

    def build(self, case: HydrostaticTankCase) -> Setup:
        tank = case.tank()
        walls = tank.walls(slip=case.slip)
        nx = round(case.width / case.dx)
        xf, zf = block(0.0, 0.0, nx, case.resolution, case.dx)
        x = np.concatenate([xf, walls.x0])
        z = np.concatenate([zf, walls.z0])
        rho = hydrostatic_density(case, z, case.water_depth)
        zero = np.zeros(x.size)
        V = np.full(x.size, case.dx * case.dx)
        return Setup(
            x,
            z,
            V,
            rho,
            zero,
            zero.copy(),
            xf.size,
            case.h,
            case.fluid(),
            walls,
            (0.0, -case.gravity),
            free_surface=True,
            h_over_dx=case.h_over_dx,
        )

    def time_scale(self, case: HydrostaticTankCase) -> float:
        return math.sqrt(case.water_depth / case.gravity)

    def exact(self, case: HydrostaticTankCase, x, z, t):
        z = np.asarray(z, dtype=np.float64)
        p = hydrostatic_pressure(case, z, case.water_depth)
        zero = np.zeros_like(z)
        return {
            "p_hat": p / (case.rho0 * case.gravity * case.water_depth),
            "rho": hydrostatic_density(case, z, case.water_depth),
            "vx": zero,
            "vz": zero,
        }

    def diagnostics(self, case: HydrostaticTankCase, v: FlowView):
        f = v.nf
        H, g, dx = case.water_depth, case.gravity, case.dx
        scale = case.rho0 * g * H
        x, z, V = v.x[:f], v.z[:f], v.V[:f]
        rho = v.rho[:f]
        p_all = case.c0**2 * (v.rho - case.rho0)
        p = p_all[:f]
        pe = hydrostatic_pressure(case, z, H)
        B = case.width
        bottom = probe_pressure(x, z, p, rho, g, case.h, B / 2, 0.0)[0] / scale
        bottom_exact = float(hydrostatic_pressure(case, 0.0, H)) / scale
        # the surface at every cell column at least 2h from the side walls
        cols = dx * (0.5 + np.arange(round(B / dx)))
        cols = cols[(cols > 2 * case.h) & (cols < B - 2 * case.h)]
        if cols.size == 0:
            cols = np.array([B / 2])
        eta = surface_elevation(x, z, dx, cols)
        m = rho * V
        e = energies(case, m, z, rho, v.vx[:f], v.vz[:f])
        s0 = self.build(case)
        m0 = s0.rho[:f] * s0.V[:f]
        e0 = energies(case, m0, s0.z[:f], s0.rho[:f], s0.vx[:f], s0.vz[:f])
        total = e["kinetic"] + e["potential"] + e["compressive"]
        total0 = e0["kinetic"] + e0["potential"] + e0["compressive"]
        walls = self._walls(case)
        obs = {
            "bottom_pressure": bottom,
            "bottom_pressure_error": bottom - bottom_exact,
            "pressure_rms": rms((p - pe) / scale, V),
            "max_speed": float(np.hypot(v.vx[:f], v.vz[:f]).max() / math.sqrt(g * H)),
            "surface_flatness": float((np.nanmax(eta) - np.nanmin(eta)) / dx),
            "surface_level": float((np.nanmean(eta) - H) / dx),
            "penetration": walls.penetration(x, z) / dx,
            "energy_kinetic": e["kinetic"],
            "energy_potential": e["potential"] - e0["potential"],
            "energy_compressive": e["compressive"],
            "energy_dissipated": total0 - total,
        }
        n = v.particles.n
        err = np.full(n, np.nan)
        err[:f] = (p - pe) / scale
        return {
            "p_hat": p_all / scale,
            "p_error": err,
            "free_surface": surface_field(v, case.dx),
        }, obs

    def _walls(self, case):
        return case.tank().walls(slip=case.slip)

    def describe(self, case: HydrostaticTankCase) -> Description:
        H = case.water_depth
        tank = case.tank()
        d = tank.layers * case.dx
        return Description(
            problem=self.name,
            title=self.title,
            box=Box(),
            extent=(-d, -d, case.width + d, tank.height),
            fields={
                "p_hat": "p / (rho0 g H), fluid and walls",
                "p_error": "(p - p_hydrostatic(z)) / (rho0 g H)",
                **SURFACE_FIELD,
            },
            observables={
                "bottom_pressure": "pressure at the bottom's middle (probe) / (rho0 g H)",
                "bottom_pressure_error": "bottom_pressure minus the exact one, 1.005 at c0 = "
                "10 sqrt(g H)",
                "pressure_rms": "RMS over the fluid of (p - p_hydrostatic(z)) / (rho0 g H)",
                "max_speed": "largest particle speed / sqrt(g H) (exact: 0)",
                "surface_flatness": "(highest - lowest surface elevation) / dx, columns 2h from "
                "the walls",
                "surface_level": "(mean surface elevation - H) / dx",
                "penetration": "deepest fluid particle beyond a wall's face / dx (0: none)",
                "energy_kinetic": "kinetic energy, J/m",
                "energy_potential": "potential energy minus its initial value, J/m",
                "energy_compressive": "compressive (elastic) energy, J/m",
                "energy_dissipated": "initial mechanical energy minus the present one, J/m",
                "mass": "total mass of the fluid",
                "momentum_x": "total x momentum",
                "momentum_z": "total z momentum",
                "fallbacks": "WENO particles that fell back to the constant reconstruction",
            },
            plots=(
                PlotSpec("pressure_map", "map", "p_hat", r"$p / \rho_0 g H$", cmap="viridis"),
                PlotSpec("pressure_depth", "profile", "p_hat", r"$p / \rho_0 g H$", axis="z"),
                PlotSpec(
                    "error_map",
                    "map",
                    "p_error",
                    r"$(p - p_h) / \rho_0 g H$",
                    cmap="coolwarm",
                    symmetric=True,
                ),
            ),
            length_scale=H,
            length_label="x",
            time_label="t_hat",
            convergence_axis="resolution",
            resolution_label=r"$H/\Delta x$",
            error_label=r"RMS of $(p - p_h) / \rho_0 g H$",
            has_exact=True,
            reference_order=1.0,
        )

    def size(self, case: HydrostaticTankCase) -> dict[str, int]:
        fluid = round(case.width / case.dx) * case.resolution
        return tank_size(case, fluid, case.outputs[-1] * self.time_scale(case), case.viscosity)


PROBLEM = HydrostaticTank()
