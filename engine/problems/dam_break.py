"""The 2-D dam break: a column of water collapses in a tank, against experiments.

A column of water, ``column_width`` wide and ``column_height`` high, stands at rest in the
hydrostatic state against the left wall of a tank ``tank_length`` long and ``tank_height`` high
(solid walls, :class:`engine.geometry.Tank`); at t = 0 it is released under gravity. Two
geometries from the literature are named cases (``geometry``), each with its experiment:

* ``martin_moyce``: a column a wide and 2a high (Martin and Moyce 1952, n^2 = 2; Koshizuka and
  Oka 1996) in a 4a x 3a tank (DualSPHysics' 2-D dam break; the experiments' tanks were longer:
  the front is compared before it reaches the far wall, at x = 4a). The surge front's position
  x_front / a against t sqrt(2 g / a);
* ``buchner``: a column H high and 2H wide in a tank 5.366 H long and 3 H high (Buchner 2002;
  Colagrossi and Landrini 2003): the pressure p / (rho0 g H) at the probe (5.366 H, 0.2 H) on
  the far wall against t sqrt(g / H), through the impact and the plunging wave.

The experiments' values are in ``engine/problems/data/`` with their sources. Output times are
t_hat = t sqrt(g / H), H the column's height (t sqrt(2 g / a) = 2 t_hat for Martin and Moyce's
column). The tank's sides are rounded to whole particle spacings (at most dx / 2; the length
used is in the run's description).

Probes (50 samples per unit of t_hat): ``front``, the largest x of the fluid plus dx / 2 (a
particle stands for its cell), over the column's width; ``pressure``, p / (rho0 g H) at the far
wall's probe (the Shepard average of the fluid within 2h, each pressure carried to the probe's
height: :func:`engine.problems._water.probe_pressure`); the energy budget over the initial
potential energy above the floor, E_p0: ``kinetic``, ``potential`` (its loss), ``compressive``
and ``dissipated`` (the rest, E(0) - E(t): viscosity, the Riemann solver, the impacts).
From the series (:meth:`DamBreak.analyse`): the front's mean relative deviation from each
experiment before the front reaches the far wall, beside the experiments' deviation from one
another (the scatter); the pressure's RMS deviation from Buchner's over the measured times.
"""

from __future__ import annotations

import math
from functools import cache
from importlib import resources
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from ..form import ui
from ..geometry import Tank, block
from ..particles import Box
from ..setup import Setup
from ._water import (
    SURFACE_FIELD,
    WaterCase,
    energies,
    hydrostatic_density,
    probe_pressure,
    surface_field,
    tank_size,
)
from .base import Description, FlowProblem, FlowView, PlotSpec

#: the named geometries: (column width, column height, tank length, tank height) in units of
#: the column's height H
GEOMETRIES = {
    "martin_moyce": (0.5, 1.0, 2.0, 1.5),
    "buchner": (2.0, 1.0, 5.366, 3.0),
}


@cache
def experiment(name: str) -> np.ndarray:
    """One of the experiments' data files (engine/problems/data/<name>.csv) as (n, 2)."""
    text = resources.files("engine.problems").joinpath(f"data/{name}.csv").read_text()
    rows = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    return np.array([[float(v) for v in ln.split(",")] for ln in rows])


