"""The per-pair physics as values: equation of state, viscosity, body force and wall rule.

Each piece of physics is a *value*, a named tuple whose fields are its parameters
(``LinearEOS(c0, rho0)``, ``Laminar(nu)``, ``Gravity(g)``), and each operation on it is a
*generic*: a function of the value and of plain numbers, whose compiled body is chosen by the
value's class when Numba types the loop that calls it (``pressure(eos, rho)`` compiles to
``c0^2 (rho - rho0)`` for a :class:`LinearEOS`). A scheme builds its values once per run, in
Python, from the case's options; the pair loops of :mod:`engine.numerics.layer` take them as
arguments, so a loop is compiled, inlined and cached once per combination of value classes, and
contains only the code of the physics it was given: no branch on a code, no call through a
pointer. The Riemann solvers are values of the same kind (:mod:`engine.numerics.riemann`).

Adding a piece of physics is one value class, one compiled function registered for it with
:func:`implements`, and the option that builds the value (docs/design.md, "Adding a Riemann
solver, a force or a wall rule"). A generic asked for a value class that has no implementation
fails at compile time with a message naming both.

Why types rather than the alternatives (measured by ``python -m bench.binding``, numbers in
docs/design.md): a compiled function passed as an argument is a first-class function type,
which Numba compiles again in every process (its cache does not key such signatures); integer
codes branch at run time inside every loop and compile every alternative into each of them;
generated source needs files outside the package and a cache of its own. Named-tuple classes
are ordinary argument types: cached on disk, and each specialisation holds one alternative.

Generics here (``values`` are the classes that implement them):

* ``pressure(eos, rho)``, ``sound_speed(eos, rho)``, ``density(eos, p)`` (the inverse) -
  :class:`LinearEOS`, eq. (7);
* ``viscous(visc, f, qi, qj, k, s, n)`` - a pair's momentum term with the viscous force added:
  :class:`Inviscid` (f unchanged), :class:`Laminar` (Morris et al. 1997), :class:`Monaghan`
  (the pair-projected form, Monaghan 1997);
* ``acceleration(force, x, z)`` - :class:`Gravity` (constant), :class:`NoForce` (zero; the
  schemes do not call the body-force pass for it);
* ``diffuses(dd)``, ``diffusion_constants(dd)`` - standard SPH's density diffusion:
  :class:`NoDiffusion`, :class:`DensityDiffusion` (delta-SPH; the pair term is the layer's);
* ``wall_state(wall, QL, Qw, n)`` - the state beyond a fluid-boundary face: :class:`FaceStates`
  (prescribed by the boundary), :class:`OwnState` (the boundary particle's own state),
  :class:`WallMirror` (a solid wall: the fluid's state mirrored in it); and
  ``face_velocity(wall, v0i, v0j)`` and ``face_mass(wall, f)`` the face's transport velocity
  and mass flux under that rule;
* ``ghost_velocity(slip, vf, vw, n)`` - a solid wall particle's velocity from the fluid's
  extrapolated to it: :class:`FreeSlip`, :class:`NoSlip`.
"""

from __future__ import annotations

from collections import namedtuple

from numba import njit
from numba.core.errors import TypingError
from numba.extending import overload


def implements(table: dict, cls: type):
    """Decorator: register a compiled function as ``table``'s implementation for values of
    ``cls`` (one implementation a class and generic)."""

    def register(fn):
        if cls in table:
            raise ValueError(f"{cls.__name__} already has an implementation here")
        table[cls] = fn
        return fn

    return register


def resolve(table: dict, value, generic: str):
    """The implementation registered in ``table`` for the Numba type ``value`` (a named tuple
    type), or a typing error naming the generic and the classes it knows. The overloads return
    its Python function, which Numba then compiles and inlines in place of the generic (one
    level of inlining: a wrapper calling the compiled function would add a second, which
    Numba's inliner handles less well)."""
    cls = getattr(value, "instance_class", None)
    impl = table.get(cls)
    if impl is None:
        known = ", ".join(sorted(c.__name__ for c in table))
        raise TypingError(f"{generic}: no implementation for {value} (known: {known})")
    return impl


