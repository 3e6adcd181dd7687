"""The pair passes of ALE Riemann SPH (paper eqs. 5, 6, 10; docs/spec.md 3.2).

State per particle: position r, volume V, mass m = V rho, momentum P = V rho v.

    dV_i/dt = V_i sum_j V_j (v0_j - v0_i) . G_ij                            (6)
    dm_i/dt = -V_i sum_j V_j 2 F^rho_ij  . G_ij                              (5)
    dP_i/dt = -V_i sum_j V_j 2 F^rhov_ij . G_ij                              (5)

with G_ij = grad_i W_ij (the paper) or 1/2 (L_i + L_j) grad_i W_ij (``renormalised``). F_ij is
the Riemann solver's flux (:mod:`engine.numerics.riemann`: Rusanov's eq. 10, or HLLC) with
Q_L from particle i's reconstruction and Q_R from particle j's, both at the pair midpoint:
constant (Q_i, Q_j), MUSCL (:mod:`engine.numerics.muscl`) or WENO
(:mod:`engine.numerics.weno`, coefficients in the basis x / h). A viscous force (Morris et al.
1997) adds to the momentum terms of each pair, a body force to each particle's rates.

The physics is given as values (:class:`RSPHPhysics`: the Riemann solver, the equation of
state, the viscosity and the wall rule, :mod:`engine.numerics.physics`), which select the
compiled code of every loop here: a loop is compiled once per combination of their classes.

Fluid particles 0..nrow-1 own a neighbour row; boundary particles j >= nrow appear as
neighbours and have no reconstruction: a fluid-boundary pair is a face, whose Q_R the wall rule
gives from the face's data (:class:`~engine.numerics.containers.Faces`, filled before the
passes: the boundary's prescribed states, or the boundary particle's own state). Each
``prange`` iteration writes only its own particle's (or pairs') numbers, so 1 and 2 threads
give identical results.

Three forms of the same rates:

* :func:`rsph_rates` - every pair from both of its rows (the oracle, tested against);
* :func:`rsph_pair_terms` then :func:`rsph_gather` - each pair's terms once, by the row that
  owns it (:mod:`engine.numerics.pairs`), by a vectorised pass (:func:`_pair_rows`) or a
  scalar one (:func:`_pair_rows_scalar`), then every particle sums its own: what the scheme
  uses;
* :func:`rsph_fit_divergence` - the corrected divergence forms (``corrected1``,
  ``corrected3``), from the pairs' flux tensors.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from ..basis import basis, evaluate
from ..fit import RCOND_MIN, min_stencil, solve_gj, test_functions
from ..kernel import dw_dr_over_r
from ..muscl import limit
from ..neighbours import EDGE2, pair_vector
from ..pairs import first_owned
from ..physics import (
    acceleration,
    face_mass,
    face_velocity,
    sound_speed,
    viscous,
    wall_state,
)
from ..riemann import flux_dot, flux_tensor, physical_tensor
from ..simd import gather_cols8

RECON_CONSTANT = 0
RECON_MUSCL = 1
RECON_WENO = 2
RECON_CODES = {"constant": RECON_CONSTANT, "muscl": RECON_MUSCL, "weno": RECON_WENO}

#: divergence forms of the rates (docs/design.md, "Divergence operators")
DIV_STANDARD = 0
DIV_RENORMALISED = 1
DIV_CORRECTED1 = 2
DIV_CORRECTED3 = 3
DIVERGENCE_CODES = {
    "standard": DIV_STANDARD,
    "renormalised": DIV_RENORMALISED,
    "corrected1": DIV_CORRECTED1,
    "corrected3": DIV_CORRECTED3,
}
TENSOR_FORMS = (DIV_CORRECTED1, DIV_CORRECTED3)

#: Q (n, 3) conserved variables (rho, rho u, rho w) of every particle; v0 (dim, n) transport
#: velocity; phi (n,) each particle's dissipation factor (1: the solver's; a pair takes the
#: larger of its two); L (nrow, 2, 2) the renormalisation matrices of the ``renormalised`` form
#: (unused otherwise)
RSPHState = namedtuple("RSPHState", "Q v0 phi L")
#: C (nrow, 3, nc) WENO coefficients in the basis x / h; grad (nrow, 3, 2) MUSCL gradients
Recon = namedtuple("Recon", "C grad")
#: dV, dm, dPx, dPz (nrow,) written
RSPHRates = namedtuple("RSPHRates", "dV dm dPx dPz")
#: everything one evaluation of the rates reads, in one flat container (Numba cannot pass a
#: tuple of tuples into a parallel loop's body): r, V of :class:`~engine.numerics.containers.
#: Points` (every particle); start, idx, ninner, L of :class:`~engine.numerics.containers.Rows`
#: (the fluid's rows, whose first ninner slots, |r_ij| <= 2h plus the skin, enter); ioff, pid,
#: owner of :class:`~engine.numerics.pairs.Pairs` (those rows' pair numbering); Q, v0, phi and
#: the renormalisation matrices M of :class:`RSPHState`; C, grad of :class:`Recon`; fstart, Qf
#: the start and the data of :class:`~engine.numerics.containers.Faces`. See :func:`make_stage`.
Stage = namedtuple("Stage", "r V start idx ninner L ioff pid owner Q v0 phi M C grad fstart Qf")


def make_stage(pts, rows, pairs, state, recon, faces) -> Stage:
    """The :class:`Stage` of these containers (``pairs`` None: a numbering of no pair, for
    :func:`rsph_rates`, which visits every slot)."""
    if pairs is None:
        ioff = np.zeros(1, np.int64)
        pid = np.zeros(0, np.int32)
        owner = np.zeros(0, np.bool_)
    else:
        ioff, pid, owner = pairs.ioff, pairs.pid, pairs.owner
    return Stage(
        pts.r,
        pts.V,
        rows.start,
        rows.idx,
        rows.ninner,
        rows.L,
        ioff,
        pid,
        owner,
        state.Q,
        state.v0,
        state.phi,
        state.L,
        recon.C,
        recon.grad,
        faces.start,
        faces.Q,
    )


#: the discretisation: h, the reconstruction's and the limiter's codes, the divergence form's
#: code
RSPHParams = namedtuple("RSPHParams", "h recon limiter divergence")
#: the physics (values of engine.numerics.physics and engine.numerics.riemann): riemann the
#: solver, eos the equation of state, viscosity, wall the wall rule
RSPHPhysics = namedtuple("RSPHPhysics", "riemann eos viscosity wall")


@njit(cache=True, inline="always", error_model="numpy")
def _muscl_half(g0, g1, dx, dz, dq, limiter):
    """Half the limited MUSCL increment of one component over the pair: 1/2 phi(g . r_ij, dQ)."""
    return 0.5 * limit(g0 * dx + g1 * dz, dq, limiter)


@njit(cache=True, inline="always", error_model="numpy")
def _weno_value(c0, c1, c2, c3, c4, xi, ze):
    """:func:`engine.numerics.basis.evaluate` of a degree-2 row, from scalars (the same sum)."""
    v = c0 * xi + c1 * ze
    v = v + c2 * xi * xi
    v = v + c3 * ze * ze
    v = v + c4 * xi * ze
    return v


@njit(cache=True, inline="always", error_model="numpy")
def _pair_states(i, j, face, dx, dz, n, stage, par, wall):
    """Q_L (particle i's reconstruction) and Q_R (particle j's, or at a face the wall rule's
    state) at the pair midpoint, as tuples (rho, rho u, rho w); n the unit vector from i to j."""
    Q = stage.Q
    C = stage.C
    grad = stage.grad
    Qf = stage.Qf
    h = par.h
    limiter = par.limiter
    if par.recon == RECON_CONSTANT:
        QL = (Q[i, 0], Q[i, 1], Q[i, 2])
        if face >= 0:
            return QL, wall_state(wall, QL, (Qf[face, 0], Qf[face, 1], Qf[face, 2]), n)
        return QL, (Q[j, 0], Q[j, 1], Q[j, 2])
    if par.recon == RECON_MUSCL:
        q0 = Q[j, 0] - Q[i, 0]
        q1 = Q[j, 1] - Q[i, 1]
        q2 = Q[j, 2] - Q[i, 2]
        rl = Q[i, 0] + _muscl_half(grad[i, 0, 0], grad[i, 0, 1], dx, dz, q0, limiter)
        mxl = Q[i, 1] + _muscl_half(grad[i, 1, 0], grad[i, 1, 1], dx, dz, q1, limiter)
        mzl = Q[i, 2] + _muscl_half(grad[i, 2, 0], grad[i, 2, 1], dx, dz, q2, limiter)
        QL = (rl, mxl, mzl)
        if face >= 0:
            return QL, wall_state(wall, QL, (Qf[face, 0], Qf[face, 1], Qf[face, 2]), n)
        rr = Q[j, 0] - _muscl_half(grad[j, 0, 0], grad[j, 0, 1], dx, dz, q0, limiter)
        mxr = Q[j, 1] - _muscl_half(grad[j, 1, 0], grad[j, 1, 1], dx, dz, q1, limiter)
        mzr = Q[j, 2] - _muscl_half(grad[j, 2, 0], grad[j, 2, 1], dx, dz, q2, limiter)
        return QL, (rr, mxr, mzr)
    hx = 0.5 * dx / h
    hz = 0.5 * dz / h
    rl = Q[i, 0] + evaluate(C[i, 0], hx, hz)
    mxl = Q[i, 1] + evaluate(C[i, 1], hx, hz)
    mzl = Q[i, 2] + evaluate(C[i, 2], hx, hz)
    QL = (rl, mxl, mzl)
    if face >= 0:
        return QL, wall_state(wall, QL, (Qf[face, 0], Qf[face, 1], Qf[face, 2]), n)
    rr = Q[j, 0] + evaluate(C[j, 0], -hx, -hz)
    mxr = Q[j, 1] + evaluate(C[j, 1], -hx, -hz)
    mzr = Q[j, 2] + evaluate(C[j, 2], -hx, -hz)
    return QL, (rr, mxr, mzr)


@njit(cache=True, inline="always", error_model="numpy")
def _pair_gradient(i, j, nrow, dx, dz, r, h, divergence, L):
    """The pair's operator gradient G_ij: grad_i W_ij, or 1/2 (L_i + L_j) grad_i W_ij."""
    f1 = dw_dr_over_r(r, h)
    gx = -f1 * dx  # grad_i W_ij = W'/r (r_i - r_j)
    gz = -f1 * dz
    if divergence != DIV_RENORMALISED:
        return gx, gz
    # a boundary particle has no matrix: its fluid partner's (explicit int64: prange's index is
    # unsigned, idx is int32, and their mix would unify to float)
    jj = np.int64(i)
    if j < nrow:
        jj = np.int64(j)
    a = 0.5 * (L[i, 0, 0] + L[jj, 0, 0])
    b = 0.5 * (L[i, 0, 1] + L[jj, 0, 1])
    c = 0.5 * (L[i, 1, 0] + L[jj, 1, 0])
    d = 0.5 * (L[i, 1, 1] + L[jj, 1, 1])
    return a * gx + b * gz, c * gx + d * gz


