"""Riemann solvers of the ALE barotropic Euler system as values (eqs. 8-10; docs/spec.md 3.2).

The flux matrix (9) is F(rho, v, p, v0) = [rho (v - v0); rho v (x) (v - v0) + p I], p = p(rho)
(the equation of state, a value of :mod:`engine.numerics.physics`). A pair (i, j) with
transport velocity v0bar_ij = (v0_i + v0_j) / 2, unit vector n_ij from i to j, Q_L from particle
i's reconstruction and Q_R from particle j's, has the numerical flux

    F_ij = 1/2 [F(Q_L) + F(Q_R)] + phi D_ij (x) n_ij,

D_ij the solver's dissipation (a vector of conserved components) and phi a factor in [0, 1]
(``riemann_dissipation``: 1, the sensor's, or 0 for the central flux). Equations (5) need only
its contraction with the operator gradient g (grad_i W_ij, or its renormalised form). With
w = v - v0bar:

    F_ij . g = 1/2 sum_{L,R} [ rho (w . g) ; rho v (w . g) + p g ] + phi D_ij (n . g)

Note the order in the momentum row: rho v (w . g), the tensor rho v (x) w contracted on its
second index. The transposed contraction rho w (v . g) is a different vector whenever w is not
parallel to v; it vanishes from Lagrangian (w ~ 0) and Eulerian (v (x) v symmetric) runs alike,
which is why the unit tests use a v0 that is neither 0 nor v.

Solvers (values; ``riemann`` option):

* :class:`Rusanov` (eq. 10): D = -(c_ij / 2)(Q_R - Q_L), c_ij = c0 or max over L, R of
  |(v - v0) . n| + c0 (``speed``);
* :class:`HLLC`: the HLLC solver of the barotropic system (Toro 2009, 10.6, in the shallow-water
  form of Toro 2001, which the barotropic equations share): HLL with Davis's wave speeds for the
  mass and the normal momentum, the tangential momentum carried across the contact by the
  upwind side. Where |v - v0| << c (weakly compressible flow) its mass and normal-momentum
  dissipation is Rusanov's, while the shear (tangential momentum) is dissipated at the contact
  speed |S_*| ~ |w . n| instead of c: a low-dissipation solver for vortical flow.
* :class:`LowDissipation`: the linearised solver of Zhang, Hu and Adams (J. Comput. Phys. 2017)
  in the ALE flux form. Rusanov's dissipation splits exactly, with bars the L-R averages, into
  D = (d_rho, vbar d_rho + rhobar (c / 2)(v_L - v_R)), d_rho = -(c / 2)(rho_R - rho_L): a
  density diffusion, the momentum that diffusing mass carries, and a velocity diffusion at the
  sound speed on every component. This solver keeps the first two (d_rho = (p_L - p_R) /
  (2 cbar), the acoustic term of the linearised star velocity) and replaces the third by
  rhobar (beta / 2)(U_L - U_R) n, U = v . n, beta = min(eta max(U_L - U_R, 0), cbar): only the
  normal velocity jump, only where the pair compresses, at a speed proportional to the jump
  (``eta``, 3 in the paper) and at most the sound speed's. Where the flow is slow against c the
  velocity diffusion of the constant and MUSCL states' jumps is then of second order in the
  jump instead of first. ``floor`` (0 in the paper) bounds beta below by floor cbar, in
  expansion too: Zhang et al.'s limiter alone leaves still water stirring (docs/results.md,
  "A low-dissipation Riemann solver for slow water").

Generics: ``flux_dot(solver, eos, QL, QR, v0, g, n, phi)`` -> (F_rho . g, F_mx . g, F_mz . g)
and ``flux_tensor(solver, eos, QL, QR, v0, n, phi)`` -> the 3 x 2 tensor row-major
(F_rho_x, F_rho_z, F_mx_x, F_mx_z, F_mz_x, F_mz_z). A solver implements either both directly
(Rusanov, whose arithmetic is kept exactly as the paper's reproduction computed it), or only its
dissipation ``D(solver, eos, QL, QR, v0, n)`` (registered in :data:`DISSIPATION`), from which
the two are assembled here: adding a solver is that one function and the option that builds its
value. Q's are tuples (rho, rho u, rho w); v0, g, n tuples (x, z).

F_ij = F_ji (swap L and R, n -> -n) for every solver here, so the pair's contributions to i and
j in eq. (5) are equal and opposite: mass and momentum are conserved to round-off.
"""