# ---- equation of state -------------------------------------------------------------------------

#: the weakly compressible fluid of eq. (7): p = c0^2 (rho - rho0), sound speed c0
LinearEOS = namedtuple("LinearEOS", "c0 rho0")

PRESSURE: dict = {}
SOUND_SPEED: dict = {}


def pressure(eos, rho):
    """p(rho) of the equation of state ``eos`` (compiled code only)."""
    raise TypeError("pressure() is a compiled generic: call it from a compiled function")


def sound_speed(eos, rho):
    """c(rho) = sqrt(dp / drho) of the equation of state ``eos`` (compiled code only)."""
    raise TypeError("sound_speed() is a compiled generic: call it from a compiled function")


@overload(pressure, inline="always")
def _pressure(eos, rho):
    impl = resolve(PRESSURE, eos, "pressure")
    return impl.py_func


@overload(sound_speed, inline="always")
def _sound_speed(eos, rho):
    impl = resolve(SOUND_SPEED, eos, "sound_speed")
    return impl.py_func


@implements(PRESSURE, LinearEOS)
@njit(cache=True, inline="always", error_model="numpy")
def linear_pressure(eos, rho):
    """Eq. (7): p = c0^2 (rho - rho0)."""
    return eos.c0 * eos.c0 * (rho - eos.rho0)


@implements(SOUND_SPEED, LinearEOS)
@njit(cache=True, inline="always", error_model="numpy")
def linear_sound_speed(eos, rho):
    """c = c0 for every density."""
    return eos.c0


DENSITY: dict = {}


def density(eos, p):
    """rho(p), the inverse of :func:`pressure` (compiled code only): the density a wall particle
    takes from the pressure extrapolated to it (engine.numerics.walls)."""
    raise TypeError("density() is a compiled generic: call it from a compiled function")


@overload(density, inline="always")
def _density(eos, p):
    impl = resolve(DENSITY, eos, "density")
    return impl.py_func


@implements(DENSITY, LinearEOS)
@njit(cache=True, inline="always", error_model="numpy")
def linear_density(eos, p):
    """rho = rho0 + p / c0^2, eq. (7) inverted."""
    return eos.rho0 + p / (eos.c0 * eos.c0)


# ---- viscosity ---------------------------------------------------------------------------------

#: no physical viscosity (the paper's inviscid runs)
Inviscid = namedtuple("Inviscid", "")
#: a laminar (Newtonian) viscosity of constant kinematic viscosity nu, Morris et al. 1997
Laminar = namedtuple("Laminar", "nu")
#: the same viscosity in the pair-projected form of Monaghan (J. Comput. Phys. 136, 1997;
#: Rep. Prog. Phys. 68, 2005): what the pair direction carries of the velocity jump only
Monaghan = namedtuple("Monaghan", "nu")

VISCOUS: dict = {}


def viscous(visc, f, qi, qj, k, s, n):
    """A pair's momentum term ``f`` (a tuple of dim numbers) with the viscous force added.

    ``qi``, ``qj``: (rho, vx, vz) of the two particles; ``k`` = (r_ij . grad_i W_ij) / |r_ij|^2
    = W'(r) / r, r_ij = r_i - r_j; ``s`` the scheme's scale of the term (what multiplies
    (mu_i + mu_j) k (v_i - v_j) in ``f``'s units); ``n`` the pair's unit direction (a tuple of
    dim numbers, either sign: only the projected form reads it). Compiled code only.
    """
    raise TypeError("viscous() is a compiled generic: call it from a compiled function")


@overload(viscous, inline="always")
def _viscous(visc, f, qi, qj, k, s, n):
    impl = resolve(VISCOUS, visc, "viscous")
    return impl.py_func


@implements(VISCOUS, Inviscid)
@njit(cache=True, inline="always", error_model="numpy")
def inviscid(visc, f, qi, qj, k, s, n):
    """No viscous force: ``f`` unchanged (the same numbers, bit for bit)."""
    return f


