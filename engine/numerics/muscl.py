"""MUSCL reconstruction with SPH gradients and slope limiters (docs/spec.md 3.3, after Vila 1999).

    grad Q_i = sum_j V_j (Q_j - Q_i) grad_i W_ij                      (standard SPH gradient)
    Q_L = Q_i + phi(grad Q_i . r_ij, Q_j - Q_i) / 2
    Q_R = Q_j - phi(grad Q_j . r_ij, Q_j - Q_i) / 2                    r_ij = r_j - r_i

phi is minmod (default) or van Leer; both return 0 when the two slopes differ in sign.
"""

from __future__ import annotations

import math

from numba import njit, prange

from .kernel import dw_dr_over_r
from .neighbours import pair_vector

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


@njit(cache=True, parallel=True, error_model="numpy")
def sph_gradients(pts, Q, rows, h, grad):
    """grad[i, q, :] = sum_j V_j (Q_j,q - Q_i,q) grad_i W_ij over the kernel support.

    Q (n, 3): the conserved variables (rho, rho u, rho w), the only data the schemes limit.

    ``pts`` (:class:`~engine.numerics.containers.Points`), ``rows``
    (:class:`~engine.numerics.containers.Rows`); grad (nrow, 3, 2) written.
    """
    x = pts.x
    z = pts.z
    V = pts.V
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.Lx
    Lz = rows.Lz
    if Q.shape[1] != 3:
        raise ValueError("sph_gradients: Q must have the three conserved components")
    for i in prange(start.shape[0] - 1):
        # the six sums in registers, not in grad (1.2 times faster, docs/performance.md)
        g00 = 0.0
        g01 = 0.0
        g10 = 0.0
        g11 = 0.0
        g20 = 0.0
        g21 = 0.0
        xi = x[i]
        zi = z[i]
        q0 = Q[i, 0]
        q1 = Q[i, 1]
        q2 = Q[i, 2]
        for s in range(start[i], start[i] + ninner[i]):
            j = idx[s]
            dx, dz = pair_vector(xi, zi, x[j], z[j], Lx, Lz)
            r = math.sqrt(dx * dx + dz * dz)
            # grad_i W_ij = W'(r)/r (r_i - r_j) = -W'(r)/r (dx, dz)
            f = -dw_dr_over_r(r, h) * V[j]
            d = Q[j, 0] - q0
            g00 += f * d * dx
            g01 += f * d * dz
            d = Q[j, 1] - q1
            g10 += f * d * dx
            g11 += f * d * dz
            d = Q[j, 2] - q2
            g20 += f * d * dx
            g21 += f * d * dz
        grad[i, 0, 0] = g00
        grad[i, 0, 1] = g01
        grad[i, 1, 0] = g10
        grad[i, 1, 1] = g11
        grad[i, 2, 0] = g20
        grad[i, 2, 1] = g21
