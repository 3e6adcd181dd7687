"""Half pair lists (engine/numerics/pairs.py): every pair once, rates as the full-list form's."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

import engine
from engine.numerics.containers import Faces, no_faces, points
from engine.numerics.layer.rsph import (
    DIVERGENCE_CODES,
    PBLOCK,
    RECON_CODES,
    Recon,
    RSPHParams,
    RSPHPhysics,
    RSPHRates,
    RSPHState,
    _pair_flux,
    face_offsets,
    make_stage,
    rsph_pair_terms,
    rsph_rates,
)
from engine.numerics.layer.sph import (
    SBLOCK,
    SPHParams,
    SPHPhysics,
    SPHRates,
    SPHState,
    density_diffusion,
    sph_pack,
    sph_rates,
    sph_rates_fast,
    wall_viscosity,
)
from engine.numerics.muscl import LIMITER_CODES
from engine.numerics.neighbours import EDGE2, build_neighbours, pair_vector, within_images
from engine.numerics.pairs import INSERTION_MAX, build_pairs, first_owned, sort_inner
from engine.numerics.physics import DensityDiffusion, FaceStates, Inviscid, Laminar, LinearEOS
from engine.numerics.riemann import HLLC, SPEED_CODES, Rusanov
from engine.numerics.walls import wall_rows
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


def test_owned_slots_are_each_rows_tail_with_consecutive_ids(rng):
    # the pair loops and the gathers rely on this instead of testing ``owner`` a slot: the
    # owned slots of a sorted row are those from first_owned on, their ids consecutive, and
    # the boundary particles (j >= nf) the end of that tail. Two sets: a periodic one whose
    # last 37 particles play boundary particles, and an open one without (its last rows own
    # no pair)
    x, z, dx = perturbed_lattice(20, 1.0, 0.3, rng)
    kinds = {"no owned slot": 0, "boundary tail after fluid": 0, "only boundary owned": 0}
    for nf, box in ((x.size - 37, (1.0, 1.0)), (x.size, (0.0, 0.0))):
        nb = build_neighbours(x, z, 4.2 * dx, inner=2.2 * dx, nquery=nf, box=box)
        p = build_pairs(nb.start, nb.idx, nb.ninner)
        for i in range(nf):
            s0, e = nb.start[i], nb.start[i] + nb.ninner[i]
            k0 = first_owned(nb.idx, s0, e, i)
            kb = first_owned(nb.idx, k0, e, nf - 1)
            own = p.owner[p.ioff[i] : p.ioff[i] + nb.ninner[i]]
            assert np.array_equal(own, np.arange(s0, e) >= k0)
            ids = p.pid[p.ioff[i] + (k0 - s0) : p.ioff[i] + nb.ninner[i]]
            if ids.size:
                assert np.array_equal(ids, ids[0] + np.arange(ids.size))
            assert np.all(nb.idx[s0:kb] < nf) and np.all(nb.idx[kb:e] >= nf)
            kinds["no owned slot"] += k0 == e
            kinds["boundary tail after fluid"] += k0 < kb < e
            kinds["only boundary owned"] += k0 == kb < e
    assert all(kinds.values()), kinds  # every case was exercised


def test_row_sort_orders_each_inner_part_and_leaves_the_rest(rng):
    # rows either side of the insertion sort's limit, empty and one-slot rows, reversed and
    # random orders; the outer parts (after ninner) must stay as they were
    lens = [0, 1, 2, 7, 56, INSERTION_MAX, INSERTION_MAX + 1, 300]
    ninner = np.array([n for n in lens for _ in range(3)], np.int64)
    nouter = rng.integers(0, 20, ninner.size)
    start = np.zeros(ninner.size + 1, np.int64)
    np.cumsum(ninner + nouter, out=start[1:])
    idx = np.empty(start[-1], np.int32)
    for i in range(ninner.size):
        row = rng.choice(100_000, ninner[i] + nouter[i], replace=False).astype(np.int32)
        if i % 3 == 1:
            row[: ninner[i]] = np.sort(row[: ninner[i]])[::-1]  # the insertion sort's worst case
        idx[start[i] : start[i + 1]] = row
    before = idx.copy()
    sort_inner(start, idx, ninner)
    for i in range(ninner.size):
        s0, n = start[i], ninner[i]
        assert np.array_equal(idx[s0 : s0 + n], np.sort(before[s0 : s0 + n]))
        assert np.array_equal(idx[s0 + n : start[i + 1]], before[s0 + n : start[i + 1]])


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


def _reference_ids(start, idx, ninner):
    """Every inner slot's pair id by a plain Python numbering: the owner slots (j > i) in
    row-major slot order, the others the id of the owner's slot; -1 where there is none."""
    nrow = start.size - 1
    ids, where = [], {}
    n = 0
    for i in range(nrow):
        for r in range(ninner[i]):
            j = int(idx[start[i] + r])
            if j > i:
                where[(i, j)] = n
                ids.append(n)
                n += 1
            else:
                ids.append(None)
    k = 0
    for i in range(nrow):
        for r in range(ninner[i]):
            if ids[k] is None:
                ids[k] = where.get((int(idx[start[i] + r]), i), -1)
            k += 1
    return np.array(ids, np.int64), n


