"""The 2-D Taylor-Green vortex: a viscous flow with an exact solution, the test of a viscous force.

In the periodic square [0, L)^2 with k = 2 pi / L, the incompressible Navier-Stokes equations
have the decaying solution (Taylor and Green 1937)

    u = -U e^{b t} cos(k x) sin(k z),    w = U e^{b t} sin(k x) cos(k z),
    p = -rho0 U^2 e^{2 b t} (cos(2 k x) + cos(2 k z)) / 4,    b = -2 nu k^2,

nu = U L / Re the kinematic viscosity. It is the standard SPH test of a viscous term (Morris et
al. 1997; PySPH's ``pysph/examples/taylor_green.py``, whose set-up this follows: L = U = rho0 = 1,
c0 = 10 U, particles on the lattice ((i + 1/2) dx, (k + 1/2) dx)). The weakly compressible
fluid starts from the exact velocity and the density of the exact pressure, rho = rho0 + p / c0^2;
its departure from the incompressible solution is O(Ma^2), Ma = U / c0 (1 % at the default).

Output times are t_hat = U t / L. Diagnostics at each output time (those of PySPH's example,
with the same definitions, so that the two can be set side by side, and the mode's decay):

* ``v_l1`` - mean over particles of ||v| - |v_exact|| over the mean |v_exact| (PySPH's ``l1``);
* ``decay_error`` - (max |v| - U e^{bt}) / (U e^{bt}) (PySPH's ``linf``, with its sign);
* ``p_l1`` - mean |p - p_mean - p_exact| over max |p_exact| (PySPH's ``p_l1``);
* ``amplitude`` - the velocity's projection on the Taylor-Green mode over the mode's norm, A =
  sum V v . m / sum V m . m with m the t = 0 velocity field: e^{bt} exactly;
* ``decay_rate`` - -ln(A) / t, the measured decay rate of the mode, and ``decay_rate_error`` its
  relative error against 2 nu k^2 (numerical dissipation adds to the physical one);
* ``ke_ratio`` - kinetic energy over the exact one; mass and momentum totals (conserved to
  round-off in the periodic box).

The viscosity comes from ``reynolds``; the common ``viscosity`` key is refused here.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field
from pydantic.json_schema import SkipJsonSchema

from ..boundary import Periodic
from ..form import ui
from ..numerics.kernel import smoothing_length
from ..numerics.norms import rms
from ..particles import Box, Fluid
from ..setup import Setup
from ..spec import FlowCase, step_estimate
from .base import Description, FlowProblem, FlowView, PlotSpec


class TaylorGreenCase(FlowCase):
    """The 2-D Taylor-Green vortex in a periodic square: the decay of a viscous flow.

    Output times are t_hat = U t / L. The kinematic viscosity is nu = U L / reynolds.
    """

    max_output: ClassVar[float] = 100.0

    problem: Literal["taylor_green"]
    resolution: int = Field(
        ge=10,
        le=2000,
        description="L / dx: particles along each side of the periodic square",
        title="Resolution L/dx",
        json_schema_extra=ui("problem"),
    )
    #: set by reynolds (nu = U L / Re): not in this problem's schema, refused if given
    viscosity: SkipJsonSchema[float] = 0.0
    reynolds: float = Field(
        100.0,
        ge=1.0,
        le=1e6,
        description="Re = U L / nu",
        title="Reynolds number",
        json_schema_extra=ui("problem"),
    )
    outputs: tuple[float, ...] = Field(
        (0.5, 1.0),
        min_length=1,
        max_length=50,
        description="output times t_hat = U t / L, strictly increasing",
        title="Output times",
        json_schema_extra=ui("outputs", unit="t_hat"),
    )
    length: float = Field(
        1.0,
        ge=1e-3,
        le=1e3,
        description="L, the side of the square, m",
        title="Box side L",
        json_schema_extra=ui("problem", unit="m"),
    )
    speed: float = Field(
        1.0,
        ge=1e-3,
        le=1e3,
        description="U, the velocity scale, m/s",
        title="Velocity scale U",
        json_schema_extra=ui("problem", unit="m/s"),
    )
    c0: float = Field(
        10.0,
        ge=1e-3,
        le=1e4,
        description="speed of sound, m/s",
        title="Speed of sound c0",
        json_schema_extra=ui("problem", unit="m/s"),
    )
    rho0: float = Field(
        1.0,
        ge=1e-3,
        le=1e4,
        description="reference density, kg/m^2",
        title="Reference density rho0",
        json_schema_extra=ui("problem", unit="kg/m^2"),
    )

    def case_errors(self) -> list[tuple[str, str]]:
        errs = []
        if self.viscosity != 0.0:
            errs.append(("viscosity", "set by reynolds here (nu = U L / Re): leave it out"))
        if self.c0 < 2.0 * self.speed:
            hi = 2.0 * self.speed
            errs.append(("c0", f"must be at least 2 speed = {hi:g} (a weakly compressible flow)"))
        return errs

    @property
    def dx(self) -> float:
        return self.length / self.resolution

    @property
    def nu(self) -> float:
        return self.speed * self.length / self.reynolds

    @property
    def k(self) -> float:
        return 2.0 * math.pi / self.length

    @property
    def b(self) -> float:
        """The velocity's decay rate, b = -2 nu k^2 (u ~ e^{bt})."""
        return -2.0 * self.nu * self.k * self.k


