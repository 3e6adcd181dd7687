"""ALE Riemann SPH (paper eqs. 5, 6, 10; docs/spec.md 3.2): its rates and its scheme.

State per particle: position r, volume V, mass m = V rho, momentum P = V rho v.

    dV_i/dt = V_i sum_j V_j (v0_j - v0_i) . grad_i W_ij                    (6)
    dm_i/dt = -V_i sum_j V_j 2 F^rho_ij  . grad_i W_ij                      (5)
    dP_i/dt = -V_i sum_j V_j 2 F^rhov_ij . grad_i W_ij                      (5)
    dr_i/dt = v0_i

F_ij is the Rusanov flux (10) with left state from particle i's reconstruction and right state
from particle j's, both at the pair midpoint (:mod:`engine.numerics.riemann`). Reconstructions:
constant, MUSCL (:mod:`engine.numerics.muscl`) or WENO (:mod:`engine.numerics.weno`).
Transport: Lagrangian v0 = v, Eulerian v0 = 0, ALE shifting v0 = v - A h |v| grad C, or the
particle regularisation v0 = v - B (h^2 / dt_ref) grad C (docs/design.md).

Fluid particles 0..nf-1 own a neighbour row; boundary particles j >= nf appear as neighbours.
A boundary particle has no reconstruction of its own: with MUSCL or WENO its Q_R is the state
the boundary gives at the pair midpoint (:class:`~engine.numerics.containers.Faces`), with the
constant reconstruction its own state. Each ``prange`` iteration writes only its own particle's
rates, so 1 and 2 threads give identical results.
"""

from __future__ import annotations

import math
import time
from collections import namedtuple

import numpy as np
from numba import njit, prange

from ..numerics.basis import basis, evaluate, ncoef
from ..numerics.containers import Faces, RSPHParams, WenoParams, no_faces, stencil_scale
from ..numerics.fit import (
    FIT_CODES,
    FORM_CODES,
    RCOND_MIN,
    WEIGHT_CODES,
    min_stencil,
    solve_gj,
    test_functions,
)
from ..numerics.kernel import dw_dr_over_r
from ..numerics.muscl import LIMITER_CODES, limit, sph_gradients
from ..numerics.neighbours import EDGE2, pair_vector
from ..numerics.operators import grad_partition_vec
from ..numerics.pairs import build_pairs, first_owned
from ..numerics.riemann import SPEED_CODES, physical_tensor, rusanov_dot, rusanov_tensor
from ..numerics.simd import gather_cols8
from ..numerics.weno import (
    REUSE_NONE,
    REUSE_READ,
    REUSE_STORE,
    STENCIL_CODES,
    STENCILS_ADAPTIVE,
    STENCILS_ALL,
    adaptive_coefficients,
    central_coefficients,
    weno_coefficients,
)
from .base import BlowUp, Scheme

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

#: Q (n, 3) conserved variables (rho, rho u, rho w); v0x, v0z (n,) transport velocity; phi (n,)
#: each particle's dissipation factor (1: Rusanov's; a pair takes the larger of its two); L
#: (nrow, 2, 2) the renormalisation matrices of the ``renormalised`` form (unused otherwise)
RSPHState = namedtuple("RSPHState", "Q v0x v0z phi L")
#: C (nrow, 3, nc) WENO coefficients in the basis x / h; grad (nrow, 3, 2) MUSCL gradients
Recon = namedtuple("Recon", "C grad")
#: dV, dm, dPx, dPz (nrow,) written
RSPHRates = namedtuple("RSPHRates", "dV dm dPx dPz")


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
def _pair_states(i, j, face, dx, dz, Q, C, grad, Qf, h, recon_code, limiter):
    """Q_L (particle i's reconstruction) and Q_R (particle j's, or the face's) at the midpoint."""
    if recon_code == RECON_CONSTANT:
        return Q[i, 0], Q[i, 1], Q[i, 2], Q[j, 0], Q[j, 1], Q[j, 2]
    if recon_code == RECON_MUSCL:
        q0 = Q[j, 0] - Q[i, 0]
        q1 = Q[j, 1] - Q[i, 1]
        q2 = Q[j, 2] - Q[i, 2]
        rl = Q[i, 0] + _muscl_half(grad[i, 0, 0], grad[i, 0, 1], dx, dz, q0, limiter)
        mxl = Q[i, 1] + _muscl_half(grad[i, 1, 0], grad[i, 1, 1], dx, dz, q1, limiter)
        mzl = Q[i, 2] + _muscl_half(grad[i, 2, 0], grad[i, 2, 1], dx, dz, q2, limiter)
        if face >= 0:
            return rl, mxl, mzl, Qf[face, 0], Qf[face, 1], Qf[face, 2]
        rr = Q[j, 0] - _muscl_half(grad[j, 0, 0], grad[j, 0, 1], dx, dz, q0, limiter)
        mxr = Q[j, 1] - _muscl_half(grad[j, 1, 0], grad[j, 1, 1], dx, dz, q1, limiter)
        mzr = Q[j, 2] - _muscl_half(grad[j, 2, 0], grad[j, 2, 1], dx, dz, q2, limiter)
        return rl, mxl, mzl, rr, mxr, mzr
    hx = 0.5 * dx / h
    hz = 0.5 * dz / h
    rl = Q[i, 0] + evaluate(C[i, 0], hx, hz)
    mxl = Q[i, 1] + evaluate(C[i, 1], hx, hz)
    mzl = Q[i, 2] + evaluate(C[i, 2], hx, hz)
    if face >= 0:
        return rl, mxl, mzl, Qf[face, 0], Qf[face, 1], Qf[face, 2]
    rr = Q[j, 0] + evaluate(C[j, 0], -hx, -hz)
    mxr = Q[j, 1] + evaluate(C[j, 1], -hx, -hz)
    mzr = Q[j, 2] + evaluate(C[j, 2], -hx, -hz)
    return rl, mxl, mzl, rr, mxr, mzr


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
def _pair_flux(
    i,
    j,
    face,
    nrow,
    dx,
    dz,
    r,
    Q,
    v0x,
    v0z,
    phi,
    L,
    C,
    grad,
    Qf,
    h,
    recon_code,
    limiter,
    c0,
    rho0,
    speed,
    divergence,
):
    """(F_ij . G_ij, (v0_j - v0_i) . G_ij) of one pair: eqs. (5), (6), (10)."""
    gx, gz = _pair_gradient(i, j, nrow, dx, dz, r, h, divergence, L)
    nx = dx / r
    nz = dz / r
    rl, mxl, mzl, rr, mxr, mzr = _pair_states(
        i, j, face, dx, dz, Q, C, grad, Qf, h, recon_code, limiter
    )
    vbx = 0.5 * (v0x[i] + v0x[j])
    vbz = 0.5 * (v0z[i] + v0z[j])
    ph = max(phi[i], phi[j]) if j < nrow else phi[i]
    fr, fx, fz = rusanov_dot(
        rl, mxl, mzl, rr, mxr, mzr, vbx, vbz, gx, gz, nx, nz, c0, rho0, speed, ph
    )
    return fr, fx, fz, (v0x[j] - v0x[i]) * gx + (v0z[j] - v0z[i]) * gz