@pytest.mark.parametrize("nchunk", [1, 2, 7, 64, 10**6])
def test_reverse_slots_by_cursor_whatever_the_chunks(rng, nchunk):
    # the reverse-slot pass keeps a cursor a partner and chunk; the ids must be the plain
    # numbering's for one chunk, for chunks cutting through every neighbourhood, and for more
    # chunks than rows, on a periodic set with boundary particles and on rows whose inner part
    # lost a slot (that pair's other side must be reported missing, and the cursor must not
    # carry the loss into the slots after it)
    from engine.numerics.pairs import _build

    x, z, dx = perturbed_lattice(22, 1.0, 0.3, rng)
    nf = x.size - 41
    nb = build_neighbours(x, z, 4.2 * dx, inner=2.2 * dx, nquery=nf, box=(1.0, 1.0))
    idx = nb.idx.copy()
    sort_inner(nb.start, idx, nb.ninner)
    want, npairs = _reference_ids(nb.start, idx, nb.ninner)
    ioff, pid, owner, n, miss = _build(nb.start, idx, nb.ninner, nchunk)
    assert n == npairs and miss == 0
    assert np.array_equal(pid, want)
    # the particles numbered at random (no spatial order left): the chunks' partners reach far
    # below them, and the pass takes a search a slot; the same numbering still
    perm = rng.permutation(nf)
    inv = np.empty(nf, np.int64)
    inv[perm] = np.arange(nf)
    ridx = idx.copy()
    fluid = ridx < nf
    ridx[fluid] = inv[ridx[fluid]].astype(np.int32)
    rstart = np.zeros(nf + 1, np.int64)
    lens = np.diff(nb.start)[perm]
    np.cumsum(lens, out=rstart[1:])
    rrow = np.concatenate([ridx[nb.start[p] : nb.start[p + 1]] for p in perm])
    rinner = nb.ninner[perm].copy()
    sort_inner(rstart, rrow, rinner)
    want_r, np_r = _reference_ids(rstart, rrow, rinner)
    _, pid_r, _, n_r, miss_r = _build(rstart, rrow, rinner, nchunk)
    assert n_r == np_r and miss_r == 0 and np.array_equal(pid_r, want_r)
    # drop one fluid partner j > i from the middle of a few rows' owned tails: row j's slot
    # of i then has no owner, and every other slot keeps its id
    start = nb.start.copy()
    ninner = nb.ninner.copy()
    cut = idx.copy()
    lost = 0
    for i in range(3, nf, max(1, nf // 9)):
        s0, e = start[i], start[i] + ninner[i]
        tail = [s for s in range(s0, e) if i < cut[s] < nf]
        if len(tail) < 3:
            continue
        s = tail[len(tail) // 2]
        cut[s : e - 1] = cut[s + 1 : e].copy()  # the row's inner part closes up; its end slot is
        cut[e - 1] = cut[s]  # left outer (rows keep their length)
        ninner[i] -= 1
        lost += 1
    assert lost >= 5
    want, npairs = _reference_ids(start, cut, ninner)
    ioff, pid, owner, n, miss = _build(start, cut, ninner, nchunk)
    assert miss == lost == np.count_nonzero(want < 0)
    assert np.array_equal(pid, want)
    with pytest.raises(RuntimeError, match="not symmetric"):
        build_pairs(start, cut.copy(), ninner)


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
    sim = engine.simulation(engine.load_case({"problem": "vortex", "resolution": 14, **spec}))
    for _ in range(3):
        sim.step(1.0)
    s = sim.scheme
    half = [d.copy() for d in s.rates(sim.t)]
    full = RSPHRates(*[np.zeros(s.nf) for _ in range(4)])
    stage = make_stage(
        s.particles.points(),
        s.lists.current(),
        None,
        RSPHState(s.Q, s.v0, s.phi, s.L),
        Recon(s.C, s.grad),
        s.faces,
    )
    rsph_rates(stage, s.par, s.physics, full)
    for a, b in zip(half, full, strict=True):
        # the same pair terms summed in the same slot order; only the non-owner side's terms
        # come from the owner's evaluation: round-off of the flux, ~1e-16 of its scale
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())


@pytest.mark.parametrize(
    "case",
    [
        {"problem": "vortex", "resolution": 14, "scheme": "sph"},
        {"problem": "vortex", "resolution": 14, "scheme": "sph", "tensile": False},
        {"problem": "acoustic_pulse", "resolution": 16, "scheme": "sph", "outputs": [1.0]},
    ],
    ids=["vortex", "vortex-no-tensile", "periodic"],
)
def test_sph_fast_form_equals_the_strict_full_list(case):
    """The scheme's vectorised form (sph_rates_fast: packed partner rows, one division fewer
    for the viscosity, reciprocals of h and rho) against the formulas as written (sph_rates),
    with the dummies of a wall (the vortex) and the minimum image (the periodic box)."""
    sim = engine.simulation(engine.load_case(case))
    for _ in range(3):
        sim.step(1.0)
    s = sim.scheme
    fast = [d.copy() for d in s.rates(sim.t)] + [s.visc.copy()]
    full = SPHRates(*[np.zeros(s.nf) for _ in range(4)])
    state = SPHState(s.rho, s.vx, s.vz, s.mass)
    sph_rates(s.particles.points(), state, s.lists.current(), s.par, s.physics, full)
    for a, b in zip(fast, full, strict=True):
        # each term differs by a few roundings (~1e-16 of it), ~50 terms a sum, terms up to
        # ~10 times the largest sum where pressure terms cancel: well under 1e-13 of the scale;
        # a wrong term (a sign, a missing factor) moves the sums by O(1) of it
        assert np.abs(b).max() > 0.0
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * np.abs(b).max())


def random_sph_lattice(rng, h_over_dx, with_boundary, box=(1.0, 1.0)):
    """A perturbed 24 x 24 lattice of unit side, its last three rows boundary particles if
    ``with_boundary``, rows of 2.2 h for the fluid, random densities, velocities and masses:
    (neighbours, nf, h, points, SPHState)."""
    n, L = 24, 1.0
    x, z, dx = perturbed_lattice(n, L, 0.25, rng)
    h = h_over_dx * dx
    nf = x.size - (3 * n if with_boundary else 0)
    nb = build_neighbours(x, z, 2.2 * h, inner=2.1 * h, nquery=nf, box=box)
    m = x.size
    rho = 1.0 + 0.01 * rng.normal(size=m)
    vx, vz = 0.05 * rng.normal(size=(2, m))
    mass = rho * dx * dx * rng.uniform(0.9, 1.1, m)
    return nb, nf, h, points(x, z, mass / rho), SPHState(rho, vx, vz, mass)


def fast_on_each_thread_count(T, rows, nf, par, phys):
    """sph_rates_fast on 1 and (where there are two) 2 threads: one SPHRates for each."""
    got = []
    old = numba.get_num_threads()
    try:
        for k in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
            numba.set_num_threads(k)
            out = SPHRates(*[np.full(nf, np.nan) for _ in range(4)])
            sph_rates_fast(T, rows, par, phys, out)
            got.append(out)
    finally:
        numba.set_num_threads(old)
    return got


@pytest.mark.parametrize("tensile", [True, False])
@pytest.mark.parametrize("with_boundary", [False, True], ids=["fluid", "boundary"])
def test_sph_fast_form_over_several_blocks_and_threads(rng, tensile, with_boundary):
    """Rows longer than two of the fast form's blocks (SBLOCK = 64; h = 3.3 dx gives about 150
    slots a row), a periodic box, random states, the lattice's last rows as boundary partners
    (indices past the rows): the fast form equals the strict one to round-off, and 1 and 2
    threads give the same bits."""
    nb, nf, h, pts, state = random_sph_lattice(rng, 3.3, with_boundary)
    assert nb.ninner.max() > 2 * SBLOCK
    rows = nb.rows()
    m = state.rho.size
    par = SPHParams(h, 10.0, 0.3, tensile)
    phys = SPHPhysics(LinearEOS(10.0, 1.0), Inviscid())
    ref = SPHRates(*[np.zeros(nf) for _ in range(4)])
    sph_rates(pts, state, rows, par, phys, ref)
    T = np.empty((m, 8))
    sph_pack(pts, state, phys.eos, T)
    got = fast_on_each_thread_count(T, rows, nf, par, phys)
    for a, b in zip(got[0], ref, strict=True):
        assert np.abs(b).max() > 0.0
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * np.abs(b).max())
    for a, b in zip(got[0], got[-1], strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize(
    "with_boundary, box",
    [(False, (1.0, 1.0)), (True, (1.0, 1.0)), (True, (0.0, 0.0)), (True, (1.0, 0.0))],
    ids=["fluid", "boundary", "boundary-open", "boundary-x-periodic"],
)
def test_sph_fast_form_diffusion_equals_the_strict_pass(rng, with_boundary, box):
    """The delta-SPH diffusion in the fast pass (its fifth term) equals the strict pass's
    (density_diffusion after sph_rates) to round-off on rows of several blocks, random states,
    gravity along both axes for the hydrostatic part, the lattice's last rows as boundary
    partners (which the diffusion leaves out); 1 and 2 threads give the same bits; without the
    diffusion the fast pass gives the bits it gave before (NoDiffusion compiles no term). In a
    periodic box, an open one (the dam break's: the block loop without the minimum image) and
    one periodic in x alone."""
    nb, nf, h, pts, state = random_sph_lattice(rng, 3.3, with_boundary, box)
    rows = nb.rows()
    m = state.rho.size
    rho = state.rho
    par = SPHParams(h, 10.0, 0.3, True)
    eos = LinearEOS(10.0, 1.0)
    dd = DensityDiffusion(0.1, h, 10.0, 1.0, np.array([0.3, -9.81]))
    ref = SPHRates(*[np.zeros(nf) for _ in range(4)])
    sph_rates(pts, state, rows, par, SPHPhysics(eos, Inviscid()), ref)
    plain = ref.drho.copy()
    density_diffusion(pts, rho, rows, nf, dd, ref.drho)
    # the diffusion moves the rates by a good part of themselves: a dropped term shows
    assert np.abs(ref.drho - plain).max() > 0.05 * np.abs(plain).max()
    T = np.empty((m, 8))
    sph_pack(pts, state, eos, T)
    got = fast_on_each_thread_count(T, rows, nf, par, SPHPhysics(eos, Inviscid(), dd))
    for a, b in zip(got[0], ref, strict=True):
        # the diffusion's terms are as large as the continuity's and differ by as many
        # roundings (V_b = m_b (1 / rho_b), W'(r) / r from q = r (1 / h)): the same bound
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * np.abs(b).max())
    for a, b in zip(got[0], got[-1], strict=True):
        assert np.array_equal(a, b)
    out = SPHRates(*[np.full(nf, np.nan) for _ in range(4)])
    sph_rates_fast(T, rows, par, SPHPhysics(eos, Inviscid()), out)
    np.testing.assert_allclose(out.drho, plain, rtol=0, atol=1e-13 * np.abs(plain).max())
    assert np.array_equal(out.dvx, got[0].dvx) and np.array_equal(out.visc, got[0].visc)


