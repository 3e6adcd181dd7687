"""What a flow problem's diagnostics see of a run at an output time (:class:`FlowView`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .numerics.operators import grad_partition
from .particles import ParticleSet, support_rows


@dataclass
class FlowView:
    """The particles at an output time, as a flow problem's diagnostics see them (copies)."""

    t: float
    t_hat: float
    step: int
    particles: ParticleSet
    rho: np.ndarray
    vx: np.ndarray
    vz: np.ndarray
    totals: dict[str, float]
    scheme: str
    #: the fluid's transport velocity v0 of the latest stage (eqs. 5-6: v for Lagrangian
    #: transport, 0 for Eulerian, v plus the shifting or regularising velocity otherwise)
    w_x: np.ndarray | None = None
    w_z: np.ndarray | None = None

    @property
    def nf(self) -> int:
        return self.particles.nf

    @property
    def x(self) -> np.ndarray:
        return self.particles.x

    @property
    def z(self) -> np.ndarray:
        return self.particles.z

    @property
    def V(self) -> np.ndarray:
        return self.particles.V

    def grad_c(self) -> np.ndarray:
        """|grad C_i| of the fluid particles (eq. 24 without r0), on fresh neighbour rows."""
        p = self.particles
        return grad_partition(p.points(), support_rows(p), p.h)