@njit(cache=True, parallel=True, error_model="numpy")
def rsph_rates(pts, state, rows, recon, faces, par, out):
    """ALE Riemann-SPH rates, eqs. (5) and (6), with the Rusanov flux (10): the full-list form.

    Every pair is visited from both of its rows (the reference the half-pair form,
    :func:`rsph_pair_terms` and :func:`rsph_gather`, which the scheme uses, is tested against).
    The conservative divergence forms only (``standard``, ``renormalised``).

        dV_i/dt = V_i sum_j V_j (v0_j - v0_i) . G_ij                          (6)
        dm_i/dt = -V_i sum_j V_j 2 F^rho_ij  . G_ij                            (5)
        dP_i/dt = -V_i sum_j V_j 2 F^rhov_ij . G_ij                            (5)

    with G_ij = grad_i W_ij (the paper) or 1/2 (L_i + L_j) grad_i W_ij (``renormalised``).
    Q_L is particle i's reconstruction at the pair midpoint, Q_R particle j's: constant (Q_i,
    Q_j), MUSCL (``recon.grad``, ``par.limiter``) or WENO (``recon.C`` in the basis x / h).
    A boundary particle j (j >= nrow) has no reconstruction: with face states given
    (``faces.start`` of length nrow + 1) Q_R is its face's state, else its own Q_j.

    Parameters
    ----------
    pts : :class:`~engine.numerics.containers.Points` of all particles.
    state : :class:`RSPHState`; rows : :class:`~engine.numerics.containers.Rows` of the fluid,
        whose first ninner slots (|r_ij| <= 2h plus the skin) enter; recon : :class:`Recon`;
        faces : :class:`~engine.numerics.containers.Faces`; par :
        :class:`~engine.numerics.containers.RSPHParams`.
    out : :class:`RSPHRates`, written.
    """
    x = pts.x
    z = pts.z
    V = pts.V
    Q = state.Q
    v0x = state.v0x
    v0z = state.v0z
    phi = state.phi
    L = state.L
    C = recon.C
    grad = recon.grad
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.Lx
    Lz = rows.Lz
    h = par.h
    c0 = par.c0
    rho0 = par.rho0
    speed = par.speed
    recon_code = par.recon
    limiter = par.limiter
    divergence = par.divergence
    fstart = faces.start
    Qf = faces.Q
    dV = out.dV
    dm = out.dm
    dPx = out.dPx
    dPz = out.dPz
    nrow = start.shape[0] - 1
    use_faces = fstart.shape[0] == nrow + 1
    supp2 = 4.0 * h * h * EDGE2  # W vanishes at 2h: the margin only saves work
    for i in prange(nrow):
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
            fr, fx, fz, fv = _pair_flux(
                i,
                j,
                face,
                nrow,
                dx,
                dz,
                math.sqrt(d2),
                Q,
                v0x,
                v0z,
                phi,
                L,
                C,
                grad,
                Qf,
                h,
                recon_code,
                limiter,
                c0,
                rho0,
                speed,
                divergence,
            )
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
def renormalisation(pts, rows, h, L):
    """L_i = M_i^-1, M_i = sum_j V_j grad_i W_ij (x) (r_j - r_i) over the kernel support.

    With it sum_j V_j (f_j - f_i) L_i grad_i W_ij is exact for linear f (first-order
    consistency, the kernel-gradient renormalisation of Randles and Libersky 1996, Bonet and Lok
    1999). A singular M (too few neighbours) leaves L_i = I.
    """
    x = pts.x
    z = pts.z
    V = pts.V
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.Lx
    Lz = rows.Lz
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
    """Column c's pair vector, then (d2, G_ij, n_ij) as :func:`_pair_gradient` and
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
    return dx, dz, (d2, gx, gz, dx / r, dz / r)


@njit(cache=True, inline="always", error_model="numpy")
def _block_terms(W, c, states, vxi, vzi, g, par, supp2):
    """Column c's four terms into W's result rows: the Rusanov flux of the midpoint states
    (Q_L, then Q_R unless the partner is a face), zeros outside the support."""
    d2, gx, gz, nx, nz = g
    rl, mxl, mzl, rr, mxr, mzr = states
    B = PBLOCK
    isf = W[_W_FACE * B + c] != 0.0
    rr = W[_W_QF * B + c] if isf else rr
    mxr = W[(_W_QF + 1) * B + c] if isf else mxr
    mzr = W[(_W_QF + 2) * B + c] if isf else mzr
    vxj = W[_W_V0 * B + c]
    vzj = W[(_W_V0 + 1) * B + c]
    fr, fx, fz = rusanov_dot(
        rl,
        mxl,
        mzl,
        rr,
        mxr,
        mzr,
        0.5 * (vxi + vxj),
        0.5 * (vzi + vzj),
        gx,
        gz,
        nx,
        nz,
        par.c0,
        par.rho0,
        par.speed,
        W[_W_PH * B + c],
    )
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
def _pair_block(i, n, p0, W, F, Q, v0x, v0z, L, C, grad, par, supp2):
    """The owned pairs of row i gathered in W (columns 0..n-1, consecutive pair ids from p0):
    their terms (F_ij . G_ij, (v0_j - v0_i) . G_ij) computed column by column, then stored at
    F[p0 + c].

    The column loop reads W alone and writes W's result rows, with no call, gather or branch
    that depends on the data (a face or a pair outside the support is a select; the helpers
    are inlined, and this runs without reference counting): LLVM vectorises it. Particle i's
    own data are read once, before it. Every lane does the operations of :func:`_pair_flux`,
    so the terms are bit-identical to the scalar pass.
    """
    h = par.h
    limiter = par.limiter
    renorm = par.divergence == DIV_RENORMALISED
    qi0 = Q[i, 0]
    qi1 = Q[i, 1]
    qi2 = Q[i, 2]
    vxi = v0x[i]
    vzi = v0z[i]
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
            states = (
                qi0 + _muscl_half(g00, g01, dx, dz, q0, limiter),
                qi1 + _muscl_half(g10, g11, dx, dz, q1, limiter),
                qi2 + _muscl_half(g20, g21, dx, dz, q2, limiter),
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
            _block_terms(W, c, states, vxi, vzi, g, par, supp2)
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
            states = (
                qi0 + _weno_value(ci00, ci01, ci02, ci03, ci04, hx, hz),
                qi1 + _weno_value(ci10, ci11, ci12, ci13, ci14, hx, hz),
                qi2 + _weno_value(ci20, ci21, ci22, ci23, ci24, hx, hz),
                W[_W_Q * B + c] + _weno_partner(W, R, c, hx, hz),
                W[(_W_Q + 1) * B + c] + _weno_partner(W, R + 5 * B, c, hx, hz),
                W[(_W_Q + 2) * B + c] + _weno_partner(W, R + 10 * B, c, hx, hz),
            )
            _block_terms(W, c, states, vxi, vzi, g, par, supp2)
    for c in range(n):
        p = p0 + c
        F[p, 0] = W[_W_OUT * B + c]
        F[p, 1] = W[(_W_OUT + 1) * B + c]
        F[p, 2] = W[(_W_OUT + 2) * B + c]
        F[p, 3] = W[(_W_OUT + 3) * B + c]


@njit(cache=True, inline="always", error_model="numpy")
def _gather_partner(W, n, j, xi, zi, x, z, Lx, Lz, Q, v0x, v0z):
    """Column n of W: the pair vector r_j - r_i, the partner's state and transport velocity."""
    B = PBLOCK
    dx, dz = pair_vector(xi, zi, x[j], z[j], Lx, Lz)
    W[_W_DX * B + n] = dx
    W[_W_DZ * B + n] = dz
    W[_W_Q * B + n] = Q[j, 0]
    W[(_W_Q + 1) * B + n] = Q[j, 1]
    W[(_W_Q + 2) * B + n] = Q[j, 2]
    W[_W_V0 * B + n] = v0x[j]
    W[(_W_V0 + 1) * B + n] = v0z[j]