def test_wall_artificial_viscosity_with_the_extrapolated_velocity_is_the_strict_form(rng):
    """``wall_av = "extrapolated"``: the fast pass (the wall particles' own velocity) plus
    wall_viscosity's artificial-viscosity difference equals the strict pass with the wall
    particles given the extrapolated velocity, in the momentum equation (which is where the
    option puts it; random velocities, so that pairs approach with one velocity and separate
    with the other), to round-off; the time-step quantity is at least the strict one's; only
    the rows that meet a wall particle change."""
    nb, nf, h, pts, state = random_sph_lattice(rng, 2.0, True)
    rows = nb.rows()
    rho, vx, vz, mass = state
    m = rho.size
    ghost = 0.05 * rng.normal(size=(2, m - nf))
    par = SPHParams(h, 10.0, 0.3, True)
    eos = LinearEOS(10.0, 1.0)
    phys = SPHPhysics(eos, Inviscid())
    T = np.empty((m, 8))
    sph_pack(pts, state, eos, T)
    out = SPHRates(*[np.zeros(nf) for _ in range(4)])
    sph_rates_fast(T, rows, par, phys, out)
    before = SPHRates(*[a.copy() for a in out])
    targets = np.unique(wall_rows(rows.start, rows.idx, nf, m - nf)[1])
    assert 0 < targets.size < nf
    wall_viscosity(pts, state, rows, targets, nf, ghost, Inviscid(), par, True, out)
    vx2, vz2 = vx.copy(), vz.copy()
    vx2[nf:], vz2[nf:] = ghost
    ref = SPHRates(*[np.zeros(nf) for _ in range(4)])
    sph_rates(pts, SPHState(rho, vx2, vz2, mass), rows, par, phys, ref)
    for a, b in ((out.dvx, ref.dvx), (out.dvz, ref.dvz)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * np.abs(b).max())
    assert np.all(out.visc >= ref.visc - 1e-13 * ref.visc.max())
    untouched = np.setdiff1d(np.arange(nf), targets)
    assert np.array_equal(out.dvx[untouched], before.dvx[untouched])
    # the wall particles' velocity matters: the difference is not round-off
    assert np.abs(out.dvx - before.dvx).max() > 1e-3 * np.abs(ref.dvx).max()