@njit(cache=True, inline="always", error_model="numpy")
def _primitive(Q, k):
    """(rho, vx, vz) of particle k from its conserved variables."""
    rho = Q[k, 0]
    return rho, Q[k, 1] / rho, Q[k, 2] / rho


@njit(cache=True, inline="always", error_model="numpy")
def _face_transport(i, j, face, v0x, v0z, wall):
    """The pair's transport velocity: (v0_i + v0_j) / 2, or at a face the wall rule's."""
    if face >= 0:
        return face_velocity(wall, (v0x[i], v0z[i]), (v0x[j], v0z[j]))
    return 0.5 * (v0x[i] + v0x[j]), 0.5 * (v0z[i] + v0z[j])


@njit(cache=True, inline="always", error_model="numpy")
def _pair_flux(i, j, face, dx, dz, r, stage, par, phys):
    """(F_ij . G_ij, with the viscous force in its momentum rows, and (v0_j - v0_i) . G_ij)
    of one pair: eqs. (5), (6), (10)."""
    v0x = stage.v0[0]
    v0z = stage.v0[1]
    phi = stage.phi
    nrow = stage.start.shape[0] - 1
    gx, gz = _pair_gradient(i, j, nrow, dx, dz, r, par.h, par.divergence, stage.M)
    nx = dx / r
    nz = dz / r
    QL, QR = _pair_states(i, j, face, dx, dz, (nx, nz), stage, par, phys.wall)
    vbx, vbz = _face_transport(i, j, face, v0x, v0z, phys.wall)
    ph = max(phi[i], phi[j]) if j < nrow else phi[i]
    fr, fx, fz = flux_dot(phys.riemann, phys.eos, QL, QR, (vbx, vbz), (gx, gz), (nx, nz), ph)
    if face >= 0:
        fr = face_mass(phys.wall, fr)
    # k_ij = (r_ij . grad_i W_ij) / |r_ij|^2 = W'(r) / r (engine.numerics.physics.laminar)
    k = dw_dr_over_r(r, par.h)
    fx, fz = viscous(
        phys.viscosity,
        (fx, fz),
        _primitive(stage.Q, i),
        _primitive(stage.Q, j),
        k,
        0.5,
        (nx, nz),
    )
    return fr, fx, fz, (v0x[j] - v0x[i]) * gx + (v0z[j] - v0z[i]) * gz


def rsph_rates(stage, par, phys, out):
    """The RSPH rates, eqs. (5) and (6), with the solver's flux: the full-list form.

    Every pair is visited from both of its rows (the reference the half-pair form,
    :func:`rsph_pair_terms` and :func:`rsph_gather`, which the scheme uses, is tested against).
    The conservative divergence forms only (``standard``, ``renormalised``).

        dV_i/dt = V_i sum_j V_j (v0_j - v0_i) . G_ij                          (6)
        dm_i/dt = -V_i sum_j V_j 2 F^rho_ij  . G_ij                            (5)
        dP_i/dt = -V_i sum_j V_j 2 F^rhov_ij . G_ij                            (5)

    ``stage`` (:class:`Stage`; its pair numbering unused), ``par`` (:class:`RSPHParams`),
    ``phys`` (:class:`RSPHPhysics`); ``out`` (:class:`RSPHRates`) written. A boundary particle
    j (j >= nrow) is a face (faces numbered in slot order over each row's inner part) when face
    states are given (``fstart`` of length nrow + 1), else its own state is Q_R. Chunks of rows
    (:func:`_rates_rows`).
    """
    _rates_pass(stage, par, *phys, out)


