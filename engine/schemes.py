"""Right-hand sides of the two schemes (SPEC 3.1, 3.2), gather form over fluid particles.

Particles 0..nf-1 are fluid and own a neighbour row; particles j >= nf are dummies that only
appear as neighbours (their state is the exact solution). Each ``prange`` iteration writes only
its own particle's rates, so 1 and 2 threads give identical results.
"""

from __future__ import annotations

import math

from numba import njit, prange

from . import exact
from .fit import evaluate
from .kernel import dw_dr_over_r, w
from .muscl import limit
from .neighbours import EDGE2, pair_vector
from .riemann import rusanov_dot

RECON_CONSTANT = 0
RECON_MUSCL = 1
RECON_WENO = 2
RECON_CODES = {"constant": RECON_CONSTANT, "muscl": RECON_MUSCL, "weno": RECON_WENO}


@njit(cache=True, parallel=True)
def rsph_rates(
    x,
    z,
    V,
    Q,
    v0x,
    v0z,
    nf,
    start,
    idx,
    ninner,
    h,
    Lx,
    Lz,
    recon,
    C,
    grad,
    limiter,
    c0,
    rho0,
    speed,
    par,
    dummies_exact,
    dV,
    dm,
    dPx,
    dPz,
):
    """ALE Riemann-SPH rates, eqs. (5) and (6), with the Rusanov flux (10).

        dV_i/dt = V_i sum_j V_j (v0_j - v0_i) . grad_i W_ij                    (6)
        dm_i/dt = -V_i sum_j V_j 2 F^rho_ij  . grad_i W_ij                      (5)
        dP_i/dt = -V_i sum_j V_j 2 F^rhov_ij . grad_i W_ij                      (5)

    Q_L is particle i's reconstruction at the pair midpoint, Q_R particle j's: constant (Q_i,
    Q_j), MUSCL (``grad``: (nf, 3, 2) SPH gradients, ``limiter``) or WENO (``C``: (nf, 3, 5)
    coefficients in the basis x / h). A dummy j (j >= nf with ``dummies_exact``) has no
    reconstruction of its own: Q_R is the exact state at the midpoint (MUSCL, WENO) or its own
    exact Q_j (constant).

    Parameters
    ----------
    x, z, V : (n,) all particles; Q : (n, 3) (rho, rho u, rho w); v0x, v0z : (n,) transport.
    start, idx, ninner : neighbour rows of the nf fluid particles; only the first ninner slots
        (|r_ij| <= 2h, the kernel support) enter.
    Writes dV, dm, dPx, dPz (nf,).
    """
    supp2 = 4.0 * h * h * EDGE2  # W vanishes at 2h: the margin only saves work
    for i in prange(nf):
        aV = 0.0
        am = 0.0
        ax = 0.0
        az = 0.0
        xi_ = x[i]
        zi_ = z[i]
        for s in range(start[i], start[i] + ninner[i]):
            j = idx[s]
            dx, dz = pair_vector(xi_, zi_, x[j], z[j], Lx, Lz)
            d2 = dx * dx + dz * dz
            if d2 > supp2 or d2 == 0.0:
                continue  # outside the kernel support (Verlet skin) or coincident
            r = math.sqrt(d2)
            f1 = dw_dr_over_r(r, h)
            gx = -f1 * dx  # grad_i W_ij = W'/r (r_i - r_j)
            gz = -f1 * dz
            nx = dx / r
            nz = dz / r
            dummy = dummies_exact and j >= nf
            if recon == RECON_CONSTANT:
                rl, mxl, mzl = Q[i, 0], Q[i, 1], Q[i, 2]
                rr, mxr, mzr = Q[j, 0], Q[j, 1], Q[j, 2]
            elif recon == RECON_MUSCL:
                q0 = Q[j, 0] - Q[i, 0]
                q1 = Q[j, 1] - Q[i, 1]
                q2 = Q[j, 2] - Q[i, 2]
                rl = Q[i, 0] + 0.5 * limit(grad[i, 0, 0] * dx + grad[i, 0, 1] * dz, q0, limiter)
                mxl = Q[i, 1] + 0.5 * limit(grad[i, 1, 0] * dx + grad[i, 1, 1] * dz, q1, limiter)
                mzl = Q[i, 2] + 0.5 * limit(grad[i, 2, 0] * dx + grad[i, 2, 1] * dz, q2, limiter)
                if dummy:
                    rr, mxr, mzr = exact.state(xi_ + 0.5 * dx, zi_ + 0.5 * dz, par)
                else:
                    rr = Q[j, 0] - 0.5 * limit(grad[j, 0, 0] * dx + grad[j, 0, 1] * dz, q0, limiter)
                    mxr = Q[j, 1] - 0.5 * limit(
                        grad[j, 1, 0] * dx + grad[j, 1, 1] * dz, q1, limiter
                    )
                    mzr = Q[j, 2] - 0.5 * limit(
                        grad[j, 2, 0] * dx + grad[j, 2, 1] * dz, q2, limiter
                    )
            else:
                hx = 0.5 * dx / h
                hz = 0.5 * dz / h
                rl = Q[i, 0] + evaluate(C[i, 0], hx, hz)
                mxl = Q[i, 1] + evaluate(C[i, 1], hx, hz)
                mzl = Q[i, 2] + evaluate(C[i, 2], hx, hz)
                if dummy:
                    rr, mxr, mzr = exact.state(xi_ + 0.5 * dx, zi_ + 0.5 * dz, par)
                else:
                    rr = Q[j, 0] + evaluate(C[j, 0], -hx, -hz)
                    mxr = Q[j, 1] + evaluate(C[j, 1], -hx, -hz)
                    mzr = Q[j, 2] + evaluate(C[j, 2], -hx, -hz)
            vbx = 0.5 * (v0x[i] + v0x[j])
            vbz = 0.5 * (v0z[i] + v0z[j])
            fr, fx, fz = rusanov_dot(
                rl, mxl, mzl, rr, mxr, mzr, vbx, vbz, gx, gz, nx, nz, c0, rho0, speed
            )
            Vj = V[j]
            am += Vj * fr
            ax += Vj * fx
            az += Vj * fz
            aV += Vj * ((v0x[j] - v0x[i]) * gx + (v0z[j] - v0z[i]) * gz)
        dV[i] = V[i] * aV
        dm[i] = -2.0 * V[i] * am
        dPx[i] = -2.0 * V[i] * ax
        dPz[i] = -2.0 * V[i] * az


