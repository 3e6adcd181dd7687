"""Polynomial WENO reconstruction on particles (paper 2.3, eqs. 11-16; SPEC 3.3).

For every particle i and each conserved component q of Q = (rho, rho u, rho w):

* nine candidate stencils: the central one (neighbours with |r_ij| <= 2h) and eight one-sided
  lateral ones (|r_ij| <= 4h, polar angle of r_ij = r_j - r_i in [(s-1) pi/4, s pi/4), eq. 12);
* a degree-2 polynomial per stencil by corrected SPH or MLS (:mod:`engine.fit`), fitted in the
  stencil's scaled coordinates xi = x / h_s with the kernel of smoothing length h_s = h (central)
  or 2h (lateral), so that the kernel support covers the stencil;
* coefficients converted to the common basis xi = x / h (a lateral coefficient of degree k is
  multiplied by (h / 2h)^k = 2^-k) before anything is added;
* smoothness sigma_s = sum_m C_{s,m}^2 (15), weights omega~_s = lambda_s / (eps + sigma_s)^4 (14)
  with lambda = 1e5 (central), 1 (lateral), eps = 1e-14, normalised (16), and the combination
  C = sum_s omega_s C_s (13).

A stencil with fewer than 10 particles or with a reciprocal condition number below 1e-12 gets
weight 0. If the central stencil fails, particle i falls back to the constant reconstruction
(C = 0) and is flagged.

The three components share each stencil's matrix (one factorisation, three right-hand sides), and
one pass over the neighbour row builds all nine systems. Weights are computed as ratios to the
central weight, lambda_s/lambda_0 ((eps + sigma_0)/(eps + sigma_s))^4, which cannot overflow or
underflow to 0/0 the way the raw omega~ can for large sigma.

Sector membership: theta = atan2 mapped into [0, 2 pi), snapped to k pi/4 when within 1e-9 of it
(lattice neighbours lie exactly on sector edges and round-off in r_j - r_i would otherwise scatter
them at random), then the half-open rule; sector 8 wraps to 1.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .fit import (
    FIT_CSPH,
    FORM_FULL,
    MIN_STENCIL,
    NCOEF,
    RCOND_MIN,
    WEIGHT_KERNEL,
    basis,
    solve_gj,
    solve_svd,
    test_functions,
)
from .kernel import w
from .neighbours import pair_vector

NSTENCIL = 9
SNAP = 1e-9
_QUARTER = 0.25 * math.pi
#: degree of each basis function B_1..B_5
_DEG = (1, 1, 2, 2, 2)


@njit(cache=True, inline="always")
def sector(dx: float, dz: float) -> int:
    """Lateral stencil index 0..7 (the paper's s - 1) of the pair vector (dx, dz)."""
    theta = math.atan2(dz, dx)
    if theta < 0.0:
        theta += 2.0 * math.pi
    k = math.floor(theta / _QUARTER + 0.5)
    if abs(theta - k * _QUARTER) < SNAP:
        s = int(k)
    else:
        s = int(math.floor(theta / _QUARTER))
    if s >= 8:
        s -= 8
    return s


@njit(cache=True)
def sectors_py(dx: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """Vectorised :func:`sector` for tests."""
    out = np.empty(dx.shape[0], np.int64)
    for k in range(dx.shape[0]):
        out[k] = sector(dx[k], dz[k])
    return out


@njit(cache=True)
def _weno_one(
    i,
    x,
    z,
    V,
    Q,
    start,
    idx,
    ninner,
    h,
    Lx,
    Lz,
    method,
    full,
    weight,
    lam_c,
    lam_l,
    eps,
    power,
    scaled,
    A,
    b,
    inv,
    sol,
    psi,
    B,
    cnt,
    Cs,
    ok,
    sig,
    wts,
    M,
    rhs,
    sect,
    C_out,
):
    """WENO coefficients of particle i into C_out[i]; returns 1 if it fell back to constant."""
    nsys = NCOEF + 1 if full else NCOEF
    o = 1 if full else 0
    # offset of C_1 in the solution vector: the full corrected-SPH system solves for C_0 too
    osol = o if method == FIT_CSPH else 0
    ncomp = Q.shape[1]
    A[:] = 0.0
    b[:] = 0.0
    cnt[:] = 0
    row0 = start[i]
    nrow = start[i + 1] - row0
    for r in range(nrow):
        j = idx[row0 + r]
        dx, dz = pair_vector(x[i], z[i], x[j], z[j], Lx, Lz)
        s = 1 + sector(dx, dz)
        sect[r] = s
        cnt[s] += 1
        if r < ninner[i]:
            cnt[0] += 1
        if method != FIT_CSPH:
            continue
        for st in range(2):
            if st == 0:
                if r >= ninner[i]:
                    continue
                t = 0
                hs = h
            else:
                t = s
                hs = 2.0 * h
            xi = dx / hs
            ze = dz / hs
            test_functions(xi, ze, full, psi)
            if full:
                B[0] = 1.0
            basis(xi, ze, B, o)
            for k in range(nsys):
                vp = V[j] * psi[k]
                for m in range(nsys):
                    A[t, k, m] += vp * B[m]
                for q in range(ncomp):
                    b[t, k, q] += vp * (Q[j, q] - Q[i, q])
    for t in range(NSTENCIL):
        ok[t] = False
        if cnt[t] < MIN_STENCIL:
            continue
        hs = h if t == 0 else 2.0 * h
        if method == FIT_CSPH:
            rc = solve_gj(A[t], b[t], nsys, ncomp, inv, sol)
        else:
            nr = 0
            for r in range(nrow):
                if (t == 0 and r < ninner[i]) or (t > 0 and sect[r] == t):
                    j = idx[row0 + r]
                    dx, dz = pair_vector(x[i], z[i], x[j], z[j], Lx, Lz)
                    xi = dx / hs
                    ze = dz / hs
                    sw = 1.0
                    if weight == WEIGHT_KERNEL:
                        sw = math.sqrt(w(math.sqrt(xi * xi + ze * ze), 1.0))
                    basis(xi, ze, B, 0)
                    for m in range(NCOEF):
                        M[nr, m] = sw * B[m]
                    for q in range(ncomp):
                        rhs[nr, q] = sw * (Q[j, q] - Q[i, q])
                    nr += 1
            rc = solve_svd(M, rhs, nr, ncomp, sol)
        if not rc >= RCOND_MIN:
            continue
        ok[t] = True
        # to the common basis x / h: a degree-k coefficient in x / hs times (h / hs)^k
        ratio = h / hs
        for q in range(ncomp):
            for m in range(NCOEF):
                fac = ratio if m < 2 else ratio * ratio
                Cs[t, q, m] = sol[osol + m, q] * fac
    if not ok[0]:
        C_out[i, :, :] = 0.0
        return 1
    for q in range(ncomp):
        for t in range(NSTENCIL):
            if not ok[t]:
                continue
            s2 = 0.0
            for m in range(NCOEF):
                c = Cs[t, q, m]
                if not scaled:
                    # physical units: a degree-k coefficient of x / h divided by h^k
                    c = c / h if m < 2 else c / (h * h)
                s2 += c * c
            sig[t] = s2
        # ratios to the central weight: stable for any sigma
        tot = 0.0
        for t in range(NSTENCIL):
            if ok[t]:
                lam = lam_c if t == 0 else lam_l
                wts[t] = (lam / lam_c) * ((eps + sig[0]) / (eps + sig[t])) ** power
                tot += wts[t]
        for m in range(NCOEF):
            acc = 0.0
            for t in range(NSTENCIL):
                if ok[t]:
                    acc += wts[t] * Cs[t, q, m]
            C_out[i, q, m] = acc / tot
    return 0


@njit(cache=True, parallel=True)
def weno_coefficients(
    x,
    z,
    V,
    Q,
    start,
    idx,
    ninner,
    nquery,
    h,
    Lx,
    Lz,
    method,
    form,
    weight,
    lam_c,
    lam_l,
    eps,
    power,
    scaled,
    C_out,
    fallback,
    nchunk,
):
    """WENO polynomial coefficients of particles 0..nquery-1.

    Parameters
    ----------
    x, z, V : (n,) positions and volumes of all particles; Q : (n, 3) conserved variables.
    start, idx, ninner : neighbour rows at radius 4h whose first ``ninner`` slots lie within 2h.
    method, form, weight : fit codes of :mod:`engine.fit`; scaled : sigma in the basis x / h.
    C_out : (nquery, 3, 5) written, coefficients of eq. (11) in the basis x / h.
    fallback : (nquery,) int8 written, 1 where the central stencil failed (constant used).
    nchunk : number of work chunks (each allocates its scratch once per call).
    Returns the number of fallbacks.
    """
    ncomp = Q.shape[1]
    full = form == FORM_FULL
    nsys = NCOEF + 1 if full else NCOEF
    maxrow = 0
    for i in range(nquery):
        maxrow = max(maxrow, start[i + 1] - start[i])
    per = (nquery + nchunk - 1) // nchunk
    nfail = np.zeros(nchunk, np.int64)
    for c in prange(nchunk):
        A = np.empty((NSTENCIL, nsys, nsys))
        b = np.empty((NSTENCIL, nsys, ncomp))
        inv = np.empty((nsys, nsys))
        sol = np.empty((nsys, ncomp))
        psi = np.empty(nsys)
        B = np.empty(nsys)
        cnt = np.empty(NSTENCIL, np.int64)
        Cs = np.zeros((NSTENCIL, ncomp, NCOEF))
        ok = np.zeros(NSTENCIL, np.bool_)
        sig = np.empty(NSTENCIL)
        wts = np.empty(NSTENCIL)
        M = np.empty((max(maxrow, 1), NCOEF))
        rhs = np.empty((max(maxrow, 1), ncomp))
        sect = np.empty(max(maxrow, 1), np.int64)
        for i in range(c * per, min(nquery, (c + 1) * per)):
            f = _weno_one(
                i,
                x,
                z,
                V,
                Q,
                start,
                idx,
                ninner,
                h,
                Lx,
                Lz,
                method,
                full,
                weight,
                lam_c,
                lam_l,
                eps,
                power,
                scaled,
                A,
                b,
                inv,
                sol,
                psi,
                B,
                cnt,
                Cs,
                ok,
                sig,
                wts,
                M,
                rhs,
                sect,
                C_out,
            )
            fallback[i] = f
            nfail[c] += f
    return nfail.sum()