@njit(cache=True, parallel=True, error_model="numpy")
def _rates_pass(stage, par, riemann, eos, viscosity, wall, out):
    """:func:`rsph_rates` in chunks of rows. A parallel kernel takes the physics as its four
    values: Numba cannot compile a parallel loop in a function that takes a tuple of tuples."""
    nrow = stage.start.shape[0] - 1
    nchunk = max(1, min(nrow, 256))
    per = (nrow + nchunk - 1) // nchunk
    for c in prange(nchunk):
        _rates_rows(
            c * per, min(nrow, (c + 1) * per), stage, par, riemann, eos, viscosity, wall, out
        )


@njit(cache=True, error_model="numpy")
def _rates_rows(lo, hi, stage, par, riemann, eos, viscosity, wall, out):
    """:func:`rsph_rates` for rows lo..hi-1."""
    phys = RSPHPhysics(riemann, eos, viscosity, wall)
    x = stage.r[0]
    z = stage.r[1]
    V = stage.V
    start = stage.start
    idx = stage.idx
    ninner = stage.ninner
    Lx = stage.L[0]
    Lz = stage.L[1]
    h = par.h
    fstart = stage.fstart
    dV = out.dV
    dm = out.dm
    dPx = out.dPx
    dPz = out.dPz
    nrow = start.shape[0] - 1
    use_faces = fstart.shape[0] == nrow + 1
    supp2 = 4.0 * h * h * EDGE2  # W vanishes at 2h: the margin only saves work
    for i in range(lo, hi):
        aV = 0.0
        am = 0.0
        ax = 0.0
        az = 0.0
        kf = fstart[i] if use_faces else 0
        for s in range(start[i], start[i] + ninner[i]):
            j = idx[s]
            face = -1
            if use_faces and j >= nrow:
                # faces are numbered in slot order over the inner part: count every one
                face = kf
                kf += 1
            dx, dz = pair_vector(x[i], z[i], x[j], z[j], Lx, Lz)
            d2 = dx * dx + dz * dz
            if d2 > supp2 or d2 == 0.0:
                continue  # outside the kernel support (Verlet skin) or coincident
            fr, fx, fz, fv = _pair_flux(i, j, face, dx, dz, math.sqrt(d2), stage, par, phys)
            Vj = V[j]
            am += Vj * fr
            ax += Vj * fx
            az += Vj * fz
            aV += Vj * fv
        dV[i] = V[i] * aV
        dm[i] = -2.0 * V[i] * am
        dPx[i] = -2.0 * V[i] * ax
        dPz[i] = -2.0 * V[i] * az


@njit(cache=True, parallel=True, error_model="numpy")
def hydrostatic_slopes(Q, force, eos, pts, h, C):
    """C[i] (nrow, 3, nc): the hydrostatic reconstruction of the constant scheme under a body
    force g: Q_i extrapolated to the pair midpoint with the hydrostatic density gradient
    grad rho = rho g / c^2 (dp = c^2 drho = rho g . dr), the velocity kept, as linear
    coefficients in the basis x / h (the pair passes evaluate them as WENO's).

    In still water (the exponential profile of dp/dz = -rho g) the two sides of every face then
    agree to O((g dx / c^2)^2), so the solver's dissipation, which acts on their difference,
    leaves the water still: a well-balanced scheme (docs/design.md, "Walls, gravity and the
    free surface")."""
    x = pts.r[0]
    z = pts.r[1]
    for i in prange(C.shape[0]):
        gx, gz = acceleration(force, x[i], z[i])
        c = sound_speed(eos, Q[i, 0])
        s = h / (c * c)
        for k in range(3):
            C[i, k, 0] = Q[i, k] * gx * s
            C[i, k, 1] = Q[i, k] * gz * s
            for m in range(2, C.shape[2]):
                C[i, k, m] = 0.0


@njit(cache=True, parallel=True, error_model="numpy")
def renormalisation(pts, rows, h, L):
    """L_i = M_i^-1, M_i = sum_j V_j grad_i W_ij (x) (r_j - r_i) over the kernel support.

    With it sum_j V_j (f_j - f_i) L_i grad_i W_ij is exact for linear f (first-order
    consistency, the kernel-gradient renormalisation of Randles and Libersky 1996, Bonet and Lok
    1999). A singular M (too few neighbours) leaves L_i = I.
    """
    x = pts.r[0]
    z = pts.r[1]
    V = pts.V
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.L[0]
    Lz = rows.L[1]
    supp2 = 4.0 * h * h * EDGE2
    for i in prange(start.shape[0] - 1):
        m00 = 0.0
        m01 = 0.0
        m10 = 0.0
        m11 = 0.0
        for s in range(start[i], start[i] + ninner[i]):
            j = idx[s]
            dx, dz = pair_vector(x[i], z[i], x[j], z[j], Lx, Lz)
            d2 = dx * dx + dz * dz
            if d2 > supp2 or d2 == 0.0:
                continue
            f = -dw_dr_over_r(math.sqrt(d2), h) * V[j]  # V_j grad_i W_ij = f (dx, dz)
            m00 += f * dx * dx
            m01 += f * dx * dz
            m10 += f * dz * dx
            m11 += f * dz * dz
        det = m00 * m11 - m01 * m10
        if abs(det) <= 1e-12 * (m00 * m00 + m11 * m11 + 1e-300):
            L[i, 0, 0] = 1.0
            L[i, 0, 1] = 0.0
            L[i, 1, 0] = 0.0
            L[i, 1, 1] = 1.0
        else:
            L[i, 0, 0] = m11 / det
            L[i, 0, 1] = -m01 / det
            L[i, 1, 0] = -m10 / det
            L[i, 1, 1] = m00 / det


#: the vectorised half-pair pass (:func:`_pair_rows`) works on blocks of a row's owned pairs,
#: PBLOCK at a time, in one work array of rows of PBLOCK numbers: the pair vector, the partner's
#: state, transport velocity and dissipation factor, whether it is a face and the face's state,
#: its reconstruction (MUSCL gradients or WENO coefficients), its renormalisation matrix, then
#: the four results. Rows of a compile-time length keep LLVM's dependence analysis exact (no
#: run-time alias checks between them).
PBLOCK = 64
_W_DX = 0
_W_DZ = 1
_W_Q = 2  # 3 rows
_W_V0 = 5  # 2 rows
_W_PH = 7
_W_FACE = 8
_W_QF = 9  # 3 rows
_W_REC = 12  # 15 rows (WENO coefficients, component-major) or 6 (MUSCL gradients)
_W_L = 27  # 4 rows
_W_OUT = 31  # 4 rows
_W_ROWS = 35


