"""Solid walls whose particles follow the fluid (engine.numerics.walls, engine.boundary.SolidWalls).

The wall state is checked against what it must reproduce exactly (the hydrostatic pressure, the
mirrored and reflected velocities); then the walls in runs of every scheme: still water stays
still and its mass is conserved to round-off, a jet thrown at a wall does not enter it (checked
after every step), and walls in uniform motion carry water at rest with them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.driver import Simulation
from engine.geometry import Tank, block, wall_layers
from engine.numerics.kernel import smoothing_length
from engine.particles import Fluid
from engine.problems import get
from engine.schemes import SchemeOptions
from engine.setup import Setup
from engine.spec import validate

G = 9.81
SCHEMES = {
    "sph": {"scheme": "sph"},
    "sph-delta": {"scheme": "sph", "density_diffusion": 0.1},
    "sph-xav": {"scheme": "sph", "wall_av": "extrapolated"},
    "constant": {"reconstruction": "constant"},
    "muscl": {"reconstruction": "muscl"},
    "weno": {"reconstruction": "weno"},
}


def tank_case(**over):
    P = get("hydrostatic_tank")
    return P, validate(
        P.Case, {"problem": "hydrostatic_tank", "resolution": 10, "aspect": 1.0, **over}
    )


def test_tank_walls_have_unit_normals_into_the_fluid_and_fill_the_support():
    t = Tank(1.0, 1.5, 0.1, 4)
    x, z, n = t.particles()
    assert np.allclose(np.hypot(n[0], n[1]), 1.0)
    # every normal points back towards the fluid's region [0, 1] x [0, 1.5]
    assert np.all((x < 0) <= (n[0] > 0)) and np.all((x > 1) <= (n[0] < 0))
    assert np.all((z < 0) <= (n[1] > 0))
    # four layers beyond each face: the cubic spline's support at h = 2 dx
    assert x.min() == pytest.approx(-0.35) and z.min() == pytest.approx(-0.35)
    assert wall_layers(2.0 * smoothing_length(0.1), 0.1) == 4
    # no wall particle inside the fluid's region
    assert not np.any((x > 0) & (x < 1) & (z > 0) & (z < 1.5))
    with pytest.raises(ValueError, match="whole number"):
        Tank(1.05, 1.0, 0.1, 4).particles()


@pytest.mark.parametrize("scheme", ["sph", "weno"])
def test_the_wall_pressure_is_the_hydrostatic_one(scheme):
    """Adami et al.'s extrapolation with the body force is exact for a linear pressure; the
    exact state's p(z) = c0^2 rho0 (exp(g (H - z) / c0^2) - 1) has the curvature rho0 g^2 / c0^2,
    so over distances up to the pass's support 2 h_w the extrapolation misses by at most
    (g H / c0^2) (2 h_w / H)^2 / 2 in units of rho0 g H (8e-4 for standard SPH here, h_w = h;
    3e-3 for WENO, h_w = 2h): measured 4.5e-4 and 1.6e-3."""
    P, c = tank_case(**SCHEMES[scheme])
    sim = Simulation(P.build(c), c.scheme_options())
    s = sim.scheme
    bs = s.wall_state(0.0)
    f = s.nf
    z = s.particles.z[f:]
    p = c.c0**2 * (bs.rho - c.rho0)
    from engine.problems._water import hydrostatic_pressure

    pe = np.maximum(hydrostatic_pressure(c, z, c.water_depth), 0.0)
    # the particles beside the fluid (the bottom and the side walls below the surface)
    reach = s._walls.p > 0.0
    x = s.particles.x[f:]
    inside = (z < c.water_depth - 2 * c.h) & (x > -2 * c.h) & (x < c.width + 2 * c.h)
    sel = reach & inside
    assert sel.sum() > 50
    err = np.abs(p[sel] - pe[sel]).max() / (c.rho0 * G * c.water_depth)
    bound = 0.5 * (G * c.water_depth / c.c0**2) * (2 * s._hw / c.water_depth) ** 2
    assert err < bound, (err, bound)
    # at rest: the walls' velocities are zero
    assert np.abs(bs.vx).max() == 0.0 and np.abs(bs.vz).max() == 0.0


@pytest.mark.parametrize("slip", ["free", "no"])
def test_the_wall_velocity_mirrors_or_reflects_the_fluid(slip):
    """A uniform stream (u, w) over the bottom: free-slip mirrors it in the wall, (u, -w);
    no-slip reflects it through the wall's velocity, (-u, -w)."""
    P, c = tank_case(scheme="sph", slip=slip)
    setup = P.build(c)
    f = setup.nf
    setup.vx[:f] = 0.3
    setup.vz[:f] = -0.1
    sim = Simulation(setup, c.scheme_options())
    bs = sim.scheme.wall_state(0.0)
    w = sim.scheme.particles
    xb, zb = w.x[f:], w.z[f:]
    bottom = (zb < 0) & (zb > -1.5 * c.h) & (xb > c.h) & (xb < c.width - c.h)
    assert bottom.sum() > 10
    ux, uz = (0.3, 0.1) if slip == "free" else (-0.3, 0.1)
    np.testing.assert_allclose(bs.vx[bottom], ux, atol=1e-12)
    np.testing.assert_allclose(bs.vz[bottom], uz, atol=1e-12)


