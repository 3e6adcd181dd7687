"""A linear standing gravity wave in a tank: the period and the decay of a free-surface flow.

Water of depth H fills a tank one wavelength lambda long (free-slip walls at x = 0 and x =
lambda, the antinodes of the mode cos(k x), k = 2 pi / lambda) under gravity. Linear theory
(Lamb 1932, art. 227 and 348) gives the standing wave

    eta = A cos(k x) sin(omega t) e^{-2 nu k^2 t},      omega^2 = g k tanh(k H),
    phi = (A omega / k) cosh(k z) / sinh(k H) cos(k x) cos(omega t),   v = grad phi,

the bottom at z = 0, the still surface at z = H; a viscosity nu damps the amplitude at the rate
2 nu k^2 (the dissipation of the irrotational motion, free-slip walls: no boundary layers;
exact as nu k^2 / omega -> 0, the rate Antuono et al. 2011 and Colagrossi et al. 2013 test SPH
against). It is the fourth test of the authors' follow-up work (Antona et al. 2023). The run
starts from the flat surface at the mode's largest velocity (t = 0 above) with the hydrostatic
density, so no particle needs to be displaced onto a curved surface.

The Reynolds number of the wave is Re = omega / (nu k^2): the amplitude falls by exp(-4 pi /
Re) a period (22 % at Re = 50, 2.5 % at Re = 500); ``reynolds`` 0 is the inviscid wave, whose
decay is the scheme's numerical dissipation alone. Output times are t_hat = t / T, T = 2 pi /
omega the exact period.

Probes (sampled 50 times a period): ``amplitude``, the velocity field's projection on the mode
(sum V v . m / sum V m . m, m the t = 0 velocity; exact cos(omega t) e^{-2 nu k^2 t}),
``elevation``, the surface's projection on cos(k x) (top particles of each column, relative to
H, over A: exact sin(omega t) e^{-2 nu k^2 t}), and ``energy``, the wave's mechanical energy
over its initial value (the kinetic energy and the surface's potential energy (rho0 g / 2) int
eta^2 dx; exact e^{-4 nu k^2 t}). From the whole series (:meth:`StandingWave.analyse`): the
period and the decay rate by a least-squares fit of A e^{-gamma t} cos(omega t + psi) to the
amplitude, the energy's decay rate by a fit of its logarithm, and their errors against the exact
ones.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field
from pydantic.json_schema import SkipJsonSchema

from ..form import ui
from ..geometry import Tank, block
from ..particles import Box, Fluid
from ..setup import Setup
from ._water import (
    SURFACE_FIELD,
    WaterCase,
    energies,
    hydrostatic_density,
    hydrostatic_pressure,
    surface_elevation,
    surface_field,
    tank_size,
)
from .base import Description, FlowProblem, FlowView, PlotSpec

#: the side walls' height over the depth
WALL_HEIGHT = 1.3


class StandingWaveCase(WaterCase):
    """A linear standing wave of amplitude A in a tank one wavelength long, depth H. Output
    times are t_hat = t / T, T = 2 pi / omega the exact period."""

    max_output: ClassVar[float] = 100.0

    problem: Literal["standing_wave"]
    resolution: int = Field(
        ge=4,
        le=400,
        description="H / dx: particles across the depth",
        title="Resolution H/dx",
        json_schema_extra=ui("problem"),
    )
    wavelength: float = Field(
        1.0,
        ge=1e-3,
        le=1e3,
        description="lambda, the wavelength and the tank's length, m",
        title="Wavelength",
        json_schema_extra=ui("problem", unit="m"),
    )
    depth_ratio: float = Field(
        0.5,
        ge=0.05,
        le=2.0,
        description="H / lambda (0.5: k H = pi, nearly deep water; lambda / dx = resolution / "
        "depth_ratio must be a whole number)",
        title="Depth H/lambda",
        json_schema_extra=ui("problem"),
    )
    amplitude: float = Field(
        0.02,
        ge=1e-6,
        le=0.2,
        description="A / H, the wave's amplitude over the depth (small: a linear wave)",
        title="Amplitude A/H",
        json_schema_extra=ui("problem"),
    )
    reynolds: float = Field(
        0.0,
        ge=0.0,
        le=1e7,
        description="Re = omega / (nu k^2); 0: inviscid (the decay is the scheme's own)",
        title="Reynolds number",
        json_schema_extra=ui("problem"),
    )
    #: set by reynolds: not in this problem's schema, refused if given
    viscosity: SkipJsonSchema[float] = 0.0
    outputs: tuple[float, ...] = Field(
        (1.0, 2.0, 4.0),
        min_length=1,
        max_length=50,
        description="output times t_hat = t / T (periods), strictly increasing",
        title="Output times",
        json_schema_extra=ui("outputs", unit="periods"),
    )

    def case_errors(self) -> list[tuple[str, str]]:
        errs = []
        if 0.0 < self.reynolds < 1.0:
            errs.append(("reynolds", "must be 0 (inviscid) or in [1, 1e7]"))
        if self.viscosity != 0.0:
            errs.append(("viscosity", "set by reynolds here (nu = omega / (Re k^2)): leave it out"))
        cells = self.resolution / self.depth_ratio
        if abs(cells - round(cells)) > 1e-9:
            errs.append(
                ("depth_ratio", f"resolution / depth_ratio must be a whole number, got {cells:g}")
            )
        return errs

    @property
    def depth(self) -> float:
        return self.depth_ratio * self.wavelength

    @property
    def dx(self) -> float:
        return self.depth / self.resolution

    @property
    def k(self) -> float:
        return 2.0 * math.pi / self.wavelength

    @property
    def omega(self) -> float:
        """The linear dispersion relation: omega^2 = g k tanh(k H)."""
        return math.sqrt(self.gravity * self.k * math.tanh(self.k * self.depth))

    @property
    def period(self) -> float:
        return 2.0 * math.pi / self.omega

    @property
    def nu(self) -> float:
        return self.omega / (self.reynolds * self.k**2) if self.reynolds > 0.0 else 0.0

    @property
    def decay(self) -> float:
        """The amplitude's exact decay rate 2 nu k^2, 1/s."""
        return 2.0 * self.nu * self.k**2

    @property
    def A(self) -> float:
        return self.amplitude * self.depth

    def fluid(self) -> Fluid:
        return Fluid(self.c0, self.rho0, self.nu)

    def tank(self) -> Tank:
        nz = math.ceil(WALL_HEIGHT * self.resolution)
        return Tank(self.wavelength, nz * self.dx, self.dx, self.layers())