@implements(VISCOUS, Laminar)
@njit(cache=True, inline="always", error_model="numpy")
def laminar(visc, f, qi, qj, k, s, n):
    """Morris, Fox and Zhu (J. Comput. Phys. 136, 1997), eq. (8):

        dv_i/dt += sum_j m_j (mu_i + mu_j) / (rho_i rho_j) k_ij (v_i - v_j),
        k_ij = (r_ij . grad_i W_ij) / |r_ij|^2 = W'(r_ij) / r_ij,   mu = rho nu,

    an approximation of div(mu grad v) that conserves momentum pair by pair (antisymmetric in
    i and j) and needs only first derivatives of the kernel. Morris et al. write the
    denominator |r_ij|^2 + eta^2, eta = 0.1 h, against r -> 0; the cubic spline's W'(r) / r is
    finite at 0, so it is left out here: with it the lattice sum of a Fourier mode's Laplacian
    is 0.987 of -k^2 at any resolution (a decay rate 1.3 % low), without it 0.968, 0.991,
    0.997, 0.999 at L / dx = 20, 40, 80, 1000 (second order; docs/results.md). Returns f - s
    (mu_i + mu_j) k_ij (v_i - v_j) component by component: ``s`` carries the scheme's factors
    (standard SPH: m_j / (rho_i rho_j), since its sums subtract f; RSPH: 1/2, since its rates
    are -2 V_i sum V_j f).
    """
    rho_i, vx_i, vz_i = qi
    rho_j, vx_j, vz_j = qj
    c = s * visc.nu * (rho_i + rho_j) * k
    return f[0] - c * (vx_i - vx_j), f[1] - c * (vz_i - vz_j)


@implements(VISCOUS, Monaghan)
@njit(cache=True, inline="always", error_model="numpy")
def monaghan(visc, f, qi, qj, k, s, n):
    """Monaghan's form: the Morris term with the velocity jump replaced by (dim + 2) times its
    projection on the pair direction n,

        dv_i/dt += sum_j m_j (mu_i + mu_j) / (rho_i rho_j) k_ij (dim + 2) (v_ij . n) n,

    an approximation of div(mu grad v) + 2 grad(mu div v) (Espanol and Revenga 2003), the same
    as Morris's in incompressible flow. Its work, sum over pairs of k (v_ij . n)^2 < 0, is the
    strain's, 2 mu e:e for incompressible flow; the Morris term's, k |v_ij|^2, is mu |grad v|^2.
    The two agree where the domain has no boundary (the integral of grad v : grad v^T, which
    is the difference, is a boundary term), and differ at a free surface, where SPH has no
    boundary term: in an irrotational wave grad v is symmetric and the Morris term dissipates
    half of the wave's 2 mu e:e (docs/results.md, the viscous standing wave).
    """
    rho_i, vx_i, vz_i = qi
    rho_j, vx_j, vz_j = qj
    nx, nz = n
    c = s * visc.nu * (rho_i + rho_j) * k * (len(f) + 2) * ((vx_i - vx_j) * nx + (vz_i - vz_j) * nz)
    return f[0] - c * nx, f[1] - c * nz


def viscous_dt(visc, h: float) -> float:
    """The time-step limit of the viscous term, dt <= 0.125 h^2 / nu (Morris et al. 1997,
    eq. 24); inf without viscosity. Monaghan's form damps a compressive mode up to three times
    as fast as Morris's (div grad v + 2 grad div v against div grad v: -3 k^2 against -k^2; the
    lattice's fastest mode 2.5-2.8 times at h / dx 1-2, tests/test_viscosity.py): its limit is
    a third of Morris's."""
    nu = getattr(visc, "nu", 0.0)
    if not nu > 0.0:
        return float("inf")
    scale = 1.0 / 3.0 if isinstance(visc, Monaghan) else 1.0
    return scale * 0.125 * h * h / nu


# ---- body forces -------------------------------------------------------------------------------

#: no body force
NoForce = namedtuple("NoForce", "")
#: a constant acceleration g, a float64 array of dim components (gravity: (0, -9.81) in 2-D;
#: an array, not a tuple, so that the value can cross into a parallel loop)
Gravity = namedtuple("Gravity", "g")

ACCELERATION: dict = {}