@njit(cache=True, inline="always", error_model="numpy")
def _block_geometry(W, c, h, renorm, la, lb, lc, ld):
    """Column c's pair vector, then (d2, G_ij, n_ij, W'(r)/r) as :func:`_pair_gradient` and
    :func:`_pair_flux` compute them (the renormalised G with particle i's matrix (la..ld) and
    the partner's, W's rows _W_L..)."""
    B = PBLOCK
    dx = W[_W_DX * B + c]
    dz = W[_W_DZ * B + c]
    d2 = dx * dx + dz * dz
    r = math.sqrt(d2)
    f1 = dw_dr_over_r(r, h)
    gx = -f1 * dx
    gz = -f1 * dz
    if renorm:
        a = 0.5 * (la + W[_W_L * B + c])
        b = 0.5 * (lb + W[(_W_L + 1) * B + c])
        cc = 0.5 * (lc + W[(_W_L + 2) * B + c])
        d = 0.5 * (ld + W[(_W_L + 3) * B + c])
        gx, gz = a * gx + b * gz, cc * gx + d * gz
    return dx, dz, (d2, gx, gz, dx / r, dz / r, f1)


@njit(cache=True, inline="always", error_model="numpy")
def _block_terms(W, c, QL, QR, v0i, qi, g, phys, supp2):
    """Column c's four terms into W's result rows: the solver's flux of the midpoint states
    (Q_L, then Q_R, or the wall rule's state if the partner is a face), the viscous force,
    zeros outside the support. ``v0i`` and ``qi`` (rho, vx, vz) are particle i's."""
    d2, gx, gz, nx, nz, f1 = g
    B = PBLOCK
    isf = W[_W_FACE * B + c] != 0.0
    Qw = wall_state(
        phys.wall,
        QL,
        (W[_W_QF * B + c], W[(_W_QF + 1) * B + c], W[(_W_QF + 2) * B + c]),
        (nx, nz),
    )
    rr = Qw[0] if isf else QR[0]
    mxr = Qw[1] if isf else QR[1]
    mzr = Qw[2] if isf else QR[2]
    vxi, vzi = v0i
    vxj = W[_W_V0 * B + c]
    vzj = W[(_W_V0 + 1) * B + c]
    fvx, fvz = face_velocity(phys.wall, v0i, (vxj, vzj))
    fr, fx, fz = flux_dot(
        phys.riemann,
        phys.eos,
        QL,
        (rr, mxr, mzr),
        (fvx if isf else 0.5 * (vxi + vxj), fvz if isf else 0.5 * (vzi + vzj)),
        (gx, gz),
        (nx, nz),
        W[_W_PH * B + c],
    )
    fr = face_mass(phys.wall, fr) if isf else fr
    rho_j = W[_W_Q * B + c]
    qj = (rho_j, W[(_W_Q + 1) * B + c] / rho_j, W[(_W_Q + 2) * B + c] / rho_j)
    fx, fz = viscous(phys.viscosity, (fx, fz), qi, qj, f1, 0.5, (nx, nz))  # k_ij = W'(r) / r
    fv = (vxj - vxi) * gx + (vzj - vzi) * gz
    out = (d2 > supp2) | (d2 == 0.0)  # outside the support (Verlet skin) or coincident
    W[_W_OUT * B + c] = 0.0 if out else fr
    W[(_W_OUT + 1) * B + c] = 0.0 if out else fx
    W[(_W_OUT + 2) * B + c] = 0.0 if out else fz
    W[(_W_OUT + 3) * B + c] = 0.0 if out else fv


@njit(cache=True, inline="always", error_model="numpy")
def _weno_partner(W, row, c, hx, hz):
    """The partner's WENO increment of one component at the midpoint (-hx, -hz) from its five
    coefficients, W's rows row .. row + 4 in column c."""
    B = PBLOCK
    return _weno_value(
        W[row + c],
        W[row + B + c],
        W[row + 2 * B + c],
        W[row + 3 * B + c],
        W[row + 4 * B + c],
        -hx,
        -hz,
    )


@njit(cache=True, inline="always", error_model="numpy")
def _pair_block(i, n, p0, W, F, stage, par, phys, supp2):
    """The owned pairs of row i gathered in W (columns 0..n-1, consecutive pair ids from p0):
    their terms (F_ij . G_ij, (v0_j - v0_i) . G_ij) computed column by column, then stored at
    F[p0 + c].

    The column loop reads W alone and writes W's result rows, with no call, gather or branch
    that depends on the data (a face or a pair outside the support is a select; the helpers
    and the physics are inlined, and this runs without reference counting): LLVM vectorises
    it. Particle i's own data are read once, before it. Every lane does the operations of
    :func:`_pair_flux`, so the terms are bit-identical to the scalar pass.
    """
    h = par.h
    limiter = par.limiter
    renorm = par.divergence == DIV_RENORMALISED
    Q = stage.Q
    L = stage.M
    C = stage.C
    grad = stage.grad
    qi0 = Q[i, 0]
    qi1 = Q[i, 1]
    qi2 = Q[i, 2]
    v0i = (stage.v0[0][i], stage.v0[1][i])
    qi = (qi0, qi1 / qi0, qi2 / qi0)
    la = L[i, 0, 0]
    lb = L[i, 0, 1]
    lc = L[i, 1, 0]
    ld = L[i, 1, 1]
    B = PBLOCK
    if par.recon == RECON_MUSCL:
        g00 = grad[i, 0, 0]
        g01 = grad[i, 0, 1]
        g10 = grad[i, 1, 0]
        g11 = grad[i, 1, 1]
        g20 = grad[i, 2, 0]
        g21 = grad[i, 2, 1]
        for c in range(n):
            dx, dz, g = _block_geometry(W, c, h, renorm, la, lb, lc, ld)
            qj0 = W[_W_Q * B + c]
            qj1 = W[(_W_Q + 1) * B + c]
            qj2 = W[(_W_Q + 2) * B + c]
            q0 = qj0 - qi0
            q1 = qj1 - qi1
            q2 = qj2 - qi2
            QL = (
                qi0 + _muscl_half(g00, g01, dx, dz, q0, limiter),
                qi1 + _muscl_half(g10, g11, dx, dz, q1, limiter),
                qi2 + _muscl_half(g20, g21, dx, dz, q2, limiter),
            )
            QR = (
                qj0 - _muscl_half(W[_W_REC * B + c], W[(_W_REC + 1) * B + c], dx, dz, q0, limiter),
                qj1
                - _muscl_half(
                    W[(_W_REC + 2) * B + c], W[(_W_REC + 3) * B + c], dx, dz, q1, limiter
                ),
                qj2
                - _muscl_half(
                    W[(_W_REC + 4) * B + c], W[(_W_REC + 5) * B + c], dx, dz, q2, limiter
                ),
            )
            _block_terms(W, c, QL, QR, v0i, qi, g, phys, supp2)
    else:
        ci00 = C[i, 0, 0]
        ci01 = C[i, 0, 1]
        ci02 = C[i, 0, 2]
        ci03 = C[i, 0, 3]
        ci04 = C[i, 0, 4]
        ci10 = C[i, 1, 0]
        ci11 = C[i, 1, 1]
        ci12 = C[i, 1, 2]
        ci13 = C[i, 1, 3]
        ci14 = C[i, 1, 4]
        ci20 = C[i, 2, 0]
        ci21 = C[i, 2, 1]
        ci22 = C[i, 2, 2]
        ci23 = C[i, 2, 3]
        ci24 = C[i, 2, 4]
        R = _W_REC * B
        for c in range(n):
            dx, dz, g = _block_geometry(W, c, h, renorm, la, lb, lc, ld)
            hx = 0.5 * dx / h
            hz = 0.5 * dz / h
            QL = (
                qi0 + _weno_value(ci00, ci01, ci02, ci03, ci04, hx, hz),
                qi1 + _weno_value(ci10, ci11, ci12, ci13, ci14, hx, hz),
                qi2 + _weno_value(ci20, ci21, ci22, ci23, ci24, hx, hz),
            )
            QR = (
                W[_W_Q * B + c] + _weno_partner(W, R, c, hx, hz),
                W[(_W_Q + 1) * B + c] + _weno_partner(W, R + 5 * B, c, hx, hz),
                W[(_W_Q + 2) * B + c] + _weno_partner(W, R + 10 * B, c, hx, hz),
            )
            _block_terms(W, c, QL, QR, v0i, qi, g, phys, supp2)
    for c in range(n):
        p = p0 + c
        F[p, 0] = W[_W_OUT * B + c]
        F[p, 1] = W[(_W_OUT + 1) * B + c]
        F[p, 2] = W[(_W_OUT + 2) * B + c]
        F[p, 3] = W[(_W_OUT + 3) * B + c]