@njit(cache=True, parallel=True, error_model="numpy")
def _pack_partners(x, z, Q, v0x, v0z, phi, TP):
    """TP[j] = (x, z, Q0, Q1, Q2, v0x, v0z, phi) of every particle j: W's rows _W_DX .. _W_PH
    in that order, one 64-byte row a particle (:func:`_gather_fluid`)."""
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


@njit(cache=True, error_model="numpy", _nrt=False)
def _pair_rows(
    lo,
    hi,
    x,
    z,
    Q,
    v0x,
    v0z,
    phi,
    L,
    C,
    grad,
    start,
    idx,
    ninner,
    Lx,
    Lz,
    fstart,
    Qf,
    ioff,
    pid,
    par,
    W,
    F,
    Jb,
    TP,
):
    """:func:`rsph_pair_terms` for rows lo..hi-1, conservative forms, MUSCL or degree-2 WENO.

    Each row's owned pairs are gathered, PBLOCK at a time, into the work array W (the fluid
    partners' packed rows ``TP``, :func:`_pack_partners`, eight at a time by
    :func:`_gather_fluid`; the boundary particles by scalar loads; the partners'
    reconstructions eight at a time, :func:`_recon_cols`, from their numbers kept in Jb), then
    :func:`_pair_block` computes their terms vectorised. The terms are those of the scalar
    pass, bit for bit. The owned pairs are the tail of the row's sorted inner part, fluid
    partners first and boundary particles (faces) last, so the gather is two loops with no
    per-slot test of ownership or of being a face (the pass 1.2-1.3 times faster:
    docs/performance.md); the fluid partners start a block at column 0, and their packed rows
    are gathered a block at a time (1.14-1.17 times faster again); a fluid column leaves W's
    face-state rows
    as they are (the block reads them only through a select on the face flag). Compiled without
    reference counting, like :func:`engine.numerics.weno._weno_rows_fast` (it allocates nothing
    and returns no array), so that the inlined helpers taking arrays add no calls to the loops.
    """
    nrow = start.shape[0] - 1
    use_faces = fstart.shape[0] == nrow + 1
    muscl = par.recon == RECON_MUSCL
    renorm = par.divergence == DIV_RENORMALISED
    h = par.h
    supp2 = 4.0 * h * h * EDGE2
    B = PBLOCK
    # no periodic direction: _gather_fluid's vectorised loop in a copy without the minimum
    # image, whose selects LLVM otherwise computes in every lane (docs/performance.md)
    open_box = Lx == 0.0 and Lz == 0.0
    for i in range(lo, hi):
        xi = x[i]
        zi = z[i]
        phi_i = phi[i]
        s0 = start[i]
        e = s0 + ninner[i]
        # the sorted inner part's owned tail: fluid partners j > i, then the boundary particles
        # (j >= nrow), whose ids are consecutive from p0 (engine.numerics.pairs)
        k0 = first_owned(idx, s0, e, i)
        kb = first_owned(idx, k0, e, nrow - 1)
        p0 = pid[ioff[i] + (k0 - s0)] if k0 < e else 0
        n = 0
        nj = 0
        # faces are numbered in slot order over the inner part, and all of them are owned
        kf = fstart[i] if use_faces else 0
        # blocks of up to B owned pairs in slot order: the fluid partners from column 0 (they
        # lead the owned tail), the boundary particles after them; one call site of the
        # reconstructions' gather and of the block's terms, so that they are inlined once
        # (this function compiled in 28.8 s with three sites, 8.9 s with one: docs/performance.md)
        sl = k0
        while sl < e:
            n = 0
            nj = 0
            if sl < kb:
                n = min(B, kb - sl)
                if open_box:  # a copy without the image code (L = 0 a constant in it)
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
                _gather_partner(W, n, j, xi, zi, x, z, Lx, Lz, Q, v0x, v0z)
                W[_W_PH * B + n] = phi_i
                if use_faces:
                    # the face's state is Q_R; the partner's reconstruction is not used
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
            _recon_cols(W, Jb, nj, muscl, C, grad)
            _pair_block(i, n, p0, W, F, Q, v0x, v0z, L, C, grad, par, supp2)
            p0 += n


