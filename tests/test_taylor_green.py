"""The Taylor-Green vortex: the viscous force against the exact decay of a viscous flow.

u = -U e^{bt} cos(kx) sin(kz), w = U e^{bt} sin(kx) cos(kz), b = -2 nu k^2
(engine/problems/taylor_green.py). The viscous term is checked where nothing else dissipates:
on the fixed lattice (Eulerian transport) with the central flux (no Riemann dissipation), its
decay rate is the viscous term's alone. The Riemann schemes' own dissipation at this Mach
number (U / c0 = 0.1) is a result, not a check: docs/results.md, "Beyond the paper: viscosity -
the Taylor-Green vortex, beside PySPH".
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import engine
from engine.errors import CaseError
from engine.problems.taylor_green import exact_state

CENTRAL = {"reconstruction": "weno", "transport": "eulerian", "riemann_dissipation": "none"}


def _run(n, outputs, **options):
    spec = {"problem": "taylor_green", "resolution": n, "outputs": outputs, **options}
    return engine.run(engine.load_case(spec))


def test_initial_state_is_the_exact_solution():
    case = engine.load_case({"problem": "taylor_green", "resolution": 20})
    sim = engine.simulation(case)
    s = sim.scheme
    rho, vx, vz = (a[: s.nf] for a in s.primitive())
    u, w, p = exact_state(case, s.particles.x[: s.nf], s.particles.z[: s.nf], 0.0)
    np.testing.assert_allclose(vx, u, atol=1e-15)
    np.testing.assert_allclose(vz, w, atol=1e-15)
    np.testing.assert_allclose(case.c0**2 * (rho - case.rho0), p, atol=1e-12)
    assert case.nu == pytest.approx(0.01) and case.b == pytest.approx(-8 * math.pi**2 / 100)
    first = _run(20, [0.0]).table[0]
    assert first["amplitude"] == pytest.approx(1.0, rel=1e-12) and first["v_l1"] < 1e-12


def test_viscosity_key_is_refused_here_and_absent_from_the_schema():
    with pytest.raises(CaseError, match="viscosity"):
        engine.load_case({"problem": "taylor_green", "resolution": 20, "viscosity": 0.1})
    schema = engine.case_schema("taylor_green")
    assert "viscosity" not in schema["properties"] and "reynolds" in schema["properties"]


def test_viscous_decay_rate_within_one_percent():
    """The mode's decay rate on the frozen lattice with the central flux, L / dx = 80, t_hat
    0.2: measured 0.70 % below the exact 2 nu k^2 (6.3 % and 1.9 % at L / dx 20 and 40: it falls
    at order 1.4-1.8 towards second order, as the Morris form's lattice sum of the mode's
    Laplacian, 0.968, 0.991, 0.997 of -k^2 at L / dx 20, 40, 80). A wrong factor in the viscous
    term (a missing 1/2, rho_i rho_j for rho_i + rho_j) is an error of 100 %; a sign error,
    growth."""
    s = _run(80, [0.2], **CENTRAL).summary
    assert abs(s["decay_rate_error"]) < 0.01, s["decay_rate_error"]


def test_viscous_flow_converges_with_the_resolution():
    """The L1 error of |v| (PySPH's l1) at L / dx 20 and 40, t_hat 0.2, the frozen lattice and
    the central flux: measured 0.0100 and 0.0030, order 1.76 (1.30 from 40 to 80, where the
    weakly compressible fluid's O(Ma^2) departure from the incompressible solution starts to
    count). The floor 1.5: a second-order scheme's 2 less the margin these sizes show."""
    a = _run(20, [0.2], **CENTRAL).summary["v_l1"]
    b = _run(40, [0.2], **CENTRAL).summary["v_l1"]
    order = math.log2(a / b)
    assert order > 1.5, (a, b, order)


@pytest.mark.parametrize(
    "options",
    [{"scheme": "sph", "alpha": 0.0}, {"reconstruction": "muscl"}, {"reconstruction": "weno"}],
    ids=["sph", "muscl", "weno"],
)
def test_mass_and_momentum_conserved_to_round_off(options):
    first, last = _run(20, [0.0, 0.05], **options).table
    assert last["mass"] == pytest.approx(first["mass"], rel=1e-13)
    for k in ("momentum_x", "momentum_z"):
        assert abs(last[k] - first[k]) <= 1e-13 * first["mass"], k
    # and the flow decayed: the viscous force (and each scheme's own dissipation) is there
    assert last["amplitude"] < 1.0


def test_the_viscosity_key_works_for_every_flow():
    """The common ``viscosity`` key: the acoustic pulse loses energy faster with it (both
    schemes), and the vortex's case accepts it."""
    for options in ({"scheme": "sph"}, {"reconstruction": "muscl"}):
        ratios = []
        for nu in (0.0, 2e-3):
            spec = {"problem": "acoustic_pulse", "resolution": 16, "outputs": [1.0]}
            s = engine.run(engine.load_case({**spec, "viscosity": nu, **options})).summary
            ratios.append(s["energy_ratio"])
        assert ratios[1] < ratios[0], (options, ratios)
    engine.load_case({"problem": "vortex", "resolution": 10, "viscosity": 1e-4})
