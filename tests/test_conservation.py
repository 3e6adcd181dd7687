"""Mass and momentum of every RSPH variant are conserved to round-off on a closed set.

A periodic box with a perturbed lattice and a perturbed state: no dummy exchanges mass, so the
totals can change only by round-off (F_ij = F_ji, eq. 5).
"""

import math

import numpy as np
import pytest

from engine.integrator import RSPHSolver, SchemeConfig
from tests.conftest import perturbed_lattice

VARIANTS = [
    dict(reconstruction="constant"),
    dict(reconstruction="muscl", limiter="minmod"),
    dict(reconstruction="muscl", limiter="vanleer"),
    dict(reconstruction="weno", fit="csph"),
    dict(reconstruction="weno", fit="csph", csph_form="full", riemann_speed="max"),
    dict(reconstruction="weno", fit="mls"),
]


def periodic_solver(rng, transport, **kw):
    n, L = 20, 1.0
    x, z, dx = perturbed_lattice(n, L, 0.1, rng)
    k = 2 * math.pi / L
    rho = 1.0 + 0.005 * np.sin(k * x) * np.cos(k * z)
    vx = 0.03 * np.sin(k * z) + 0.01
    vz = 0.02 * np.cos(k * x) - 0.005
    V = np.full(x.size, dx * dx) * (1 + 0.05 * np.cos(k * x))
    m = rho * V
    # a large shifting coefficient, so that the shift is far from round-off in 20 steps
    cfg = SchemeConfig(scheme="rsph", transport=transport, shift_coefficient=200.0, **kw)
    return RSPHSolver(x, z, V, m, m * vx, m * vz, x.size, 2 * dx, cfg, box=(L, L))


@pytest.mark.parametrize("transport", ["lagrangian", "eulerian", "shifting"])
@pytest.mark.parametrize("variant", VARIANTS, ids=lambda v: "-".join(v.values()))
def test_totals_conserved_over_20_steps(rng, variant, transport):
    s = periodic_solver(rng, transport, **variant)
    m0, px0, pz0 = s.totals()
    scale_p = float(np.abs(s.Px).sum() + np.abs(s.Pz).sum())
    x0 = s.x.copy()
    for _ in range(20):
        s.step(1e9)
    m1, px1, pz1 = s.totals()
    # round-off: ~1e-16 per operation over 400 particles x ~50 pairs; 1e-13 leaves room
    assert abs(m1 - m0) <= 1e-13 * m0
    assert abs(px1 - px0) <= 1e-13 * scale_p and abs(pz1 - pz0) <= 1e-13 * scale_p
    moved = np.abs(s.x - x0).max()
    if transport == "eulerian":
        assert moved == 0.0
    else:
        assert moved > 0.0
    # the state did change: the test is not trivially satisfied by a frozen system
    assert np.abs(s.m / s.V - 1.0).max() > 1e-4