class DamBreakCase(WaterCase):
    """A column of water released in a tank. Output times are t_hat = t sqrt(g / H), H the
    column's height."""

    max_output: ClassVar[float] = 50.0

    problem: Literal["dam_break"]
    resolution: int = Field(
        ge=4,
        le=1000,
        description="particles across the column's width",
        title="Resolution (particles across the column)",
        json_schema_extra=ui("problem"),
    )
    geometry: Literal["martin_moyce", "buchner"] = Field(
        "martin_moyce",
        description="martin_moyce: a column a wide, 2a high in a 4a x 3a tank (Martin and Moyce "
        "1952; the front); buchner: H high, 2H wide in a 5.366 H x 3 H tank (Buchner 2002; the "
        "pressure on the far wall)",
        title="Geometry",
        json_schema_extra=ui("problem"),
    )
    column_height: float = Field(
        1.0,
        ge=1e-3,
        le=1e3,
        description="H, the column's height, m (the other lengths follow the geometry)",
        title="Column height H",
        json_schema_extra=ui("problem", unit="m"),
    )
    width_ratio: float | None = Field(
        None,
        ge=0.05,
        le=20.0,
        description="the column's width over H (default: the geometry's, 0.5 or 2)",
        title="Column width / H",
        json_schema_extra=ui("advanced"),
    )
    tank_ratio: float | None = Field(
        None,
        ge=0.1,
        le=50.0,
        description="the tank's length over H (default: the geometry's, 2 or 5.366)",
        title="Tank length / H",
        json_schema_extra=ui("advanced"),
    )
    sound_speed_ratio: float = Field(
        10.0 * math.sqrt(2.0),
        ge=2.0,
        le=100.0,
        description="c0 / sqrt(g H): 14.1 makes c0 ten times the collapse's largest speed "
        "sqrt(2 g H)",
        title="Sound speed c0 / sqrt(g H)",
        json_schema_extra=ui("problem"),
    )
    outputs: tuple[float, ...] = Field(
        (0.5, 1.0, 1.5, 2.0),
        min_length=1,
        max_length=50,
        description="output times t_hat = t sqrt(g / H), strictly increasing",
        title="Output times",
        json_schema_extra=ui("outputs", unit="t_hat"),
    )

    def case_errors(self) -> list[tuple[str, str]]:
        errs = []
        w, _, L, _ = self.shape
        if w >= L:
            errs.append(
                ("width_ratio", f"the column ({w:g} H) must be narrower than the tank ({L:g} H)")
            )
        cells = self.resolution / w
        if abs(cells - round(cells)) > 1e-9:
            errs.append(
                (
                    "resolution",
                    f"the column's height must be a whole number of spacings: resolution / "
                    f"width_ratio = {cells:g}",
                )
            )
        return errs

    @property
    def shape(self) -> tuple[float, float, float, float]:
        """(column width, column height, tank length, tank height) over H."""
        w, hh, L, T = GEOMETRIES[self.geometry]
        return (
            self.width_ratio if self.width_ratio is not None else w,
            hh,
            self.tank_ratio if self.tank_ratio is not None else L,
            T,
        )

    @property
    def depth(self) -> float:
        return self.column_height

    @property
    def column_width(self) -> float:
        return self.shape[0] * self.column_height

    @property
    def dx(self) -> float:
        return self.column_width / self.resolution

    def tank(self) -> Tank:
        _, _, L, T = self.shape
        H = self.column_height
        nx = max(round(L * H / self.dx), self.resolution + 1)
        nz = max(round(T * H / self.dx), round(H / self.dx) + 1)
        return Tank(nx * self.dx, nz * self.dx, self.dx, self.layers())


def front_data(case: DamBreakCase) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The experiments' front positions as (label, t_hat, x_front / a); for a column of twice
    its width's height (the experiments' n^2 = 2) only."""
    if abs(case.shape[0] - 0.5) > 1e-12:
        return []
    out = []
    for label, name in (
        ("Martin and Moyce 1952, a = 1.125 in", "martin_moyce_1952_a1125"),
        ("Martin and Moyce 1952, a = 2.25 in", "martin_moyce_1952_a225"),
        ("Koshizuka and Oka 1996", "koshizuka_oka_1996"),
    ):
        d = experiment(name)
        # T = t sqrt(2 g / a) with a = H / 2: T = 2 t sqrt(g / H) = 2 t_hat
        out.append((label, d[:, 0] / 2.0, d[:, 1]))
    return out


def pressure_data(case: DamBreakCase) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Buchner's probe pressure (label, t_hat, p / (rho0 g H)), for the buchner geometry."""
    if case.geometry != "buchner" or case.width_ratio not in (None, 2.0):
        return []
    d = experiment("buchner_2002")
    return [("Buchner 2002", d[:, 0], d[:, 1])]


