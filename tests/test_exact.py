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


def _state_numpy(x, z, case):
    """The exact state by the NumPy expressions of density() and omega() alone."""
    from engine.problems.vortex import omega

    with np.errstate(over="ignore", invalid="ignore"):  # the non-finite inputs' NaNs
        r = np.sqrt(x * x + z * z)
        om = omega(r, case)
        return density(r, case), -om * z, om * x


def test_compiled_state_gives_numpy_bits():
    # state() compiles every operation but exp for >= _FUSED_MIN points (the boundary's dummies
    # and faces at every stage); its values reach the fluid's rates, so they must be the NumPy
    # expressions' bits, at the centre, across the vortex, where exp(-s) underflows, and for
    # non-finite input, in any shape
    from engine.problems.vortex import _FUSED_MIN, state

    rng = np.random.default_rng(3)
    n = 4 * _FUSED_MIN + 3
    r = np.concatenate([[0.0, 1e-300, 5e-324], rng.uniform(0.0, 1.0, n - 8), [40.0, 1e3, 1e308]])
    th = rng.uniform(0.0, 2.0 * np.pi, r.size)
    x, z = r * np.cos(th), r * np.sin(th)
    x[1], z[1] = -0.0, 0.0
    x = np.append(x, [np.nan, np.inf, 0.3])
    z = np.append(z, [0.1, 0.0, -np.inf])
    for case in (
        CASE,
        load_case({"problem": "vortex", "resolution": 20, "rho_max": 3.0, "r0": 0.37}),
    ):
        for xs, zs in (
            (x, z),
            (x[: 2 * _FUSED_MIN].reshape(-1, 32), z[: 2 * _FUSED_MIN].reshape(-1, 32)),
        ):
            got = state(xs, zs, case)
            want = _state_numpy(xs, zs, case)
            for g, w in zip(got, want, strict=True):
                assert g.shape == w.shape
                assert np.array_equal(g, w, equal_nan=True)
                finite = ~np.isnan(w)  # a NaN's sign bit carries nothing
                assert np.array_equal(np.signbit(g[finite]), np.signbit(w[finite]))
    # a view with strides goes through the same path
    got = state(x[::2], z[::2], CASE)
    for g, w in zip(got, _state_numpy(x[::2], z[::2], CASE), strict=True):
        assert np.array_equal(g, w, equal_nan=True)


def test_moving_dummies_rotate_by_their_stored_angular_speed():
    # the vortex's moving dummies keep omega at their start positions; the positions they
    # report must be rotate()'s, computed from scratch, bit for bit
    from engine.problems import get as get_problem
    from engine.problems.vortex import rotate

    case = load_case({"problem": "vortex", "resolution": 12})
    b = get_problem("vortex").build(case).boundary
    for t in (0.0, 0.37, 2.5):
        xr, zr = b.positions(t)
        xe, ze = rotate(b.x0.copy(), b.z0.copy(), t, case)
        assert np.array_equal(xr, xe) and np.array_equal(zr, ze)