def test_density_diffusion_is_a_laplacian_and_leaves_still_water(rng):
    """The diffusion is delta h c0 times Brookshaw's Laplacian of the density: on a lattice
    with h = 2 dx, rho = rho0 + a x^2 + b x z gives 2 a delta h c0 at the interior particles
    (the kernel's lattice sums: 0.09 % measured; bound 1 %; a factor 2 or a sign would
    be 100 %); still water's hydrostatic density, rho0 + rho0 g . r / c0^2, is not diffused (the
    Fourtakas correction, exact: the two density differences are the same numbers but for the
    roundings of rho), under gravity in any direction."""
    n, L = 40, 1.0
    dx = L / n
    g1 = (np.arange(n) + 0.5) * dx
    x, z = (a.ravel() for a in np.meshgrid(g1, g1, indexing="ij"))
    h = 2.0 * dx
    nb = build_neighbours(x, z, 2.2 * h, inner=2.1 * h)
    rows = nb.rows()
    V = np.full(x.size, dx * dx)
    pts = points(x, z, V)
    c0, rho0, delta = 10.0, 1.0, 0.1
    inner = (np.abs(x - 0.5) < 0.5 - 2 * h) & (np.abs(z - 0.5) < 0.5 - 2 * h)
    a2, bxz = 0.3, 0.7
    rho = rho0 + a2 * x * x + bxz * x * z
    drho = np.zeros(x.size)
    density_diffusion(
        pts, rho, rows, x.size, DensityDiffusion(delta, h, c0, rho0, np.zeros(2)), drho
    )
    want = 2.0 * a2 * delta * h * c0
    np.testing.assert_allclose(drho[inner], want, rtol=1e-2)
    for g in (np.array([0.0, -9.81]), np.array([3.0, -2.0])):
        rho = rho0 + rho0 * (g[0] * x + g[1] * z) / (c0 * c0)
        drho = np.zeros(x.size)
        density_diffusion(pts, rho, rows, x.size, DensityDiffusion(delta, h, c0, rho0, g), drho)
        assert np.abs(drho).max() < 1e-12 * delta * h * c0 * rho0 / (dx * dx)