from __future__ import annotations

from collections import namedtuple

from numba import njit
from numba.extending import overload

from .physics import implements, pressure, resolve, sound_speed

SPEED_C0 = 0
SPEED_MAX = 1
SPEED_CODES = {"c0": SPEED_C0, "max": SPEED_MAX}

#: the Rusanov flux of eq. (10); ``speed`` one of SPEED_CODES' values
Rusanov = namedtuple("Rusanov", "speed")
#: the HLLC flux of the barotropic system with Davis's wave-speed estimates
HLLC = namedtuple("HLLC", "")
#: the low-dissipation linearised solver (Zhang, Hu and Adams 2017); ``eta`` its limiter,
#: ``floor`` the smallest velocity dissipation speed over c
LowDissipation = namedtuple("LowDissipation", "eta floor")

FLUX_DOT: dict = {}
FLUX_TENSOR: dict = {}
#: solvers given by their dissipation vector D alone (the module docstring)
DISSIPATION: dict = {}


def flux_dot(solver, eos, QL, QR, v0, g, n, phi):
    """F_ij . g (the module docstring); compiled code only."""
    raise TypeError("flux_dot() is a compiled generic: call it from a compiled function")


def flux_tensor(solver, eos, QL, QR, v0, n, phi):
    """F_ij itself, row-major (the module docstring); compiled code only."""
    raise TypeError("flux_tensor() is a compiled generic: call it from a compiled function")


@overload(flux_dot, inline="always")
def _flux_dot(solver, eos, QL, QR, v0, g, n, phi):
    cls = getattr(solver, "instance_class", None)
    if cls in DISSIPATION:
        diss = DISSIPATION[cls]

        def assembled(solver, eos, QL, QR, v0, g, n, phi):
            c_rho, c_mx, c_mz = central_dot(eos, QL, QR, v0, g)
            d_rho, d_mx, d_mz = diss(solver, eos, QL, QR, v0, n)
            ng = phi * (n[0] * g[0] + n[1] * g[1])
            return c_rho + d_rho * ng, c_mx + d_mx * ng, c_mz + d_mz * ng

        return assembled
    impl = resolve(FLUX_DOT, solver, "flux_dot")
    return impl.py_func


@overload(flux_tensor, inline="always")
def _flux_tensor(solver, eos, QL, QR, v0, n, phi):
    cls = getattr(solver, "instance_class", None)
    if cls in DISSIPATION:
        diss = DISSIPATION[cls]

        def assembled(solver, eos, QL, QR, v0, n, phi):
            c = central_tensor(eos, QL, QR, v0)
            d_rho, d_mx, d_mz = diss(solver, eos, QL, QR, v0, n)
            nx = phi * n[0]
            nz = phi * n[1]
            return (
                c[0] + d_rho * nx,
                c[1] + d_rho * nz,
                c[2] + d_mx * nx,
                c[3] + d_mx * nz,
                c[4] + d_mz * nx,
                c[5] + d_mz * nz,
            )

        return assembled
    impl = resolve(FLUX_TENSOR, solver, "flux_tensor")
    return impl.py_func


@njit(cache=True, inline="always", error_model="numpy")
def central_dot(eos, QL, QR, v0, g):
    """1/2 [F(Q_L) + F(Q_R)] . g, the central part of every solver's F_ij . g."""
    rho_L, mx_L, mz_L = QL
    rho_R, mx_R, mz_R = QR
    v0x, v0z = v0
    gx, gz = g
    p_L = pressure(eos, rho_L)
    p_R = pressure(eos, rho_R)
    wg_L = (mx_L / rho_L - v0x) * gx + (mz_L / rho_L - v0z) * gz
    wg_R = (mx_R / rho_R - v0x) * gx + (mz_R / rho_R - v0z) * gz
    return (
        0.5 * (rho_L * wg_L + rho_R * wg_R),
        0.5 * (mx_L * wg_L + p_L * gx + mx_R * wg_R + p_R * gx),
        0.5 * (mz_L * wg_L + p_L * gz + mz_R * wg_R + p_R * gz),
    )


@njit(cache=True, inline="always", error_model="numpy")
def central_tensor(eos, QL, QR, v0):
    """1/2 [F(Q_L) + F(Q_R)] row-major, the central part of every solver's F_ij."""
    a = physical_tensor(eos, QL, v0)
    b = physical_tensor(eos, QR, v0)
    return (
        0.5 * (a[0] + b[0]),
        0.5 * (a[1] + b[1]),
        0.5 * (a[2] + b[2]),
        0.5 * (a[3] + b[3]),
        0.5 * (a[4] + b[4]),
        0.5 * (a[5] + b[5]),
    )


