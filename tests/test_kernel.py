"""Cubic spline kernel: normalisation, derivatives against finite differences, compact support."""

import math

import numpy as np
import pytest
from numba import njit

from engine.numerics.kernel import d2w_dr2, dw_dr, dw_dr_over_r, grad_w, hessian_w, w


@njit
def _w(r, h):
    return w(r, h)


@njit
def _dw(r, h):
    return dw_dr(r, h)


@njit
def _dwr(r, h):
    return dw_dr_over_r(r, h)


@njit
def _d2w(r, h):
    return d2w_dr2(r, h)


@njit
def _grad(dx, dz, h):
    return grad_w(dx, dz, h)


@njit
def _hess(dx, dz, h):
    return hessian_w(dx, dz, h)


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.3, 0.7), (0.5, 0.5)])
def test_lattice_sum_is_one(offset):
    # sum_j V_j W(r - r_j) over a lattice with h = 2 dx: the cubic spline's discrete
    # normalisation error on a lattice is well below 1e-3 at this ratio
    dx = 0.1
    h = 2 * dx
    g = dx * np.arange(-10, 11)
    X, Z = np.meshgrid(g, g)
    px, pz = offset[0] * dx, offset[1] * dx
    s = sum(
        dx * dx * _w(math.hypot(a - px, b - pz), h)
        for a, b in zip(X.ravel(), Z.ravel(), strict=True)
    )
    assert abs(s - 1.0) < 1e-3


def test_continuous_normalisation():
    # integral of W over the plane: 2 pi int_0^2h W r dr = 1 (trapezoid on a fine grid)
    h = 0.7
    r = np.linspace(0, 2 * h, 200001)
    vals = np.array([_w(x, h) for x in r])
    assert abs(np.trapezoid(2 * np.pi * r * vals, r) - 1.0) < 1e-9


@pytest.mark.parametrize("r", [0.05, 0.3, 0.9, 1.0, 1.2, 1.7, 1.99])
def test_radial_derivatives_fd(r):
    h = 1.0
    e = 1e-6
    fd1 = (_w(r + e, h) - _w(r - e, h)) / (2 * e)
    fd2 = (_dw(r + e, h) - _dw(r - e, h)) / (2 * e)
    assert _dw(r, h) == pytest.approx(fd1, rel=1e-7, abs=1e-9)
    # W'' is continuous at q = 1 but W''' jumps there, so the central difference of W' is
    # only first order at that point: error ~ e |jump W'''| / 4 ~ 1e-6 relative
    assert _d2w(r, h) == pytest.approx(fd2, rel=1e-5 if r == 1.0 else 1e-7, abs=1e-8)
    assert _dwr(r, h) == pytest.approx(_dw(r, h) / r, rel=1e-13)


def test_zero_beyond_support():
    for h in (0.1, 1.0, 3.0):
        for q in (2.0, 2.0 + 1e-12, 2.5, 10.0):
            r = q * h
            assert _w(r, h) == 0.0 or q == 2.0
            assert _dw(r, h) == 0.0 or q == 2.0
        assert _w(2.0 * h, h) == pytest.approx(0.0, abs=1e-15)
        assert _w(2.0 * h * (1 + 1e-9), h) == 0.0
        assert _d2w(2.0 * h * (1 + 1e-9), h) == 0.0


@pytest.mark.parametrize("d", [(0.3, -0.2), (-1.1, 0.4), (0.0, 1.5), (1.2, 1.2)])
def test_gradient_and_hessian_fd(d):
    h = 0.8
    e = 1e-6

    def W(x, z):
        return _w(math.hypot(x, z), h)

    x, z = d
    # grad_w takes r_i - r_j and differentiates with respect to r_i: W(|r_i - r_j|)
    gx, gz = _grad(x, z, h)
    assert gx == pytest.approx((W(x + e, z) - W(x - e, z)) / (2 * e), rel=1e-6, abs=1e-10)
    assert gz == pytest.approx((W(x, z + e) - W(x, z - e)) / (2 * e), rel=1e-6, abs=1e-10)
    hxx, hzz, hxz = _hess(x, z, h)
    e = 1e-4
    fxx = (W(x + e, z) - 2 * W(x, z) + W(x - e, z)) / e**2
    fzz = (W(x, z + e) - 2 * W(x, z) + W(x, z - e)) / e**2
    fxz = (W(x + e, z + e) - W(x + e, z - e) - W(x - e, z + e) + W(x - e, z - e)) / (4 * e * e)
    assert hxx == pytest.approx(fxx, rel=1e-5, abs=1e-7)
    assert hzz == pytest.approx(fzz, rel=1e-5, abs=1e-7)
    assert hxz == pytest.approx(fxz, rel=1e-5, abs=1e-7)


def test_hessian_at_origin_is_the_limit():
    h = 1.0
    at0 = _hess(0.0, 0.0, h)
    near = _hess(1e-7, 0.0, h)
    assert at0[0] == pytest.approx(near[0], rel=1e-6)
    assert at0[1] == pytest.approx(near[1], rel=1e-6)
    assert at0[2] == 0.0
