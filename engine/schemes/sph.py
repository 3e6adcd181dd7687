"""Standard weakly compressible SPH with artificial viscosity (DualSPHysics; docs/spec.md 3.1):
the scheme, a conductor.

    drho_a/dt = rho_a sum_b (m_b / rho_b) v_ab . grad_a W_ab
    dv_a/dt   = -sum_b m_b ((p_a + p_b) / (rho_a rho_b) + Pi_ab + T_ab) grad_a W_ab (+ viscous
                and body forces)

with the artificial viscosity Pi_ab and Monaghan's tensile correction T_ab; the pair passes are
:mod:`engine.numerics.layer.sph`. Masses are fixed (m = rho V at t = 0); particles move with
their velocity (v0 = v); boundary particles enter as neighbours b with the state their boundary
gives. The corrector of the symplectic scheme updates the density as rho^{n+1} = rho^n (2 - e) /
(2 + e), e = -dt (drho/dt)^{n+1/2} / rho^{n+1/2} (docs/spec.md 6).
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from ..numerics.layer.forces import add_body_force
from ..numerics.layer.sph import (
    SPHParams,
    SPHPhysics,
    SPHRates,
    SPHState,
    sph_pack,
    sph_rates_fast,
    wall_viscosity,
)
from ..numerics.physics import DensityDiffusion, NoDiffusion, viscous_dt
from ..numerics.update import axpy
from ..numerics.walls import FluidState
from .base import Scheme


@njit(cache=True, error_model="numpy")
def sph_limits(vx, vz, dvx, dvz, visc, f):
    """max |dv/dt|, max |v| and max(0, max visc) over the fluid."""
    a2 = 0.0
    v2 = 0.0
    vm = 0.0
    for k in range(f):
        a2 = max(a2, dvx[k] * dvx[k] + dvz[k] * dvz[k])
        v2 = max(v2, vx[k] * vx[k] + vz[k] * vz[k])
        vm = max(vm, visc[k])
    return math.sqrt(a2), math.sqrt(v2), vm


@njit(cache=True, error_model="numpy")
def sph_bad(rho, vx, vz, x, z, f, vlim):
    """True for a non-finite state, rho <= 0 or |v| > vlim anywhere in the fluid."""
    for k in range(f):
        if not (
            math.isfinite(rho[k])
            and math.isfinite(vx[k])
            and math.isfinite(vz[k])
            and math.isfinite(x[k])
            and math.isfinite(z[k])
        ):
            return True
        if rho[k] <= 0.0 or vx[k] * vx[k] + vz[k] * vz[k] > vlim * vlim:
            return True
    return False


@njit(cache=True, error_model="numpy")
def sph_density(rho, rho_n, drho, dt, f):
    """rho^{n+1} = rho^n (2 - e) / (2 + e), e = -dt drho^{n+1/2} / rho^{n+1/2} (in place)."""
    for k in range(f):
        e = -dt * drho[k] / rho[k]
        rho[k] = rho_n[k] * (2.0 - e) / (2.0 + e)


class SPH(Scheme):
    """Standard SPH; see the module docstring."""

    name = "sph"
    state_keys = ("rho", "vx", "vz", "mass")
    rate_keys = ("visc",)
    # its rates do not use the free surface: detected for the summary and the outputs only
    # (at every stage it would take 44 % of a dam-break step: docs/performance.md)
    surface_in_rates = False

    def __init__(self, setup, options):
        super().__init__(setup, options)
        f = self.nf
        p = self.particles
        self.rho = np.array(setup.rho, dtype=np.float64)
        self.vx = np.array(setup.vx, dtype=np.float64)
        self.vz = np.array(setup.vz, dtype=np.float64)
        self.mass = self.rho * p.V
        np.divide(self.mass, self.rho, out=p.V)
        self.D = [np.zeros(f) for _ in range(3)]  # drho, dvx, dvz
        self.visc = np.zeros(f)
        self._out = SPHRates(*self.D, self.visc)
        o = options
        self.par = SPHParams(p.h, self.fluid.c0, o.alpha, o.tensile)
        g = self.force.g if self.forced else np.zeros(p.dim)
        diffusion = (
            DensityDiffusion(o.density_diffusion, p.h, self.fluid.c0, self.fluid.rho0, g)
            if o.density_diffusion > 0.0
            else NoDiffusion()
        )
        # the fluid's rows come first and the boundary particles after them, as the fast
        # pass's diffusion expects (it leaves out the partners past the rows)
        self.physics = SPHPhysics(self.eos, self.viscosity, diffusion)
        self.T = np.empty((p.x.shape[0], 8))  # the packed table (sph_pack)
        self._ones = np.ones(f)
        self._wall_av = options.wall_av == "extrapolated"
        # (the wall rows they were found from, the fluid rows that meet a wall particle)
        self._meeting_rows: tuple[object, np.ndarray] = (None, np.empty(0, np.int64))

    @property
    def moving(self) -> bool:
        return True

    def conserved(self):
        return [self.rho, self.vx, self.vz]

    def transport(self):
        return self.vx, self.vz

    def set_boundary(self, bs):
        p = self.particles
        f = p.nf
        self.rho[f:] = bs.rho
        if self.boundary.follows_fluid:
            # solid walls: the wall's own velocity in the continuity equation and the artificial
            # viscosity, the extrapolated one in the viscous force alone (Adami et al. 2012;
            # the extrapolated velocity in every term lets the fluid through the wall at a dam
            # break's front: docs/design.md, "Walls")
            self.vx[f:] = bs.v0x
            self.vz[f:] = bs.v0z
            self._ghost = np.vstack([bs.vx, bs.vz])
        else:
            self.vx[f:] = bs.vx
            self.vz[f:] = bs.vz
        self.mass[f:] = bs.rho * bs.V
        p.V[f:] = bs.V

    def wall_fluid(self):
        return FluidState(self.rho, self.vx, self.vz, False)

    def compute_rates(self, t, rows):
        t0 = time.perf_counter()
        p = self.particles
        if self.T.shape[0] != p.x.shape[0]:
            self.T = np.empty((p.x.shape[0], 8))
        if rows.start.shape[0] - 1 != self.nf:
            # the pair pass takes the partners past the rows for the boundary's (delta-SPH
            # leaves them out): the rows must be the fluid's, all of them
            raise ValueError("standard SPH's rates need one row for each fluid particle")
        state = SPHState(self.rho, self.vx, self.vz, self.mass)
        pts = p.points()
        sph_pack(pts, state, self.eos, self.T)
        sph_rates_fast(self.T, rows, self.par, self.physics, self._out)  # with the diffusion
        av = self._wall_av
        if (self.viscous or av) and self.boundary.follows_fluid:
            # the fluid rows that hold a wall particle: those of the wall rows (the transposed
            # fluid-wall slots the wall state was extrapolated over this stage), once a build
            if self._meeting_rows[0] is not self._wrows:
                self._meeting_rows = (self._wrows, np.unique(self._wrows.idx))
            w = self._meeting_rows[1]
            wall_viscosity(
                pts, state, rows, w, self.nf, self._ghost, self.viscosity, self.par, av, self._out
            )
        if self.forced:
            _, dvx, dvz = self.D
            add_body_force(self.force, pts, self._ones, dvx, dvz)
        self.timings.rates += time.perf_counter() - t0

    def correct(self, U0, D, dt):
        f = self.nf
        drho, dvx, dvz = D
        sph_density(self.rho, U0[0], drho, dt, f)  # self.rho holds rho^{n+1/2} here
        axpy(self.vx, U0[1], dvx, dt, f)
        axpy(self.vz, U0[2], dvz, dt, f)

    def refresh(self):
        f = self.nf
        np.divide(self.mass[:f], self.rho[:f], out=self.particles.V[:f])

    def dt_cfl(self) -> float:
        _, ax, az = self.D
        amax, vmax, visc = sph_limits(self.vx, self.vz, ax, az, self.visc, self.nf)
        h = self.h
        dt_f = math.sqrt(h / amax) if amax > 0.0 else math.inf
        dt_cv = h / (max(self.fluid.c0, 10.0 * vmax) + h * visc)
        return min(self.options.cfl * min(dt_f, dt_cv), viscous_dt(self.viscosity, h))

    def bad(self) -> bool:
        p = self.particles
        return sph_bad(self.rho, self.vx, self.vz, p.x, p.z, self.nf, 10.0 * self.fluid.c0)

    def primitive(self):
        return self.rho, self.vx, self.vz

    def totals(self):
        f = self.nf
        m = self.mass[:f]
        return {
            "mass": float(m.sum()),
            "momentum_x": float((m * self.vx[:f]).sum()),
            "momentum_z": float((m * self.vz[:f]).sum()),
        }


__all__ = ["SPH"]