def acceleration(force, x, z):
    """The body force per unit mass at (x, z), a tuple of dim numbers (compiled code only)."""
    raise TypeError("acceleration() is a compiled generic: call it from a compiled function")


@overload(acceleration, inline="always")
def _acceleration(force, x, z):
    impl = resolve(ACCELERATION, force, "acceleration")
    return impl.py_func


@implements(ACCELERATION, Gravity)
@njit(cache=True, inline="always", error_model="numpy")
def constant_acceleration(force, x, z):
    """g everywhere."""
    return force.g[0], force.g[1]


@implements(ACCELERATION, NoForce)
@njit(cache=True, inline="always", error_model="numpy")
def no_acceleration(force, x, z):
    """Zero (the wall pass asks every force; the rates' body-force pass is not run for it)."""
    return 0.0, 0.0


# ---- density diffusion ------------------------------------------------------------------------

#: no density diffusion (the paper's standard SPH)
NoDiffusion = namedtuple("NoDiffusion", "")
#: the delta-SPH density diffusion of standard SPH (Molteni and Colagrossi 2009, with the
#: hydrostatic correction of Fourtakas et al. 2019): delta the coefficient, h, c0, rho0, and the
#: body force g (a float64 array of dim components; zeros without one)
DensityDiffusion = namedtuple("DensityDiffusion", "delta h c0 rho0 g")

DIFFUSES: dict = {}
DIFFUSION_CONSTANTS: dict = {}


def diffuses(dd):
    """Whether ``dd`` adds a density diffusion (a constant of the compiled code: the pair loop's
    diffusion terms are compiled only where it is True). Compiled code only."""
    raise TypeError("diffuses() is a compiled generic: call it from a compiled function")


def diffusion_constants(dd):
    """(s, gh) of the density diffusion ``dd``: the scale s of its sum, drho_a/dt += s sum_b
    V_b (rho_ba - g_h . r_ba) W'(r_ab) / r_ab (the Laplacian of Brookshaw 1985), and gh, the
    still water's density gradient (a tuple of dim numbers), whose part of rho_ba is taken out
    (:mod:`engine.numerics.layer.sph`, ``density_diffusion``). Compiled code only."""
    raise TypeError("diffusion_constants() is a compiled generic: call it from compiled code")


@overload(diffuses, inline="always")
def _diffuses(dd):
    impl = resolve(DIFFUSES, dd, "diffuses")
    return impl.py_func


@overload(diffusion_constants, inline="always")
def _diffusion_constants(dd):
    impl = resolve(DIFFUSION_CONSTANTS, dd, "diffusion_constants")
    return impl.py_func


@implements(DIFFUSES, NoDiffusion)
@njit(cache=True, inline="always", error_model="numpy")
def no_diffusion(dd):
    """No diffusion: the pair loop compiles no diffusion term."""
    return False


@implements(DIFFUSION_CONSTANTS, NoDiffusion)
@njit(cache=True, inline="always", error_model="numpy")
def no_diffusion_constants(dd):
    """Zeros (never read: :func:`diffuses` is False)."""
    return 0.0, (0.0, 0.0)


@implements(DIFFUSES, DensityDiffusion)
@njit(cache=True, inline="always", error_model="numpy")
def density_diffuses(dd):
    """The delta-SPH term is on."""
    return True


@implements(DIFFUSION_CONSTANTS, DensityDiffusion)
@njit(cache=True, inline="always", error_model="numpy")
def density_diffusion_constants(dd):
    """s = 2 delta h c0 (so that the sum is delta h c0 nabla^2 rho) and gh = rho0 g / c0^2, the
    density gradient of still water under the linear equation of state."""
    kh = dd.rho0 / (dd.c0 * dd.c0)
    return 2.0 * dd.delta * dd.h * dd.c0, (kh * dd.g[0], kh * dd.g[1])


# ---- wall rules --------------------------------------------------------------------------------

#: Q_R at a fluid-boundary face is the state the boundary prescribes there (its face states,
#: e.g. an exact solution at the pair midpoint): the reconstructing RSPH schemes
FaceStates = namedtuple("FaceStates", "")
#: Q_R is the boundary particle's own state (no reconstruction): the constant reconstruction
OwnState = namedtuple("OwnState", "")