@njit(cache=True, inline="always", error_model="numpy")
def physical_tensor(eos, Q, v0):
    """F(Q, v0) of eq. (9), row-major as :func:`flux_tensor` (no dissipation: one state)."""
    rho, mx, mz = Q
    wx = mx / rho - v0[0]
    wz = mz / rho - v0[1]
    p = pressure(eos, rho)
    return rho * wx, rho * wz, mx * wx + p, mx * wz, mz * wx, mz * wz + p


# ---- Rusanov (eq. 10) ------------------------------------------------------------------------


@njit(cache=True, inline="always", error_model="numpy")
def _rusanov_speed(solver, c, wn_L, wn_R):
    """c_ij of eq. (10): the sound speed c, or max(|w_L . n|, |w_R . n|) + c (``speed`` max).

    Written without a branch (the flag as a factor): c + 0 m = c and c + 1 m = m + c exactly,
    the numbers of the two-branch form (a branch here, inlined twice into the pair loops,
    trips an internal consistency check of Numba's inliner)."""
    on = solver.speed == SPEED_MAX
    return c + on * max(abs(wn_L), abs(wn_R))


@implements(FLUX_DOT, Rusanov)
@njit(cache=True, inline="always", error_model="numpy")
def rusanov_dot(solver, eos, QL, QR, v0, g, n, phi):
    """F_ij . g of the Rusanov flux (10): central minus phi (c_ij / 2)(Q_R - Q_L)(n . g)."""
    rho_L, mx_L, mz_L = QL
    rho_R, mx_R, mz_R = QR
    v0x, v0z = v0
    gx, gz = g
    nx, nz = n
    ux_L = mx_L / rho_L
    uz_L = mz_L / rho_L
    ux_R = mx_R / rho_R
    uz_R = mz_R / rho_R
    p_L = pressure(eos, rho_L)
    p_R = pressure(eos, rho_R)
    wg_L = (ux_L - v0x) * gx + (uz_L - v0z) * gz
    wg_R = (ux_R - v0x) * gx + (uz_R - v0z) * gz
    c = _rusanov_speed(
        solver,
        max(sound_speed(eos, rho_L), sound_speed(eos, rho_R)),
        (ux_L - v0x) * nx + (uz_L - v0z) * nz,
        (ux_R - v0x) * nx + (uz_R - v0z) * nz,
    )
    ng = nx * gx + nz * gz
    d = 0.5 * phi * c * ng
    f_rho = 0.5 * (rho_L * wg_L + rho_R * wg_R) - d * (rho_R - rho_L)
    f_mx = 0.5 * (mx_L * wg_L + p_L * gx + mx_R * wg_R + p_R * gx) - d * (mx_R - mx_L)
    f_mz = 0.5 * (mz_L * wg_L + p_L * gz + mz_R * wg_R + p_R * gz) - d * (mz_R - mz_L)
    return f_rho, f_mx, f_mz


@implements(FLUX_TENSOR, Rusanov)
@njit(cache=True, inline="always", error_model="numpy")
def rusanov_tensor(solver, eos, QL, QR, v0, n, phi):
    """The Rusanov flux (10) itself, row-major (the module docstring)."""
    rho_L, mx_L, mz_L = QL
    rho_R, mx_R, mz_R = QR
    v0x, v0z = v0
    nx, nz = n
    ux_L = mx_L / rho_L
    uz_L = mz_L / rho_L
    ux_R = mx_R / rho_R
    uz_R = mz_R / rho_R
    p_L = pressure(eos, rho_L)
    p_R = pressure(eos, rho_R)
    wx_L = ux_L - v0x
    wz_L = uz_L - v0z
    wx_R = ux_R - v0x
    wz_R = uz_R - v0z
    c = _rusanov_speed(
        solver,
        max(sound_speed(eos, rho_L), sound_speed(eos, rho_R)),
        wx_L * nx + wz_L * nz,
        wx_R * nx + wz_R * nz,
    )
    d = 0.5 * phi * c
    dr = d * (rho_R - rho_L)
    dx_ = d * (mx_R - mx_L)
    dz_ = d * (mz_R - mz_L)
    return (
        0.5 * (rho_L * wx_L + rho_R * wx_R) - dr * nx,
        0.5 * (rho_L * wz_L + rho_R * wz_R) - dr * nz,
        0.5 * (mx_L * wx_L + p_L + mx_R * wx_R + p_R) - dx_ * nx,
        0.5 * (mx_L * wz_L + mx_R * wz_R) - dx_ * nz,
        0.5 * (mz_L * wx_L + mz_R * wx_R) - dz_ * nx,
        0.5 * (mz_L * wz_L + p_L + mz_R * wz_R + p_R) - dz_ * nz,
    )