class DamBreak(FlowProblem):
    name = "dam_break"
    title = "Dam break: a collapsing water column against experiments"
    Case = DamBreakCase
    resolution_key = "resolution"
    primary_error = "front_rms_ko"
    norms = {
        "rms": "front_rms_ko",
        "front": "front_deviation_ko",
        "pressure": "pressure_rms_buchner",
    }
    example = {"resolution": 8, "outputs": [0.0, 0.2]}
    probes = {
        "front": "largest x of the fluid plus dx / 2, over the column's width",
        "pressure": "p / (rho0 g H) at the probe (tank length, 0.2 H) on the far wall",
        "kinetic": "kinetic energy over the initial potential energy E_p0",
        "potential": "potential energy lost, over E_p0",
        "compressive": "compressive energy over E_p0",
        "dissipated": "mechanical energy dissipated, over E_p0",
    }

    def build(self, case: DamBreakCase) -> Setup:
        tank = case.tank()
        walls = tank.walls(slip=case.slip)
        H = case.column_height
        xf, zf = block(0.0, 0.0, case.resolution, round(H / case.dx), case.dx)
        x = np.concatenate([xf, walls.x0])
        z = np.concatenate([zf, walls.z0])
        rho = hydrostatic_density(case, z, H)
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

    def time_scale(self, case: DamBreakCase) -> float:
        return math.sqrt(case.column_height / case.gravity)

    def probe_interval(self, case: DamBreakCase) -> float:
        return 0.02

    def _initial(self, case: DamBreakCase) -> dict[str, float]:
        if getattr(self, "_e0", (None,))[0] != case:
            s = self.build(case)
            f = s.nf
            m = s.rho[:f] * s.V[:f]
            self._e0 = (case, energies(case, m, s.z[:f], s.rho[:f], s.vx[:f], s.vz[:f]))
        return self._e0[1]

    def probe(self, case: DamBreakCase, v: FlowView) -> dict[str, float]:
        f = v.nf
        H, g = case.column_height, case.gravity
        x, z, V, rho = v.x[:f], v.z[:f], v.V[:f], v.rho[:f]
        p = case.c0**2 * (rho - case.rho0)
        L = case.tank().width
        pp = probe_pressure(x, z, p, rho, g, case.h, L, 0.2 * H)[0]
        e0 = self._initial(case)
        e = energies(case, rho * V, z, rho, v.vx[:f], v.vz[:f])
        ep0 = e0["potential"]
        total0 = e0["kinetic"] + e0["potential"] + e0["compressive"]
        total = e["kinetic"] + e["potential"] + e["compressive"]
        return {
            "front": (float(x.max()) + 0.5 * case.dx) / case.column_width,
            "pressure": pp / (case.rho0 * g * H) if math.isfinite(pp) else 0.0,
            "kinetic": e["kinetic"] / ep0,
            "potential": (e0["potential"] - e["potential"]) / ep0,
            "compressive": e["compressive"] / ep0,
            "dissipated": (total0 - total) / ep0,
        }

    def analyse(self, case: DamBreakCase, h: dict[str, np.ndarray]) -> dict[str, float]:
        """Front deviations from each experiment and the experiments' scatter; the probe
        pressure's deviation from Buchner's (module docstring)."""
        out: dict[str, float] = {}
        t, front = np.asarray(h["t_hat"]), np.asarray(h["front"])
        # before the front reaches the far wall (the experiments' tanks were longer)
        reach = case.tank().width / case.column_width
        data = front_data(case)
        keys = ("front_deviation_mm1", "front_deviation_mm2", "front_deviation_ko")
        for key, (_, te, xe) in zip(keys, data, strict=False) if data else ():
            ok = (te <= t[-1]) & (xe < reach - 0.05)
            if ok.sum() >= 1:
                sim = np.interp(te[ok], t, front)
                rel = (sim - xe[ok]) / xe[ok]
                out[key] = float(np.mean(np.abs(rel)))
                if key == "front_deviation_ko":
                    out["front_rms_ko"] = float(np.sqrt(np.mean(rel * rel)))
            else:
                out[key] = math.nan
                if key == "front_deviation_ko":
                    out["front_rms_ko"] = math.nan
        if data:
            # the experiments' scatter: each Martin and Moyce series against Koshizuka and Oka's
            _, tk, xk = data[2]
            dev = []
            for _, te, xe in data[:2]:
                ok = (te >= tk[0]) & (te <= tk[-1])
                dev.extend(np.abs(xe[ok] - np.interp(te[ok], tk, xk)) / np.interp(te[ok], tk, xk))
            out["front_scatter"] = float(np.mean(dev)) if dev else math.nan
        pdata = pressure_data(case)
        if pdata:
            _, te, pe = pdata[0]
            ok = te <= t[-1]
            if ok.sum() >= 2:
                sim = np.interp(te[ok], t, np.asarray(h["pressure"]))
                out["pressure_rms_buchner"] = float(np.sqrt(np.mean((sim - pe[ok]) ** 2)))
                first = np.flatnonzero(np.asarray(h["pressure"]) > 0.1)
                out["impact_time"] = float(t[first[0]]) if first.size else math.nan
        return out

    def diagnostics(self, case: DamBreakCase, v: FlowView):
        f = v.nf
        scale = case.rho0 * case.gravity * case.column_height
        p_all = case.c0**2 * (v.rho - case.rho0)
        obs = self.probe(case, v)
        walls = case.tank().walls(slip=case.slip)
        obs["penetration"] = walls.penetration(v.x[:f], v.z[:f]) / case.dx
        obs["max_speed"] = float(
            np.hypot(v.vx[:f], v.vz[:f]).max() / math.sqrt(2 * case.gravity * case.column_height)
        )
        return {"p_hat": p_all / scale, "free_surface": surface_field(v, case.dx)}, obs

    def describe(self, case: DamBreakCase) -> Description:
        tank = case.tank()
        d = tank.layers * case.dx
        H = case.column_height
        return Description(
            problem=self.name,
            title=self.title,
            box=Box(),
            extent=(-d, -d, tank.width + d, tank.height),
            fields={"p_hat": "p / (rho0 g H), fluid and walls", **SURFACE_FIELD},
            observables={
                **{k: v for k, v in self.probes.items()},
                "penetration": "deepest fluid particle beyond a wall's face / dx",
                "max_speed": "largest speed over sqrt(2 g H)",
                "front_deviation_mm1": "mean |front - Martin and Moyce (a = 1.125 in)| / theirs",
                "front_deviation_mm2": "mean |front - Martin and Moyce (a = 2.25 in)| / theirs",
                "front_deviation_ko": "mean |front - Koshizuka and Oka| / theirs",
                "front_rms_ko": "RMS of (front - Koshizuka and Oka) / theirs",
                "front_scatter": "the experiments' own: Martin and Moyce against Koshizuka and "
                "Oka, the same measure",
                "pressure_rms_buchner": "RMS of the probe pressure minus Buchner's, / (rho0 g H)",
                "impact_time": "t_hat at which the probe pressure first exceeds 0.1 rho0 g H",
                "mass": "total mass of the fluid",
                "momentum_x": "total x momentum",
                "momentum_z": "total z momentum",
                "fallbacks": "WENO particles that fell back to the constant reconstruction",
            },
            plots=(
                PlotSpec("pressure_map", "map", "p_hat", r"$p / \rho_0 g H$", cmap="viridis"),
                PlotSpec("front", "history", "front", r"$x_{front} / a$"),
                PlotSpec("probe_pressure", "history", "pressure", r"$p / \rho_0 g H$ at the probe"),
                PlotSpec("energy", "history", "dissipated", r"dissipated energy / $E_{p0}$"),
            ),
            length_scale=H,
            length_label="x",
            time_label="t_hat",
            convergence_axis="resolution",
            resolution_label="particles across the column",
            error_label="front deviation from Koshizuka and Oka",
            has_exact=False,
            reference_order=1.0,
        )

    def references(self, case: DamBreakCase):
        return {"front": front_data(case), "pressure": pressure_data(case)}

    def size(self, case: DamBreakCase) -> dict[str, int]:
        fluid = case.resolution * round(case.column_height / case.dx)
        t_end = case.outputs[-1] * self.time_scale(case)
        # the acoustic step, with a margin for the impacts (measured: 0.87 of it at 20 across)
        return tank_size(case, fluid, t_end, case.viscosity, margin=0.8)


PROBLEM = DamBreak()