@njit(cache=True, inline="always", error_model="numpy")
def _gather_partner(W, n, j, ri, stage):
    """Column n of W: the pair vector r_j - r_i (``ri`` = (x_i, z_i)), the partner's state and
    transport velocity."""
    B = PBLOCK
    r = stage.r
    Q = stage.Q
    v0 = stage.v0
    dx, dz = pair_vector(ri[0], ri[1], r[0][j], r[1][j], stage.L[0], stage.L[1])
    W[_W_DX * B + n] = dx
    W[_W_DZ * B + n] = dz
    W[_W_Q * B + n] = Q[j, 0]
    W[(_W_Q + 1) * B + n] = Q[j, 1]
    W[(_W_Q + 2) * B + n] = Q[j, 2]
    W[_W_V0 * B + n] = v0[0][j]
    W[(_W_V0 + 1) * B + n] = v0[1][j]


@njit(cache=True, parallel=True, error_model="numpy")
def _pack_partners(stage, TP):
    """TP[j] = (x, z, Q0, Q1, Q2, v0x, v0z, phi) of every particle j: W's rows _W_DX .. _W_PH
    in that order, one 64-byte row a particle (:func:`_gather_fluid`)."""
    x = stage.r[0]
    z = stage.r[1]
    Q = stage.Q
    v0x = stage.v0[0]
    v0z = stage.v0[1]
    phi = stage.phi
    for j in prange(x.shape[0]):
        TP[j, 0] = x[j]
        TP[j, 1] = z[j]
        TP[j, 2] = Q[j, 0]
        TP[j, 3] = Q[j, 1]
        TP[j, 4] = Q[j, 2]
        TP[j, 5] = v0x[j]
        TP[j, 6] = v0z[j]
        TP[j, 7] = phi[j]


@njit(cache=True, inline="always", error_model="numpy")
def _gather_fluid(W, Jb, TP, idx, sl, m, xi, zi, phi_i, Lx, Lz):
    """Columns 0 .. m-1 of W: the fluid partners idx[sl .. sl + m-1], as :func:`_gather_partner`
    and the pass's fluid loop write them (pair vector, state, transport velocity, max(phi_i,
    phi_j), not a face), their numbers in Jb: their packed rows eight at a time
    (:func:`engine.numerics.simd.gather_cols8`), then the differences, the images and the
    maxima in a vectorised loop. The same operations on the same numbers: the same bits."""
    B = PBLOCK
    gather_cols8(TP, idx[sl:], m, W, _W_DX, B, 8)
    for c in range(m):
        dx, dz = pair_vector(xi, zi, W[_W_DX * B + c], W[_W_DZ * B + c], Lx, Lz)
        W[_W_DX * B + c] = dx
        W[_W_DZ * B + c] = dz
        W[_W_PH * B + c] = max(phi_i, W[_W_PH * B + c])
        W[_W_FACE * B + c] = 0.0
        Jb[c] = idx[sl + c]


@njit(cache=True, inline="always", error_model="numpy")
def _recon_cols(W, Jb, nj, muscl, C, grad):
    """Columns 0 .. nj-1 of W: the reconstructions (MUSCL gradients or WENO coefficients) of
    the partners Jb[0 .. nj-1], eight a step (:func:`engine.numerics.simd.gather_cols8`)."""
    if muscl:
        gather_cols8(grad, Jb, nj, W, _W_REC, PBLOCK, 6)
    else:
        gather_cols8(C, Jb, nj, W, _W_REC, PBLOCK, 15)


@njit(cache=True, inline="always", error_model="numpy")
def _gather_matrix(W, n, j, L):
    """Column n of W: particle j's renormalisation matrix."""
    B = PBLOCK
    W[_W_L * B + n] = L[j, 0, 0]
    W[(_W_L + 1) * B + n] = L[j, 0, 1]
    W[(_W_L + 2) * B + n] = L[j, 1, 0]
    W[(_W_L + 3) * B + n] = L[j, 1, 1]


#: one chunk's work arrays of the vectorised pass: W (_W_ROWS * PBLOCK) the block, Jb (PBLOCK,)
#: int64 the partners' numbers, TP (n, 8) the packed partner table (:func:`_pack_partners`,
#: shared by the chunks)
PairWork = namedtuple("PairWork", "W Jb TP")


