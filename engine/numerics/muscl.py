"""MUSCL reconstruction with SPH gradients and slope limiters (docs/spec.md 3.3, after Vila 1999).

    grad Q_i = sum_j V_j (Q_j - Q_i) grad_i W_ij                      (standard SPH gradient)
    Q_L = Q_i + phi(grad Q_i . r_ij, Q_j - Q_i) / 2
    Q_R = Q_j - phi(grad Q_j . r_ij, Q_j - Q_i) / 2                    r_ij = r_j - r_i

phi is minmod (default) or van Leer; both return 0 when the two slopes differ in sign.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .kernel import dw_dr_over_r
from .neighbours import pair_vector, point_table
from .simd import gather_cols8

LIMITER_MINMOD = 0
LIMITER_VANLEER = 1
LIMITER_CODES = {"minmod": LIMITER_MINMOD, "vanleer": LIMITER_VANLEER}


@njit(cache=True, inline="always", error_model="numpy")
def limit(a: float, b: float, kind: int) -> float:
    """phi(a, b): minmod or van Leer of two slope estimates."""
    # selects, not branches (the sign test is data-dependent at random in the pair loop)
    if kind == LIMITER_MINMOD:
        v = a if abs(a) < abs(b) else b
    else:
        v = 2.0 * a * b / (a + b)
    return 0.0 if a * b <= 0.0 else v


#: the gradients are computed a block of GBLOCK slots of a row at a time, in a work array of
#: rows of GBLOCK numbers: the pair vector (2 rows), V_j, the three differences Q_j - Q_i, and
#: the kernel factor f = -W'(r)/r V_j (rows 6 and 7 first take the packed rows' last two
#: numbers, unused)
GBLOCK = 64
_G_ROWS = 8


@njit(cache=True, inline="always", error_model="numpy")
def _columns(W, n, xi, zi, q0, q1, q2, Lx, Lz, h):
    """Columns 0 .. n-1 of the gathered block W: the pair vector (minimum image where L > 0),
    the data differences and the kernel gradient's factor, in a loop LLVM vectorises. Called
    with literal zeros for a box with no periodic direction, so that the copy LLVM vectorises
    there has no image selects: it would otherwise compute their division and rounding in
    every lane (docs/performance.md, "A second machine")."""
    B = GBLOCK
    for c in range(n):
        dx, dz = pair_vector(xi, zi, W[c], W[B + c], Lx, Lz)
        W[c] = dx
        W[B + c] = dz
        W[3 * B + c] -= q0
        W[4 * B + c] -= q1
        W[5 * B + c] -= q2
        r = math.sqrt(dx * dx + dz * dz)
        # grad_i W_ij = W'(r)/r (r_i - r_j) = -W'(r)/r (dx, dz)
        W[6 * B + c] = -dw_dr_over_r(r, h) * W[2 * B + c]


@njit(cache=True, error_model="numpy", _nrt=False)
def _gradient_rows(lo, hi, T, start, idx, ninner, Lx, Lz, h, W, grad):
    """:func:`sph_gradients` for rows lo..hi-1, a block of a row's slots at a time.

    Three steps a block: the partners' packed rows ``T`` (x, z, V, Q0, Q1, Q2, -, -;
    :func:`engine.numerics.neighbours.point_table`) into W eight at a time
    (:func:`engine.numerics.simd.gather_cols8`); the pair vectors, the differences and the
    kernel factor of every slot (a square root and two divisions: vectorised, since it depends
    on its own slot alone); then the six sums in slot order (scalar, each term the operations
    of the one-loop form in the same order, so the gradients are bit-identical to it;
    docs/performance.md). Compiled without reference counting (allocates nothing).
    """
    B = GBLOCK
    for i in range(lo, hi):
        # the six sums in registers, not in grad (1.2 times faster, docs/performance.md)
        g00 = 0.0
        g01 = 0.0
        g10 = 0.0
        g11 = 0.0
        g20 = 0.0
        g21 = 0.0
        xi = T[i, 0]
        zi = T[i, 1]
        q0 = T[i, 3]
        q1 = T[i, 4]
        q2 = T[i, 5]
        s0 = start[i]
        for b0 in range(0, ninner[i], B):
            n = min(B, ninner[i] - b0)
            gather_cols8(T, idx[s0 + b0 :], n, W, 0, B, 8)
            if Lx == 0.0 and Lz == 0.0:  # a copy without the image code (L = 0 a constant)
                _columns(W, n, xi, zi, q0, q1, q2, 0.0, 0.0, h)
            else:
                _columns(W, n, xi, zi, q0, q1, q2, Lx, Lz, h)
            for c in range(n):
                f = W[6 * B + c]
                dx = W[c]
                dz = W[B + c]
                d = W[3 * B + c]
                g00 += f * d * dx
                g01 += f * d * dz
                d = W[4 * B + c]
                g10 += f * d * dx
                g11 += f * d * dz
                d = W[5 * B + c]
                g20 += f * d * dx
                g21 += f * d * dz
        grad[i, 0, 0] = g00
        grad[i, 0, 1] = g01
        grad[i, 1, 0] = g10
        grad[i, 1, 1] = g11
        grad[i, 2, 0] = g20
        grad[i, 2, 1] = g21


@njit(cache=True, parallel=True, error_model="numpy")
def sph_gradients(pts, Q, rows, h, grad):
    """grad[i, q, :] = sum_j V_j (Q_j,q - Q_i,q) grad_i W_ij over the kernel support.

    Q (n, 3): the conserved variables (rho, rho u, rho w), the only data the schemes limit.

    ``pts`` (:class:`~engine.numerics.containers.Points`), ``rows``
    (:class:`~engine.numerics.containers.Rows`); grad (nrow, 3, 2) written. Chunks of rows in
    parallel, each with its work array (:func:`_gradient_rows`).
    """
    if Q.shape[1] != 3:
        raise ValueError("sph_gradients: Q must have the three conserved components")
    n = pts.r.shape[1]
    if Q.shape[0] != n or pts.V.shape[0] != n:
        # the packed table reads every particle's Q and V, not only the neighbours'
        raise ValueError("sph_gradients: Q and V need a row for every particle")
    nrow = rows.start.shape[0] - 1
    nchunk = max(1, min(nrow, 256))
    T = point_table(pts, Q, nchunk)
    per = (nrow + nchunk - 1) // nchunk
    for c in prange(nchunk):
        W = np.zeros(_G_ROWS * GBLOCK)
        _gradient_rows(
            c * per,
            min(nrow, (c + 1) * per),
            T,
            rows.start,
            rows.idx,
            rows.ninner,
            rows.L[0],
            rows.L[1],
            h,
            W,
            grad,
        )
