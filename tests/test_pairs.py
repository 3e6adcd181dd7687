"""Half pair lists (engine/numerics/pairs.py): every pair once, rates as the full-list form's."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine.driver import Simulation
from engine.numerics.neighbours import build_neighbours
from engine.numerics.pairs import build_pairs
from engine.schemes.rsph import Recon, RSPHRates, RSPHState, rsph_rates
from engine.schemes.sph import SPHRates, SPHState, sph_rates
from tests.conftest import perturbed_lattice


def test_every_pair_has_one_id_and_both_sides_find_it(rng):
    x, z, dx = perturbed_lattice(20, 1.0, 0.3, rng)
    nf = x.size - 37  # the last 37 particles play boundary particles (no rows of their own)
    nb = build_neighbours(x, z, 4.2 * dx, inner=2.2 * dx, nquery=nf, box=(1.0, 1.0))
    p = build_pairs(nb.start, nb.idx, nb.ninner)
    seen: dict[int, list[tuple[int, int, bool]]] = {}
    for i in range(nf):
        row = nb.idx[nb.start[i] : nb.start[i] + nb.ninner[i]]
        assert np.all(np.diff(row) > 0)  # inner parts sorted
        for r, j in enumerate(row):
            k = p.ioff[i] + r
            seen.setdefault(int(p.pid[k]), []).append((i, int(j), bool(p.owner[k])))
    assert sorted(seen) == list(range(p.npairs))
    for sides in seen.values():
        (i, j, own), *rest = sides
        if j >= nf:  # a boundary pair: one side, its fluid owner
            assert own and not rest
        else:
            assert len(rest) == 1 and {i, j} == {rest[0][0], rest[0][1]}
            assert own != rest[0][2] and (own == (i < j))


def test_pair_ids_are_the_serial_numbering_whatever_the_threads(rng):
    # the owners are numbered in row-major slot order (three parallel passes build it): the
    # same ids as a serial loop, for 1 and 2 threads, so the gathers' order never changes
    import numba

    x, z, dx = perturbed_lattice(24, 1.0, 0.3, rng)
    nf = x.size - 50
    nb = build_neighbours(x, z, 4.2 * dx, inner=2.2 * dx, nquery=nf, box=(1.0, 1.0))
    serial, n = [], 0
    for i in range(nf):
        for j in sorted(nb.idx[nb.start[i] : nb.start[i] + nb.ninner[i]]):
            if j > i or j >= nf:
                serial.append(n)
                n += 1
            else:
                serial.append(-1)  # filled from the owner's side below
    old = numba.get_num_threads()
    try:
        got = []
        for k in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
            numba.set_num_threads(k)
            idx = nb.idx.copy()
            got.append(build_pairs(nb.start, idx, nb.ninner).pid.copy())
    finally:
        numba.set_num_threads(old)
    owned = np.array(serial) >= 0
    assert np.array_equal(got[0][owned], np.array(serial)[owned])
    assert all(np.array_equal(got[0], g) for g in got[1:])


@pytest.mark.parametrize(
    "spec",
    [
        dict(reconstruction="constant"),
        dict(reconstruction="muscl", limiter="vanleer", riemann_speed="max"),
        dict(reconstruction="weno"),
        dict(reconstruction="weno", transport="shifting", shift_coefficient=50.0),
    ],
)
def test_rsph_half_pairs_equal_the_full_list(spec):
    # a vortex stage after a few steps: moving particles, dummies with face states
    sim = Simulation.from_case(engine.load_case({"problem": "vortex", "resolution": 14, **spec}))
    for _ in range(3):
        sim.step(1.0)
    s = sim.scheme
    half = [d.copy() for d in s.rates(sim.t)]
    full = RSPHRates(*[np.zeros(s.nf) for _ in range(4)])
    rsph_rates(
        s.particles.points(),
        RSPHState(s.Q, s.v0x, s.v0z, s.phi, s.L),
        s.lists.current(),
        Recon(s.C, s.grad),
        s.faces,
        s.par,
        full,
    )
    for a, b in zip(half, full, strict=True):
        # the same pair terms summed in the same slot order; only the non-owner side's terms
        # come from the owner's evaluation: round-off of the flux, ~1e-16 of its scale
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())


def test_sph_half_pairs_equal_the_full_list():
    case = engine.load_case({"problem": "vortex", "resolution": 14, "scheme": "sph"})
    sim = Simulation.from_case(case)
    for _ in range(3):
        sim.step(1.0)
    s = sim.scheme
    half = [d.copy() for d in s.rates(sim.t)] + [s.visc.copy()]
    full = SPHRates(*[np.zeros(s.nf) for _ in range(4)])
    sph_rates(
        s.particles.points(), SPHState(s.rho, s.vx, s.vz, s.mass), s.lists.current(), s.par, full
    )
    for a, b in zip(half, full, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())