def test_sph_fast_form_pair_halves_exactly_opposite(rng):
    """Two particles of equal mass, alone in a periodic box, some pairs across its edge: each
    row computes the same P_ab and the opposite gradient, so the accelerations are exactly
    opposite and the time-step quantities exactly equal (the claim behind the momentum
    conservation; a round-off asymmetry would show here, not in a tolerance)."""
    L, h = 1.0, 0.1
    par = SPHParams(h, 10.0, 0.5, True)
    phys = SPHPhysics(LinearEOS(10.0, 1.0), Inviscid())
    wrapped = 0
    for _ in range(200):
        x = rng.uniform(0, L, 2)
        z = rng.uniform(0, L, 2)
        d = rng.uniform(0.05 * h, 1.95 * h) * np.array(
            [math.cos(t := rng.uniform(0, 2 * math.pi)), math.sin(t)]
        )
        x[1] = (x[0] + d[0]) % L
        z[1] = (z[0] + d[1]) % L
        wrapped += abs(x[1] - x[0]) > 0.5 * L or abs(z[1] - z[0]) > 0.5 * L
        rho = 1.0 + 0.01 * rng.normal(size=2)
        state = SPHState(rho, 0.1 * rng.normal(size=2), 0.1 * rng.normal(size=2), np.full(2, 0.01))
        nb = build_neighbours(x, z, 2.2 * h, inner=2.1 * h, box=(L, L))
        T = np.empty((2, 8))
        sph_pack(points(x, z, np.full(2, 0.01)), state, phys.eos, T)
        out = SPHRates(*[np.zeros(2) for _ in range(4)])
        sph_rates_fast(T, nb.rows(), par, phys, out)
        assert out.dvx[0] != 0.0
        assert out.dvx[0] == -out.dvx[1] and out.dvz[0] == -out.dvz[1]
        assert out.visc[0] == out.visc[1]
    assert wrapped > 10  # pairs across the box's edge were among them


