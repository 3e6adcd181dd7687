"""Polynomial coefficients by corrected SPH and by MLS (paper 2.4, 3.1; docs/spec.md 3.4).

The local polynomial of particle i (eq. 11) is, in the stencil's scaled coordinates
xi = x / h_s (docs/spec.md 3.3: keeps the systems well conditioned as dx -> 0),

    Q_i(r) = Q_i + sum_{m=1..nc} C_m B_m((r - r_i) / h_s)

with the basis B of :mod:`engine.numerics.basis` (degree 2: B = (xi, zeta, xi^2, zeta^2, xi zeta),
nc = 5). The constant is fixed to the particle's own value Q_i, as in eq. (21).

Corrected SPH, reduced form (default): with the test functions psi_k = d^(a+b) W / dx^a dz^b
paired with the monomials x^a z^b (degree 2: psi = (W_x, W_z, W_xx, W_zz, W_xz)) of the kernel
with smoothing length h_s, for k = 1..nc (eqs. 17-19 carried to the basis' degree)

    sum_j V_j psi_k(r_ij) (f_j - f_i) = sum_m C_m sum_j V_j psi_k(r_ij) B_m(r_ij),

an nc x nc system per particle and stencil, solved here by Gauss-Jordan elimination with partial
pivoting (the explicit inverse also gives the 1-norm reciprocal condition number). The full form
adds psi_0 = W and the unknown constant C_0; C_0 is then discarded, the constant stays f_i.
Test functions are used in the scaled variable (h_s = 1): a constant factor per row of the
system changes nothing in its solution.

MLS: minimise sum_j w_j (f_j - f_i - sum_m C_m B_m(r_ij))^2 by the SVD of the weighted design
matrix sqrt(w_j) B_m(r_ij) (Numerical Recipes 15.4, as the paper did), with w_j = W(r_ij, h_s)
(default) or w_j = 1. The reciprocal condition number reported is s_min / s_max.

Here r_ij = r_j - r_i.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .basis import basis
from .kernel import hessian_radial, third_radial, w
from .neighbours import pair_vector

FIT_CSPH = 0
FIT_MLS = 1
FIT_CODES = {"csph": FIT_CSPH, "mls": FIT_MLS}

FORM_REDUCED = 0
FORM_FULL = 1
FORM_CODES = {"reduced": FORM_REDUCED, "full": FORM_FULL}

WEIGHT_KERNEL = 0
WEIGHT_UNIFORM = 1
WEIGHT_CODES = {"kernel": WEIGHT_KERNEL, "uniform": WEIGHT_UNIFORM}

#: a stencil needs at least this many particles per unknown (docs/spec.md 3.3: twice)
STENCIL_PER_UNKNOWN = 2
#: systems with a smaller reciprocal condition number count as failed
RCOND_MIN = 1e-12


@njit(cache=True, inline="always", error_model="numpy")
def min_stencil(nc: int) -> int:
    """Fewest particles a stencil of nc unknowns may have (twice the unknowns)."""
    return STENCIL_PER_UNKNOWN * nc


@njit(cache=True, inline="always", error_model="numpy")
def test_functions(xi: float, zeta: float, nc: int, full: bool, psi: np.ndarray) -> None:
    """Corrected-SPH test functions at the scaled pair vector (xi, zeta), h_s = 1.

    Reduced: psi = (W_x, W_z, W_xx, W_zz, W_xz, W_xxx, W_zzz, W_xxz, W_xzz)[:nc] (the kernel
    derivative paired with each monomial of :mod:`engine.numerics.basis`); full: W first.
    Derivatives are taken with respect to r_j (the sign convention is irrelevant: both sides of
    the system carry the same psi_k).
    """
    r = math.sqrt(xi * xi + zeta * zeta)
    o = 0
    if full:
        psi[0] = w(r, 1.0)
        o = 1
    if r == 0.0:
        f1, hxx, hzz, hxz = hessian_radial(0.0, 0.0, 0.0, 1.0)
    else:
        f1, hxx, hzz, hxz = hessian_radial(r, xi / r, zeta / r, 1.0)
    psi[o] = f1 * xi
    psi[o + 1] = f1 * zeta
    if nc > 2:
        psi[o + 2] = hxx
        psi[o + 3] = hzz
        psi[o + 4] = hxz
    if nc > 5:
        if r == 0.0:
            for m in range(5, 9):
                psi[o + m] = 0.0
        else:
            t_xxx, t_zzz, t_xxz, t_xzz = third_radial(r, xi / r, zeta / r, 1.0)
            psi[o + 5] = t_xxx
            psi[o + 6] = t_zzz
            psi[o + 7] = t_xxz
            psi[o + 8] = t_xzz


@njit(cache=True, inline="always", error_model="numpy")
def add_csph_pair(A, b, Vj, xi, zeta, f, ij, nc, full, work, with_A):
    """Add neighbour j of particle i (``ij`` = (i, j); scaled pair vector xi, zeta) to a
    corrected-SPH system (eqs. 17-19).

    A[k, m] += V_j psi_k B_m and b[k, q] += V_j psi_k (f_j,q - f_i,q); the full form puts
    psi_0 = W and B_0 = 1 first. ``work`` = (psi, B), two arrays of nsys numbers; ``with_A``
    False sums only the right-hand sides.
    """
    i, j = ij
    psi, B = work
    nsys = nc + 1 if full else nc
    test_functions(xi, zeta, nc, full, psi)
    if full:
        B[0] = 1.0
        basis(xi, zeta, nc, B, 1)
    else:
        basis(xi, zeta, nc, B, 0)
    for k in range(nsys):
        vp = Vj * psi[k]
        if with_A:
            for m in range(nsys):
                A[k, m] += vp * B[m]
        for q in range(f.shape[1]):
            b[k, q] += vp * (f[j, q] - f[i, q])


@njit(cache=True, inline="always", error_model="numpy")
def mls_row(M, rhs, r, xi, zeta, f, i, j, nc, weight, B):
    """Row r of the weighted MLS least-squares problem: sqrt(w_j) B(xi, zeta), sqrt(w_j) df."""
    sw = 1.0
    if weight == WEIGHT_KERNEL:
        sw = math.sqrt(w(math.sqrt(xi * xi + zeta * zeta), 1.0))
    basis(xi, zeta, nc, B, 0)
    for m in range(nc):
        M[r, m] = sw * B[m]
    for q in range(f.shape[1]):
        rhs[r, q] = sw * (f[j, q] - f[i, q])


@njit(cache=True, error_model="numpy")
def solve_gj(
    A: np.ndarray, b: np.ndarray, n: int, nrhs: int, inv: np.ndarray, x: np.ndarray
) -> float:
    """Solve A x = b (n x n, nrhs right-hand sides in b[:n, :nrhs]) by Gauss-Jordan inversion.

    A is overwritten. Writes x[:n, :nrhs] and returns the 1-norm reciprocal condition number
    1 / (|A|_1 |A^-1|_1), or 0.0 for an exactly singular pivot (x is then left undefined).
    """
    anorm = 0.0
    for c in range(n):
        s = 0.0
        for r in range(n):
            s += abs(A[r, c])
        anorm = max(anorm, s)
    for r in range(n):
        for c in range(n):
            inv[r, c] = 1.0 if r == c else 0.0
    for c in range(n):
        p = c
        big = abs(A[c, c])
        for r in range(c + 1, n):
            if abs(A[r, c]) > big:
                big = abs(A[r, c])
                p = r
        if big == 0.0 or anorm == 0.0:
            return 0.0
        if p != c:
            for k in range(n):
                A[c, k], A[p, k] = A[p, k], A[c, k]
                inv[c, k], inv[p, k] = inv[p, k], inv[c, k]
        d = 1.0 / A[c, c]
        for k in range(n):
            A[c, k] *= d
            inv[c, k] *= d
        for r in range(n):
            if r != c:
                f = A[r, c]
                if f != 0.0:
                    for k in range(n):
                        A[r, k] -= f * A[c, k]
                        inv[r, k] -= f * inv[c, k]
    inorm = 0.0
    for c in range(n):
        s = 0.0
        for r in range(n):
            s += abs(inv[r, c])
        inorm = max(inorm, s)
    for r in range(n):
        for q in range(nrhs):
            s = 0.0
            for k in range(n):
                s += inv[r, k] * b[k, q]
            x[r, q] = s
    return 1.0 / (anorm * inorm)


@njit(cache=True, inline="always", error_model="numpy")
def solve_gj5(acc: np.ndarray, a0: int, inv: np.ndarray, x: np.ndarray) -> float:
    """:func:`solve_gj` for a 5 x 5 system with three right-hand sides, specialised.

    ``acc[a0:a0 + 40]`` holds the augmented system row by row, eight numbers a row (A_k0..A_k4,
    b_k0..b_k2), the layout the WENO fast path sums it in; its A part is overwritten. ``inv``
    (25,) receives A^-1 row-major, x[:5, :3] the solution. Returns the reciprocal condition
    number as :func:`solve_gj` does.

    The same floating-point operations as :func:`solve_gj` on every entry that is read again,
    in the same order (the pivots, the eliminations, the inverse, the norms and x = A^-1 b),
    so the results are bit-identical (tested); what it leaves out is dead work: a column of A
    is never read after its own elimination step, so the row updates start right of the pivot
    column, and the sizes are compile-time constants (the loops unroll). About 1.6 times
    faster than the generic solver (docs/performance.md).
    """
    anorm = 0.0
    for c in range(5):
        s = 0.0
        for r in range(5):
            s += abs(acc[a0 + 8 * r + c])
        anorm = max(anorm, s)
    for r in range(5):
        for c in range(5):
            inv[5 * r + c] = 1.0 if r == c else 0.0
    for c in range(5):
        p = c
        big = abs(acc[a0 + 9 * c])
        for r in range(c + 1, 5):
            if abs(acc[a0 + 8 * r + c]) > big:
                big = abs(acc[a0 + 8 * r + c])
                p = r
        if big == 0.0 or anorm == 0.0:
            return 0.0
        if p != c:
            for k in range(c, 5):
                acc[a0 + 8 * c + k], acc[a0 + 8 * p + k] = acc[a0 + 8 * p + k], acc[a0 + 8 * c + k]
            for k in range(5):
                inv[5 * c + k], inv[5 * p + k] = inv[5 * p + k], inv[5 * c + k]
        d = 1.0 / acc[a0 + 9 * c]
        for k in range(c + 1, 5):
            acc[a0 + 8 * c + k] *= d
        for k in range(5):
            inv[5 * c + k] *= d
        for r in range(5):
            if r != c:
                f = acc[a0 + 8 * r + c]
                if f != 0.0:
                    for k in range(c + 1, 5):
                        acc[a0 + 8 * r + k] -= f * acc[a0 + 8 * c + k]
                    for k in range(5):
                        inv[5 * r + k] -= f * inv[5 * c + k]
    inorm = 0.0
    for c in range(5):
        s = 0.0
        for r in range(5):
            s += abs(inv[5 * r + c])
        inorm = max(inorm, s)
    for r in range(5):
        for q in range(3):
            s = 0.0
            for k in range(5):
                s += inv[5 * r + k] * acc[a0 + 8 * k + 5 + q]
            x[r, q] = s
    return 1.0 / (anorm * inorm)


@njit(cache=True, error_model="numpy")
def solve_gj5_py(acc: np.ndarray, inv: np.ndarray, x: np.ndarray) -> float:
    """Callable-from-Python :func:`solve_gj5` (for tests)."""
    return solve_gj5(acc, 0, inv, x)


@njit(cache=True, error_model="numpy")
def solve_svd(M: np.ndarray, rhs: np.ndarray, nrows: int, nrhs: int, x: np.ndarray) -> float:
    """Least-squares solution of M[:nrows, :nc] x = rhs[:nrows, :nrhs] by SVD (nc = M's width).

    Writes x[:nc, :nrhs]; returns s_min / s_max (0.0 when the matrix is rank deficient).
    """
    nc = M.shape[1]
    U, s, Vt = np.linalg.svd(M[:nrows, :], full_matrices=False)
    if s[0] == 0.0:
        return 0.0
    rc = s[nc - 1] / s[0]
    if rc == 0.0:
        return 0.0
    for q in range(nrhs):
        for m in range(nc):
            x[m, q] = 0.0
        for k in range(nc):
            t = 0.0
            for r in range(nrows):
                t += U[r, k] * rhs[r, q]
            t /= s[k]
            for m in range(nc):
                x[m, q] += Vt[k, m] * t
    return rc


@njit(cache=True, parallel=True, error_model="numpy")
def fit_neighbourhood(pts, f, rows, par, C, rcond):
    """One polynomial per row particle from all of its listed neighbours.

    The reconstruction study's fit (paper 3.1): a single stencil, the whole neighbour row, with
    kernel smoothing length ``par.h`` (the kernel support 2h should equal the search radius).

    Parameters
    ----------
    pts : :class:`~engine.numerics.containers.Points`; f : (n, ncomp) data.
    rows : :class:`~engine.numerics.containers.Rows` of particles 0..nquery-1.
    par : :class:`~engine.numerics.containers.FitParams`.
    C : (nquery, ncomp, nc) written: coefficients in the scaled basis xi = x / h (nc, the basis
        size, is the degree).
    rcond : (nquery,) written: reciprocal condition number (0 where the fit failed).
    """
    nquery = rows.start.shape[0] - 1
    ncomp = f.shape[1]
    nc = C.shape[2]
    full = par.form == FORM_FULL
    nsys = nc + 1 if full else nc
    maxrow = 1
    for i in range(nquery):
        maxrow = max(maxrow, rows.start[i + 1] - rows.start[i])
    # scratch is allocated once per chunk, not per particle, for both methods alike (the
    # timing comparison of paper 3.1 then measures the fits, not the allocator)
    nchunk = min(nquery, 64) if nquery > 0 else 1
    per = (nquery + nchunk - 1) // nchunk
    for c in prange(nchunk):
        A = np.empty((nsys, nsys))
        b = np.empty((nsys, ncomp))
        inv = np.empty((nsys, nsys))
        sol = np.empty((nsys, ncomp))
        psi = np.empty(nsys)
        B = np.empty(nsys)
        M = np.empty((maxrow, nc))
        rhs = np.empty((maxrow, ncomp))
        scratch = (A, b, inv, sol, psi, B, M, rhs)
        for i in range(c * per, min(nquery, (c + 1) * per)):
            _fit_one(i, pts, f, rows, par, C, rcond, scratch)


@njit(cache=True, error_model="numpy")
def _fit_one(i, pts, f, rows, par, C, rcond, scratch):
    """Particle i's fit of :func:`fit_neighbourhood` (the chunk's work arrays in ``scratch``)."""
    A, b, inv, sol, psi, B, M, rhs = scratch
    ncomp = f.shape[1]
    nc = C.shape[2]
    full = par.form == FORM_FULL
    nsys = nc + 1 if full else nc
    h = par.h
    x, z, V = pts.r[0], pts.r[1], pts.V
    start, idx = rows.start, rows.idx
    A[:] = 0.0
    b[:] = 0.0
    nrow = start[i + 1] - start[i]
    if nrow < min_stencil(nc):
        rcond[i] = 0.0
        C[i, :, :] = 0.0
        return
    if par.method == FIT_CSPH:
        for s in range(start[i], start[i + 1]):
            j = idx[s]
            dx, dz = pair_vector(x[i], z[i], x[j], z[j], rows.L[0], rows.L[1])
            add_csph_pair(A, b, V[j], dx / h, dz / h, f, (i, j), nc, full, (psi, B), True)
        rc = solve_gj(A, b, nsys, ncomp, inv, sol)
        o = 1 if full else 0
        for q in range(ncomp):
            for m in range(nc):
                C[i, q, m] = sol[o + m, q]
    else:
        for r in range(nrow):
            j = idx[start[i] + r]
            dx, dz = pair_vector(x[i], z[i], x[j], z[j], rows.L[0], rows.L[1])
            mls_row(M, rhs, r, dx / h, dz / h, f, i, j, nc, par.weight, B)
        rc = solve_svd(M, rhs, nrow, ncomp, sol)
        for q in range(ncomp):
            for m in range(nc):
                C[i, q, m] = sol[m, q]
    if rc < RCOND_MIN:
        rc = 0.0
        C[i, :, :] = 0.0
    rcond[i] = rc