@njit(cache=True, error_model="numpy")
def _pair_rows_scalar(lo, hi, pts, state, rows, recon, faces, par, pairs, F):
    """:func:`rsph_pair_terms` for rows lo..hi-1 by the scalar loop: the corrected (tensor)
    forms and the reconstructions the vectorised :func:`_pair_rows` does not cover.

    A function of its own, called from the chunk loop, rather than the body of a ``prange``:
    Numba's parfor passes and the gufunc built from a loop body re-type and re-lower all the
    code inlined into it, which made this loop the largest part of the pass's cold
    compilation (docs/performance.md, "Cold compilation").
    """
    x = pts.x
    z = pts.z
    Q = state.Q
    v0x = state.v0x
    v0z = state.v0z
    phi = state.phi
    L = state.L
    C = recon.C
    grad = recon.grad
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.Lx
    Lz = rows.Lz
    fstart = faces.start
    Qf = faces.Q
    ioff = pairs.ioff
    pid = pairs.pid
    owner = pairs.owner
    h = par.h
    c0 = par.c0
    rho0 = par.rho0
    speed = par.speed
    recon_code = par.recon
    limiter = par.limiter
    divergence = par.divergence
    nrow = start.shape[0] - 1
    use_faces = fstart.shape[0] == nrow + 1
    tensor = divergence == DIV_CORRECTED1 or divergence == DIV_CORRECTED3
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
                rl, mxl, mzl, rr, mxr, mzr = _pair_states(
                    i, j, face, dx, dz, Q, C, grad, Qf, h, recon_code, limiter
                )
                vbx = 0.5 * (v0x[i] + v0x[j])
                vbz = 0.5 * (v0z[i] + v0z[j])
                ph = max(phi[i], phi[j]) if j < nrow else phi[i]
                t0, t1, t2, t3, t4, t5 = rusanov_tensor(
                    rl, mxl, mzl, rr, mxr, mzr, vbx, vbz, dx / rr_, dz / rr_, c0, rho0, speed, ph
                )
                F[p, 0] = t0
                F[p, 1] = t1
                F[p, 2] = t2
                F[p, 3] = t3
                F[p, 4] = t4
                F[p, 5] = t5
                F[p, 6] = vbx
                F[p, 7] = vbz
            else:
                fr, fx, fz, fv = _pair_flux(
                    i,
                    j,
                    face,
                    nrow,
                    dx,
                    dz,
                    rr_,
                    Q,
                    v0x,
                    v0z,
                    phi,
                    L,
                    C,
                    grad,
                    Qf,
                    h,
                    recon_code,
                    limiter,
                    c0,
                    rho0,
                    speed,
                    divergence,
                )
                F[p, 0] = fr
                F[p, 1] = fx
                F[p, 2] = fz
                F[p, 3] = fv