@numba.njit(cache=True)
def _scalar_pair_terms(stage, par, phys, F):
    # the scalar half-pair pass (engine.numerics.layer.rsph._pair_flux on every owned slot,
    # tested by the owner flags, faces numbered over every inner slot): the vectorised pass's
    # reference, term for term
    nrow = stage.start.shape[0] - 1
    supp2 = 4.0 * par.h * par.h * EDGE2
    use_faces = stage.fstart.shape[0] == nrow + 1
    x = stage.r[0]
    z = stage.r[1]
    for i in range(nrow):
        kf = stage.fstart[i] if use_faces else 0
        for r in range(stage.ninner[i]):
            face = -1
            if use_faces and stage.idx[stage.start[i] + r] >= nrow:
                face = kf
                kf += 1
            if not stage.owner[stage.ioff[i] + r]:
                continue
            j = stage.idx[stage.start[i] + r]
            p = stage.pid[stage.ioff[i] + r]
            dx, dz = pair_vector(x[i], z[i], x[j], z[j], stage.L[0], stage.L[1])
            d2 = dx * dx + dz * dz
            if d2 > supp2 or d2 == 0.0:
                F[p, :] = 0.0
                continue
            F[p, 0], F[p, 1], F[p, 2], F[p, 3] = _pair_flux(
                i, j, face, dx, dz, math.sqrt(d2), stage, par, phys
            )


