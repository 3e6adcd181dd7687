"""The interface every scheme offers the integrator, and the machinery they share.

A scheme owns its state on a :class:`~engine.particles.ParticleSet` (fluid particles first,
boundary particles after) and offers the time integrator (:mod:`engine.integrator`)

* ``conserved()`` - the arrays U the integrator advances (their first nf entries);
* ``rates(t, stage)`` - D(U) at time t (it places the boundary, refreshes the neighbour rows
  and calls the scheme's own ``compute_rates``); ``stage`` is "predictor" or "corrector" when
  the integrator asks, None for an evaluation outside a step;
* ``transport()`` - the transport velocity v0 with which positions move, dr/dt = v0;
* ``dt_cfl()`` - the scheme's time-step limit from the latest rates (docs/spec.md 6);
* ``correct(U0, D, dt)`` - the corrector's update (default U = U0 + dt D) and ``refresh()``,
  which recomputes derived quantities afterwards;
* ``bad()`` - whether the fluid state is non-finite or exploding.

For diagnostics a scheme gives ``primitive()`` (rho, vx, vz of every particle) and ``totals()``
(mass and momentum of the fluid); for checkpoints ``state_arrays()`` and ``restore(arrays)``
(its ``state_keys`` arrays with positions and volumes: engine.checkpoint).
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

import numba
import numpy as np

from ..boundary import BoundaryState
from ..numerics.physics import SLIP_RULES, Gravity, NoForce
from ..numerics.surface import SCAN_SPACINGS, detect_surface, new_surface
from ..numerics.update import axpy
from ..numerics.walls import FluidState, WallRows, WallState, adami_states, wall_rows
from ..particles import NeighbourLists, ParticleSet, surface_now
from .options import riemann_solver, viscosity

if TYPE_CHECKING:
    from ..boundary import Boundary
    from ..numerics.containers import Rows
    from ..setup import Setup
    from .options import SchemeOptions


class BlowUp(RuntimeError):
    """Non-finite or exploding state; the message names the step and time."""


@dataclass
class Timings:
    """Wall time per phase of the stages, in seconds."""

    reconstruction: float = 0.0
    rates: float = 0.0
    update: float = 0.0
    boundary: float = 0.0
    stages: int = 0
    extra: dict = field(default_factory=dict)


def put_state(arrays: dict[str, np.ndarray], targets: dict[str, np.ndarray]) -> None:
    """Copy each saved array into its target of the same name, refusing another shape."""
    for k, target in targets.items():
        a = np.asarray(arrays[k], dtype=np.float64)
        if a.shape != target.shape:
            raise ValueError(f"saved {k} has shape {a.shape}, the scheme's {target.shape}")
        target[...] = a


class Scheme(ABC):
    """Shared state and the template of a stage; see the module docstring."""

    name: ClassVar[str]

    def __init__(self, setup: Setup, options: SchemeOptions):
        self.options = options
        self.fluid = setup.fluid
        self.boundary: Boundary = setup.boundary
        # the physics as values (engine.numerics.physics), once per run: the equation of
        # state, the viscosity, the body force and (RSPH) the Riemann solver
        self.eos = setup.fluid.eos()
        nu = float(setup.fluid.nu)
        self.viscous = nu > 0.0
        self.viscosity = viscosity(options, nu)
        g = tuple(float(c) for c in setup.gravity)
        self.forced = any(c != 0.0 for c in g)
        self.force = Gravity(np.array(g)) if self.forced else NoForce()
        self.riemann = riemann_solver(options)
        self.particles = ParticleSet(
            setup.x, setup.z, setup.V, setup.nf, setup.h, setup.boundary.box
        )
        n, nf = self.particles.n, self.particles.nf
        if n - nf != self.boundary.count:
            raise ValueError(
                f"{n - nf} particles beyond the fluid but the boundary has {self.boundary.count}"
            )
        self.lists = NeighbourLists(
            self.particles, self.radius_factor, self.moving, options.verlet_skin
        )
        if self.boundary.follows_fluid:
            b = self.boundary
            self._slip = SLIP_RULES[b.slip]()
            self._walls = WallState(*(np.zeros(b.count) for _ in range(4)))
            self._wall_rows_version = -1
            self._wrows = None
            # the wall pass's support: the rows' radius, so that every wall particle that is a
            # member of a fluid particle's stencil has a state (engine.numerics.walls)
            self._hw = 0.5 * self.radius_factor * setup.h
        #: the free surface's particles and normals (None without one): of the latest stage if
        #: the rates use them (:attr:`surface_in_rates`), else of the latest summary
        self.surface = new_surface(nf) if setup.free_surface else None
        self._scan = SCAN_SPACINGS * setup.h / setup.h_over_dx  # the scan length, 1.33 dx
        self.surface_count = 0  # surface particles summed over the stages that detect them
        self.timings = Timings()
        self.fallbacks = 0
        self.nchunk = max(1, 8 * numba.get_num_threads())
        self._synced: float | None = None
        self.stage_name: str | None = None  # the stage of the latest rates (rates())

    # ---- what a scheme declares ---------------------------------------------------------
    @property
    def moving(self) -> bool:
        """Whether the particles move (neighbour rows then carry a Verlet skin)."""
        return self.options.moving

    @property
    def radius_factor(self) -> float:
        """Neighbour radius in units of h."""
        return 2.0

    @property
    def nf(self) -> int:
        return self.particles.nf

    @property
    def h(self) -> float:
        return self.particles.h

    @abstractmethod
    def conserved(self) -> list[np.ndarray]: ...

    @abstractmethod
    def transport(self) -> tuple[np.ndarray, np.ndarray]: ...

    @abstractmethod
    def set_boundary(self, bs: BoundaryState) -> None:
        """Copy a boundary state into the scheme's arrays of particles nf..n-1."""

    @abstractmethod
    def wall_fluid(self) -> FluidState:
        """The fluid's current primitive state as the wall pass reads it (every particle's
        rows; only the fluid's are read)."""

    @abstractmethod
    def compute_rates(self, t: float, rows: Rows) -> None:
        """D(U) at time t into the arrays returned by :meth:`rates`."""

    @abstractmethod
    def dt_cfl(self) -> float: ...

    @abstractmethod
    def refresh(self) -> None: ...

    @abstractmethod
    def bad(self) -> bool: ...

    @abstractmethod
    def primitive(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    @abstractmethod
    def totals(self) -> dict[str, float]: ...

    #: the scheme's own arrays that, with positions and volumes, make its state between steps
    #: (everything else is recomputed from them at the next stage): see :meth:`state_arrays`
    state_keys: ClassVar[tuple[str, ...]] = ()
    #: arrays an evaluation of the rates fills besides D that a step reads (dt_cfl): kept with D
    #: by the one-evaluation integrator (engine.integrator, "pec")
    rate_keys: ClassVar[tuple[str, ...]] = ()
    #: counters summed over the run that its results report (saved with the state)
    counter_keys: ClassVar[tuple[str, ...]] = ("fallbacks", "surface_count")
    #: whether the rates use the free surface (the transport velocity, the reconstruction's
    #: fallbacks): if so it is detected at every stage, otherwise only for the summary and the
    #: snapshots (a scheme sets it from its options)
    surface_in_rates: bool = True

    # ---- shared -------------------------------------------------------------------------
    D: list[np.ndarray]

    def rate_arrays(self) -> list[np.ndarray]:
        """D and the ``rate_keys`` arrays: what one evaluation of the rates leaves for a step."""
        return [*self.D, *(getattr(self, k) for k in self.rate_keys)]

    def state_arrays(self) -> dict[str, np.ndarray]:
        """Copies of the state between two steps (engine.checkpoint): positions and volumes of
        every particle and the scheme's ``state_keys`` arrays."""
        p = self.particles
        out = {"x": p.x, "z": p.z, "V": p.V}
        out.update({k: getattr(self, k) for k in self.state_keys})
        out.update({f"count.{k}": np.array([getattr(self, k)]) for k in self.counter_keys})
        return {k: np.array(v, dtype=np.float64, copy=True) for k, v in out.items()}

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        """Put the state of :meth:`state_arrays` back (after the neighbour lists: see
        engine.checkpoint), then recompute what derives from it."""
        p = self.particles
        targets = {"x": p.x, "z": p.z, "V": p.V}
        targets.update({k: getattr(self, k) for k in self.state_keys})
        missing = set(targets) - set(arrays)
        if missing:
            raise ValueError(f"the saved state lacks {', '.join(sorted(missing))}")
        put_state(arrays, targets)
        for k in self.counter_keys:
            if f"count.{k}" in arrays:
                setattr(self, k, int(np.asarray(arrays[f"count.{k}"])[0]))
        self._synced = None  # the boundary is placed again at the next stage
        self.refresh()

    def sync(self, t: float) -> None:
        """Boundary particles' positions and states at time t (before rates or diagnostics)."""
        b = self.boundary
        if b.count == 0:
            return
        t0 = time.perf_counter()
        p = self.particles
        f = p.nf
        if b.moving or self._synced is None:
            x, z = b.positions(t)
            p.x[f:] = x
            p.z[f:] = z
        if b.follows_fluid:
            self.set_boundary(self.wall_state(t))
        else:
            self.set_boundary(b.state(t, p.x[f:], p.z[f:]))
        self._synced = t
        self.timings.boundary += time.perf_counter() - t0

    def wall_state(self, t: float) -> BoundaryState:
        """The solid walls' state at time t from the fluid's now (engine.numerics.walls)."""
        b = self.boundary
        self.refresh()  # the fluid's primitive state from its conserved one
        rows = self.lists.rows()
        if self._wall_rows_version != self.lists.version:
            self._wrows = WallRows(*wall_rows(rows.start, rows.idx, self.nf, b.count))
            self._wall_rows_version = self.lists.version
        kin = b.kinematics(t)
        out = self._walls
        adami_states(
            self.particles.points(),
            self._wrows,
            rows.L,
            self._hw,
            self.wall_fluid(),
            self.eos,
            self.force,
            self._slip,
            kin,
            out,
        )
        return BoundaryState(b.V, out.rho, out.vx, out.vz, kin.v[0], kin.v[1])

    def rates(self, t: float, stage: str | None = None) -> list[np.ndarray]:
        """D(U) at time t: boundary placed, neighbour rows refreshed, then the scheme's rates.
        ``stage`` ("predictor", "corrector" or None) is kept in :attr:`stage_name` for
        compute_rates."""
        self.stage_name = stage
        self.sync(t)
        rows = self.lists.rows()
        if self.surface is not None and self.surface_in_rates:
            detect_surface(self.particles.points(), rows, self.h, self._scan, self.surface)
            self.surface_count += int(self.surface.flag.sum())
        self.compute_rates(t, rows)
        self.timings.stages += 1
        return self.D

    def correct(self, U0: list[np.ndarray], D: list[np.ndarray], dt: float) -> None:
        """The corrector U^{n+1} = U^n + dt D(U^{n+1/2}) (a scheme may differ, e.g. SPH's rho)."""
        f = self.nf
        for u, u0, d in zip(self.conserved(), U0, D, strict=True):
            axpy(u, u0, d, dt, f)

    def stats(self) -> dict[str, float]:
        """Scheme-specific counts for the run's summary: the share of fluid particles on the
        free surface, where there is one: its mean over the stages where the rates use it
        (:attr:`surface_in_rates`), otherwise the share now, detected once."""
        if self.surface is None:
            return {}
        if not self.surface_in_rates:
            self.surface = surface_now(self.particles, self._scan)
            return {"surface_fraction": int(self.surface.flag.sum()) / max(self.nf, 1)}
        stages = max(self.timings.stages, 1)
        return {"surface_fraction": self.surface_count / (stages * max(self.nf, 1))}

    def timing_dict(self) -> dict[str, float]:
        tm = self.timings
        d = {
            "neighbours": self.lists.seconds,
            "reconstruction": tm.reconstruction,
            "rates": tm.rates,
            "update": tm.update,
            "boundary": tm.boundary,
        }
        d.update(tm.extra)
        return d