WALL_STATE: dict = {}


def wall_state(wall, QL, Qw, n):
    """Q_R beyond a fluid-boundary face: from the fluid's reconstructed state ``QL``, the
    wall's data ``Qw`` (the face state or the boundary particle's state, as the rule takes it)
    and the unit vector ``n`` from the fluid particle to the boundary particle. Tuples of
    conserved variables (rho, rho u, rho w). Compiled code only."""
    raise TypeError("wall_state() is a compiled generic: call it from a compiled function")


@overload(wall_state, inline="always")
def _wall_state(wall, QL, Qw, n):
    impl = resolve(WALL_STATE, wall, "wall_state")
    return impl.py_func


@implements(WALL_STATE, FaceStates)
@njit(cache=True, inline="always", error_model="numpy")
def prescribed_state(wall, QL, Qw, n):
    """The boundary's face state as given."""
    return Qw


@implements(WALL_STATE, OwnState)
@njit(cache=True, inline="always", error_model="numpy")
def own_state(wall, QL, Qw, n):
    """The boundary particle's own state as given."""
    return Qw


#: Q_R is the mirror image of Q_L in the wall (solid walls, engine.boundary.SolidWalls): the
#: one-sided Riemann problem of a wall (Zhang, Hu and Adams, J. Comput. Phys. 340, 2017): the
#: same density, the velocity's component along the wall normal reflected about the wall's
WallMirror = namedtuple("WallMirror", "")


@implements(WALL_STATE, WallMirror)
@njit(cache=True, inline="always", error_model="numpy")
def mirrored_state(wall, QL, Qw, n):
    """Q_R = (rho_L, rho_L v_R), v_R = v_L - 2 ((v_L - v_w) . n_w) n_w, from ``Qw`` = (n_w,x,
    n_w,z, v_w . n_w): the wall's unit normal (into the fluid) and normal velocity at the wall
    particle. The solution of this Riemann problem has the wall's normal velocity at the
    contact, so that a flux taken relative to the wall (:func:`face_velocity`) carries no mass
    through it, and its pressure is the fluid's plus rho c (v_L - v_w) . n for a fluid moving
    into the wall (the acoustic impedance of the Rusanov and HLLC fluxes)."""
    rho = QL[0]
    ux = QL[1] / rho
    uz = QL[2] / rho
    nwx = Qw[0]
    nwz = Qw[1]
    d = 2.0 * (ux * nwx + uz * nwz - Qw[2])
    return rho, rho * (ux - d * nwx), rho * (uz - d * nwz)


FACE_VELOCITY: dict = {}


def face_velocity(wall, v0i, v0j):
    """The transport velocity of a fluid-boundary face (tuples of dim numbers): the mean of the
    two particles' (a boundary that prescribes the flow: the pair's own rule, eq. 10), or the
    wall's (a solid wall: the face moves with it, and no mass crosses it). Compiled code only."""
    raise TypeError("face_velocity() is a compiled generic: call it from a compiled function")


@overload(face_velocity, inline="always")
def _face_velocity(wall, v0i, v0j):
    impl = resolve(FACE_VELOCITY, wall, "face_velocity")
    return impl.py_func


@njit(cache=True, inline="always", error_model="numpy")
def mean_velocity(wall, v0i, v0j):
    """(v0_i + v0_j) / 2, as a fluid pair's."""
    return 0.5 * (v0i[0] + v0j[0]), 0.5 * (v0i[1] + v0j[1])


@njit(cache=True, inline="always", error_model="numpy")
def wall_velocity(wall, v0i, v0j):
    """v0_j, the wall particle's."""
    return v0j[0], v0j[1]


implements(FACE_VELOCITY, FaceStates)(mean_velocity)
implements(FACE_VELOCITY, OwnState)(mean_velocity)
implements(FACE_VELOCITY, WallMirror)(wall_velocity)

FACE_MASS: dict = {}


