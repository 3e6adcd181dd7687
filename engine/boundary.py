"""Boundary kinds: what surrounds the fluid, given to the schemes as data.

A problem returns one of these from its ``build`` (:mod:`engine.problems`); the schemes ask it,
at every stage's time t, for

* the positions of the boundary particles (``positions``), if they move;
* their state (``state``): volume, density, velocity and transport velocity;
* the states on the boundary side of fluid-boundary faces (``face_states``), i.e. at the
  midpoints of the pairs (i fluid, j boundary), which the reconstructing RSPH schemes use as
  Q_R where particle j has no reconstruction of its own (docs/spec.md 2).

The problem supplies plain NumPy functions; nothing here, and nothing in the numerics, imports a
problem, and no problem touches a scheme's arrays.

Kinds:

* :class:`Periodic` - a periodic box, no boundary particles;
* :class:`FixedDummies` - dummy particles at fixed positions (v0 = 0) whose state a function
  of (x, z, t) gives, e.g. an exact solution;
* :class:`MovingDummies` - dummies carried along given trajectories (path lines of the flow), with
  the state's velocity as their transport velocity;
* :class:`Open` - nothing (free surface-less open space: the fluid alone).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .particles import Box

#: (x, z, t) -> (rho, vx, vz), vectorised over x and z
StateFunction = Callable[[np.ndarray, np.ndarray, float], tuple[np.ndarray, np.ndarray, np.ndarray]]
#: (x0, z0, t) -> (x, z): where the particles that started at (x0, z0) are at time t
Trajectory = Callable[[np.ndarray, np.ndarray, float], tuple[np.ndarray, np.ndarray]]


@dataclass
class BoundaryState:
    """The state of the boundary particles at one time (arrays of the boundary count)."""

    V: np.ndarray
    rho: np.ndarray
    vx: np.ndarray
    vz: np.ndarray
    v0x: np.ndarray
    v0z: np.ndarray


class Boundary:
    """Base kind: no boundary particles, an open box. Subclasses override what they provide."""

    #: number of boundary particles
    count: int = 0
    #: whether their positions change with time
    moving: bool = False

    def __init__(self, box: Box | None = None):
        self.box = box or Box()

    @property
    def has_faces(self) -> bool:
        """Whether :meth:`face_states` can be asked (boundary particles exist)."""
        return self.count > 0

    def initial_positions(self) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(0), np.zeros(0)

    def positions(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Boundary positions at time t."""
        return self.initial_positions()

    def state(self, t: float, x: np.ndarray, z: np.ndarray) -> BoundaryState:
        """Boundary state at time t, the particles standing at (x, z)."""
        e = np.zeros(0)
        return BoundaryState(e, e, e, e, e, e)

    def face_states(
        self, t: float, x: np.ndarray, z: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rho, vx, vz) on the boundary side of faces at the points (x, z) at time t."""
        raise NotImplementedError(f"{type(self).__name__} has no boundary particles")


class Open(Boundary):
    """No boundary: the fluid particles alone, in open space."""


class Periodic(Boundary):
    """A periodic box [origin, origin + L) in each periodic direction, no boundary particles."""

    def __init__(self, Lx: float, Lz: float, origin: tuple[float, float] = (0.0, 0.0)):
        if not (Lx >= 0.0 and Lz >= 0.0 and (Lx > 0.0 or Lz > 0.0)):
            raise ValueError(f"periodic lengths must be >= 0 and not both 0, got {Lx}, {Lz}")
        super().__init__(Box(float(Lx), float(Lz), (float(origin[0]), float(origin[1]))))


class FixedDummies(Boundary):
    """Dummy particles at fixed positions; their state is ``state(x, z, t)``, v0 = 0.

    Parameters
    ----------
    x, z, V : (nb,) positions and (fixed) volumes of the dummies.
    state : the state function, e.g. the problem's exact solution.
    box : periodic directions, if any (dummies may close the others).
    """

    def __init__(self, x, z, V, state: StateFunction, box: Box | None = None):
        super().__init__(box)
        self.x0 = np.array(x, dtype=np.float64)
        self.z0 = np.array(z, dtype=np.float64)
        self.V = np.array(V, dtype=np.float64)
        self.count = self.x0.size
        if self.z0.shape != (self.count,) or self.V.shape != (self.count,):
            raise ValueError("x, z and V of the dummies must have the same length")
        self.state_function = state
        self._t: float | None = None
        self._state: BoundaryState | None = None

    def initial_positions(self) -> tuple[np.ndarray, np.ndarray]:
        return self.x0, self.z0

    def _velocity0(self, vx: np.ndarray, vz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros_like(vx), np.zeros_like(vz)

    def state(self, t: float, x: np.ndarray, z: np.ndarray) -> BoundaryState:
        # cached per time: both stages of a step and the diagnostics ask more than once
        if self._t != t or self._state is None:
            rho, vx, vz = (np.asarray(a, dtype=np.float64) for a in self.state_function(x, z, t))
            v0x, v0z = self._velocity0(vx, vz)
            self._state = BoundaryState(self.V, rho, vx, vz, v0x, v0z)
            self._t = t
        return self._state

    def face_states(self, t, x, z):
        return self.state_function(x, z, t)


class MovingDummies(FixedDummies):
    """Dummies on trajectories ``trajectory(x0, z0, t)``; v0 is the state's velocity.

    The trajectories must be the flow's path lines (the dummies move with the fluid), so that
    their transport velocity, the state's velocity, is their actual velocity: then no spurious
    volume change appears at the fluid's edge (docs/spec.md 2).
    """

    moving = True

    def __init__(self, x0, z0, V, state: StateFunction, trajectory: Trajectory, box=None):
        super().__init__(x0, z0, V, state, box)
        self.trajectory = trajectory
        self._pt: float | None = None
        self._pos: tuple[np.ndarray, np.ndarray] | None = None

    def positions(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        if self._pt != t or self._pos is None:
            self._pos = self.trajectory(self.x0, self.z0, t)
            self._pt = t
            self._t = None  # the state follows the positions
        return self._pos

    def _velocity0(self, vx, vz):
        return vx, vz