# ---- HLLC (barotropic) -----------------------------------------------------------------------


@implements(DISSIPATION, HLLC)
@njit(cache=True, inline="always", error_model="numpy")
def hllc_dissipation(solver, eos, QL, QR, v0, n):
    """D_ij of the barotropic HLLC flux: F_hllc . n - 1/2 (F(Q_L) + F(Q_R)) . n.

    In the frame of the pair's transport velocity, with q = (v - v0bar) . n the normal
    velocity relative to it, u_n = v . n and u_t = v . t (t = (-n_z, n_x)) the absolute normal
    and tangential velocities, the normal fluxes of (rho, rho u_n, rho u_t) are
    F = (rho q, rho u_n q + p, rho u_t q). Davis's estimates S_L = min(q_L - c_L, q_R - c_R),
    S_R = max(q_L + c_L, q_R + c_R), the contact speed (Toro 2009, eq. 10.37)

        S_* = (p_R - p_L + rho_L q_L (S_L - q_L) - rho_R q_R (S_R - q_R))
              / (rho_L (S_L - q_L) - rho_R (S_R - q_R)),

    and in the fan (S_L < 0 < S_R) the HLL flux F_hll = (S_R F_L - S_L F_R + S_L S_R (U_R -
    U_L)) / (S_R - S_L) for the mass and the normal momentum, F_hll,rho u_t* with u_t* the
    upwind side's (L if S_* >= 0, else R) for the tangential momentum (Toro 2001, 10.4). Outside
    the fan, the upwind side's physical flux. The dissipation is returned in (rho, rho u, rho
    w) components.
    """
    rho_L, mx_L, mz_L = QL
    rho_R, mx_R, mz_R = QR
    v0x, v0z = v0
    nx, nz = n
    ux_L = mx_L / rho_L
    uz_L = mz_L / rho_L
    ux_R = mx_R / rho_R
    uz_R = mz_R / rho_R
    q_L = (ux_L - v0x) * nx + (uz_L - v0z) * nz
    q_R = (ux_R - v0x) * nx + (uz_R - v0z) * nz
    un_L = ux_L * nx + uz_L * nz
    un_R = ux_R * nx + uz_R * nz
    ut_L = uz_L * nx - ux_L * nz
    ut_R = uz_R * nx - ux_R * nz
    p_L = pressure(eos, rho_L)
    p_R = pressure(eos, rho_R)
    c_L = sound_speed(eos, rho_L)
    c_R = sound_speed(eos, rho_R)
    s_L = min(q_L - c_L, q_R - c_R)
    s_R = max(q_L + c_L, q_R + c_R)
    # the physical normal fluxes of (rho, rho u_n, rho u_t)
    f1_L = rho_L * q_L
    f1_R = rho_R * q_R
    f2_L = rho_L * un_L * q_L + p_L
    f2_R = rho_R * un_R * q_R + p_R
    f3_L = f1_L * ut_L
    f3_R = f1_R * ut_R
    # the fan's fluxes, then the upwind side's outside it: selected by factors, not branches
    # (branches here, inlined into the pair loops, trip an internal check of Numba's inliner)
    inv = 1.0 / (s_R - s_L)
    h1 = (s_R * f1_L - s_L * f1_R + s_L * s_R * (rho_R - rho_L)) * inv
    h2 = (s_R * f2_L - s_L * f2_R + s_L * s_R * (rho_R * un_R - rho_L * un_L)) * inv
    den = rho_L * (s_L - q_L) - rho_R * (s_R - q_R)
    s_star = (p_R - p_L + rho_L * q_L * (s_L - q_L) - rho_R * q_R * (s_R - q_R)) / den
    h3 = h1 * ((s_star >= 0.0) * ut_L + (s_star < 0.0) * ut_R)
    on_L = s_L >= 0.0
    on_R = s_R <= 0.0
    fan = (s_L < 0.0) & (s_R > 0.0)  # s_R - s_L >= 2 c > 0: exactly one of the three
    g1 = on_L * f1_L + on_R * f1_R + fan * h1
    g2 = on_L * f2_L + on_R * f2_R + fan * h2
    g3 = on_L * f3_L + on_R * f3_R + fan * h3
    d1 = g1 - 0.5 * (f1_L + f1_R)
    d2 = g2 - 0.5 * (f2_L + f2_R)
    d3 = g3 - 0.5 * (f3_L + f3_R)
    # (normal, tangential) momentum back to (x, z): n d2 + t d3, t = (-n_z, n_x)
    return d1, nx * d2 - nz * d3, nz * d2 + nx * d3


