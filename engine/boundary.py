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
* :class:`SolidWalls` - layers of wall particles whose state follows the fluid at every stage
  (Adami, Hu and Adams 2012: :mod:`engine.numerics.walls`), free-slip or no-slip, fixed or in
  rigid motion; the schemes compute their state (``follows_fluid``), the boundary gives their
  geometry and kinematics;
* :class:`Open` - nothing (open space: the fluid alone, every surface free).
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
    #: whether their state follows the fluid's (solid walls: the scheme computes it each stage)
    follows_fluid: bool = False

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


#: (t) -> (offset, velocity, acceleration) of a rigid wall, each (dim,): where the wall is
#: relative to its position at t = 0, and how it moves
RigidMotion = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Plane:
    """A half-plane that bounds the fluid: the points r with (r - point) . normal >= 0 are on
    the fluid's side (``normal`` a unit vector into the fluid)."""

    point: tuple[float, float]
    normal: tuple[float, float]


class SolidWalls(Boundary):
    """Solid walls of particles whose state follows the fluid (Adami, Hu and Adams 2012).

    The scheme computes the wall particles' state at every stage from the fluid's
    (:func:`engine.numerics.walls.adami_states`): pressure extrapolated with the body force and
    the wall's acceleration, velocity mirrored in the wall (``slip`` "free") or reflected
    through it (``slip`` "no"). The RSPH schemes take the fluid-wall faces as the mirrored
    one-sided Riemann problem (:class:`~engine.numerics.physics.WallMirror`).

    Parameters
    ----------
    x, z, V : (nb,) positions at t = 0 and volumes of the wall particles.
    normals : (2, nb) unit normals into the fluid (a corner particle's: the bisector).
    slip : "free" or "no".
    planes : the half-planes whose intersection is the region the fluid may occupy (for the
        no-penetration check, :meth:`penetration`; a convex container).
    motion : the walls' rigid motion (:data:`RigidMotion`); None for walls at rest.
    box : periodic directions, if any (the walls close the others).
    """

    follows_fluid = True

    def __init__(
        self,
        x,
        z,
        V,
        normals,
        slip: str = "free",
        planes: tuple[Plane, ...] = (),
        motion: RigidMotion | None = None,
        box: Box | None = None,
    ):
        super().__init__(box)
        self.x0 = np.array(x, dtype=np.float64)
        self.z0 = np.array(z, dtype=np.float64)
        self.V = np.array(V, dtype=np.float64)
        self.count = self.x0.size
        self.normals = np.array(normals, dtype=np.float64).reshape(2, -1)
        if (
            self.z0.shape != (self.count,)
            or self.V.shape != (self.count,)
            or self.normals.shape != (2, self.count)
        ):
            raise ValueError("x, z, V and normals (2, nb) of the walls must have one length")
        norm = np.hypot(self.normals[0], self.normals[1])
        if self.count and not np.allclose(norm, 1.0, atol=1e-12):
            raise ValueError("the walls' normals must be unit vectors")
        if slip not in ("free", "no"):
            raise ValueError(f"slip must be 'free' or 'no', got {slip!r}")
        self.slip = slip
        self.planes = tuple(planes)
        self.motion = motion
        self.moving = motion is not None
        self._kt: float | None = None
        self._kin = None

    def initial_positions(self) -> tuple[np.ndarray, np.ndarray]:
        return self.x0, self.z0

    def _rigid(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.motion is None:
            z2 = np.zeros(2)
            return z2, z2, z2
        return tuple(np.asarray(a, dtype=np.float64).reshape(2) for a in self.motion(t))

    def positions(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        if self.motion is None:
            return self.x0, self.z0
        off, _, _ = self._rigid(t)
        return self.x0 + off[0], self.z0 + off[1]

    def kinematics(self, t: float):
        """The walls' :class:`~engine.numerics.walls.WallKinematics` at time t."""
        from .numerics.walls import WallKinematics

        if self._kt != t or self._kin is None:
            _, v, a = self._rigid(t)
            ones = np.ones(self.count)
            self._kin = WallKinematics(
                self.normals,
                np.ascontiguousarray(np.outer(v, ones)),
                np.ascontiguousarray(np.outer(a, ones)),
            )
            self._kt = t
        return self._kin

    def face_data(self, t: float) -> np.ndarray:
        """(nb, 3): each wall particle's normal and normal velocity (n_x, n_z, v_w . n), the data
        of the mirrored wall state (:class:`~engine.numerics.physics.WallMirror`)."""
        kin = self.kinematics(t)
        out = np.empty((self.count, 3))
        out[:, 0] = kin.n[0]
        out[:, 1] = kin.n[1]
        out[:, 2] = kin.v[0] * kin.n[0] + kin.v[1] * kin.n[1]
        return out

    def state(self, t: float, x: np.ndarray, z: np.ndarray) -> BoundaryState:
        raise TypeError("SolidWalls' state follows the fluid: the scheme computes it (Scheme.sync)")

    def face_states(self, t, x, z):
        raise TypeError("SolidWalls prescribe no face states: the wall rule mirrors the fluid")

    def penetration(self, x: np.ndarray, z: np.ndarray, t: float = 0.0) -> float:
        """How far the deepest of the points (x, z) lies beyond the planes (0 if none does), the
        planes moved with the walls to time t."""
        off = self._rigid(t)[0]
        depth = 0.0
        for pl in self.planes:
            d = (x - pl.point[0] - off[0]) * pl.normal[0] + (z - pl.point[1] - off[1]) * pl.normal[
                1
            ]
            if d.size:
                depth = max(depth, float(-d.min()))
        return depth
