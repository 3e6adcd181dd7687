"""The vortex's exact solution satisfies the steady 2-D Euler equations (eq. 22 with its root)."""

import numpy as np

from engine import load_case
from engine.problems.vortex import density, pressure, pressure_scale, time_scale, u_ref, u_theta

CASE = load_case({"problem": "vortex", "resolution": 20})  # c0 1, rho0 1, rhoM 1.01, r0 0.1


def fields(x, z):
    r = np.hypot(x, z)
    rho = density(r, CASE)
    ut = u_theta(r, CASE)
    return rho, -ut * z / r, ut * x / r, pressure(r, CASE)


def residual(x, z, e):
    """Central-difference residual of div(rho v) and div(rho v (x) v + p I) at (x, z)."""

    def flux(x, z):
        rho, u, w, p = fields(x, z)
        return (
            np.array([rho * u, rho * u * u + p, rho * w * u]),
            np.array([rho * w, rho * u * w, rho * w * w + p]),
        )

    fxp, _ = flux(x + e, z)
    fxm, _ = flux(x - e, z)
    _, fzp = flux(x, z + e)
    _, fzm = flux(x, z - e)
    return (fxp - fxm) / (2 * e) + (fzp - fzm) / (2 * e)


def test_steady_euler_residual_falls_at_second_order():
    rng = np.random.default_rng(3)
    r = rng.uniform(0.02, 0.6, 200)
    a = rng.uniform(0, 2 * np.pi, 200)
    x, z = r * np.cos(a), r * np.sin(a)
    res = [np.abs(residual(x, z, e)).max() for e in (4e-3, 2e-3, 1e-3)]
    scale = 0.01 * 1.0 / 0.1  # (rhoM - rho0) c0^2 / r0: the size of each term
    # truncation error of the differences ~ scale (e / 0.02)^2 at the smallest radius
    assert res[-1] < 1e-2 * scale
    orders = np.log2(np.array(res[:-1]) / np.array(res[1:]))
    assert np.all((orders > 1.8) & (orders < 2.2)), (res, orders)


def test_radial_balance_and_scales():
    r = np.linspace(0.01, 0.7, 500)
    rho = density(r, CASE)
    ut = u_theta(r, CASE)
    dpdr = np.gradient(pressure(r, CASE), r, edge_order=2)
    np.testing.assert_allclose((rho * ut**2 / r)[1:-1], dpdr[1:-1], rtol=1e-3, atol=1e-7)
    # u_theta peaks at about r0 (0.0997 m with the square root; 0.0498 m without it)
    fine = np.linspace(0.05, 0.15, 100001)
    assert abs(fine[np.argmax(u_theta(fine, CASE))] - 0.0997) < 5e-4
    case = load_case({"problem": "vortex", "resolution": 20})
    assert u_ref(case) == u_theta(0.1, CASE)
    np.testing.assert_allclose(u_ref(case), 0.0733583, rtol=1e-6)
    np.testing.assert_allclose(pressure_scale(case), 5.38145e-3, rtol=1e-5)
    np.testing.assert_allclose(0.37 * time_scale(case), 0.504373, rtol=1e-6)
