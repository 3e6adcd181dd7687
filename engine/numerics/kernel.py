"""Cubic spline kernel in 2-D (Monaghan & Lattanzio 1985, as used by DualSPHysics).

With q = r / h, support 2h and the 2-D normalisation aD = 10 / (7 pi h^2) (docs/spec.md 1):

    W(r)      = aD (1 - 1.5 q^2 + 0.75 q^3)        0 <= q <= 1
              = aD / 4 (2 - q)^3                    1 <  q <= 2
    dW/dr     = (aD/h) (-3 q + 2.25 q^2)            0 <= q <= 1
              = -(aD/h) 0.75 (2 - q)^2              1 <  q <= 2
    d2W/dr2   = (aD/h^2) (-3 + 4.5 q)               0 <= q <= 1
              = (aD/h^2) 1.5 (2 - q)                1 <  q <= 2

The gradient of W_ij with respect to r_i is (dW/dr) (r_i - r_j) / r and the Hessian of a radial
kernel is W_ab = W'' e_a e_b + (W'/r) (delta_ab - e_a e_b). W'/r = (aD/h^2)(-3 + 2.25 q) is finite
at r = 0, so the Hessian at the origin is (aD/h^2)(-3) delta_ab, the limit of both forms.

All functions are scalar, ``@njit`` and inlined into the pair loops that call them. They are
written without branches: both pieces are computed and one is selected (a conditional
expression on computed values compiles to a select instruction). Which piece applies is
data-dependent at random in a pair loop (a quarter of the support lies within q <= 1), and a
mispredicted branch costs more than the few flops of the unused piece (docs/performance.md). The
values are those of the piecewise formulas, operation for operation.
"""

from __future__ import annotations

import math

from numba import njit

#: support radius in units of h
SUPPORT = 2.0
#: the smoothing length in units of the lattice's spacing (docs/spec.md 1): every problem's but
#: the water ones', whose ``h_over_dx`` defaults to it (engine.problems._water)
H_OVER_DX = 2.0


def w_array(r, h: float):
    """W(r) of an array of distances (NumPy, for diagnostics: the compiled loops use :func:`w`)."""
    import numpy as np

    q = np.asarray(r, dtype=np.float64) / h
    ad = 10.0 / (7.0 * math.pi * h * h)
    inner = ad * (1.0 - 1.5 * q * q + 0.75 * q**3)
    outer = 0.25 * ad * np.clip(2.0 - q, 0.0, None) ** 3
    return np.where(q <= 1.0, inner, outer)


def smoothing_length(dx: float) -> float:
    """h = 2 dx, the default ratio of the smoothing length to the spacing (the water problems
    take theirs from ``h_over_dx``)."""
    return H_OVER_DX * dx


@njit(cache=True, inline="always", error_model="numpy")
def alpha_d(h: float) -> float:
    """2-D normalisation aD = 10 / (7 pi h^2)."""
    return 10.0 / (7.0 * math.pi * h * h)


@njit(cache=True, inline="always", error_model="numpy")
def w(r: float, h: float) -> float:
    """Kernel value W(r, h)."""
    return w_of_q(r / h, h)


