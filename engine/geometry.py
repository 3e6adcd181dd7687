"""Particle lattices of containers: blocks of fluid and the solid walls of a rectangular tank.

Every problem with walls builds them here, so that the layers, their normals and the planes of
the no-penetration check follow one rule. Particles sit on the lattice ((i + 1/2) dx, (k + 1/2)
dx) of the tank's frame, the tank's inner corner at the origin: the fluid fills cells, the walls
the cells beyond x = 0, x = width and z = 0 (and z = height with a lid).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .boundary import Plane, SolidWalls


def wall_layers(support: float, dx: float) -> int:
    """Layers of wall particles that fill ``support`` (the scheme's rows' radius, in length):
    a fluid particle at the wall then has its whole stencil filled, fluid or wall."""
    return max(1, math.ceil(support / dx - 1e-9))


def block(x0: float, z0: float, nx: int, nz: int, dx: float) -> tuple[np.ndarray, np.ndarray]:
    """Cell centres of an nx-by-nz block of cells of side dx whose lower corner is (x0, z0)."""
    X, Z = np.meshgrid(
        x0 + dx * (0.5 + np.arange(nx)), z0 + dx * (0.5 + np.arange(nz)), indexing="ij"
    )
    return X.ravel(), Z.ravel()


@dataclass(frozen=True)
class Tank:
    """A rectangular tank [0, width] x [0, height] (inner faces), its walls ``layers`` cells
    thick on the left, the right and the bottom (and the top with ``lid``)."""

    width: float
    height: float
    dx: float
    layers: int
    lid: bool = False

    @property
    def cells(self) -> tuple[int, int]:
        """Cells across the inner width and height (both must be whole numbers of dx)."""
        return round(self.width / self.dx), round(self.height / self.dx)

    def check(self) -> None:
        nx, nz = self.cells
        for name, v, n in (("width", self.width, nx), ("height", self.height, nz)):
            if n < 1 or abs(n * self.dx - v) > 1e-9 * max(1.0, v):
                raise ValueError(
                    f"tank {name} {v:g} is not a whole number of cells dx = {self.dx:g}"
                )

    def particles(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (x, z) and unit normals (2, nb) into the fluid of the wall particles.

        A particle beside one wall has that wall's normal; one in a corner region (beyond two
        walls) the direction from it to the corner, so that mirroring in its normal maps it
        onto the fluid's side of both walls."""
        self.check()
        nx, nz = self.cells
        L = self.layers
        dx = self.dx
        top = nz + (L if self.lid else 0)
        i = np.arange(-L, nx + L)
        k = np.arange(-L, top)
        I, K = np.meshgrid(i, k, indexing="ij")
        I = I.ravel()
        K = K.ravel()
        inside = (I >= 0) & (I < nx) & (K >= 0) & (K < nz)
        I = I[~inside]
        K = K[~inside]
        x = dx * (0.5 + I)
        z = dx * (0.5 + K)
        # distances beyond each wall (0 on the fluid's side)
        bx = np.where(x < 0.0, -x, np.where(x > self.width, x - self.width, 0.0))
        bz = np.where(z < 0.0, -z, np.where(z > self.height, z - self.height, 0.0))
        sx = np.where(x < 0.0, 1.0, -1.0)  # the normal's sign along x where beyond a side wall
        sz = np.where(z < 0.0, 1.0, -1.0)
        r = np.hypot(bx, bz)
        n = np.vstack([sx * bx / r, sz * bz / r])
        return x, z, n

    def planes(self) -> tuple[Plane, ...]:
        """The half-planes of the inner faces (the fluid's region is their intersection)."""
        out = [Plane((0.0, 0.0), (1.0, 0.0)), Plane((self.width, 0.0), (-1.0, 0.0))]
        out.append(Plane((0.0, 0.0), (0.0, 1.0)))
        if self.lid:
            out.append(Plane((0.0, self.height), (0.0, -1.0)))
        return tuple(out)

    def walls(self, slip: str = "free", motion=None) -> SolidWalls:
        x, z, n = self.particles()
        V = np.full(x.size, self.dx * self.dx)
        return SolidWalls(x, z, V, n, slip=slip, planes=self.planes(), motion=motion)


__all__ = ["Tank", "block", "wall_layers"]