def test_the_artificial_viscosity_at_a_wall_brakes_sliding_water_with_the_walls_velocity():
    """A uniform stream U = 0.1 c0 along the bottom of a tank (40 x 20 particles), the rates
    of the bottom rows away from the side walls. The fluid pairs carry no artificial viscosity
    (v_ab = 0). With the wall's own velocity (``wall_av = "wall"``, the default) the wall
    particles ahead of each sliding particle approach it and their Pi_ab brakes it (measured
    -7.8 m/s^2, most of g, whatever the slip rule); with the extrapolated velocity of a free-slip
    wall (the stream's own, mirrored normal: zero relative velocity) there is no force beyond
    round-off (measured 3e-13); with a no-slip wall's (2 v_w - v, the relative velocity 2U) the
    brake is exactly twice the wall velocity's, pair by pair (Pi_ab is linear in v_ab while the
    particles approach)."""
    dvx = {}
    for slip, av in (
        ("free", "wall"),
        ("no", "wall"),
        ("free", "extrapolated"),
        ("no", "extrapolated"),
    ):
        P, c = tank_case(scheme="sph", slip=slip, wall_av=av, aspect=2.0, resolution=20)
        setup = P.build(c)
        f = setup.nf
        setup.vx[:f] = 0.1 * c.c0
        D = Simulation(setup, c.scheme_options()).scheme.rates(0.0)
        x, z = setup.x[:f], setup.z[:f]
        rows = (x > 3 * c.h) & (x < x.max() - 3 * c.h) & (z < 2 * c.h)
        assert rows.sum() > 50
        dvx[slip, av] = D[1][rows].copy()
    assert dvx["free", "wall"].min() < -0.5 * G
    np.testing.assert_array_equal(dvx["free", "wall"], dvx["no", "wall"])
    assert np.abs(dvx["free", "extrapolated"]).max() < 1e-10 * G
    base = dvx["free", "extrapolated"]
    np.testing.assert_allclose(
        dvx["no", "extrapolated"] - base, 2.0 * (dvx["free", "wall"] - base), rtol=1e-9, atol=1e-10
    )


@pytest.mark.parametrize(
    "scheme, h_over_dx",
    [(s, 2.0) for s in SCHEMES] + [("sph", 1.41), ("muscl", 1.41)],
)
def test_still_water_between_walls_stays_still(scheme, h_over_dx):
    """300 steps (t sqrt(g / H) = 0.6, two acoustic crossings of the depth) of still water at
    H / dx = 10: the bottom pressure within dx / 2H = 5 % of its exact value, the largest speed
    below 0.05 sqrt(g H), the mass conserved to round-off, no particle beyond a wall's face.

    The bounds are those of the start-up, which these steps are within: the top row's support
    is cut by the surface, so the pressure rho0 g dx / 2 it starts with is out of balance and
    sends an acoustic wave down of that size (dx / 2H = 0.05 of rho0 g H; velocity g dx / 2 c0
    = 0.005 sqrt(g H) in the linear estimate, which standard SPH's undamped noise exceeds five
    times). Measured: bottom pressure errors of 0.1 % (constant) to 2.5 % (MUSCL), largest
    speeds 0.0016 (constant), 0.004-0.005 (WENO, MUSCL) and 0.025-0.026 sqrt(g H) (standard
    SPH with and without delta-SPH); they fall below 1 % and 0.3 % by t sqrt(g / H) = 5
    (docs/results.md, "Still water"). A wall that lost its hydrostatic pressure shows as a
    bottom pressure off by tens of per cent and speeds of O(sqrt(g H)) within 50 steps.

    Also at DualSPHysics's smoothing length, h = 1.41 dx (``h_over_dx``; about 25 neighbours
    within 2h, three wall layers for standard SPH): the same bounds.
    """
    P, c = tank_case(**SCHEMES[scheme], h_over_dx=h_over_dx)
    setup = P.build(c)
    assert setup.h == pytest.approx(h_over_dx * c.dx)
    if (scheme, h_over_dx) == ("sph", 1.41):
        # the support 2h = 2.82 dx: three wall layers, against four at h = 2 dx
        assert c.layers() == 3 and tank_case(scheme="sph")[1].layers() == 4
    sim = Simulation(setup, c.scheme_options())
    s = sim.scheme
    m0 = s.totals()["mass"]
    walls = setup.boundary
    deepest = 0.0
    for _ in range(300):
        sim.step(1e9)
        p = s.particles
        deepest = max(deepest, walls.penetration(p.x[: p.nf], p.z[: p.nf]))
    v = sim.view()
    _, obs = P.diagnostics(c, v)
    from engine.problems._water import hydrostatic_pressure

    exact = float(hydrostatic_pressure(c, 0.0, c.water_depth)) / (c.rho0 * G * c.water_depth)
    assert abs(obs["bottom_pressure"] - exact) < 0.5 / c.resolution, obs["bottom_pressure"]
    assert obs["max_speed"] < 0.05, obs["max_speed"]
    assert abs(s.totals()["mass"] / m0 - 1.0) < 1e-13
    assert deepest == 0.0
    if scheme != "weno":  # WENO's rows reach 4h
        # rows of the support 2h and the Verlet skin: about pi (2 h / dx)^2 neighbours a
        # particle, fewer at the walls and the surface
        full = math.pi * (2.0 * h_over_dx) ** 2
        assert 0.6 * full < s.lists.mean_neighbours < 1.1 * full, s.lists.mean_neighbours


