"""A body force as a value: gravity, and a column at rest that holds its hydrostatic pressure.

The column is periodic in x and held between dummy particles below and above that carry the
exact hydrostatic state (a prescribed boundary: walls that follow the fluid come with the free
surface). With p = c0^2 (rho - rho0) and dp/dz = -rho g, the exact state is rho(z) = rho0
exp(g (H - z) / c0^2): zero pressure at z = H.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.boundary import FixedDummies
from engine.driver import Simulation
from engine.numerics.containers import points
from engine.numerics.layer.forces import add_body_force
from engine.numerics.physics import Gravity
from engine.particles import Box, Fluid
from engine.schemes import SchemeOptions
from engine.setup import Setup

G, H, N, LAYERS = 9.81, 1.0, 20, 8


def column():
    """The hydrostatic column: N x N fluid particles (dx = H / N) in [0, H)^2, periodic in x,
    LAYERS rows of dummies below z = 0 and above z = H with the exact state."""
    dx = H / N
    c0 = 10.0 * math.sqrt(G * H)
    rho0 = 1000.0

    def rho_of(z):
        return rho0 * np.exp(G * (H - z) / c0**2)

    g = dx * (0.5 + np.arange(N))
    X, Z = np.meshgrid(g, g, indexing="ij")
    zb = np.concatenate([-dx * (0.5 + np.arange(LAYERS)), H + dx * (0.5 + np.arange(LAYERS))])
    XB, ZB = np.meshgrid(g, zb, indexing="ij")

    def state(x, z, t):
        r = rho_of(z)
        return r, np.zeros_like(r), np.zeros_like(r)

    dummies = FixedDummies(XB.ravel(), ZB.ravel(), np.full(XB.size, dx * dx), state, Box(H, 0.0))
    x = np.concatenate([X.ravel(), XB.ravel()])
    z = np.concatenate([Z.ravel(), ZB.ravel()])
    zero = np.zeros_like(x)
    setup = Setup(
        x,
        z,
        np.full(x.size, dx * dx),
        rho_of(z),
        zero,
        zero.copy(),
        X.size,
        2.0 * dx,
        Fluid(c0, rho0),
        dummies,
        gravity=(0.0, -G),
    )
    return setup, c0, rho0, rho_of


def test_gravity_adds_m_g_to_the_rates():
    rng = np.random.default_rng(3)
    n = 50
    pts = points(rng.random(n), rng.random(n), np.ones(n))
    m = rng.uniform(0.5, 2.0, n)
    ax, az = rng.normal(size=(2, n))
    bx, bz = ax.copy(), az.copy()
    add_body_force(Gravity(np.array([0.3, -9.81])), pts, m, bx, bz)
    np.testing.assert_array_equal(bx, ax + m * 0.3)
    np.testing.assert_array_equal(bz, az + m * -9.81)


@pytest.mark.parametrize(
    "options",
    [
        {"scheme": "sph"},
        {"reconstruction": "constant"},
        {"reconstruction": "muscl"},
        {"reconstruction": "weno"},
        {"reconstruction": "weno", "riemann": "hllc"},
    ],
    ids=["sph", "constant", "muscl", "weno", "weno-hllc"],
)
def test_column_at_rest_keeps_its_hydrostatic_pressure(options):
    """200 steps (t sqrt(g / H) = 0.4, four acoustic crossings of the column): the pressure stays
    within BOUND of the exact profile (in units of rho0 g H) and the fluid at rest to within
    VBOUND of sqrt(g H).

    The discrete balance is not exact: on the lattice the SPH pressure gradient of the
    exponential profile misses by its curvature (g H / c0^2 = 1 %) times the kernel's second
    moment, and the fluid relaxes to the scheme's own equilibrium, a few per mil away, through
    acoustic waves that the Riemann schemes damp and standard SPH does not. Measured on this
    column: pressure errors of 0.48 % (standard SPH), 0.07 % (constant), 0.05 % (MUSCL, WENO,
    WENO with HLLC), largest speeds 3e-4 (standard SPH) and 5e-5 to 7e-5 sqrt(g H) (RSPH). The
    bounds, 1 % and 2e-3, leave twice standard SPH's and sixfold its speed; a sign error in the
    force or a force missing on the boundary's side shows as an O(1) pressure error and
    velocities of O(sqrt(g H)) within a few dozen steps.
    """
    setup, c0, rho0, rho_of = column()
    sim = Simulation(setup, SchemeOptions(**options))
    s = sim.scheme
    mass0 = s.totals()["mass"]
    for _ in range(200):
        sim.step(1e9)
    f = s.nf
    rho, vx, vz = (a[:f] for a in s.primitive())
    z = s.particles.z[:f]
    p_err = np.abs(c0**2 * (rho - rho_of(z))).max() / (rho0 * G * H)
    speed = np.hypot(vx, vz).max() / math.sqrt(G * H)
    assert p_err < BOUND, p_err
    assert speed < VBOUND, speed
    # standard SPH's masses are fixed; an RSPH particle exchanges mass with the prescribed
    # dummies through its faces (the solver's dissipation sees their state's jump): measured
    # 1e-5 of the fluid's mass over the run, a wall's mirrored state removes it
    drift = abs(s.totals()["mass"] / mass0 - 1.0)
    assert drift < (1e-13 if options.get("scheme") == "sph" else 1e-4), drift


BOUND = 0.01
VBOUND = 2e-3