# ---- the low-dissipation solver (Zhang, Hu and Adams 2017) ---------------------------------


@implements(DISSIPATION, LowDissipation)
@njit(cache=True, inline="always", error_model="numpy")
def low_dissipation(solver, eos, QL, QR, v0, n):
    """D_ij of the low-dissipation solver (the module docstring), in (rho, rho u, rho w).

    Zhang et al.'s star state, U* = Ubar + (p_L - p_R) / (2 rhobar cbar) and p* = pbar +
    rhobar (beta / 2)(U_L - U_R), gives the Lagrangian mass flux rhobar (U* - Ubar) = d_rho and
    the normal momentum flux p* - pbar; the momentum vbar d_rho that the diffusing mass carries
    keeps the flux Galilean invariant in the ALE frame (it is part of Rusanov's too). The
    velocity's tangential jump is not dissipated (a one-dimensional Riemann problem along n).
    """
    rho_L, mx_L, mz_L = QL
    rho_R, mx_R, mz_R = QR
    nx, nz = n
    ux_L = mx_L / rho_L
    uz_L = mz_L / rho_L
    ux_R = mx_R / rho_R
    uz_R = mz_R / rho_R
    c = 0.5 * (sound_speed(eos, rho_L) + sound_speed(eos, rho_R))
    rho = 0.5 * (rho_L + rho_R)
    jump = (ux_L - ux_R) * nx + (uz_L - uz_R) * nz  # U_L - U_R: > 0 where the pair compresses
    beta = min(max(solver.eta * max(jump, 0.0), solver.floor * c), c)
    d_rho = (pressure(eos, rho_L) - pressure(eos, rho_R)) / (2.0 * c)
    d_n = 0.5 * beta * rho * jump
    return (
        d_rho,
        0.5 * (ux_L + ux_R) * d_rho + d_n * nx,
        0.5 * (uz_L + uz_R) * d_rho + d_n * nz,
    )


# ---- wrappers callable from Python (tests) ---------------------------------------------------


@njit(cache=True, error_model="numpy")
def flux_dot_py(solver, eos, QL, QR, v0, g, n, phi):
    """:func:`flux_dot` callable from Python (tests)."""
    return flux_dot(solver, eos, QL, QR, v0, g, n, phi)


@njit(cache=True, error_model="numpy")
def flux_tensor_py(solver, eos, QL, QR, v0, n, phi):
    """:func:`flux_tensor` callable from Python (tests)."""
    return flux_tensor(solver, eos, QL, QR, v0, n, phi)


def physical_flux_dot(Q, v0, g, c0: float, rho0: float):
    """F(Q, v0) . g of eq. (9) with p = c0^2 (rho - rho0), written out independently (test
    oracle, plain Python)."""
    rho, mx, mz = Q
    ux, uz = mx / rho, mz / rho
    p = c0 * c0 * (rho - rho0)
    wx, wz = ux - v0[0], uz - v0[1]
    wg = wx * g[0] + wz * g[1]
    # row a of F . g: sum_b F_ab g_b with F_ab = rho v_a w_b + p delta_ab
    return (
        rho * wg,
        rho * ux * wx * g[0] + rho * ux * wz * g[1] + p * g[0],
        rho * uz * wx * g[0] + rho * uz * wz * g[1] + p * g[1],
    )


__all__ = [
    "DISSIPATION",
    "HLLC",
    "SPEED_CODES",
    "LowDissipation",
    "Rusanov",
    "central_dot",
    "flux_dot",
    "flux_dot_py",
    "flux_tensor",
    "flux_tensor_py",
    "hllc_dissipation",
    "low_dissipation",
    "physical_flux_dot",
    "physical_tensor",
    "rusanov_dot",
    "rusanov_tensor",
]