def face_mass(wall, f):
    """A fluid-boundary face's mass flux ``f`` under the wall rule: as computed (a boundary
    that prescribes the flow lets mass through it), or 0 (a solid wall is impermeable; the
    mirrored state cancels the normal part of the central mass flux, and this the tangential
    velocity's share across an oblique pair, which only cancels over a symmetric row of wall
    particles). Compiled code only."""
    raise TypeError("face_mass() is a compiled generic: call it from a compiled function")


@overload(face_mass, inline="always")
def _face_mass(wall, f):
    impl = resolve(FACE_MASS, wall, "face_mass")
    return impl.py_func


@njit(cache=True, inline="always", error_model="numpy")
def open_face(wall, f):
    """The mass flux as computed."""
    return f


@njit(cache=True, inline="always", error_model="numpy")
def closed_face(wall, f):
    """No mass through the face."""
    return 0.0 * f


implements(FACE_MASS, FaceStates)(open_face)
implements(FACE_MASS, OwnState)(open_face)
implements(FACE_MASS, WallMirror)(closed_face)

#: the wall rules whose data is the boundary's face states (filled at every stage), rather than
#: the boundary particle's own state
USES_FACES = (FaceStates,)
#: the wall rules whose data is the boundary's own per-particle rows (engine.boundary.
#: SolidWalls.face_data: normal and normal velocity)
USES_WALL_DATA = (WallMirror,)

# ---- wall particles' velocity (solid walls) ----------------------------------------------------

#: the free-slip wall: a wall particle's velocity is the fluid's mirrored in the wall
FreeSlip = namedtuple("FreeSlip", "")
#: the no-slip wall: the fluid's velocity reflected through the wall's (zero at the wall)
NoSlip = namedtuple("NoSlip", "")

GHOST_VELOCITY: dict = {}


def ghost_velocity(slip, vf, vw, n):
    """A wall particle's velocity from the fluid's velocity ``vf`` extrapolated to it, the
    wall's velocity ``vw`` and its unit normal ``n`` (tuples of dim numbers; Adami, Hu and
    Adams, J. Comput. Phys. 231, 2012). Compiled code only."""
    raise TypeError("ghost_velocity() is a compiled generic: call it from a compiled function")


@overload(ghost_velocity, inline="always")
def _ghost_velocity(slip, vf, vw, n):
    impl = resolve(GHOST_VELOCITY, slip, "ghost_velocity")
    return impl.py_func


@implements(GHOST_VELOCITY, FreeSlip)
@njit(cache=True, inline="always", error_model="numpy")
def free_slip(slip, vf, vw, n):
    """vf - 2 ((vf - vw) . n) n: the tangential velocity the fluid's, the normal one reflected
    about the wall's (no shear at the wall, no flow through it)."""
    d = 2.0 * ((vf[0] - vw[0]) * n[0] + (vf[1] - vw[1]) * n[1])
    return vf[0] - d * n[0], vf[1] - d * n[1]


@implements(GHOST_VELOCITY, NoSlip)
@njit(cache=True, inline="always", error_model="numpy")
def no_slip(slip, vf, vw, n):
    """2 vw - vf: the velocity's linear extrapolation through the wall vanishes relative to it
    at the wall (Adami et al. 2012, eq. 22)."""
    return 2.0 * vw[0] - vf[0], 2.0 * vw[1] - vf[1]


#: the wall particles' velocity rule of each ``slip`` option
SLIP_RULES = {"free": FreeSlip, "no": NoSlip}

__all__ = [
    "DENSITY",
    "DensityDiffusion",
    "NoDiffusion",
    "diffuses",
    "diffusion_constants",
    "FaceStates",
    "FreeSlip",
    "NoSlip",
    "SLIP_RULES",
    "USES_WALL_DATA",
    "WallMirror",
    "density",
    "face_mass",
    "face_velocity",
    "ghost_velocity",
    "Gravity",
    "Inviscid",
    "Laminar",
    "LinearEOS",
    "NoForce",
    "OwnState",
    "USES_FACES",
    "acceleration",
    "implements",
    "pressure",
    "resolve",
    "sound_speed",
    "viscous",
    "viscous_dt",
    "wall_state",
]
