"""What a problem's ``build`` returns: the particles at t = 0, the fluid and the boundary."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .boundary import Boundary
from .numerics.kernel import H_OVER_DX
from .particles import Fluid


@dataclass
class Setup:
    """Every particle's state at t = 0 (fluid 0..nf-1 first, then the boundary's particles).

    The boundary particles' entries are overwritten by the boundary at every stage; giving
    them their initial state here keeps the arrays fully defined.
    """

    x: np.ndarray
    z: np.ndarray
    V: np.ndarray
    rho: np.ndarray
    vx: np.ndarray
    vz: np.ndarray
    nf: int
    h: float
    fluid: Fluid
    boundary: Boundary = field(default_factory=Boundary)
    #: a constant body force per unit mass (gx, gz), e.g. gravity (0, -g); none by default
    gravity: tuple[float, float] = (0.0, 0.0)
    #: whether the fluid has a free surface: the schemes then find its particles
    #: (engine.numerics.surface), at every stage where the rates use them (the transport
    #: velocity, the reconstruction: Scheme.surface_in_rates)
    free_surface: bool = False
    #: the smoothing length over the particle spacing, h / dx (the scan length of the free
    #: surface's detection is a number of spacings: engine.numerics.surface)
    h_over_dx: float = H_OVER_DX

    def __post_init__(self) -> None:
        n = np.asarray(self.x).shape[0]
        for k in ("z", "V", "rho", "vx", "vz"):
            if np.asarray(getattr(self, k)).shape != (n,):
                raise ValueError(f"Setup.{k} must have the shape of x, ({n},)")
        if len(self.gravity) != 2 or not all(np.isfinite(g) for g in self.gravity):
            raise ValueError(f"Setup.gravity must be two finite numbers, got {self.gravity}")
        if not (math.isfinite(self.h_over_dx) and self.h_over_dx > 0.0):
            raise ValueError(f"Setup.h_over_dx must be a positive number, got {self.h_over_dx}")
        if n - self.nf != self.boundary.count:
            raise ValueError(
                f"Setup has {n - self.nf} particles beyond the fluid, its boundary "
                f"{type(self.boundary).__name__} has {self.boundary.count}"
            )