@njit(cache=True, error_model="numpy", _nrt=False)
def _row_block(i, sl, kb, e, kf, stage, par, work):
    """One block of row i's owned pairs, from slot sl: up to PBLOCK of them and their partners'
    reconstructions gathered into the work array W, for :func:`_pair_block`. Returns (n, sl,
    kf): the block's pairs, the next slot and the next face.

    The fluid partners (slots sl .. kb-1 of the owned tail) come first, their packed rows
    ``TP`` (:func:`_pack_partners`) eight at a time by :func:`_gather_fluid`; the boundary
    particles (slots kb .. e-1, faces if the stage has them, numbered from kf) after them, by
    scalar loads; then the partners' reconstructions eight at a time (:func:`_recon_cols`)
    from their numbers kept in Jb. A fluid column leaves W's face-state rows as they are (the
    block reads them only through a select on the face flag). Nothing here depends on the
    physics: a function of its own, not inlined into :func:`_pair_rows`, so that it is
    compiled once however many combinations of physics values a process runs
    (docs/performance.md, "Cold compilation"). One call site of the reconstructions' gather,
    so that it is inlined once.
    """
    W = work.W
    Jb = work.Jb
    TP = work.TP
    L = stage.M
    idx = stage.idx
    Lx = stage.L[0]
    Lz = stage.L[1]
    Qf = stage.Qf
    nrow = stage.start.shape[0] - 1
    use_faces = stage.fstart.shape[0] == nrow + 1
    muscl = par.recon == RECON_MUSCL
    renorm = par.divergence == DIV_RENORMALISED
    xi = stage.r[0][i]
    zi = stage.r[1][i]
    phi_i = stage.phi[i]
    B = PBLOCK
    n = 0
    nj = 0
    if sl < kb:
        n = min(B, kb - sl)
        # no periodic direction: _gather_fluid's vectorised loop in a copy without the minimum
        # image, whose selects LLVM otherwise computes in every lane (docs/performance.md)
        if Lx == 0.0 and Lz == 0.0:  # a copy without the image code (L = 0 a constant in it)
            _gather_fluid(W, Jb, TP, idx, sl, n, xi, zi, phi_i, 0.0, 0.0)
        else:
            _gather_fluid(W, Jb, TP, idx, sl, n, xi, zi, phi_i, Lx, Lz)
        nj = n
        if renorm:
            for c in range(n):
                _gather_matrix(W, c, idx[sl + c], L)
        sl += n
    while n < B and kb <= sl < e:
        j = idx[sl]
        _gather_partner(W, n, j, (xi, zi), stage)
        W[_W_PH * B + n] = phi_i
        if use_faces:
            # the wall rule's data; the partner's reconstruction is not used
            W[_W_FACE * B + n] = 1.0
            for k in range(3):
                W[(_W_QF + k) * B + n] = Qf[kf, k]
            kf += 1
            for k in range(15 if not muscl else 6):
                W[(_W_REC + k) * B + n] = 0.0
        else:
            W[_W_FACE * B + n] = 0.0
            Jb[n] = j
            nj = n + 1
        if renorm:
            # a boundary particle has no matrix: its fluid partner's
            _gather_matrix(W, n, i, L)
        n += 1
        sl += 1
    _recon_cols(W, Jb, nj, muscl, stage.C, stage.grad)
    return n, sl, kf


@njit(cache=True, error_model="numpy", _nrt=False)
def _pair_rows(lo, hi, stage, par, riemann, eos, viscosity, wall, work, F):
    """:func:`rsph_pair_terms` for rows lo..hi-1, conservative forms, MUSCL or degree-2 WENO.

    Each row's owned pairs go in blocks of up to PBLOCK through the work array W: gathered and
    reconstructed by :func:`_row_block`, which does not depend on the physics and is compiled
    once, then their terms computed vectorised by :func:`_pair_block`, the part inlined
    here and so compiled for each combination of physics values. The terms are those of the
    scalar pass, bit for bit. The owned pairs are the tail of the row's sorted inner part,
    fluid partners first and boundary particles (faces) last, so the gather is two loops with
    no per-slot test of ownership or of being a face (docs/performance.md); the fluid partners
    start a block at column 0. Compiled without reference counting, like
    :func:`engine.numerics.weno._weno_rows_fast` (it allocates nothing and returns no array),
    so that the inlined helpers taking arrays and containers add no calls to the loops. The
    physics comes as its four values (:class:`RSPHPhysics`' fields), as the calling parallel
    kernel takes them.
    """
    phys = RSPHPhysics(riemann, eos, viscosity, wall)
    W = work.W
    start = stage.start
    idx = stage.idx
    ninner = stage.ninner
    fstart = stage.fstart
    ioff = stage.ioff
    pid = stage.pid
    nrow = start.shape[0] - 1
    use_faces = fstart.shape[0] == nrow + 1
    supp2 = 4.0 * par.h * par.h * EDGE2
    for i in range(lo, hi):
        s0 = start[i]
        e = s0 + ninner[i]
        # the sorted inner part's owned tail: fluid partners j > i, then the boundary particles
        # (j >= nrow), whose ids are consecutive from p0 (engine.numerics.pairs)
        k0 = first_owned(idx, s0, e, i)
        kb = first_owned(idx, k0, e, nrow - 1)
        p0 = pid[ioff[i] + (k0 - s0)] if k0 < e else 0
        # faces are numbered in slot order over the inner part, and all of them are owned
        kf = fstart[i] if use_faces else 0
        sl = k0
        while sl < e:
            n, sl, kf = _row_block(i, sl, kb, e, kf, stage, par, work)
            _pair_block(i, n, p0, W, F, stage, par, phys, supp2)
            p0 += n


@njit(cache=True, error_model="numpy", _nrt=False)
def _pair_rows_scalar(lo, hi, stage, par, riemann, eos, viscosity, wall, F):
    """:func:`rsph_pair_terms` for rows lo..hi-1 by the scalar loop: the corrected (tensor)
    forms and the reconstructions the vectorised :func:`_pair_rows` does not cover.

    A function of its own, called from the chunk loop, rather than the body of a ``prange``:
    Numba's parfor passes and the gufunc built from a loop body re-type and re-lower all the
    code inlined into it, which made this loop the largest part of the pass's cold
    compilation (docs/performance.md, "Cold compilation"). Without reference counting, as
    :func:`_pair_rows` (it allocates nothing); the physics as its four values, as there.
    """
    phys = RSPHPhysics(riemann, eos, viscosity, wall)
    x = stage.r[0]
    z = stage.r[1]
    Q = stage.Q
    v0x = stage.v0[0]
    v0z = stage.v0[1]
    phi = stage.phi
    start = stage.start
    idx = stage.idx
    ninner = stage.ninner
    Lx = stage.L[0]
    Lz = stage.L[1]
    fstart = stage.fstart
    ioff = stage.ioff
    pid = stage.pid
    owner = stage.owner
    h = par.h
    nrow = start.shape[0] - 1
    use_faces = fstart.shape[0] == nrow + 1
    tensor = par.divergence == DIV_CORRECTED1 or par.divergence == DIV_CORRECTED3
    width = F.shape[1]
    supp2 = 4.0 * h * h * EDGE2
    for i in range(lo, hi):
        kf = fstart[i] if use_faces else 0
        for r in range(ninner[i]):
            j = idx[start[i] + r]
            face = -1
            if use_faces and j >= nrow:
                face = kf
                kf += 1
            if not owner[ioff[i] + r]:
                continue
            p = pid[ioff[i] + r]
            dx, dz = pair_vector(x[i], z[i], x[j], z[j], Lx, Lz)
            d2 = dx * dx + dz * dz
            if d2 > supp2 or d2 == 0.0:
                for c in range(width):
                    F[p, c] = 0.0
                continue
            rr_ = math.sqrt(d2)
            if tensor:
                n = (dx / rr_, dz / rr_)
                QL, QR = _pair_states(i, j, face, dx, dz, n, stage, par, phys.wall)
                vbx, vbz = _face_transport(i, j, face, v0x, v0z, phys.wall)
                ph = max(phi[i], phi[j]) if j < nrow else phi[i]
                t = flux_tensor(phys.riemann, phys.eos, QL, QR, (vbx, vbz), n, ph)
                for c in range(6):
                    F[p, c] = t[c]
                if face >= 0:
                    F[p, 0] = face_mass(phys.wall, t[0])
                    F[p, 1] = face_mass(phys.wall, t[1])
                F[p, 6] = vbx
                F[p, 7] = vbz
                if width > 8:
                    # the viscous force of the pair, summed apart (rsph_fit_divergence)
                    k = dw_dr_over_r(rr_, h)  # k_ij of the viscous term
                    tx, tz = viscous(
                        phys.viscosity,
                        (0.0, 0.0),
                        _primitive(Q, i),
                        _primitive(Q, j),
                        k,
                        0.5,
                        n,
                    )
                    F[p, 8] = tx
                    F[p, 9] = tz
            else:
                fr, fx, fz, fv = _pair_flux(i, j, face, dx, dz, rr_, stage, par, phys)
                F[p, 0] = fr
                F[p, 1] = fx
                F[p, 2] = fz
                F[p, 3] = fv