def mode_velocity(case: StandingWaveCase, x, z, t: float = 0.0):
    """The linear wave's velocity (u, w) at (x, z) and time t (seconds), viscous decay included."""
    k, H, A, om = case.k, case.depth, case.A, case.omega
    f = A * om / math.sinh(k * H) * math.cos(om * t) * math.exp(-case.decay * t)
    return -f * np.cosh(k * z) * np.sin(k * x), f * np.sinh(k * z) * np.cos(k * x)


class StandingWave(FlowProblem):
    name = "standing_wave"
    title = "Standing wave: the period and decay of a linear gravity wave in a tank"
    Case = StandingWaveCase
    resolution_key = "resolution"
    primary_error = "amplitude_rms"
    norms = {
        "rms": "amplitude_rms",
        "period": "period_error",
        "decay": "decay_rate_error",
        "energy": "energy_decay_error",
    }
    example = {"resolution": 6, "outputs": [0.0, 0.6]}
    probes = {
        "amplitude": "the velocity's projection on the mode (exact cos(omega t) e^{-2 nu k^2 t})",
        "elevation": "the surface's projection on cos(k x), over A (exact sin(omega t) "
        "e^{-2 nu k^2 t})",
        "energy": "the wave's mechanical energy over its initial value (exact e^{-4 nu k^2 t})",
    }

    def build(self, case: StandingWaveCase) -> Setup:
        tank = case.tank()
        walls = tank.walls(slip=case.slip)
        nx = round(case.wavelength / case.dx)
        xf, zf = block(0.0, 0.0, nx, case.resolution, case.dx)
        x = np.concatenate([xf, walls.x0])
        z = np.concatenate([zf, walls.z0])
        rho = hydrostatic_density(case, z, case.depth)
        vx = np.zeros(x.size)
        vz = np.zeros(x.size)
        vx[: xf.size], vz[: xf.size] = mode_velocity(case, xf, zf)
        V = np.full(x.size, case.dx * case.dx)
        return Setup(
            x,
            z,
            V,
            rho,
            vx,
            vz,
            xf.size,
            case.h,
            case.fluid(),
            walls,
            (0.0, -case.gravity),
            free_surface=True,
            h_over_dx=case.h_over_dx,
        )

    def time_scale(self, case: StandingWaveCase) -> float:
        return case.period

    def probe_interval(self, case: StandingWaveCase) -> float:
        return 0.02

    def exact(self, case: StandingWaveCase, x, z, t):
        x = np.asarray(x, dtype=np.float64)
        z = np.asarray(z, dtype=np.float64)
        u, w = mode_velocity(case, x, z, t)
        p = hydrostatic_pressure(case, z, case.depth)
        # the linear dynamic pressure -rho0 d phi / dt
        k, H, A, om = case.k, case.depth, case.A, case.omega
        pd = (
            case.rho0
            * A
            * om
            * om
            / k
            * np.cosh(k * z)
            / math.sinh(k * H)
            * np.cos(k * x)
            * math.sin(om * t)
            * math.exp(-case.decay * t)
        )
        return {"vx": u, "vz": w, "p": p + pd}

    def _initial_energy(self, case: StandingWaveCase) -> float:
        """The wave's initial energy: its kinetic energy (the surface starts flat)."""
        s = self.build(case)
        f = s.nf
        m = s.rho[:f] * s.V[:f]
        return energies(case, m, s.z[:f], s.rho[:f], s.vx[:f], s.vz[:f])["kinetic"]

    def probe(self, case: StandingWaveCase, v: FlowView) -> dict[str, float]:
        if getattr(self, "_e0", (None,))[0] != case:
            self._e0 = (case, self._initial_energy(case))
        e0 = self._e0[1]
        f = v.nf
        x, z, V = v.x[:f], v.z[:f], v.V[:f]
        rho = v.rho[:f]
        # the mode at the particles' present positions (they move by about A)
        mx, mz = mode_velocity(case, x, z)
        amp = float(np.sum(V * (v.vx[:f] * mx + v.vz[:f] * mz)) / np.sum(V * (mx * mx + mz * mz)))
        dx = case.dx
        cols = dx * (0.5 + np.arange(round(case.wavelength / dx)))
        # the top of each column of the lattice's width
        eta = surface_elevation(x, z, dx, cols, half_width=0.5 * dx) - case.depth
        c = np.cos(case.k * cols)
        elev = float(np.sum(eta * c) / np.sum(c * c)) / case.A
        # the linear wave's energy: kinetic, and potential from the surface's elevation
        # (rho0 g / 2) int eta^2 dx; the bulk's potential and compressive energy would carry
        # the settling of the particles under the surface, larger than the wave's energy
        kin = 0.5 * float(np.sum(rho * V * (v.vx[:f] ** 2 + v.vz[:f] ** 2)))
        pot = 0.5 * case.rho0 * case.gravity * float(np.nansum(eta * eta)) * dx
        return {"amplitude": amp, "elevation": elev, "energy": (kin + pot) / e0}

    def analyse(self, case: StandingWaveCase, h: dict[str, np.ndarray]) -> dict[str, float]:
        """Period and decay rate from the amplitude's series, the energy's decay rate (module
        docstring); NaN where the series is too short (under half a period) to fit."""
        from scipy.optimize import curve_fit

        t = np.asarray(h["time"])
        a = np.asarray(h["amplitude"])
        out = {
            k: math.nan
            for k in (
                "amplitude_rms",
                "period",
                "period_error",
                "decay_rate",
                "decay_rate_error",
                "damping_ratio",
                "energy_decay_rate",
                "energy_decay_error",
            )
        }
        om, T = case.omega, case.period
        ok = np.isfinite(a)
        t, a, en = t[ok], a[ok], np.asarray(h["energy"])[ok]
        exact_a = np.cos(om * t) * np.exp(-case.decay * t)
        out["amplitude_rms"] = float(np.sqrt(np.mean((a - exact_a) ** 2))) if t.size else math.nan
        if t.size < 10 or t[-1] < 0.5 * T:
            return out

        def model(t, A, g, w, psi):
            return A * np.exp(-g * t) * np.cos(w * t + psi)

        try:
            p, _ = curve_fit(model, t, a, p0=(1.0, case.decay, om, 0.0), maxfev=20000)
        except (RuntimeError, ValueError):
            return out
        w_fit, g_fit = abs(p[2]), p[1]
        out["period"] = 2.0 * math.pi / w_fit
        out["period_error"] = out["period"] / T - 1.0
        out["decay_rate"] = g_fit
        # the decay over the frequency: the numerical damping ratio of an inviscid run
        out["damping_ratio"] = g_fit / om
        exact = case.decay
        out["decay_rate_error"] = (g_fit - exact) / exact if exact > 0.0 else g_fit / om
        pos = en > 0.0
        if pos.sum() >= 10:
            slope = np.polyfit(t[pos], np.log(en[pos]), 1)[0]
            out["energy_decay_rate"] = -slope
            ex = 2.0 * exact
            out["energy_decay_error"] = (-slope - ex) / ex if ex > 0.0 else -slope / om
        return out

    def diagnostics(self, case: StandingWaveCase, v: FlowView):
        f = v.nf
        scale = case.rho0 * case.gravity * case.depth
        p_all = case.c0**2 * (v.rho - case.rho0)
        ex = self.exact(case, v.x[:f], v.z[:f], v.t)
        n = v.particles.n
        err = np.full(n, np.nan)
        err[:f] = (p_all[:f] - ex["p"]) / scale
        obs = self.probe(case, v)
        obs["amplitude_exact"] = math.cos(case.omega * v.t) * math.exp(-case.decay * v.t)
        walls = case.tank().walls(slip=case.slip)
        obs["penetration"] = walls.penetration(v.x[:f], v.z[:f]) / case.dx
        return {
            "p_hat": p_all / scale,
            "p_error": err,
            "free_surface": surface_field(v, case.dx),
        }, obs

    def describe(self, case: StandingWaveCase) -> Description:
        tank = case.tank()
        d = tank.layers * case.dx
        return Description(
            problem=self.name,
            title=self.title,
            box=Box(),
            extent=(-d, -d, case.wavelength + d, tank.height),
            fields={
                "p_hat": "p / (rho0 g H), fluid and walls",
                "p_error": "(p - p_linear) / (rho0 g H): against the linear wave's pressure",
                **SURFACE_FIELD,
            },
            observables={
                "amplitude": "velocity's projection on the mode",
                "amplitude_exact": "cos(omega t) e^{-2 nu k^2 t}",
                "elevation": "surface's projection on cos(k x) over A",
                "energy": "wave energy over its initial value",
                "penetration": "deepest fluid particle beyond a wall's face / dx",
                "amplitude_rms": "RMS over the run of the amplitude minus linear theory's",
                "period": "fitted period, s",
                "period_error": "period / (2 pi / omega) - 1",
                "decay_rate": "fitted amplitude decay rate, 1/s",
                "decay_rate_error": "(decay_rate - 2 nu k^2) / (2 nu k^2); inviscid: "
                "decay_rate / omega",
                "damping_ratio": "decay_rate / omega",
                "energy_decay_rate": "fitted decay rate of the wave energy, 1/s",
                "energy_decay_error": "(rate - 4 nu k^2) / (4 nu k^2); inviscid: rate / omega",
                "mass": "total mass of the fluid",
                "momentum_x": "total x momentum",
                "momentum_z": "total z momentum",
                "fallbacks": "WENO particles that fell back to the constant reconstruction",
            },
            plots=(
                PlotSpec("pressure_map", "map", "p_hat", r"$p / \rho_0 g H$", cmap="viridis"),
                PlotSpec("amplitude", "history", "amplitude", "velocity amplitude"),
                PlotSpec("elevation", "history", "elevation", r"$\eta / A$ (mode)"),
                PlotSpec("energy", "history", "energy", r"$E / E_0$"),
            ),
            length_scale=case.wavelength,
            length_label="x",
            time_label="t_hat",
            convergence_axis="resolution",
            resolution_label=r"$H/\Delta x$",
            error_label="period error",
            has_exact=True,
            reference_order=2.0,
        )

    def references(self, case: StandingWaveCase):
        t = np.linspace(0.0, max(case.outputs), 400)
        ts = t * case.period
        env = np.exp(-case.decay * ts)
        return {
            "amplitude": [("linear theory", t, np.cos(case.omega * ts) * env)],
            "elevation": [("linear theory", t, np.sin(case.omega * ts) * env)],
            "energy": [("linear theory", t, env * env)],
        }

    def size(self, case: StandingWaveCase) -> dict[str, int]:
        fluid = round(case.wavelength / case.dx) * case.resolution
        return tank_size(case, fluid, case.outputs[-1] * self.time_scale(case), case.nu)


PROBLEM = StandingWave()
