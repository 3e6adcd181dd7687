"""WENO: sector membership, exactness on quadratics, and the lateral stencils at a jump."""

import math

import numpy as np
import pytest

import engine
from engine.driver import Simulation
from engine.numerics.containers import Points, Rows, WenoParams
from engine.numerics.neighbours import build_neighbours
from engine.numerics.weno import REUSE_NONE, sectors_py, weno_coefficients
from tests.conftest import perturbed_lattice


def brute_sectors(dx, dz):
    """Angle in [0, 2 pi), snapped to k pi/4 within 1e-9, half-open octants (paper eq. 12)."""
    out = []
    for a, b in zip(dx, dz, strict=True):
        t = math.atan2(b, a) % (2 * math.pi)
        k = round(t / (math.pi / 4))
        if abs(t - k * math.pi / 4) < 1e-9:
            t = k * math.pi / 4
        out.append(int(t // (math.pi / 4)) % 8 if abs(t - k * math.pi / 4) else k % 8)
    return np.array(out)


def test_sectors_match_brute_force_including_lattice_edges(rng):
    d = rng.normal(size=(2, 2000))
    # lattice pair vectors from differences of positions that are not exact in binary: the
    # axis and diagonal directions must land in the sector that starts there
    dx = 0.1
    g = np.arange(-8, 9)
    I, K = np.meshgrid(g, g)
    I, K = I.ravel(), K.ravel()
    keep = (I != 0) | (K != 0)
    I, K = I[keep], K[keep]
    xi, zi = 0.3, 0.7  # particle i off the origin: r_j - r_i carries round-off
    lx = (xi + I * dx) - xi
    lz = (zi + K * dx) - zi
    allx = np.concatenate([d[0], lx])
    allz = np.concatenate([d[1], lz])
    assert np.array_equal(sectors_py(allx, allz), brute_sectors(allx, allz))
    s = sectors_py(lx, lz)
    on = {
        (1, 0): 0,
        (1, 1): 1,
        (0, 1): 2,
        (-1, 1): 3,
        (-1, 0): 4,
        (-1, -1): 5,
        (0, -1): 6,
        (1, -1): 7,
    }
    for (a, b), sec in on.items():
        for m in (1, 3, 7):
            k = np.flatnonzero((I == a * m) & (K == b * m))[0]
            assert s[k] == sec, (a, b, m, s[k])
    # within 4h = 8 dx, sectors starting on an axis own its 8 nodes, those starting on a
    # diagonal own its 5 (5^2 + 5^2 <= 64): the counts alternate, differing by exactly 3
    within = I * I + K * K <= 64
    counts = np.bincount(s[within], minlength=8)
    assert np.all(counts[0::2] == counts[0]) and np.all(counts[1::2] == counts[0] - 3), counts


def _weno(x, z, V, Q, nb, h, L, lam_l=1.0, fit=0):
    n = x.size
    C = np.zeros((n, Q.shape[1], 5))
    fb = np.zeros(n, np.int8)
    nfail = weno_coefficients(
        Points(x, z, V),
        Q,
        Rows(nb.start, nb.idx, nb.ninner, L, L),
        WenoParams(h, fit, 0, 0, 1e5, lam_l, 1e-14, 4.0, True),
        (REUSE_NONE, np.zeros((1, 1, 1, 1)), np.zeros((1, 1))),
        C,
        fb,
        8,
    )
    return C, nfail


@pytest.mark.parametrize("fit", [0, 1], ids=["csph", "mls"])
def test_weno_reproduces_a_quadratic(rng, fit):
    # every candidate is exact on a quadratic, so any convex combination is too
    n, L = 24, 1.0
    x, z, dx = perturbed_lattice(n, L, 0.25, rng)
    h = 2 * dx
    nb = build_neighbours(x, z, 4 * h, inner=2 * h, box=(L, L))
    c = np.array([0.3, -0.2, 0.5, 0.7, -0.4])
    # centred so that the particles used (|r - 0.5| < 0.5 - 4h) never see the wrap
    X, Z = x - 0.5, z - 0.5
    Q = np.stack([1 + c[0] * X + c[1] * Z + c[2] * X**2 + c[3] * Z**2 + c[4] * X * Z] * 3, 1)
    C, nfail = _weno(x, z, np.full(x.size, dx * dx), Q, nb, h, L, fit=fit)
    assert nfail == 0
    inner = np.flatnonzero((np.abs(X) < 0.5 - 4 * h) & (np.abs(Z) < 0.5 - 4 * h))
    assert inner.size > 10
    for i in inner:
        xi, zi = X[i], Z[i]
        ex = np.array(
            [
                (c[0] + 2 * c[2] * xi + c[4] * zi) * h,
                (c[1] + 2 * c[3] * zi + c[4] * xi) * h,
                c[2] * h * h,
                c[3] * h * h,
                c[4] * h * h,
            ]
        )
        np.testing.assert_allclose(C[i, 1], ex, atol=1e-12)


def test_lateral_stencils_keep_values_within_the_data_at_a_jump(rng):
    # A step across a line at 30 degrees on a 20 % perturbed lattice. At each pair midpoint of
    # the kernel support, the WENO value stays inside the range of the data of i and its
    # neighbours; the central polynomial alone overshoots by a large fraction of the jump.
    n, L = 40, 1.0
    x, z, dx = perturbed_lattice(n, L, 0.2, rng)
    h = 2 * dx
    nb = build_neighbours(x, z, 4 * h, inner=2 * h, box=(L, L))
    a = math.radians(30.0)
    Q = np.where((x - 0.5) * math.cos(a) + (z - 0.5) * math.sin(a) > 0, 1.0, 0.0)[:, None].copy()
    V = np.full(x.size, dx * dx)

    def worst_overshoot(lam_l):
        C, _ = _weno(x, z, V, Q, nb, h, L, lam_l=lam_l)
        worst = 0.0
        for i in range(x.size):
            row = nb.idx[nb.start[i] : nb.start[i] + nb.ninner[i]]
            lo = min(Q[i, 0], Q[row, 0].min())
            hi = max(Q[i, 0], Q[row, 0].max())
            d = np.stack([x[row] - x[i], z[row] - z[i]])
            d -= L * np.floor(d / L + 0.5)
            hx, hz = d / (2 * h)
            v = Q[i, 0] + C[i, 0] @ np.stack([hx, hz, hx * hx, hz * hz, hx * hz])
            worst = max(worst, float(np.max(v - hi)), float(np.max(lo - v)))
        return worst

    assert worst_overshoot(1.0) < 1e-6  # measured ~1e-28: the smooth one-sided stencils win
    assert worst_overshoot(0.0) > 0.3  # measured 0.69: the central fit alone oscillates


def test_eulerian_matrix_reuse_gives_the_same_coefficients():
    # Eulerian runs keep each stencil's inverse (fixed particles): the coefficients must be
    # those of a fresh factorisation, to round-off, at every later stage
    case = engine.load_case({"problem": "vortex", "resolution": 12, "transport": "eulerian"})
    sim = Simulation.from_case(case)
    sim.step(1.0)  # stage 1 stores, stages 2-3 reuse
    sim.step(1.0)
    s = sim.scheme
    assert s._stored
    reused = s.C.copy()
    fresh = Simulation.from_case(case)
    none = fresh.scheme._cache
    fresh.scheme._weno_cache = lambda: none  # never store or reuse
    fresh.step(1.0)
    fresh.step(1.0)
    np.testing.assert_allclose(reused, fresh.scheme.C, rtol=1e-12, atol=1e-16)
    assert np.array_equal(s.particles.x, fresh.scheme.particles.x)
    assert s.fallbacks == fresh.scheme.fallbacks == 0