def rsph_pair_terms(stage, par, phys, F):
    """First pass of the half-pair rates: each pair's terms once, by the row that owns it.

    Conservative forms: F (npairs, 4) written: (F_ij . G_ij, the same for the momentum
    components with the viscous force, (v0_j - v0_i) . G_ij) for the owner i of pair (i, j)
    (:mod:`engine.numerics.pairs`). Corrected forms: F (npairs, 8): the flux tensor
    (:func:`engine.numerics.riemann.flux_tensor`, six components) and the pair's transport
    velocity (v0_i + v0_j) / 2, then, when F has 10 columns, the pair's viscous momentum terms.
    Zeros outside the kernel support. Arguments as for :func:`rsph_rates`.
    """
    # two compiled kernels, chosen here, so that a run compiles only the one it takes
    # (docs/performance.md, "Cold compilation")
    tensor = par.divergence in TENSOR_FORMS
    C = stage.C
    if not tensor and (par.recon == RECON_MUSCL or (par.recon == RECON_WENO and C.shape[2] == 5)):
        n = stage.r.shape[1]
        if any(a.shape[0] != n for a in (stage.Q, stage.v0[0], stage.v0[1], stage.phi)):
            # the packed table reads every particle's state, not only the neighbours'
            raise ValueError("rsph_pair_terms: Q, v0 and phi need a row for every particle")
        _pair_terms_vector(stage, par, *phys, F)
    else:
        _pair_terms_scalar(stage, par, *phys, F)


@njit(cache=True, parallel=True, error_model="numpy")
def _pair_terms_vector(stage, par, riemann, eos, viscosity, wall, F):
    """:func:`rsph_pair_terms` by the vectorised pass (:func:`_pair_rows`), in chunks of rows
    with their work arrays (the physics as its four values, as :func:`_rates_pass`)."""
    TP = np.empty((stage.r.shape[1], 8))
    _pack_partners(stage, TP)
    nrow = stage.start.shape[0] - 1
    nchunk = max(1, min(nrow, 256))
    per = (nrow + nchunk - 1) // nchunk
    for c in prange(nchunk):
        work = PairWork(np.zeros(_W_ROWS * PBLOCK), np.zeros(PBLOCK, np.int64), TP)
        lo = c * per
        hi = min(nrow, (c + 1) * per)
        _pair_rows(lo, hi, stage, par, riemann, eos, viscosity, wall, work, F)


@njit(cache=True, parallel=True, error_model="numpy")
def _pair_terms_scalar(stage, par, riemann, eos, viscosity, wall, F):
    """:func:`rsph_pair_terms` by the scalar loop (:func:`_pair_rows_scalar`), in chunks of
    rows."""
    nrow = stage.start.shape[0] - 1
    nchunk = max(1, min(nrow, 256))
    per = (nrow + nchunk - 1) // nchunk
    for c in prange(nchunk):
        lo = c * per
        hi = min(nrow, (c + 1) * per)
        _pair_rows_scalar(lo, hi, stage, par, riemann, eos, viscosity, wall, F)


@njit(cache=True, parallel=True, error_model="numpy")
def rsph_gather(stage, F, out):
    """Second pass (conservative forms): each particle sums its pairs' terms in slot order.

    The non-owner side of a pair takes the owner's terms with G_ji = -G_ij and F_ji = F_ij: the
    flux terms change sign, (v0_i - v0_j) . G_ji = (v0_j - v0_i) . G_ij does not (eqs. 5, 6);
    the viscous force is antisymmetric like the flux. Each row in slot order: first the pairs
    it does not own (ids looked up), then its owned tail (consecutive ids:
    :func:`~engine.numerics.pairs.first_owned`).
    """
    V = stage.V
    start = stage.start
    idx = stage.idx
    ninner = stage.ninner
    ioff = stage.ioff
    pid = stage.pid
    dV = out.dV
    dm = out.dm
    dPx = out.dPx
    dPz = out.dPz
    for i in prange(start.shape[0] - 1):
        aV = 0.0
        am = 0.0
        ax = 0.0
        az = 0.0
        s0 = start[i]
        e = s0 + ninner[i]
        k0 = first_owned(idx, s0, e, i)
        o = ioff[i] - s0
        for s in range(s0, k0):
            Vj = V[idx[s]]
            p = pid[o + s]
            am -= Vj * F[p, 0]
            ax -= Vj * F[p, 1]
            az -= Vj * F[p, 2]
            aV += Vj * F[p, 3]
        p0 = pid[o + k0] - k0 if k0 < e else 0
        for s in range(k0, e):
            Vj = V[idx[s]]
            p = p0 + s
            am += Vj * F[p, 0]
            ax += Vj * F[p, 1]
            az += Vj * F[p, 2]
            aV += Vj * F[p, 3]
        dV[i] = V[i] * aV
        dm[i] = -2.0 * V[i] * am
        dPx[i] = -2.0 * V[i] * ax
        dPz[i] = -2.0 * V[i] * az


@njit(cache=True, parallel=True, error_model="numpy")
def particle_fluxes(stage, eos, Y):
    """Y[i] = (F(Q_i, v0_i) row-major as :func:`engine.numerics.riemann.flux_tensor`, v0_i)."""
    Q = stage.Q
    v0x = stage.v0[0]
    v0z = stage.v0[1]
    for i in prange(Y.shape[0]):
        t = physical_tensor(eos, (Q[i, 0], Q[i, 1], Q[i, 2]), (v0x[i], v0z[i]))
        for c in range(6):
            Y[i, c] = t[c]
        Y[i, 6] = v0x[i]
        Y[i, 7] = v0z[i]


