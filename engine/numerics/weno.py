"""Polynomial WENO reconstruction on particles (paper 2.3, eqs. 11-16; docs/spec.md 3.3).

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

from .basis import order
from .fit import (
    FIT_CSPH,
    FORM_FULL,
    RCOND_MIN,
    add_csph_pair,
    min_stencil,
    mls_row,
    solve_gj,
    solve_svd,
)
from .kernel import hessian_radial
from .neighbours import EDGE2, pair_vector

NSTENCIL = 9
REUSE_NONE = 0
REUSE_STORE = 1
REUSE_READ = 2
SNAP = 1e-9


@njit(cache=True, inline="always")
def sector(dx: float, dz: float) -> int:
    """Lateral stencil index 0..7 (the paper's s - 1) of the pair vector (dx, dz).

    Equivalent to theta = atan2(dz, dx) in [0, 2 pi), snapped to k pi/4 within 1e-9 rad, then
    floor(theta / (pi/4)), but decided by comparisons (no atan2 or sqrt in the pair loop): a
    vector within 1e-9 rad of an axis or a diagonal has a perpendicular offset below 1e-9 |r|
    from it, compared here in squares.
    """
    ax = abs(dx)
    az = abs(dz)
    tol2 = SNAP * SNAP * (dx * dx + dz * dz)
    # on an axis or a diagonal (within the snap tolerance): the sector that starts there
    if az * az <= tol2:
        return 0 if dx > 0.0 else 4
    if ax * ax <= tol2:
        return 2 if dz > 0.0 else 6
    if (ax - az) * (ax - az) <= 2.0 * tol2:
        if dz > 0.0:
            return 1 if dx > 0.0 else 3
        return 5 if dx < 0.0 else 7
    if dz > 0.0:
        if dx > 0.0:
            return 0 if az < ax else 1
        return 2 if ax < az else 3
    if dx < 0.0:
        return 4 if az < ax else 5
    return 6 if ax < az else 7


@njit(cache=True)
def sectors_py(dx: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """Vectorised :func:`sector` for tests."""
    out = np.empty(dx.shape[0], np.int64)
    for k in range(dx.shape[0]):
        out[k] = sector(dx[k], dz[k])
    return out


@njit(cache=True, inline="always")
def _acc_reduced(A, b, t, Vj, xi, ze, q, ex, ez, dq0, dq1, dq2, with_A):
    """Add one neighbour to stencil t's reduced corrected-SPH system (unrolled 5x5 + 5x3).

    Same sums as the generic loop over :func:`engine.numerics.fit.test_functions` and
    :func:`engine.numerics.basis.basis` (that loop serves the full form, other degrees and the
    tests).
    """
    f1, hxx, hzz, hxz = hessian_radial(q, ex, ez, 1.0)
    p0 = Vj * f1 * xi
    p1 = Vj * f1 * ze
    p2 = Vj * hxx
    p3 = Vj * hzz
    p4 = Vj * hxz
    b0 = xi
    b1 = ze
    b2 = xi * xi
    b3 = ze * ze
    b4 = xi * ze
    c = b[t]
    c[0, 0] += p0 * dq0
    c[0, 1] += p0 * dq1
    c[0, 2] += p0 * dq2
    c[1, 0] += p1 * dq0
    c[1, 1] += p1 * dq1
    c[1, 2] += p1 * dq2
    c[2, 0] += p2 * dq0
    c[2, 1] += p2 * dq1
    c[2, 2] += p2 * dq2
    c[3, 0] += p3 * dq0
    c[3, 1] += p3 * dq1
    c[3, 2] += p3 * dq2
    c[4, 0] += p4 * dq0
    c[4, 1] += p4 * dq1
    c[4, 2] += p4 * dq2
    if not with_A:
        return
    a = A[t]
    a[0, 0] += p0 * b0
    a[0, 1] += p0 * b1
    a[0, 2] += p0 * b2
    a[0, 3] += p0 * b3
    a[0, 4] += p0 * b4
    a[1, 0] += p1 * b0
    a[1, 1] += p1 * b1
    a[1, 2] += p1 * b2
    a[1, 3] += p1 * b3
    a[1, 4] += p1 * b4
    a[2, 0] += p2 * b0
    a[2, 1] += p2 * b1
    a[2, 2] += p2 * b2
    a[2, 3] += p2 * b3
    a[2, 4] += p2 * b4
    a[3, 0] += p3 * b0
    a[3, 1] += p3 * b1
    a[3, 2] += p3 * b2
    a[3, 3] += p3 * b3
    a[3, 4] += p3 * b4
    a[4, 0] += p4 * b0
    a[4, 1] += p4 * b1
    a[4, 2] += p4 * b2
    a[4, 3] += p4 * b3
    a[4, 4] += p4 * b4


@njit(cache=True)
def _weno_one(i, pts, Q, rows, par, scratch, cache, C_out):
    """WENO coefficients of particle i into C_out[i]; returns 1 if it fell back to constant.

    ``scratch`` is the chunk's tuple of work arrays, ``cache`` the (mode, inverses, rconds)
    tuple of :func:`weno_coefficients`.
    """
    A, b, inv, sol, psi, B, cnt, Cs, ok, sig, wts, M, rhs, sect = scratch
    reuse, Icache, rcache = cache
    x, z, V = pts.x, pts.z, pts.V
    start, idx = rows.start, rows.idx
    Lx, Lz = rows.Lx, rows.Lz
    h = par.h
    method = par.method
    full = par.form == FORM_FULL
    nc = C_out.shape[2]
    nsys = nc + 1 if full else nc
    o = 1 if full else 0
    # offset of C_1 in the solution vector: the full corrected-SPH system solves for C_0 too
    osol = o if method == FIT_CSPH else 0
    ncomp = Q.shape[1]
    # unrolled accumulation for the default (reduced corrected SPH, degree 2, three components)
    fast = method == FIT_CSPH and not full and ncomp == 3 and nc == 5
    # the matrices are needed unless their stored inverses are used
    build = not (method == FIT_CSPH and reuse == REUSE_READ)
    A[:] = 0.0
    b[:] = 0.0
    cnt[:] = 0
    row0 = start[i]
    nrow = start[i + 1] - row0
    c2 = 4.0 * h * h * EDGE2  # central stencil: |r_ij| <= 2h (nodes on the radius inside)
    l2 = 16.0 * h * h * EDGE2  # lateral stencils: |r_ij| <= 4h
    for r in range(nrow):
        j = idx[row0 + r]
        dx, dz = pair_vector(x[i], z[i], x[j], z[j], Lx, Lz)
        d2 = dx * dx + dz * dz
        if d2 > l2:
            # beyond the widest stencil (the row holds a Verlet skin)
            sect[r] = -1
            continue
        s = 1 + sector(dx, dz)
        sect[r] = s
        cnt[s] += 1
        central = d2 <= c2
        if central:
            cnt[0] += 1
        if method != FIT_CSPH:
            if not central:
                continue
            sect[r] = s + NSTENCIL  # marks central membership for the MLS pass
            continue
        if fast:
            rr = math.sqrt(d2)
            inv_r = 1.0 / rr
            ex = dx * inv_r
            ez = dz * inv_r
            dq0 = Q[j, 0] - Q[i, 0]
            dq1 = Q[j, 1] - Q[i, 1]
            dq2 = Q[j, 2] - Q[i, 2]
            inv_h = 1.0 / h
            xi = dx * inv_h
            ze = dz * inv_h
            q = rr * inv_h
            if central:
                _acc_reduced(A, b, 0, V[j], xi, ze, q, ex, ez, dq0, dq1, dq2, build)
            _acc_reduced(A, b, s, V[j], 0.5 * xi, 0.5 * ze, 0.5 * q, ex, ez, dq0, dq1, dq2, build)
            continue
        if central:
            add_csph_pair(A[0], b[0], V[j], dx / h, dz / h, Q, i, j, nc, full, psi, B, build)
        hl = 2.0 * h
        add_csph_pair(A[s], b[s], V[j], dx / hl, dz / hl, Q, i, j, nc, full, psi, B, build)
    for t in range(NSTENCIL):
        ok[t] = False
        if cnt[t] < min_stencil(nc):
            if reuse == REUSE_STORE:
                rcache[i, t] = 0.0
            continue
        hs = h if t == 0 else 2.0 * h
        if method == FIT_CSPH and reuse == REUSE_READ:
            # fixed particles (Eulerian): the inverse of this stencil's matrix is stored
            rc = rcache[i, t]
            if rc >= RCOND_MIN:
                for r in range(nsys):
                    for q in range(ncomp):
                        acc = 0.0
                        for k in range(nsys):
                            acc += Icache[i, t, r, k] * b[t, k, q]
                        sol[r, q] = acc
        elif method == FIT_CSPH:
            rc = solve_gj(A[t], b[t], nsys, ncomp, inv, sol)
            if reuse == REUSE_STORE:
                rcache[i, t] = rc
                if rc > 0.0:
                    Icache[i, t, :, :] = inv[:nsys, :nsys]
        else:
            nr = 0
            for r in range(nrow):
                sr = sect[r]
                if (t == 0 and sr > NSTENCIL) or (t > 0 and (sr == t or sr == t + NSTENCIL)):
                    j = idx[row0 + r]
                    dx, dz = pair_vector(x[i], z[i], x[j], z[j], Lx, Lz)
                    mls_row(M, rhs, nr, dx / hs, dz / hs, Q, i, j, nc, par.weight, B)
                    nr += 1
            rc = solve_svd(M, rhs, nr, ncomp, sol)
        if not rc >= RCOND_MIN:
            continue
        ok[t] = True
        # to the common basis x / h: a degree-k coefficient in x / hs times (h / hs)^k
        ratio = h / hs
        for q in range(ncomp):
            for m in range(nc):
                fac = ratio ** order(m) if nc != 5 else (ratio if m < 2 else ratio * ratio)
                Cs[t, q, m] = sol[osol + m, q] * fac
    if not ok[0]:
        C_out[i, :, :] = 0.0
        return 1
    lam_c = par.lam_c
    eps = par.eps
    power = par.power
    for q in range(ncomp):
        for t in range(NSTENCIL):
            if not ok[t]:
                continue
            s2 = 0.0
            for m in range(nc):
                c = Cs[t, q, m]
                if not par.scaled:
                    # physical units: a degree-k coefficient of x / h divided by h^k
                    c = c / h ** order(m)
                s2 += c * c
            sig[t] = s2
        # ratios to the central weight: stable for any sigma
        tot = 0.0
        for t in range(NSTENCIL):
            if ok[t]:
                lam = lam_c if t == 0 else par.lam_l
                ratio = (eps + sig[0]) / (eps + sig[t])
                if power == 4.0:  # the paper's power: two multiplications instead of pow()
                    ratio *= ratio
                    ratio *= ratio
                else:
                    ratio = ratio**power
                wts[t] = (lam / lam_c) * ratio
                tot += wts[t]
        for m in range(nc):
            acc = 0.0
            for t in range(NSTENCIL):
                if ok[t]:
                    acc += wts[t] * Cs[t, q, m]
            C_out[i, q, m] = acc / tot
    return 0


@njit(cache=True, parallel=True)
def weno_coefficients(pts, Q, rows, par, cache, C_out, fallback, nchunk):
    """WENO polynomial coefficients of the row particles 0..nquery-1.

    Parameters
    ----------
    pts : :class:`~engine.numerics.containers.Points` of all particles; Q : (n, ncomp)
        conserved variables.
    rows : :class:`~engine.numerics.containers.Rows` at radius 4h whose first ``ninner`` slots
        lie within 2h.
    par : :class:`~engine.numerics.containers.WenoParams`.
    cache : (mode, Icache, rcache). mode REUSE_NONE; or, for particles that never move
        (Eulerian transport, fixed volumes), REUSE_STORE to keep each corrected-SPH stencil's
        inverse matrix and rcond in ``Icache`` (nquery, 9, nsys, nsys) and ``rcache``
        (nquery, 9), then REUSE_READ to use them: only the right-hand sides are summed (the
        matrices depend on positions and volumes alone). Ignored for MLS. Pass 1-element
        arrays with REUSE_NONE.
    C_out : (nquery, ncomp, nc) written, coefficients of eq. (11) in the basis x / h (nc, the
        basis size, is the degree).
    fallback : (nquery,) int8 written, 1 where the central stencil failed (constant used).
    nchunk : number of work chunks (each allocates its scratch once per call).
    Returns the number of fallbacks.
    """
    nquery = rows.start.shape[0] - 1
    ncomp = Q.shape[1]
    nc = C_out.shape[2]
    full = par.form == FORM_FULL
    nsys = nc + 1 if full else nc
    maxrow = 0
    for i in range(nquery):
        maxrow = max(maxrow, rows.start[i + 1] - rows.start[i])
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
        Cs = np.zeros((NSTENCIL, ncomp, nc))
        ok = np.zeros(NSTENCIL, np.bool_)
        sig = np.empty(NSTENCIL)
        wts = np.empty(NSTENCIL)
        M = np.empty((max(maxrow, 1), nc))
        rhs = np.empty((max(maxrow, 1), ncomp))
        sect = np.empty(max(maxrow, 1), np.int64)
        scratch = (A, b, inv, sol, psi, B, cnt, Cs, ok, sig, wts, M, rhs, sect)
        for i in range(c * per, min(nquery, (c + 1) * per)):
            f = _weno_one(i, pts, Q, rows, par, scratch, cache, C_out)
            fallback[i] = f
            nfail[c] += f
    return nfail.sum()