def rsph_pair_terms(pts, state, rows, recon, faces, par, pairs, F):
    """First pass of the half-pair rates: each pair's terms once, by the row that owns it.

    Conservative forms: F (npairs, 4) written: (F_ij . G_ij, the same for the momentum
    components, (v0_j - v0_i) . G_ij) for the owner i of pair (i, j)
    (:mod:`engine.numerics.pairs`). Corrected forms: F (npairs, 8): the Rusanov flux tensor
    (:func:`engine.numerics.riemann.rusanov_tensor`, six components) and the pair's transport
    velocity (v0_i + v0_j) / 2. Zeros outside the kernel support. Arguments as for
    :func:`rsph_rates`.
    """
    # two compiled kernels, chosen here, so that a run compiles only the one it takes
    # (docs/performance.md, "Cold compilation")
    tensor = par.divergence in (DIV_CORRECTED1, DIV_CORRECTED3)
    if not tensor and (
        par.recon == RECON_MUSCL or (par.recon == RECON_WENO and recon.C.shape[2] == 5)
    ):
        n = pts.x.shape[0]
        if any(a.shape[0] != n for a in (state.Q, state.v0x, state.v0z, state.phi)):
            # the packed table reads every particle's state, not only the neighbours'
            raise ValueError("rsph_pair_terms: Q, v0 and phi need a row for every particle")
        _pair_terms_vector(pts, state, rows, recon, faces, par, pairs, F)
    else:
        _pair_terms_scalar(pts, state, rows, recon, faces, par, pairs, F)


@njit(cache=True, parallel=True, error_model="numpy")
def _pair_terms_vector(pts, state, rows, recon, faces, par, pairs, F):
    """:func:`rsph_pair_terms` by the vectorised pass (:func:`_pair_rows`), in chunks of rows
    with their work arrays."""
    x = pts.x
    z = pts.z
    Q = state.Q
    TP = np.empty((x.shape[0], 8))
    _pack_partners(x, z, Q, state.v0x, state.v0z, state.phi, TP)
    nrow = rows.start.shape[0] - 1
    nchunk = max(1, min(nrow, 256))
    per = (nrow + nchunk - 1) // nchunk
    for c in prange(nchunk):
        W = np.zeros(_W_ROWS * PBLOCK)
        Jb = np.zeros(PBLOCK, np.int64)
        _pair_rows(
            c * per,
            min(nrow, (c + 1) * per),
            x,
            z,
            Q,
            state.v0x,
            state.v0z,
            state.phi,
            state.L,
            recon.C,
            recon.grad,
            rows.start,
            rows.idx,
            rows.ninner,
            rows.Lx,
            rows.Lz,
            faces.start,
            faces.Q,
            pairs.ioff,
            pairs.pid,
            par,
            W,
            F,
            Jb,
            TP,
        )


@njit(cache=True, parallel=True, error_model="numpy")
def _pair_terms_scalar(pts, state, rows, recon, faces, par, pairs, F):
    """:func:`rsph_pair_terms` by the scalar loop (:func:`_pair_rows_scalar`), in chunks of
    rows."""
    nrow = rows.start.shape[0] - 1
    nchunk = max(1, min(nrow, 256))
    per = (nrow + nchunk - 1) // nchunk
    for c in prange(nchunk):
        _pair_rows_scalar(
            c * per, min(nrow, (c + 1) * per), pts, state, rows, recon, faces, par, pairs, F
        )


@njit(cache=True, parallel=True, error_model="numpy")
def rsph_gather(pts, rows, pairs, F, out):
    """Second pass (conservative forms): each particle sums its pairs' terms in slot order.

    The non-owner side of a pair takes the owner's terms with G_ji = -G_ij and F_ji = F_ij: the
    flux terms change sign, (v0_i - v0_j) . G_ji = (v0_j - v0_i) . G_ij does not (eqs. 5, 6).
    Each row in slot order: first the pairs it does not own (ids looked up), then its owned
    tail (consecutive ids: :func:`~engine.numerics.pairs.first_owned`).
    """
    V = pts.V
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    ioff = pairs.ioff
    pid = pairs.pid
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
def particle_fluxes(state, par, Y):
    """Y[i] = (F(Q_i, v0_i) row-major as :func:`engine.numerics.riemann.rusanov_tensor`, v0_i)."""
    Q = state.Q
    v0x = state.v0x
    v0z = state.v0z
    c0 = par.c0
    rho0 = par.rho0
    for i in prange(Y.shape[0]):
        t = physical_tensor(Q[i, 0], Q[i, 1], Q[i, 2], v0x[i], v0z[i], c0, rho0)
        for c in range(6):
            Y[i, c] = t[c]
        Y[i, 6] = v0x[i]
        Y[i, 7] = v0z[i]


