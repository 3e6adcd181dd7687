"""The particle set a scheme advances, its periodic box, and its neighbour rows (Verlet skin).

Particles are a structure of arrays: fluid particles 0..nf-1 first, then boundary particles
nf..n-1 (whose positions and states the problem's :mod:`boundary <engine.boundary>` fills at
every stage). Only fluid particles own a neighbour row; boundary particles appear as neighbours.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .numerics.containers import Points, Rows
from .numerics.neighbours import Neighbours, build_neighbours, max_displacement, wrap_into
from .numerics.physics import LinearEOS
from .numerics.surface import Surface, detect_surface, new_surface

#: default Verlet skin in units of h (the case key ``verlet_skin``; docs/design.md: 0.1 h costs
#: ~10 % more pair visits and saves most rebuilds; docs/performance.md measures others)
SKIN = 0.1


@dataclass(frozen=True)
class Box:
    """The simulation box: periodic lengths (0 for an open direction) and the lower corner."""

    Lx: float = 0.0
    Lz: float = 0.0
    origin: tuple[float, float] = (0.0, 0.0)

    @property
    def lengths(self) -> tuple[float, float]:
        return (float(self.Lx), float(self.Lz))

    @property
    def periods(self) -> np.ndarray:
        """The periodic lengths as the compiled loops take them (:class:`~engine.numerics.
        containers.Rows`' L: a float64 array, one entry a dimension)."""
        return np.array(self.lengths, dtype=np.float64)

    @property
    def periodic(self) -> bool:
        return self.Lx > 0.0 or self.Lz > 0.0

    def wrap(self, x: np.ndarray, z: np.ndarray) -> None:
        """Move positions into the box in its periodic directions (in place)."""
        for arr, L, o in ((x, self.Lx, self.origin[0]), (z, self.Lz, self.origin[1])):
            if L > 0.0:
                wrap_into(arr, float(L), float(o))


@dataclass(frozen=True)
class Fluid:
    """The weakly compressible fluid: p = c0^2 (rho - rho0), eq. (7), and its kinematic
    viscosity nu (0: inviscid)."""

    c0: float
    rho0: float
    nu: float = 0.0

    def pressure(self, rho: np.ndarray) -> np.ndarray:
        return self.c0 * self.c0 * (np.asarray(rho) - self.rho0)

    def eos(self) -> LinearEOS:
        """The equation of state as the compiled loops take it."""
        return LinearEOS(float(self.c0), float(self.rho0))


class ParticleSet:
    """Positions and volumes of all particles (fluid first), smoothing length and box."""

    def __init__(self, x, z, V, nf: int, h: float, box: Box):
        x = np.asarray(x, dtype=np.float64)
        self.n = x.size
        z = np.asarray(z, dtype=np.float64)
        self.V = np.array(V, dtype=np.float64)
        if x.shape != (self.n,) or z.shape != (self.n,) or self.V.shape != (self.n,):
            raise ValueError("x, z and V must have the same length")
        #: positions (dim, n), a C-contiguous row a coordinate; x and z are views of its rows
        self.r = np.empty((2, self.n))
        self.r[0] = x
        self.r[1] = z
        if not 0 <= nf <= self.n:
            raise ValueError(f"nf must be in [0, {self.n}], got {nf}")
        if not h > 0.0:
            raise ValueError(f"h must be > 0, got {h}")
        self.nf = int(nf)
        self.h = float(h)
        self.box = box

    @property
    def x(self) -> np.ndarray:
        return self.r[0]

    @property
    def z(self) -> np.ndarray:
        return self.r[1]

    @property
    def dim(self) -> int:
        return self.r.shape[0]

    @property
    def kind(self) -> np.ndarray:
        """0 for fluid, 1 for boundary particles."""
        k = np.zeros(self.n, np.int8)
        k[self.nf :] = 1
        return k

    def points(self) -> Points:
        return Points(self.r, self.V)


class NeighbourLists:
    """The fluid particles' neighbour rows at (radius + skin), rebuilt only when needed.

    A Verlet skin: the lists hold every pair within radius + skin at build time, so they hold
    every pair within the radius for as long as no particle has moved more than skin / 2. The
    compiled loops apply the exact criteria (|r_ij| <= 2h for the kernel and the central
    stencil, <= 4h for the lateral ones), so the pairs used are exactly those of a list rebuilt
    at every stage; only the summation order can differ (round-off). Particles that never move
    get no skin and one build.

    ``version`` counts builds: data tied to the rows' slots (the boundary's face states) is
    rebuilt when it changes.
    """

    def __init__(
        self, particles: ParticleSet, radius_factor: float, moving: bool, skin: float = SKIN
    ):
        self.p = particles
        self.radius_factor = float(radius_factor)
        self.moving = bool(moving)
        self.skin = float(skin) * particles.h if moving else 0.0
        self.nb: Neighbours | None = None
        self.version = 0
        self.seconds = 0.0
        self._xref = self._zref = None

    @property
    def radius(self) -> float:
        return self.radius_factor * self.p.h + self.skin

    @property
    def inner(self) -> float:
        return 2.0 * self.p.h + self.skin

    def rows(self, force: bool = False) -> Rows:
        p = self.p
        rebuild = self.nb is None or force
        if not rebuild and self.moving:
            t0 = time.perf_counter()
            if p.box.periodic:
                p.box.wrap(p.x, p.z)
            moved = max_displacement(p.x, p.z, self._xref, self._zref, *p.box.lengths)
            rebuild = 2.0 * moved > self.skin
            self.seconds += time.perf_counter() - t0
        if rebuild:
            t0 = time.perf_counter()
            if p.box.periodic:
                p.box.wrap(p.x, p.z)
            self.nb = build_neighbours(
                p.x,
                p.z,
                self.radius,
                inner=self.inner,
                nquery=p.nf,
                box=p.box.lengths,
                origin=p.box.origin,
            )
            self._xref = p.x.copy()
            self._zref = p.z.copy()
            self.version += 1
            self.seconds += time.perf_counter() - t0
        return self.current()

    def current(self) -> Rows:
        """The rows as last built (no check)."""
        nb = self.nb
        return Rows(nb.start, nb.idx, nb.ninner, self.p.box.periods)

    @property
    def mean_neighbours(self) -> float:
        if self.nb is None or self.nb.nquery == 0:
            return 0.0
        return float(np.mean(np.diff(self.nb.start)))


def support_rows(particles: ParticleSet) -> Rows:
    """Fresh rows at the kernel support 2h (for diagnostics: never the scheme's own list)."""
    p = particles
    nb = build_neighbours(p.x, p.z, 2.0 * p.h, nquery=p.nf, box=p.box.lengths, origin=p.box.origin)
    return Rows(nb.start, nb.idx, nb.ninner, p.box.periods)


def surface_now(particles: ParticleSet, scan: float) -> Surface:
    """The fluid's free surface as the particles stand (engine.numerics.surface, scan length
    ``scan``), on fresh rows of the support: for diagnostics, leaving a scheme's own lists (their
    rebuilds, their slot order) as its run has them."""
    out = new_surface(particles.nf)
    detect_surface(particles.points(), support_rows(particles), particles.h, scan, out)
    return out


def lattice_count(n: int) -> int:
    """Number of integer lattice nodes with i^2 + k^2 <= n^2."""
    i = np.arange(-n, n + 1)
    I2 = i[:, None] ** 2 + i[None, :] ** 2
    return int(np.count_nonzero(I2 <= n * n))


__all__ = ["Box", "Fluid", "NeighbourLists", "ParticleSet", "SKIN", "lattice_count", "support_rows"]