@njit(cache=True, parallel=True, error_model="numpy")
def rsph_fit_divergence(stage, F, Y, par, nc, out):
    """Second pass of the corrected forms: the divergence of a corrected-SPH fit of the fluxes.

    For particle i the pairs' flux tensors F_ij (and transport velocities) are data at the pair
    midpoints, r_i + (r_j - r_i) / 2; the reduced corrected-SPH fit of degree 1 (nc = 2,
    ``corrected1``) or 3 (nc = 9, ``corrected3``) of the differences F_ij - F(Q_i, v0_i), with
    the kernel's derivatives at r_ij as test functions (:mod:`engine.numerics.fit`), is exact
    for linear or cubic flux fields: its gradient, hence the divergence, is exact to first
    order, or free of the O(h^2) term (the third derivatives) that limits the standard sum.
    (Degree 2 would not do: on a symmetric neighbourhood its linear coefficients decouple from
    the quadratic ones and equal degree 1's.) Its linear coefficients give

        dV_i/dt = V_i div v0,   dm_i/dt = -V_i div F^rho,   dP_i/dt = -V_i div F^rhov.

    ``Y`` (nrow, 8) holds the same eight quantities at the particles (:func:`particle_fluxes`).
    Not conservative: the pair terms of i and j no longer cancel (tests document the drift).
    A particle whose fit fails (too few neighbours, rcond < 1e-12) takes the standard sum.
    When F has 10 columns its last two are the pairs' viscous momentum terms
    (:func:`rsph_pair_terms`), added as the conservative forms add them: -2 V_i sum_j V_j t_ij
    (the owner's sign, the other side's opposite).
    """
    x = stage.r[0]
    z = stage.r[1]
    V = stage.V
    v0x = stage.v0[0]
    v0z = stage.v0[1]
    start = stage.start
    idx = stage.idx
    ninner = stage.ninner
    Lx = stage.L[0]
    Lz = stage.L[1]
    ioff = stage.ioff
    pid = stage.pid
    owner = stage.owner
    h = par.h
    dV = out.dV
    dm = out.dm
    dPx = out.dPx
    dPz = out.dPz
    supp2 = 4.0 * h * h * EDGE2
    inv_h = 1.0 / h
    visc = F.shape[1] > 8
    for i in prange(start.shape[0] - 1):
        A = np.zeros((nc, nc))
        b = np.zeros((nc, 8))
        inv = np.empty((nc, nc))
        sol = np.empty((nc, 8))
        psi = np.empty(nc)
        B = np.empty(nc)
        y = Y[i]
        std = np.zeros(4)  # the standard sums, should the fit fail
        count = 0
        vx_sum = 0.0
        vz_sum = 0.0
        for r in range(ninner[i]):
            j = idx[start[i] + r]
            dx, dz = pair_vector(x[i], z[i], x[j], z[j], Lx, Lz)
            d2 = dx * dx + dz * dz
            if d2 > supp2 or d2 == 0.0:
                continue
            p = pid[ioff[i] + r]
            count += 1
            Vj = V[j]
            xi = dx * inv_h
            ze = dz * inv_h
            test_functions(xi, ze, nc, False, psi)
            basis(0.5 * xi, 0.5 * ze, nc, B, 0)
            for k in range(nc):
                vp = Vj * psi[k]
                for m in range(nc):
                    A[k, m] += vp * B[m]
                for c in range(8):
                    b[k, c] += vp * (F[p, c] - y[c])
            # the standard form's terms (F . g, g = grad_i W_ij; the tensor is symmetric)
            f1 = dw_dr_over_r(math.sqrt(d2), h)
            gx = -f1 * dx
            gz = -f1 * dz
            std[0] += Vj * (F[p, 0] * gx + F[p, 1] * gz)
            std[1] += Vj * (F[p, 2] * gx + F[p, 3] * gz)
            std[2] += Vj * (F[p, 4] * gx + F[p, 5] * gz)
            std[3] += Vj * ((F[p, 6] - v0x[i]) * gx + (F[p, 7] - v0z[i]) * gz)
            if visc:
                sg = 1.0 if owner[ioff[i] + r] else -1.0
                vx_sum += sg * Vj * F[p, 8]
                vz_sum += sg * Vj * F[p, 9]
        rc = solve_gj(A, b, nc, 8, inv, sol) if count >= min_stencil(nc) else 0.0
        if rc >= RCOND_MIN:
            # the linear coefficients are d/dx and d/dz of the data in units of 1 / h
            dV[i] = V[i] * (sol[0, 6] + sol[1, 7]) * inv_h
            dm[i] = -V[i] * (sol[0, 0] + sol[1, 1]) * inv_h
            dPx[i] = -V[i] * (sol[0, 2] + sol[1, 3]) * inv_h
            dPz[i] = -V[i] * (sol[0, 4] + sol[1, 5]) * inv_h
        else:
            # the standard sum of eqs. (5), (6): 2 V_j F_ij . g and V_j (v0_j - v0_i) . g, the
            # latter as 2 V_j (v0bar_ij - v0_i) . g
            dV[i] = 2.0 * V[i] * std[3]
            dm[i] = -2.0 * V[i] * std[0]
            dPx[i] = -2.0 * V[i] * std[1]
            dPz[i] = -2.0 * V[i] * std[2]
        if visc:
            dPx[i] -= 2.0 * V[i] * vx_sum
            dPz[i] -= 2.0 * V[i] * vz_sum


@njit(cache=True, parallel=True, error_model="numpy")
def face_offsets(rows):
    """Start of each row's faces: one per inner slot whose neighbour is a boundary particle."""
    nrow = rows.start.shape[0] - 1
    rstart = rows.start
    idx = rows.idx
    ninner = rows.ninner
    start = np.zeros(nrow + 1, np.int64)
    for i in prange(nrow):
        c = 0
        for s in range(rstart[i], rstart[i] + ninner[i]):
            c += idx[s] >= nrow
        start[i + 1] = c
    for i in range(nrow):
        start[i + 1] += start[i]
    return start


@njit(cache=True, parallel=True, error_model="numpy")
def face_midpoints(pts, rows, fstart, xm, zm, jf):
    """Pair midpoints r_i + (r_j - r_i) / 2 of the faces, numbered as by :func:`face_offsets`,
    and the boundary particle jf of each."""
    x = pts.r[0]
    z = pts.r[1]
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.L[0]
    Lz = rows.L[1]
    nrow = start.shape[0] - 1
    for i in prange(nrow):
        k = fstart[i]
        if fstart[i + 1] == k:
            continue  # no face in this row (all but the rows at the fluid's edge)
        for s in range(start[i], start[i] + ninner[i]):
            j = idx[s]
            if j >= nrow:
                dx, dz = pair_vector(x[i], z[i], x[j], z[j], Lx, Lz)
                xm[k] = x[i] + 0.5 * dx
                zm[k] = z[i] + 0.5 * dz
                jf[k] = j
                k += 1


__all__ = [
    "DIVERGENCE_CODES",
    "RECON_CODES",
    "RSPHParams",
    "RSPHPhysics",
    "RSPHRates",
    "RSPHState",
    "Recon",
    "Stage",
    "make_stage",
    "face_midpoints",
    "face_offsets",
    "hydrostatic_slopes",
    "particle_fluxes",
    "renormalisation",
    "rsph_fit_divergence",
    "rsph_gather",
    "rsph_pair_terms",
    "rsph_rates",
]
