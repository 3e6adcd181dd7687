"""The polynomial basis of the local reconstructions (eq. 11), with the degree as data.

A particle's polynomial is its own value plus a combination of monomials of the scaled offset
(xi, zeta) = (r - r_i) / h_s, the constant excluded (it stays Q_i, eq. 21):

    Q_i(r) = Q_i + sum_m C_m B_m(xi, zeta),     B_m = xi^a_m zeta^b_m,   1 <= a_m + b_m <= degree

ordered by total degree, pure powers before mixed ones within a degree:

    degree 1:  xi, zeta
    degree 2:  ... xi^2, zeta^2, xi zeta                      (the paper's degree)
    degree 3:  ... xi^3, zeta^3, xi^2 zeta, xi zeta^2

so that the first ``ncoef(d)`` monomials are the basis of degree d: ``ncoef(d) = (d+1)(d+2)/2 - 1``
= 2, 5, 9. Compiled code takes the number of coefficients ``nc`` (the trailing dimension of a
coefficient array) as the degree.

A coefficient of total degree k in the basis xi = x / h_s becomes, in the basis x / h,
``C (h / h_s)^k`` (:data:`ORDER` gives k for each monomial): coefficients fitted in different
scalings must be converted to one basis before they are compared or added (docs/spec.md 3.3).

The corrected-SPH test function paired with a monomial x^a z^b is the kernel derivative
d^(a+b) W / dx^a dz^b (:func:`engine.numerics.fit.test_functions`); for degree 2 these are the
kernel's gradient and Hessian, :func:`engine.numerics.kernel.hessian_radial`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: highest degree the basis is written out for
MAX_DEGREE = 3
#: exponents (a, b) of the monomials x^a z^b, in basis order
EXPONENTS = np.array([[1, 0], [0, 1], [2, 0], [0, 2], [1, 1], [3, 0], [0, 3], [2, 1], [1, 2]])
#: total degree a + b of each monomial
ORDER = EXPONENTS.sum(axis=1)


def ncoef(degree: int) -> int:
    """Number of coefficients of the basis of ``degree`` (the constant excluded)."""
    if not 1 <= degree <= MAX_DEGREE:
        raise ValueError(f"degree must be in [1, {MAX_DEGREE}], got {degree}")
    return (degree + 1) * (degree + 2) // 2 - 1


def degree_of(nc: int) -> int:
    """The degree whose basis has ``nc`` coefficients."""
    for d in range(1, MAX_DEGREE + 1):
        if ncoef(d) == nc:
            return d
    raise ValueError(f"no basis has {nc} coefficients")


@njit(cache=True, inline="always", error_model="numpy")
def order(m: int) -> int:
    """Total degree of monomial m (compiled form of :data:`ORDER`)."""
    if m < 2:
        return 1
    if m < 5:
        return 2
    return 3


@njit(cache=True, inline="always", error_model="numpy")
def basis(xi: float, zeta: float, nc: int, B: np.ndarray, off: int) -> None:
    """Write B_1..B_nc at (xi, zeta) into B[off:off + nc]."""
    B[off] = xi
    B[off + 1] = zeta
    if nc > 2:
        x2 = xi * xi
        z2 = zeta * zeta
        B[off + 2] = x2
        B[off + 3] = z2
        B[off + 4] = xi * zeta
        if nc > 5:
            B[off + 5] = x2 * xi
            B[off + 6] = z2 * zeta
            B[off + 7] = x2 * zeta
            B[off + 8] = xi * z2


@njit(cache=True, inline="always", error_model="numpy")
def evaluate(C: np.ndarray, xi: float, zeta: float) -> float:
    """sum_m C_m B_m(xi, zeta) for one coefficient row C (its length is the basis size).

    Summed left to right in basis order (the degree-2 sum is the one the paper's scheme has
    always used, term by term).
    """
    nc = C.shape[0]
    v = C[0] * xi + C[1] * zeta
    if nc > 2:
        v = v + C[2] * xi * xi
        v = v + C[3] * zeta * zeta
        v = v + C[4] * xi * zeta
        if nc > 5:
            v = v + C[5] * xi * xi * xi
            v = v + C[6] * zeta * zeta * zeta
            v = v + C[7] * xi * xi * zeta
            v = v + C[8] * xi * zeta * zeta
    return v


def evaluate_np(C: np.ndarray, xi: np.ndarray, zeta: np.ndarray) -> np.ndarray:
    """NumPy form of :func:`evaluate`: C (..., nc) against offsets broadcast to C[..., 0]."""
    nc = C.shape[-1]
    out = np.zeros(np.broadcast_shapes(C.shape[:-1], np.shape(xi)))
    for m in range(nc):
        a, b = EXPONENTS[m]
        out = out + C[..., m] * xi**a * zeta**b
    return out