@njit(cache=True, parallel=True)
def sph_rates(
    x,
    z,
    rho,
    vx,
    vz,
    m,
    nf,
    start,
    idx,
    ninner,
    h,
    Lx,
    Lz,
    c0,
    rho0,
    alpha,
    tensile,
    drho,
    dvx,
    dvz,
    visc,
):
    """Standard weakly compressible SPH with artificial viscosity (DualSPHysics style, SPEC 3.1).

        drho_a/dt = rho_a sum_b (m_b / rho_b) v_ab . grad_a W_ab
        dv_a/dt   = -sum_b m_b ((p_a + p_b) / (rho_a rho_b) + Pi_ab + T_ab) grad_a W_ab
        Pi_ab     = -alpha c0 mu_ab / rhobar_ab  if v_ab . r_ab < 0,
        mu_ab     = h v_ab . r_ab / (r_ab^2 + 0.01 h^2)
        T_ab      = f^4 (R_a + R_b), f = W(r) / W(h / 1.5),
                    R = 0.01 p / rho^2 (p > 0), -0.2 p / rho^2 (p < 0)   (Monaghan 2000)

    Writes drho, dvx, dvz (nf,) and visc[a] = max(0, max_b v_ab . r_ab / (r^2 + 0.01 h^2)) for
    the time-step rule.
    """
    eta2 = 0.01 * h * h
    supp2 = 4.0 * h * h * EDGE2  # W vanishes at 2h: the margin only saves work
    wdp = w(h / 1.5, h)
    for a in prange(nf):
        pa = c0 * c0 * (rho[a] - rho0)
        Ra = 0.0
        if tensile:
            Ra = (0.01 if pa > 0.0 else -0.2) * pa / (rho[a] * rho[a])
        ad = 0.0
        axx = 0.0
        azz = 0.0
        vm = 0.0
        for s in range(start[a], start[a] + ninner[a]):
            b = idx[s]
            dx, dz = pair_vector(x[a], z[a], x[b], z[b], Lx, Lz)
            rx = -dx  # r_ab = r_a - r_b
            rz = -dz
            r2 = rx * rx + rz * rz
            if r2 > supp2 or r2 == 0.0:
                continue  # outside the support (Verlet skin) or coincident
            r = math.sqrt(r2)
            f1 = dw_dr_over_r(r, h)
            gx = f1 * rx
            gz = f1 * rz
            vabx = vx[a] - vx[b]
            vabz = vz[a] - vz[b]
            vr = vabx * rx + vabz * rz
            ad += m[b] / rho[b] * (vabx * gx + vabz * gz)
            pb = c0 * c0 * (rho[b] - rho0)
            prs = (pa + pb) / (rho[a] * rho[b])
            dot_rr2 = vr / (r2 + eta2)
            if vr < 0.0:
                mu = h * dot_rr2
                prs += -alpha * c0 * mu / (0.5 * (rho[a] + rho[b]))
            vm = max(vm, dot_rr2)
            if tensile:
                Rb = (0.01 if pb > 0.0 else -0.2) * pb / (rho[b] * rho[b])
                fab = w(r, h) / wdp
                fab *= fab
                prs += fab * fab * (Ra + Rb)
            axx -= m[b] * prs * gx
            azz -= m[b] * prs * gz
        drho[a] = rho[a] * ad
        dvx[a] = axx
        dvz[a] = azz
        visc[a] = vm


@njit(cache=True, parallel=True)
def grad_partition_vec(x, z, V, start, idx, ninner, nquery, h, Lx, Lz, gx_out, gz_out):
    """grad C_i = sum_j V_j grad_i W_ij, with C_i = sum_j V_j W_ij (eq. 24 without r0)."""
    for i in prange(nquery):
        gx = 0.0
        gz = 0.0
        for s in range(start[i], start[i] + ninner[i]):
            j = idx[s]
            dx, dz = pair_vector(x[i], z[i], x[j], z[j], Lx, Lz)
            r = math.sqrt(dx * dx + dz * dz)
            f = -dw_dr_over_r(r, h) * V[j]  # grad_i W_ij = -W'/r (r_j - r_i)
            gx += f * dx
            gz += f * dz
        gx_out[i] = gx
        gz_out[i] = gz


def grad_partition(x, z, V, start, idx, ninner, nquery, h, Lx, Lz, out):
    """|grad C_i| (eq. 24 without the factor r0) into ``out``."""
    import numpy as np

    gx = np.empty(nquery)
    gz = np.empty(nquery)
    grad_partition_vec(x, z, V, start, idx, ninner, nquery, h, Lx, Lz, gx, gz)
    np.hypot(gx, gz, out=out[:nquery])