def jet(options, speed=0.1):
    """A 6 x 6 block of water moving at ``speed`` c0 towards the right wall of a tank, no
    gravity: it hits the wall after 6 spacings."""
    dx = 0.05
    h = smoothing_length(dx)
    o = SchemeOptions(**options)
    tank = Tank(1.0, 1.0, dx, wall_layers(o.row_factor() * h, dx))
    walls = tank.walls("free")
    xf, zf = block(1.0 - 12 * dx, 0.5 - 3 * dx, 6, 6, dx)
    x = np.concatenate([xf, walls.x0])
    z = np.concatenate([zf, walls.z0])
    c0 = 10.0
    vx = np.zeros(x.size)
    vx[: xf.size] = speed * c0
    setup = Setup(
        x,
        z,
        np.full(x.size, dx * dx),
        np.full(x.size, 1000.0),
        vx,
        np.zeros(x.size),
        xf.size,
        h,
        Fluid(c0, 1000.0),
        walls,
        free_surface=True,
    )
    return setup, dx, c0


@pytest.mark.parametrize("scheme", list(SCHEMES))
def test_a_jet_thrown_at_a_wall_does_not_enter_it(scheme):
    """A block at Mach 0.1 hits the right wall: after every step no fluid particle lies more
    than half a spacing beyond the wall's face (the first row of wall particles, the band's
    edge), and every particle is still in the tank.

    Measured: the deepest particle 0 to 0.2 dx beyond the face (the particles at the impact
    compress the fluid against the wall's mirrored pressure within a spacing)."""
    setup, dx, c0 = jet(SCHEMES[scheme])
    sim = Simulation(setup, SchemeOptions(**SCHEMES[scheme]))
    walls = setup.boundary
    deepest = 0.0
    T = 12 * dx / (0.1 * c0)  # twice the time to reach the wall
    while sim.t < T:
        sim.step(T)
        p = sim.scheme.particles
        deepest = max(deepest, walls.penetration(p.x[: p.nf], p.z[: p.nf]))
    assert deepest < 0.5 * dx, deepest / dx
    p = sim.scheme.particles
    assert p.x[: p.nf].max() < 1.0 + 0.5 * dx


@pytest.mark.parametrize("scheme", ["sph", "sph-xav", "muscl"])
def test_walls_in_uniform_motion_carry_still_water_with_them(scheme):
    """The tank and its water translate at a constant velocity U = 0.05 c0 = 0.5 sqrt(g H)
    (Galilean invariance): after 200 steps every particle's velocity is U to within 0.1 U
    (the still water's start-up noise of the test above, up to 0.03 sqrt(g H) = 0.06 U), and
    no particle has crossed a moving wall; the walls are where the motion puts them."""
    P, c = tank_case(**SCHEMES[scheme])
    setup = P.build(c)
    U = 0.05 * c.c0
    from engine.geometry import Tank as _Tank

    tank = c.tank()
    walls = _Tank(tank.width, tank.height, tank.dx, tank.layers).walls(
        "free", motion=lambda t: (np.array([U * t, 0.0]), np.array([U, 0.0]), np.zeros(2))
    )
    setup.boundary = walls
    f = setup.nf
    setup.vx[:f] = U
    sim = Simulation(setup, c.scheme_options())
    s = sim.scheme
    for _ in range(200):
        sim.step(1e9)
        p = s.particles
        assert walls.penetration(p.x[:f], p.z[:f], sim.t) == 0.0
    sim.view()  # the walls placed at the present time
    _, vx, vz = s.primitive()
    drift = np.abs(vx[:f] - U).max() / U
    assert drift < 0.1, drift
    # the walls moved with the water
    assert s.particles.x[f:].min() == pytest.approx(walls.x0.min() + U * sim.t)
