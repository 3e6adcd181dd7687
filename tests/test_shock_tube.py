"""The barotropic shock tube: the exact Riemann solution, and the HLLC solver against Rusanov's.

The exact solution (engine/problems/shock_tube.py) is checked on its own (Rankine-Hugoniot
across the shock, the Riemann invariant through the fan); the schemes run the strip as the 1-D
problem it is and are held to the exact solution: errors that fall with the resolution, no
overshoot, and HLLC's shear layer sharper than Rusanov's (what it was built for).
"""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine.problems.shock_tube import Solution, exact_state

CASE = {
    "problem": "shock_tube",
    "outputs": [0.25],
    "reconstruction": "muscl",
    "w_left": 0.1,
    "w_right": -0.1,
}


@pytest.mark.parametrize(
    ("rl", "ul", "rr", "ur"),
    [
        (1.1, 0.0, 1.0, 0.0),  # rarefaction left, shock right
        (1.0, 0.2, 1.0, -0.2),  # two shocks
        (1.0, -0.2, 1.0, 0.2),  # two rarefactions
        (2.0, 0.3, 1.0, -0.1),  # a strong jump
    ],
)
def test_exact_solution_satisfies_the_wave_relations(rl, ul, rr, ur):
    s = Solution(rl, ul, 0.0, rr, ur, 0.0)
    for rk, uk, side in ((rl, ul, -1), (rr, ur, 1)):
        if s.rs > rk:
            # Rankine-Hugoniot of the isothermal system (c = 1): mass and momentum fluxes
            S = (s.rs * s.us - rk * uk) / (s.rs - rk)
            assert s.rs * (s.us - S) == pytest.approx(rk * (uk - S), rel=1e-12)
            mom_star = s.rs * s.us * (s.us - S) + s.rs
            assert mom_star == pytest.approx(rk * uk * (uk - S) + rk, rel=1e-12)
        else:
            # the Riemann invariant u - side ln(rho) is the same on both sides of the fan
            assert s.us - side * np.log(s.rs) == pytest.approx(uk - side * np.log(rk), abs=1e-12)
    # the sampled solution: the far states, and the star state at the contact
    r, u, _ = s.sample(np.array([-5.0, s.us - 1e-9, s.us + 1e-9, 5.0]))
    assert (r[0], u[0], r[-1], u[-1]) == pytest.approx((rl, ul, rr, ur))
    assert r[1:3] == pytest.approx([s.rs, s.rs]) and u[1:3] == pytest.approx([s.us, s.us])


def test_fan_is_continuous_and_follows_its_characteristics():
    s = Solution(1.1, 0.0, 0.0, 1.0, 0.0, 0.0)  # a left rarefaction from -1 to u_* - 1
    xi = np.linspace(-1.0, s.us - 1.0, 200)
    r, u, _ = s.sample(xi)
    np.testing.assert_allclose(u, xi + 1.0, atol=1e-12)  # u - c = x / t inside the fan
    np.testing.assert_allclose(u + np.log(r), np.log(1.1), atol=1e-12)  # u + c ln rho
    assert np.all(np.diff(r) <= 1e-15)


def test_two_problems_of_the_strip_are_solved_apart():
    case = engine.load_case({**CASE, "resolution": 20})
    x = np.linspace(-1.0, 1.0, 401, endpoint=False)
    rho, u, w = exact_state(case, x, 0.25)
    rho0, u0, w0 = exact_state(case, x, 0.0)
    # far from both discontinuities (distance > 0.25 c0 t + margin) nothing has moved yet
    far = (np.abs(np.abs(x) - 0.5) > 0.3) & (np.abs(np.abs(x) - 0.5) < 0.45)
    np.testing.assert_array_equal(rho[far], rho0[far])
    # rest states: the solution is even in x, the normal velocity odd
    np.testing.assert_allclose(rho[1:], rho[1:][::-1], rtol=1e-12)
    np.testing.assert_allclose(u[1:], -u[1:][::-1], atol=1e-12)


def _run(n, riemann):
    spec = {**CASE, "resolution": n, "riemann": riemann, "outputs": [0.0, 0.25]}
    first, last = engine.run(engine.load_case(spec)).table
    # mass and momentum: conserved to round-off (a periodic strip; the momenta start at zero)
    assert last["mass"] == pytest.approx(first["mass"], rel=1e-13)
    for k in ("momentum_x", "momentum_z"):
        assert abs(last[k] - first[k]) <= 1e-13 * first["mass"], k
    return last


def test_muscl_hllc_converges_to_the_exact_solution_and_keeps_the_shear_sharper():
    """MUSCL (minmod) on the strip at 1 / dx = 25 and 50, t_hat = 0.25.

    Measured (both solvers): rho's L1 error over the jump 0.042 at 50; w's L1 error 0.0153
    (Rusanov) and 0.0088 (HLLC); the shear layer's 10-90 % width 6.0 and 4.0 dx. Bounds: a
    discontinuous solution converges at first order at best in L1 (shocks and contacts are
    smeared over a fixed number of particles), and at 0.5-1 in practice at these sizes: the
    errors must fall by at least 2^0.5 from 25 to 50; no overshoot above either state (minmod
    is TVD in 1-D); HLLC's shear error at most 0.7 times Rusanov's (measured 0.58: HLLC carries
    the tangential velocity at the contact speed, 0 here, instead of dissipating it at c0), and
    its density error no larger (the mass and normal momentum see nearly the same dissipation).
    """
    runs = {(n, r): _run(n, r) for n in (25, 50) for r in ("rusanov", "hllc")}
    for riemann in ("rusanov", "hllc"):
        a, b = runs[(25, riemann)], runs[(50, riemann)]
        for key in ("rho_l1", "u_l1", "w_l1"):
            assert a[key] / b[key] > 2**0.5, (riemann, key, a[key], b[key])
        assert b["rho_overshoot"] == 0.0
    h, r = runs[(50, "hllc")], runs[(50, "rusanov")]
    assert h["w_l1"] < 0.7 * r["w_l1"], (h["w_l1"], r["w_l1"])
    assert h["shear_width"] < r["shear_width"]
    assert h["rho_l1"] <= 1.02 * r["rho_l1"]
    assert h["rho_l1"] < 0.06 and h["w_l1"] < 0.012  # 1.4 times the measured 0.042, 0.0088