def lattice(case: TaylorGreenCase) -> tuple[np.ndarray, np.ndarray]:
    """Nodes ((i + 1/2) dx, (k + 1/2) dx), i, k = 0 .. resolution - 1 (row-major)."""
    g = case.dx * (0.5 + np.arange(case.resolution))
    X, Z = np.meshgrid(g, g, indexing="ij")
    return X.ravel(), Z.ravel()


def exact_state(case: TaylorGreenCase, x, z, t: float):
    """Exact (u, w, p) at (x, z) and time t (seconds)."""
    x = np.asarray(x, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    k, U = case.k, case.speed
    f = U * math.exp(case.b * t)
    u = -f * np.cos(k * x) * np.sin(k * z)
    w = f * np.sin(k * x) * np.cos(k * z)
    p = -0.25 * case.rho0 * f * f * (np.cos(2.0 * k * x) + np.cos(2.0 * k * z))
    return u, w, p


class TaylorGreen(FlowProblem):
    name = "taylor_green"
    title = "Taylor-Green vortex: the decay of a viscous flow in a periodic box"
    Case = TaylorGreenCase
    resolution_key = "resolution"
    primary_error = "v_l2_rms"
    norms = {"rms": "v_l2_rms", "l1": "v_l1", "decay": "decay_rate_error"}
    example = {"resolution": 20, "outputs": [0.0, 0.05]}

    def build(self, case: TaylorGreenCase) -> Setup:
        x, z = lattice(case)
        u, w, p = exact_state(case, x, z, 0.0)
        rho = case.rho0 + p / case.c0**2
        V = np.full(x.size, case.dx * case.dx)
        L = case.length
        fluid = Fluid(case.c0, case.rho0, case.nu)
        h = smoothing_length(case.dx)
        return Setup(x, z, V, rho, u, w, x.size, h, fluid, Periodic(L, L, (0.0, 0.0)))

    def time_scale(self, case: TaylorGreenCase) -> float:
        return case.length / case.speed

    def exact(self, case: TaylorGreenCase, x, z, t):
        u, w, p = exact_state(case, x, z, t)
        return {"vx": u, "vz": w, "p": p, "rho": case.rho0 + p / case.c0**2}

    def diagnostics(self, case: TaylorGreenCase, v: FlowView):
        f = v.nf
        x, z, V = v.x[:f], v.z[:f], v.V[:f]
        vx, vz = v.vx[:f], v.vz[:f]
        ue, we, pe = exact_state(case, x, z, v.t)
        speed = np.hypot(vx, vz)
        speed_e = np.hypot(ue, we)
        decay = math.exp(case.b * v.t)
        u_max = case.speed * decay
        p = case.c0**2 * (v.rho[:f] - case.rho0)
        p_mean = float(np.sum(V * p) / np.sum(V))
        # the velocity's projection on the mode m = v_exact(t = 0)
        m_x, m_z, _ = exact_state(case, x, z, 0.0)
        amp = float(np.sum(V * (vx * m_x + vz * m_z)) / np.sum(V * (m_x * m_x + m_z * m_z)))
        rate = -math.log(amp) / v.t if v.t > 0.0 and amp > 0.0 else math.nan
        rate_exact = -case.b
        ke = 0.5 * np.sum(V * v.rho[:f] * speed * speed)
        ke_e = 0.5 * np.sum(V * case.rho0 * speed_e * speed_e)
        obs = {
            "v_l1": float(np.mean(np.abs(speed - speed_e)) / np.mean(speed_e)),
            "v_l2_rms": rms(np.hypot(vx - ue, vz - we) / u_max, V),
            "decay_error": float((speed.max() - u_max) / u_max),
            "p_l1": float(np.mean(np.abs(p - p_mean - pe)) / np.abs(pe).max()),
            "amplitude": amp,
            "amplitude_ratio": amp / decay,
            "decay_rate": rate,
            "decay_rate_exact": rate_exact,
            "decay_rate_error": (rate - rate_exact) / rate_exact,
            "ke_ratio": float(ke / ke_e),
        }
        n = v.particles.n
        speed_full = np.full(n, np.nan)
        speed_full[:f] = speed / u_max
        err = np.full(n, np.nan)
        err[:f] = (speed - speed_e) / u_max
        return {"speed": speed_full, "speed_error": err}, obs

    def describe(self, case: TaylorGreenCase) -> Description:
        L = case.length
        return Description(
            problem=self.name,
            title=self.title,
            box=Box(L, L, (0.0, 0.0)),
            extent=(0.0, 0.0, L, L),
            fields={
                "speed": "|v| / (U e^{bt}), the speed over the exact maximum",
                "speed_error": "(|v| - |v_exact|) / (U e^{bt})",
            },
            observables={
                "v_l1": "mean | |v| - |v_exact| | over mean |v_exact| (PySPH's l1)",
                "v_l2_rms": "RMS of |v - v_exact| over U e^{bt} (volume-weighted)",
                "decay_error": "(max |v| - U e^{bt}) / (U e^{bt}) (PySPH's linf)",
                "p_l1": "mean |p - p_mean - p_exact| over max |p_exact| (PySPH's p_l1)",
                "amplitude": "the velocity's projection on the mode (exact: e^{bt})",
                "amplitude_ratio": "amplitude over e^{bt}",
                "decay_rate": "-ln(amplitude) / t, 1/s",
                "decay_rate_exact": "2 nu k^2, 1/s",
                "decay_rate_error": "(decay_rate - 2 nu k^2) / (2 nu k^2)",
                "ke_ratio": "kinetic energy over the exact one",
                "mass": "total mass",
                "momentum_x": "total x momentum",
                "momentum_z": "total z momentum",
                "fallbacks": "WENO particles that fell back to the constant reconstruction",
            },
            plots=(
                PlotSpec("speed_map", "map", "speed", r"$|v| / U e^{bt}$", cmap="viridis"),
                PlotSpec(
                    "error_map",
                    "map",
                    "speed_error",
                    r"$|v|$ error $/ U e^{bt}$",
                    cmap="coolwarm",
                    symmetric=True,
                ),
            ),
            length_scale=case.length,
            length_label="x",
            time_label="t_hat",
            convergence_axis="resolution",
            resolution_label=r"$L/\Delta x$",
            error_label=r"RMS error of $v$ / $U e^{bt}$",
            has_exact=True,
            reference_order=2.0,
        )

    def size(self, case: TaylorGreenCase) -> dict[str, int]:
        n = case.resolution
        h = smoothing_length(case.dx)
        t_end = case.outputs[-1] * self.time_scale(case)
        # the acoustic step (|v| <= U << c0) or the viscous one, 0.125 h^2 / nu
        dt = min(case.cfl * h / max(case.c0, 10.0 * case.speed), 0.125 * h * h / case.nu)
        return {"particles": n * n, "fluid": n * n, "steps": step_estimate(t_end, dt)}


PROBLEM = TaylorGreen()