@njit(cache=True, parallel=True, error_model="numpy")
def rsph_fit_divergence(pts, state, rows, pairs, F, Y, par, nc, out):
    """Second pass of the corrected forms: the divergence of a corrected-SPH fit of the fluxes.

    For particle i the pairs' Rusanov flux tensors F_ij (and transport velocities) are data at
    the pair midpoints, r_i + (r_j - r_i) / 2; the reduced corrected-SPH fit of degree 1 (nc =
    2, ``corrected1``) or 3 (nc = 9, ``corrected3``) of the differences F_ij - F(Q_i, v0_i),
    with the kernel's derivatives at r_ij as test functions (:mod:`engine.numerics.fit`), is
    exact for linear or cubic flux fields: its gradient, hence the divergence, is exact to
    first order, or free of the O(h^2) term (the third derivatives) that limits the standard
    sum. (Degree 2 would not do: on a symmetric neighbourhood its linear coefficients decouple
    from the quadratic ones and equal degree 1's.) Its linear coefficients give

        dV_i/dt = V_i div v0,   dm_i/dt = -V_i div F^rho,   dP_i/dt = -V_i div F^rhov.

    ``Y`` (nrow, 8) holds the same eight quantities at the particles (:func:`particle_fluxes`).
    Not conservative: the pair terms of i and j no longer cancel (tests document the drift).
    A particle whose fit fails (too few neighbours, rcond < 1e-12) takes the standard sum.
    """
    x = pts.x
    z = pts.z
    V = pts.V
    v0x = state.v0x
    v0z = state.v0z
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.Lx
    Lz = rows.Lz
    ioff = pairs.ioff
    pid = pairs.pid
    h = par.h
    dV = out.dV
    dm = out.dm
    dPx = out.dPx
    dPz = out.dPz
    supp2 = 4.0 * h * h * EDGE2
    inv_h = 1.0 / h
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
def face_midpoints(pts, rows, fstart, xm, zm):
    """Pair midpoints r_i + (r_j - r_i) / 2 of the faces, numbered as by :func:`face_offsets`."""
    x = pts.x
    z = pts.z
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.Lx
    Lz = rows.Lz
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
                k += 1


@njit(cache=True, error_model="numpy")
def rsph_limits(m, Px, Pz, dm, dPx, dPz, f):
    """max |a| with a = (dP/dt - v dm/dt) / m, and max |v|, over the fluid."""
    a2 = 0.0
    v2 = 0.0
    for k in range(f):
        vx = Px[k] / m[k]
        vz = Pz[k] / m[k]
        ax = (dPx[k] - vx * dm[k]) / m[k]
        az = (dPz[k] - vz * dm[k]) / m[k]
        a2 = max(a2, ax * ax + az * az)
        v2 = max(v2, vx * vx + vz * vz)
    return math.sqrt(a2), math.sqrt(v2)


@njit(cache=True, error_model="numpy")
def rsph_bad(m, V, Px, Pz, x, z, f, vlim):
    """True for a non-finite state, rho <= 0, V <= 0 or |v| > vlim anywhere in the fluid."""
    for k in range(f):
        rho = m[k] / V[k]
        if not (
            math.isfinite(rho)
            and math.isfinite(Px[k])
            and math.isfinite(Pz[k])
            and math.isfinite(x[k])
            and math.isfinite(z[k])
        ):
            return True
        if V[k] <= 0.0 or rho <= 0.0:
            return True
        if (Px[k] * Px[k] + Pz[k] * Pz[k]) > vlim * vlim * m[k] * m[k]:
            return True
    return False