@pytest.mark.parametrize("physics", ["rusanov", "hllc, viscous"])
@pytest.mark.parametrize("unwrapped", [False, True])
@pytest.mark.parametrize("with_faces", [False, True])
@pytest.mark.parametrize(
    "recon, limiter, speed, divergence",
    [
        ("muscl", "minmod", "c0", "standard"),
        ("muscl", "vanleer", "max", "renormalised"),
        ("weno", "minmod", "c0", "standard"),
        ("weno", "minmod", "max", "renormalised"),
    ],
)
def test_vectorised_pair_pass_is_the_scalar_one_bit_for_bit(
    rng, recon, limiter, speed, divergence, with_faces, unwrapped, physics
):
    # rows with more owned pairs than two blocks of the vectorised pass (PBLOCK = 64; h = 3.3 dx:
    # up to about 165 a row), a periodic box, a perturbed lattice, random states; with faces,
    # the lattice's last 3 rows are boundary particles with random face states, so the rows
    # near them end in faces, some of them after a full block of fluid partners. The positions
    # in the box, or ``unwrapped``: every seventh moved by one period after the rows are built,
    # so that some pair vectors take the minimum image's far branch (|d| >= 1.25 L)
    n, L = 24, 1.0
    x, z, dx = perturbed_lattice(n, L, 0.25, rng)
    h = 3.3 * dx
    nf = x.size - (3 * n if with_faces else 0)
    nb = build_neighbours(x, z, 2.3 * h, inner=2.2 * h, nquery=nf, box=(L, L))
    pairs = build_pairs(nb.start, nb.idx, nb.ninner)
    owned = np.add.reduceat(pairs.owner.astype(np.int64), pairs.ioff[:-1])
    # rows of two full blocks and more, rows of a part block, rows that own no pair (without
    # boundary particles: with them, the last rows own their faces)
    assert owned.max() > 2 * PBLOCK and (with_faces or (owned == 0).any()), owned.max()
    m = x.size
    Q = np.stack(
        [1 + 0.01 * rng.normal(size=m), 0.1 * rng.normal(size=m), 0.1 * rng.normal(size=m)], 1
    )
    Lm = np.eye(2)[None] + 0.05 * rng.normal(size=(m, 2, 2))
    state = RSPHState(Q, 0.05 * rng.normal(size=(2, m)), rng.uniform(0.5, 1, m), Lm)
    recon_ = Recon(0.01 * rng.normal(size=(m, 3, 5)), rng.normal(size=(m, 3, 2)))
    par = RSPHParams(h, RECON_CODES[recon], LIMITER_CODES[limiter], DIVERGENCE_CODES[divergence])
    solver = HLLC() if physics == "hllc, viscous" else Rusanov(SPEED_CODES[speed])
    visc = Laminar(0.01) if physics == "hllc, viscous" else Inviscid()
    phys = RSPHPhysics(solver, LinearEOS(10.0, 1.0), visc, FaceStates())
    rows = nb.rows()
    if unwrapped:
        x = x.copy()
        x[::7] += L
        owner = np.repeat(np.arange(rows.start.size - 1), np.diff(rows.start))
        assert (np.abs(x[rows.idx] - x[owner]) >= 1.25 * L).any()  # the far branch is taken
    assert within_images(x, z, L, L) != unwrapped
    pts = points(x, z, np.full(m, dx * dx))
    faces = no_faces()
    if with_faces:
        fstart = face_offsets(rows)
        nface = np.diff(fstart)
        fluid_before = owned - nface  # the owned fluid partners before a row's faces
        assert nface.max() > 0 and (fluid_before[nface > 0] > PBLOCK).any()
        Qf = np.stack(
            [1 + 0.01 * rng.normal(size=fstart[-1]), *(0.1 * rng.normal(size=(2, fstart[-1])))], 1
        )
        faces = Faces(fstart, Qf)
    got = np.full((pairs.npairs, 4), np.nan)
    ref = np.full((pairs.npairs, 4), np.nan)
    stage = make_stage(pts, rows, pairs, state, recon_, faces)
    rsph_pair_terms(stage, par, phys, got)
    _scalar_pair_terms(stage, par, phys, ref)
    assert np.isfinite(ref).all() and np.abs(ref).max() > 0
    assert np.array_equal(got.view(np.int64), ref.view(np.int64))
