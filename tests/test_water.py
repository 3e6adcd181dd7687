"""The water problems against their exact solution or experiment, at small sizes: the standing
wave's period (linear theory), the dam break's front (Martin and Moyce 1952, Koshizuka and Oka
1996), with the mass of each run conserved to round-off. The full studies, every scheme at three
resolutions, are ``python -m bench.free_surface`` (docs/results.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import engine
from engine.problems.dam_break import experiment, front_data


def run(problem, **keys):
    return engine.run(engine.load_case({"problem": problem, **keys}))


def mass_drift(r):
    return abs(r.snapshots[-1].observables["mass"] / r.snapshots[0].observables["mass"] - 1.0)


@pytest.mark.parametrize(
    "options",
    [
        {"scheme": "sph"},
        pytest.param({"scheme": "sph", "density_diffusion": 0.1}, marks=pytest.mark.slow),
    ],
)
def test_the_standing_wave_has_the_period_of_linear_theory(options):
    """H / dx = 20 (40 particles a wavelength), two periods, inviscid: the fitted period within
    2 % of 2 pi / sqrt(g k tanh(k H)). Measured 1.3 % (standard SPH) and 1.2 % (with delta-SPH)
    over three periods; the RSPH schemes' periods are longer (their Rusanov dissipation over-
    damps the wave at this Mach number, 0.004: docs/results.md), not asserted here."""
    r = run("standing_wave", resolution=20, outputs=[0.0, 2.0], **options)
    assert abs(r.summary["period_error"]) < 0.02, r.summary["period_error"]
    assert mass_drift(r) < 1e-13
    assert r.snapshots[-1].observables["penetration"] == 0.0


def test_the_experiments_data_are_the_published_values():
    ko = experiment("koshizuka_oka_1996")
    assert ko.shape == (9, 2) and ko[0].tolist() == [0.0, 1.0] and ko[-1].tolist() == [3.096, 3.624]
    assert experiment("martin_moyce_1952_a225").shape == (15, 2)
    b = experiment("buchner_2002")
    assert b.shape[1] == 2 and b[:, 1].max() == pytest.approx(0.887)
    # the Martin and Moyce times t sqrt(2 g / a) become t sqrt(g / H) = T / 2 for H = 2a
    case = engine.load_case({"problem": "dam_break", "resolution": 10})
    labels = [d[0] for d in front_data(case)]
    assert labels[2] == "Koshizuka and Oka 1996"
    assert front_data(case)[2][1][-1] == pytest.approx(3.096 / 2)


@pytest.mark.parametrize(
    "options",
    [
        {"scheme": "sph"},
        {"reconstruction": "constant", "riemann": "low_dissipation", "riemann_floor": 0.1},
        pytest.param({"reconstruction": "muscl"}, marks=pytest.mark.slow),
    ],
    ids=["sph", "constant-low-dissipation", "muscl"],
)
def test_the_dam_break_front_is_within_the_experiments_scatter(options):
    """20 particles across the column, to t sqrt(g / H) = 1.2 (the front at about 3.3 a, short of
    the far wall): the front's mean deviation from Koshizuka and Oka's experiment is within the
    experiments' own scatter (Martin and Moyce's two columns against Koshizuka and Oka's, 5.4 %).
    Measured 3.0 % (standard SPH) and 3.1 % (RSPH MUSCL) to t sqrt(g / H) = 2; RSPH constant
    with the low-dissipation solver 3.4 % (with Rusanov's 21 %: its dissipation at the sound
    speed slows the front, docs/results.md)."""
    r = run("dam_break", resolution=20, outputs=[0.0, 1.2], **options)
    s = r.summary
    assert s["front_deviation_ko"] < s["front_scatter"], (
        s["front_deviation_ko"],
        s["front_scatter"],
    )
    assert math.isclose(s["front_scatter"], 0.0538, abs_tol=5e-4)
    assert mass_drift(r) < 1e-13
    h = r.history
    assert h["front"][0] == pytest.approx(1.0) and np.all(np.diff(h["t_hat"]) > 0)
    # the energy budget's terms at the last probe (t_hat 1.2, the last snapshot's state) against
    # the snapshots' fields, written out here: E_p0 = g sum m z at rest, the compressive energy
    # sum m c0^2 (ln r + 1 / r - 1) of the linear EOS (integral of p / rho^2), r = rho / rho0
    c = r.case
    c0, g = c.sound_speed_ratio * math.sqrt(c.gravity * c.column_height), c.gravity

    def terms(snap):
        f = snap.fields
        fl = f["kind"] == 0
        m, z, q = f["rho"][fl] * f["V"][fl], f["z"][fl], f["rho"][fl] / c.rho0
        ke = 0.5 * np.sum(m * (f["vx"][fl] ** 2 + f["vz"][fl] ** 2))
        return ke, g * np.sum(m * z), c0**2 * np.sum(m * (np.log(q) + 1 / q - 1))

    (k0, p0, c_0), (k1, p1, c1) = terms(r.snapshots[0]), terms(r.snapshots[-1])
    assert h["t_hat"][-1] == pytest.approx(r.snapshots[-1].t_hat)
    assert h["kinetic"][-1] == pytest.approx(k1 / p0, rel=1e-9)
    assert h["potential"][-1] == pytest.approx((p0 - p1) / p0, rel=1e-9)
    assert h["compressive"][-1] == pytest.approx(c1 / p0, rel=1e-9)
    assert h["dissipated"][-1] == pytest.approx((k0 + p0 + c_0 - k1 - p1 - c1) / p0, rel=1e-9)
    # released from rest, the column turns potential energy into kinetic and dissipates some
    # of it, and the mechanical energy never grows by more than the time integration's error
    assert k0 == 0.0 and 0.2 < h["kinetic"][-1] < h["potential"][-1]
    assert 0.0 < h["dissipated"][-1] < 0.1
    assert np.all(np.diff(h["dissipated"]) > -1e-3), np.diff(h["dissipated"]).min()


def test_the_dam_break_at_dualsphysics_settings_keeps_its_front_within_the_scatter():
    """Standard SPH as DualSPHysics runs it by default: h = 1.41 dx (``h_over_dx``, about 25
    neighbours) and one rate evaluation a step (``integrator = "pec"``), 20 particles across
    the column to t sqrt(g / H) = 1.2: the front within the experiments' scatter as at the
    engine's defaults, the mass conserved to round-off, no particle in a wall. Measured 4.5 %
    from Koshizuka and Oka's front against the scatter's 5.4 % (2.3 % at h = 2 dx, either
    integrator): the smaller support's front runs ahead of the experiments' (2.48 a at t sqrt(g
    / H) = 1 against 2.38 a at h = 2 dx)."""
    r = run(
        "dam_break",
        resolution=20,
        outputs=[0.0, 1.2],
        scheme="sph",
        integrator="pec",
        h_over_dx=1.41,
    )
    s = r.summary
    assert s["front_deviation_ko"] < s["front_scatter"], s["front_deviation_ko"]
    assert 20.0 < s["neighbours_mean"] < 28.0, s["neighbours_mean"]
    assert mass_drift(r) < 1e-13
    assert r.snapshots[-1].observables["penetration"] == 0.0


@pytest.mark.parametrize("value", [1.0, 2.5])
def test_the_smoothing_length_ratio_is_refused_outside_its_range(value):
    with pytest.raises(engine.CaseError) as e:
        engine.load_case({"problem": "dam_break", "resolution": 20, "h_over_dx": value})
    msg = dict(e.value.errors)["h_over_dx"]
    assert ("greater than or equal to 1.3" if value < 1.3 else "less than or equal to 2") in msg
    # a problem without walls has no such key
    with pytest.raises(engine.CaseError, match="h_over_dx"):
        engine.load_case({"problem": "vortex", "resolution": 20, "h_over_dx": 1.41})


def test_surface_elevation_is_the_top_of_each_window():
    from engine.problems._water import surface_elevation

    rng = np.random.default_rng(3)
    x, z, dx = rng.uniform(0.0, 2.0, 400), rng.uniform(0.0, 1.0, 400), 0.05
    px = np.concatenate([dx * (0.5 + np.arange(40)), [-1.0, 3.0]])  # two windows hold no one
    for w in (dx, 0.5 * dx):
        want = [
            z[(x >= p - w) & (x < p + w)].max() + 0.5 * dx
            if ((x >= p - w) & (x < p + w)).any()
            else np.nan
            for p in px
        ]
        np.testing.assert_array_equal(surface_elevation(x, z, dx, px, half_width=w), want)


def test_standard_sph_reaches_buchners_wall_on_time_with_the_extrapolated_wall_velocity():
    """Buchner's column (H high, 2H wide, 15 particles per H) to t sqrt(g / H) = 3.5: with the
    wall particles' extrapolated velocity in the artificial viscosity (``wall_av =
    "extrapolated"``) the probe's pressure rises within 0.15 of the experiment's rise (its first
    sample above 0.1 rho0 g H after t sqrt(g / H) = 2, 2.49; measured 2.58 at 15 and 20
    particles per H, 2.56 at 25, 2.62 at 50: 0.15 bounds that spread and PySPH's schemes',
    2.46-2.60, docs/results.md); with the wall's own velocity the same run rises more than 0.4 later
    (measured 3.36): the artificial viscosity of the pairs with the wall particles ahead of a
    particle sliding along the floor brakes the thin surge (docs/results.md, "Beside PySPH on the
    same cases"). Without that brake the surge, one or two particles thick,
    sinks into the floor by up to 0.64 dx here (0.96 dx at 25 per H; 0.57 dx with the wall's
    velocity): the wall velocity's Pi_ab of the wall particles ahead also pushed the layer up
    (along r_ab), which its pressure, that of a layer cut by the free surface, does not replace.
    Bound 1 dx: short of the second wall row (1.5 dx beyond the face); a wall losing its
    pressure lets particles through it within steps."""
    data = experiment("buchner_2002")
    t_exp = float(data[(data[:, 0] > 2.0) & (data[:, 1] > 0.1), 0].min())
    assert t_exp == pytest.approx(2.49, abs=0.01)
    outputs = [0.0, 2.0, 2.5, 3.0, 3.5]
    base = {"geometry": "buchner", "resolution": 30, "outputs": outputs, "scheme": "sph"}
    ext = run("dam_break", **base, wall_av="extrapolated")
    wall = run("dam_break", **base)
    t_ext = ext.summary["impact_time"]
    assert abs(t_ext - t_exp) < 0.15, t_ext
    assert wall.summary["impact_time"] > t_ext + 0.4, wall.summary["impact_time"]
    assert max(v.observables["penetration"] for v in ext.snapshots) < 1.0