class RSPH(Scheme):
    """ALE Riemann SPH with constant, MUSCL or WENO reconstruction; see the module docstring."""

    name = "rsph"
    state_keys = ("m", "Px", "Pz", "shift_x", "shift_z")
    counter_keys = ("fallbacks", "flagged")

    def __init__(self, setup, options):
        super().__init__(setup, options)
        o = options
        p = self.particles
        n = p.n
        f = p.nf
        rho = np.asarray(setup.rho, dtype=np.float64)
        self.m = rho * p.V
        self.Px = self.m * np.asarray(setup.vx, dtype=np.float64)
        self.Pz = self.m * np.asarray(setup.vz, dtype=np.float64)
        self.Q = np.empty((n, 3))
        self.v0x = np.zeros(n)
        self.v0z = np.zeros(n)
        self.nc = ncoef(o.degree)
        self.C = np.zeros((f, 3, self.nc))
        self.grad = np.zeros((f, 3, 2))
        self.fallback = np.zeros(f, np.int8)
        self.D = [np.zeros(f) for _ in range(4)]  # dV, dm, dPx, dPz
        self._out = RSPHRates(*self.D)
        self._recon = RECON_CODES[o.reconstruction]
        self._divergence = DIVERGENCE_CODES[o.divergence]
        self.par = RSPHParams(
            p.h,
            self.fluid.c0,
            self.fluid.rho0,
            self._recon,
            LIMITER_CODES[o.limiter],
            SPEED_CODES[o.riemann_speed],
            self._divergence,
        )
        # each particle's dissipation factor (riemann_dissipation) and renormalisation matrix
        self.phi = np.ones(n) if o.riemann_dissipation != "none" else np.zeros(n)
        self.L = np.zeros((f if self._divergence == DIV_RENORMALISED else 1, 2, 2))
        self._tensor = self._divergence in (DIV_CORRECTED1, DIV_CORRECTED3)
        self._fit_nc = 2 if self._divergence == DIV_CORRECTED1 else 9
        self._Y = np.zeros((f if self._tensor else 0, 8))
        self.weno = WenoParams(
            p.h,
            FIT_CODES[o.fit],
            FORM_CODES[o.csph_form],
            WEIGHT_CODES[o.mls_weight],
            o.weno_lambda,
            1.0,
            o.weno_eps,
            o.weno_power,
            o.sigma == "scaled",
            STENCIL_CODES[o.weno_stencils],
            o.weno_sensor,
            stencil_scale(ncoef(o.degree)),
        )
        self._stencils = STENCIL_CODES[o.weno_stencils]
        self.sensor = np.zeros(f)
        self._targets = np.arange(f, dtype=np.int64)
        self.flagged = 0  # particles given the nine stencils, summed over stages (adaptive)
        self._lagrangian = o.transport in ("lagrangian", "shifting", "regularised")
        self._shifting = o.transport in ("shifting", "regularised")
        self.shift_x = np.zeros(f)
        self.shift_z = np.zeros(f)
        self._stored = False
        self._cache = (REUSE_NONE, np.zeros((1, 1, 1, 1)), np.zeros((1, 1)))
        # boundary particles without a reconstruction take their Q_R from face states
        self._needs_faces = self.boundary.count > 0 and self._recon != RECON_CONSTANT
        if self._needs_faces and not self.boundary.has_faces:
            raise ValueError(
                f"{o.reconstruction} needs face states of the boundary particles, which "
                f"{type(self.boundary).__name__} does not give"
            )
        self.faces: Faces = no_faces()
        self._faces_version = -1
        self._pairs_version = -1
        self.pairs = None
        self.F = np.zeros((0, 4))
        self.refresh()

    @property
    def radius_factor(self) -> float:
        """4h for WENO's lateral stencils everywhere, else the kernel support (adaptive WENO
        builds 4h rows for the particles that need them, stage by stage)."""
        o = self.options
        if o.reconstruction != "weno":
            return 2.0
        sc = stencil_scale(ncoef(o.degree))
        return 4.0 * sc if o.weno_stencils == "all" else 2.0 * max(1.0, sc)

    def conserved(self):
        return [self.particles.V, self.m, self.Px, self.Pz]

    def transport(self):
        return self.v0x, self.v0z

    def set_boundary(self, t):
        p = self.particles
        f = p.nf
        bs = self.boundary.state(t, p.x[f:], p.z[f:])
        p.V[f:] = bs.V
        self.m[f:] = bs.rho * bs.V
        self.Px[f:] = self.m[f:] * bs.vx
        self.Pz[f:] = self.m[f:] * bs.vz
        self.Q[f:, 0] = bs.rho
        self.Q[f:, 1] = bs.rho * bs.vx
        self.Q[f:, 2] = bs.rho * bs.vz
        self.v0x[f:] = bs.v0x
        self.v0z[f:] = bs.v0z

    def refresh(self):
        """Q and v0 of the fluid particles from (V, m, P)."""
        f = self.nf
        V = self.particles.V
        np.divide(self.m[:f], V[:f], out=self.Q[:f, 0])
        np.divide(self.Px[:f], V[:f], out=self.Q[:f, 1])
        np.divide(self.Pz[:f], V[:f], out=self.Q[:f, 2])
        if self._lagrangian:
            np.divide(self.Px[:f], self.m[:f], out=self.v0x[:f])
            np.divide(self.Pz[:f], self.m[:f], out=self.v0z[:f])
            if self._shifting:
                # v0 = v + dv_shift; the shift is the one of the latest stage (docs/spec.md 6:
                # at the corrector v0^{n+1} is implicit and takes the value at n + 1/2)
                self.v0x[:f] += self.shift_x
                self.v0z[:f] += self.shift_z
        else:
            self.v0x[:f] = 0.0
            self.v0z[:f] = 0.0

    def _weno_cache(self):
        """Keep the WENO matrices' inverses when no particle ever moves (Eulerian transport).

        Positions and volumes are then fixed (dV/dt = 0 exactly with v0 = 0 everywhere), so
        the corrected-SPH matrices of every stencil are constant; 9 x 25 numbers a particle
        (145 MB at R/dx = 160).
        """
        o = self.options
        if self.moving or o.fit != "csph" or o.weno_stencils != "all":
            return self._cache
        if self._stored:
            return (REUSE_READ, self._cache[1], self._cache[2])
        nsys = self.nc + 1 if o.csph_form == "full" else self.nc
        self._cache = (REUSE_STORE, np.zeros((self.nf, 9, nsys, nsys)), np.zeros((self.nf, 9)))
        return self._cache

    def _update_shift(self, rows) -> None:
        """ALE shifting velocity dv = -A h |v| grad C_i at the current positions (docs/spec.md 5).

        Written as a velocity, so it does not grow as 1 / dt: particles drift from dense to
        sparse regions at a fraction A h grad C of their own speed (the form of DualSPHysics'
        shifting; Lind et al. 2012 for its Fickian origin). Boundary particles are not shifted.
        """
        f = self.nf
        grad_partition_vec(self.particles.points(), rows, self.h, self.shift_x, self.shift_z)
        o = self.options
        if o.transport == "regularised":
            # a displacement -B h^2 grad C per acoustic step dt_ref = cfl h / c0, as a velocity:
            # independent of the flow speed, so that particles at rest are regularised too
            k = -o.regularisation * self.h * self.fluid.c0 / o.cfl
            self.shift_x *= k
            self.shift_z *= k
            return
        speed = np.hypot(self.Px[:f], self.Pz[:f])
        np.divide(speed, self.m[:f], out=speed)
        k = -o.shift_coefficient * self.h
        self.shift_x *= k * speed
        self.shift_z *= k * speed

    def stats(self) -> dict[str, float]:
        if self._recon == RECON_WENO and self._stencils == STENCILS_ADAPTIVE:
            stages = max(self.timings.stages, 1)
            return {"weno_flagged_fraction": self.flagged / (stages * max(self.nf, 1))}
        return {}

    def _fill_faces(self, t, rows) -> None:
        """The boundary's states at the midpoints of every fluid-boundary pair of the rows."""
        t0 = time.perf_counter()
        pts = self.particles.points()
        if self._faces_version != self.lists.version:
            start = face_offsets(rows)
            self.faces = Faces(start, np.empty((int(start[-1]), 3)))
            self._xm = np.empty(int(start[-1]))
            self._zm = np.empty(int(start[-1]))
            self._faces_version = self.lists.version
        face_midpoints(pts, rows, self.faces.start, self._xm, self._zm)
        rho, vx, vz = self.boundary.face_states(t, self._xm, self._zm)
        Qf = self.faces.Q
        Qf[:, 0] = rho
        np.multiply(rho, vx, out=Qf[:, 1])
        np.multiply(rho, vz, out=Qf[:, 2])
        self.timings.boundary += time.perf_counter() - t0

    def _half_pairs(self, rows) -> None:
        """Number the pairs of freshly built rows (sorting their inner parts: before any use)."""
        if self._pairs_version != self.lists.version:
            self.pairs = build_pairs(rows.start, rows.idx, rows.ninner)
            self.F = np.empty((self.pairs.npairs, 8 if self._tensor else 4))
            self._pairs_version = self.lists.version

    def compute_rates(self, t, rows):
        self._half_pairs(rows)
        if self._shifting:
            self._update_shift(rows)
        self.refresh()
        pts = self.particles.points()
        tm = self.timings
        t0 = time.perf_counter()
        if self._recon == RECON_WENO and self._stencils == STENCILS_ALL:
            cache = self._weno_cache()
            self.fallbacks += weno_coefficients(
                pts,
                self.Q,
                rows,
                self._targets,
                self.weno,
                cache,
                self.C,
                self.fallback,
                self.nchunk,
            )
            if cache[0] == REUSE_STORE:
                self._stored = True
        elif self._recon == RECON_WENO and self._stencils == STENCILS_ADAPTIVE:
            # the nine stencils only where the central fit's sensor asks for them, on 4h rows
            # built for those particles alone (engine.numerics.weno.adaptive_coefficients)
            nfail, flagged = adaptive_coefficients(
                pts,
                self.Q,
                rows,
                self.weno,
                self.C,
                self.fallback,
                self.sensor,
                self.nchunk,
                self.particles.box.origin,
            )
            self.fallbacks += nfail
            self.flagged += flagged.size
        elif self._recon == RECON_WENO:
            self.fallbacks += central_coefficients(
                pts,
                self.Q,
                rows,
                self.weno,
                self.C,
                self.fallback,
                self.sensor,
                self.nchunk,
                np.zeros(3),
            )
        elif self._recon == RECON_MUSCL:
            sph_gradients(pts, self.Q, rows, self.h, self.grad)
        t1 = time.perf_counter()
        if self._needs_faces:
            self._fill_faces(t, rows)
        t2 = time.perf_counter()
        if self._divergence == DIV_RENORMALISED:
            renormalisation(pts, rows, self.h, self.L)
        if self.options.riemann_dissipation == "sensor":
            # Rusanov's dissipation where the central fit is rough, less where it is smooth
            f = self.nf
            np.minimum(1.0, self.sensor / self.options.weno_sensor, out=self.phi[:f])
            self.phi[f:] = 1.0
        state = RSPHState(self.Q, self.v0x, self.v0z, self.phi, self.L)
        # each pair's flux once, then every particle gathers its own (engine.numerics.pairs)
        rsph_pair_terms(
            pts, state, rows, Recon(self.C, self.grad), self.faces, self.par, self.pairs, self.F
        )
        if self._tensor:
            particle_fluxes(state, self.par, self._Y)
            rsph_fit_divergence(
                pts, state, rows, self.pairs, self.F, self._Y, self.par, self._fit_nc, self._out
            )
        else:
            rsph_gather(pts, rows, self.pairs, self.F, self._out)
        tm.reconstruction += t1 - t0
        tm.rates += time.perf_counter() - t2

    def dt_cfl(self) -> float:
        _, dm, dPx, dPz = self.D
        amax, vmax = rsph_limits(self.m, self.Px, self.Pz, dm, dPx, dPz, self.nf)
        h = self.h
        o = self.options
        dt_f = math.sqrt(h / amax) if amax > 0.0 else math.inf
        dt_cv = h / max(self.fluid.c0, 10.0 * vmax)
        return o.cfl * min(dt_f, dt_cv)

    def bad(self) -> bool:
        p = self.particles
        return rsph_bad(self.m, p.V, self.Px, self.Pz, p.x, p.z, self.nf, 10.0 * self.fluid.c0)

    def primitive(self):
        return self.m / self.particles.V, self.Px / self.m, self.Pz / self.m

    def totals(self):
        f = self.nf
        return {
            "mass": float(self.m[:f].sum()),
            "momentum_x": float(self.Px[:f].sum()),
            "momentum_z": float(self.Pz[:f].sum()),
        }


__all__ = [
    "DIVERGENCE_CODES",
    "RECON_CODES",
    "RSPH",
    "BlowUp",
    "RSPHRates",
    "RSPHState",
    "Recon",
    "rsph_rates",
]