@njit(cache=True, inline="always", error_model="numpy")
def w_of_q(q: float, h: float) -> float:
    """W at q = r / h (a caller with 1 / h at hand passes r (1 / h))."""
    t = 2.0 - q
    a = alpha_d(h) * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
    b = 0.25 * alpha_d(h) * t * t * t
    return a if q <= 1.0 else (b if q <= 2.0 else 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def dw_dr(r: float, h: float) -> float:
    """Radial derivative dW/dr (<= 0)."""
    q = r / h
    t = 2.0 - q
    a = alpha_d(h) / h * (-3.0 * q + 2.25 * q * q)
    b = -0.75 * alpha_d(h) / h * t * t
    return a if q <= 1.0 else (b if q <= 2.0 else 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def dw_dr_over_r(r: float, h: float) -> float:
    """(dW/dr) / r, finite at r = 0; the gradient is this times (r_i - r_j)."""
    return dw_dr_over_r_of_q(r / h, h)


@njit(cache=True, inline="always", error_model="numpy")
def dw_dr_over_r_of_q(q: float, h: float) -> float:
    """(dW/dr) / r at q = r / h."""
    t = 2.0 - q
    a = alpha_d(h) / (h * h) * (-3.0 + 2.25 * q)
    # max(q, 1): the outer piece is used only for q > 1, and no division by 0 for q = 0
    b = -0.75 * alpha_d(h) / (h * h) * t * t / max(q, 1.0)
    return a if q <= 1.0 else (b if q <= 2.0 else 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def d2w_dr2(r: float, h: float) -> float:
    """Second radial derivative d2W/dr2."""
    q = r / h
    a = alpha_d(h) / (h * h) * (-3.0 + 4.5 * q)
    b = alpha_d(h) / (h * h) * 1.5 * (2.0 - q)
    return a if q <= 1.0 else (b if q <= 2.0 else 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def grad_w(dx: float, dz: float, h: float) -> tuple[float, float]:
    """Gradient of W with respect to r_i for dx, dz = components of r_i - r_j."""
    r = math.sqrt(dx * dx + dz * dz)
    f = dw_dr_over_r(r, h)
    return f * dx, f * dz


@njit(cache=True, inline="always", error_model="numpy")
def d3w_dr3(r: float, h: float) -> float:
    """Third radial derivative d3W/dr3 (piecewise constant: 4.5 aD/h^3, then -1.5 aD/h^3)."""
    q = r / h
    if q <= 1.0:
        return 4.5 * alpha_d(h) / (h * h * h)
    if q <= 2.0:
        return -1.5 * alpha_d(h) / (h * h * h)
    return 0.0


@njit(cache=True, inline="always", error_model="numpy")
def third_radial(r: float, ex: float, ez: float, h: float) -> tuple[float, float, float, float]:
    """(W_xxx, W_zzz, W_xxz, W_xzz) at distance r > 0 along the unit vector (ex, ez).

    For a radial W, with W1 = dW/dr, W2 = d2W/dr2, W3 = d3W/dr3:
    W_abc = (W3 - 3 W2 / r + 3 W1 / r^2) e_a e_b e_c
    + (W2 / r - W1 / r^2) (delta_ab e_c + delta_ac e_b + delta_bc e_a). Both coefficients stay
    finite as r -> 0 (-2.25 and 2.25 aD/h^3 for the cubic spline), the directions do not: the
    third derivatives are odd, and the fits never evaluate them at r = 0 (j != i).
    """
    f1 = dw_dr_over_r(r, h)  # W1 / r
    f2 = d2w_dr2(r, h)
    f3 = d3w_dr3(r, h)
    b = (f2 - f1) / r  # W2 / r - W1 / r^2
    a = f3 - 3.0 * b  # W3 - 3 W2 / r + 3 W1 / r^2
    return (
        a * ex * ex * ex + 3.0 * b * ex,
        a * ez * ez * ez + 3.0 * b * ez,
        a * ex * ex * ez + b * ez,
        a * ex * ez * ez + b * ex,
    )


@njit(cache=True, inline="always", error_model="numpy")
def hessian_radial(r: float, ex: float, ez: float, h: float) -> tuple[float, float, float, float]:
    """(W'/r, W_xx, W_zz, W_xz) at distance r along the unit vector (ex, ez).

    W_ab = W'' e_a e_b + (W'/r)(delta_ab - e_a e_b): the one place this formula is written (the
    corrected-SPH test functions of :mod:`engine.numerics.fit` and the WENO fast path call it).
    At r = 0 both terms tend to (aD/h^2)(-3) delta_ab, whatever (ex, ez).
    """
    f1 = dw_dr_over_r(r, h)
    f2 = d2w_dr2(r, h)
    hxx = f2 * ex * ex + f1 * (1.0 - ex * ex)
    hzz = f2 * ez * ez + f1 * (1.0 - ez * ez)
    hxz = (f2 - f1) * ex * ez
    at0 = r == 0.0
    return f1, f1 if at0 else hxx, f1 if at0 else hzz, 0.0 if at0 else hxz


@njit(cache=True, inline="always", error_model="numpy")
def hessian_w(dx: float, dz: float, h: float) -> tuple[float, float, float]:
    """Hessian (W_xx, W_zz, W_xz) of W(|d|) at d = (dx, dz).

    The Hessian is even in d, so the sign convention of d does not matter.
    """
    r = math.sqrt(dx * dx + dz * dz)
    if r == 0.0:
        _, hxx, hzz, hxz = hessian_radial(0.0, 0.0, 0.0, h)
        return hxx, hzz, hxz
    _, hxx, hzz, hxz = hessian_radial(r, dx / r, dz / r, h)
    return hxx, hzz, hxz
