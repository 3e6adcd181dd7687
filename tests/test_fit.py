"""Polynomial coefficients: exactness on quadratics, observed order, thread independence."""

import llvmlite.binding
import numba
import numpy as np
import pytest

import engine
from engine.numerics import weno
from engine.numerics.containers import FitParams, Rows, points, stencil_scale
from engine.numerics.fit import (
    FIT_CODES,
    FORM_CODES,
    WEIGHT_CODES,
    fit_neighbourhood,
    solve_gj,
    solve_gj5_py,
)
from engine.numerics.neighbours import build_neighbours
from engine.numerics.norms import orders
from engine.numerics.simd import (
    GJ8_INV,
    GJ8_RC,
    GJ8_ROWS,
    GJ8_X,
    LANES,
    WIDE_ATTRIBUTE,
    bucket8,
    gather_cols8,
    gather_row8,
    solve_gj5x8,
    wide_vectors,
)
from tests.conftest import perturbed_lattice

VARIANTS = [
    ("csph", "reduced", "kernel"),
    ("csph", "full", "kernel"),
    ("mls", "reduced", "kernel"),
    ("mls", "reduced", "uniform"),
]
A = np.array([0.7, 1.3, -0.6, 2.1, -1.7, 0.9])  # q(d) = a0 + a1 dx + a2 dz + a3 dx^2 + ...


def _fit(x, z, V, f, nb, h, L, variant, nc=5):
    fit, form, weight = variant
    n = x.size
    C = np.zeros((n, f.shape[1], nc))
    rc = np.zeros(n)
    fit_neighbourhood(
        points(x, z, V),
        f,
        Rows(nb.start, nb.idx, nb.ninner, np.array([L, L])),
        FitParams(h, FIT_CODES[fit], FORM_CODES[form], WEIGHT_CODES[weight]),
        C,
        rc,
    )
    return C, rc


@pytest.mark.parametrize("variant", VARIANTS, ids=["-".join(v) for v in VARIANTS])
def test_quadratic_reproduced_on_perturbed_periodic_lattice(rng, variant):
    # For particle i the data are f_j = q(r_ij) with r_ij the minimum-image pair vector, so the
    # check covers particles whose neighbours lie across the periodic boundary (corners too).
    n, L = 24, 2.0
    x, z, dx = perturbed_lattice(n, L, 0.3, rng, origin=-1.0)
    h = 2 * dx
    nb = build_neighbours(x, z, 2 * h, box=(L, L), origin=(-1.0, -1.0))
    V = np.full(x.size, dx * dx) * rng.uniform(0.8, 1.2, x.size)  # unequal volumes on purpose
    near_edge = np.flatnonzero((np.abs(x) > 1 - 2.5 * dx) | (np.abs(z) > 1 - 2.5 * dx))
    picks = list(near_edge[:: max(1, near_edge.size // 12)]) + [int(np.argmin(x * x + z * z))]
    expect = np.array([A[1] * h, A[2] * h, A[3] * h * h, A[4] * h * h, A[5] * h * h])
    for i in picks:
        dxj = x - x[i]
        dzj = z - z[i]
        dxj -= L * np.floor(dxj / L + 0.5)
        dzj -= L * np.floor(dzj / L + 0.5)
        f = A[0] + A[1] * dxj + A[2] * dzj + A[3] * dxj**2 + A[4] * dzj**2 + A[5] * dxj * dzj
        C, rc = _fit(x, z, V, f[:, None].copy(), nb, h, L, variant)
        assert rc[i] > 1e-6
        np.testing.assert_allclose(C[i, 0], expect, rtol=0, atol=1e-12 * np.abs(expect).max())


@pytest.mark.parametrize("layout", ["lattice", "perturbed"])
@pytest.mark.parametrize("fit", ["csph", "mls"])
def test_reconstruction_third_order(layout, fit):
    # A degree-2 fit evaluated ~0.14 dx from the particle: error O(dx^3). The band [2.7, 4.0]:
    # 2.7 allows the pre-asymptotic N = 20 (h = 0.2 against a wavelength of 2), 4.0 catches a
    # superconvergence that would hide a wrong error measure.
    ns = [20, 40, 80]
    errs = [
        engine.run(
            engine.load_case({"problem": "reconstruction", "n": n, "fit": fit, "layout": layout})
        ).summary["l2"]
        for n in ns
    ]
    p = orders(errs, [2.0 / n for n in ns])[1:]
    table = ", ".join(f"N={n}: {e:.3e}" for n, e in zip(ns, errs, strict=True))
    assert all(2.7 <= q <= 4.0 for q in p), f"{fit}/{layout} orders {p} from {table}"


@pytest.mark.parametrize("variant", VARIANTS[::2], ids=["csph", "mls"])
def test_one_and_two_threads_identical(rng, variant):
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 Numba threads")
    n, L = 30, 2.0
    x, z, dx = perturbed_lattice(n, L, 0.1, rng, origin=-1.0)
    h = 2 * dx
    nb = build_neighbours(x, z, 2 * h, box=(L, L), origin=(-1.0, -1.0))
    f = np.stack([np.sin(np.pi * x) * np.sin(np.pi * z), np.cos(x)], axis=1)
    V = np.full(x.size, dx * dx)
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        C1, r1 = _fit(x, z, V, f, nb, h, L, variant)
        numba.set_num_threads(2)
        C2, r2 = _fit(x, z, V, f, nb, h, L, variant)
    finally:
        numba.set_num_threads(old)
    assert np.array_equal(C1, C2) and np.array_equal(r1, r2)


@pytest.mark.parametrize("variant", VARIANTS, ids=["-".join(v) for v in VARIANTS])
def test_cubic_reproduced_by_degree_3_on_perturbed_periodic_lattice(rng, variant):
    # degree 3 (nine unknowns: the third kernel derivatives as corrected-SPH test functions):
    # an arbitrary cubic, exactly, with unequal volumes and neighbours across the boundary
    n, L = 30, 2.0
    x, z, dx = perturbed_lattice(n, L, 0.3, rng, origin=-1.0)
    sc = stencil_scale(9)
    h = 2 * dx * sc
    nb = build_neighbours(x, z, 2 * h, box=(L, L), origin=(-1.0, -1.0))
    V = np.full(x.size, dx * dx) * rng.uniform(0.8, 1.2, x.size)
    a = rng.uniform(-1, 1, 10)  # 1, x, z, x^2, z^2, xz, x^3, z^3, x^2 z, x z^2
    near_edge = np.flatnonzero((np.abs(x) > 1 - 2.5 * dx) | (np.abs(z) > 1 - 2.5 * dx))
    picks = list(near_edge[:: max(1, near_edge.size // 8)]) + [int(np.argmin(x * x + z * z))]
    powers = [h, h, h**2, h**2, h**2, h**3, h**3, h**3, h**3]
    expect = np.array([a[k + 1] * powers[k] for k in range(9)])
    for i in picks:
        dxj = x - x[i]
        dzj = z - z[i]
        dxj -= L * np.floor(dxj / L + 0.5)
        dzj -= L * np.floor(dzj / L + 0.5)
        mon = [dxj, dzj, dxj**2, dzj**2, dxj * dzj, dxj**3, dzj**3, dxj**2 * dzj, dxj * dzj**2]
        f = a[0] + sum(a[k + 1] * mon[k] for k in range(9))
        C, rc = _fit(x, z, V, f[:, None].copy(), nb, h, L, variant, nc=9)
        assert rc[i] > 1e-9
        np.testing.assert_allclose(C[i, 0], expect, rtol=0, atol=1e-11 * np.abs(expect).max())


@pytest.mark.parametrize("degree", [1, 3])
@pytest.mark.parametrize("layout", ["lattice", "perturbed"])
def test_reconstruction_order_follows_the_degree(degree, layout):
    # measured N 20 -> 40 -> 80: degree 1 2.53, 2.24 (lattice) and 2.32, 2.14 (perturbed), the
    # linear fit's O(dx^2) approached from above; degree 3 4.72, 4.57 and 4.61, 4.48, O(dx^4)
    # from above. Bands: [1.8, 2.8] and [3.8, 5.0] around degree + 1, wide enough for the
    # pre-asymptotic N = 20 and narrow enough to tell the degrees apart.
    ns = [20, 40, 80]
    errs = [
        engine.run(
            engine.load_case(
                {"problem": "reconstruction", "n": n, "layout": layout, "degree": degree}
            )
        ).summary["l2"]
        for n in ns
    ]
    p = orders(errs, [2.0 / n for n in ns])[1:]
    lo, hi = (1.8, 2.8) if degree == 1 else (3.8, 5.0)
    assert all(lo <= q <= hi for q in p), (degree, layout, p, errs)


@numba.njit(cache=True)
def _generic(A, b):
    inv = np.empty((5, 5))
    x = np.empty((5, 3))
    rc = solve_gj(A.copy(), b.copy(), 5, 3, inv, x)
    return rc, inv, x


def test_specialised_5x5_solver_is_bit_identical_to_the_generic_one(rng):
    """solve_gj5 against solve_gj: random systems, systems that need row exchanges at every
    step, lattice-like ones with exact zeros, badly conditioned, singular and zero ones."""
    cases = [rng.normal(size=(5, 5)) for _ in range(300)]
    cases += [np.flipud(np.diag(rng.uniform(1, 2, 5))) + 1e-3 * rng.normal(size=(5, 5))]
    cases += [np.triu(rng.normal(size=(5, 5)))[::-1] for _ in range(20)]  # pivot every step
    lat = np.diag([2.0, 2.0, 3.0, 3.0, 1.0])
    lat[2, 3] = lat[3, 2] = 0.5
    cases += [lat, lat * 1e-30, lat * 1e30]
    u = np.linalg.qr(rng.normal(size=(5, 5)))[0]
    cases += [u @ np.diag([1, 1, 1, 1, 10.0**-k]) @ u.T for k in (6, 11, 13, 15, 17)]
    sing = rng.normal(size=(5, 5))
    sing[4] = sing[0] + sing[1]
    cases += [sing, np.zeros((5, 5)), np.eye(5)]
    seen = {"pivoted": 0, "failed": 0, "rejected": 0}
    for A in cases:
        b = rng.normal(size=(5, 3))
        rc, inv, x = _generic(A, b)
        acc = np.zeros(40)
        for k in range(5):
            acc[8 * k : 8 * k + 5] = A[k]
            acc[8 * k + 5 : 8 * k + 8] = b[k]
        inv5 = np.empty(25)
        x5 = np.empty((5, 3))
        rc5 = solve_gj5_py(acc, inv5, x5)
        assert rc5 == rc or (np.isnan(rc) and np.isnan(rc5))
        if rc > 0.0:
            assert np.array_equal(inv5.reshape(5, 5), inv)
            assert np.array_equal(x5, x)
        else:
            seen["failed"] += 1
        seen["rejected"] += int(rc < 1e-12)
        seen["pivoted"] += int(np.argmax(np.abs(A[:, 0])) != 0)
    # the zero matrix fails outright; the singular and the worst conditioned ones are rejected
    # by the WENO's condition bound (1e-12) with the same rcond
    assert seen["failed"] >= 1 and seen["rejected"] >= 3 and seen["pivoted"] > 100, seen


@numba.njit(cache=True)
def _gj8(acc, base, out):
    solve_gj5x8(acc, base, out)


def test_eight_lane_solver_is_bit_identical_to_the_5x5_one(rng):
    """simd.solve_gj5x8 (eight systems, one a vector lane) against solve_gj5 lane by lane, on
    systems like those above mixed at random into groups of eight: each lane pivots, fails or
    is rejected on its own and gets solve_gj5's inverse, solution and rcond bit for bit."""
    cases = [rng.normal(size=(5, 5)) for _ in range(150)]
    cases += [np.triu(rng.normal(size=(5, 5)))[::-1] for _ in range(20)]  # pivot every step
    lat = np.diag([2.0, 2.0, 3.0, 3.0, 1.0])
    lat[2, 3] = lat[3, 2] = 0.5
    cases += [lat, lat * 1e-30, lat * 1e30, -lat]
    u = np.linalg.qr(rng.normal(size=(5, 5)))[0]
    cases += [u @ np.diag([1, 1, 1, 1, 10.0**-k]) @ u.T for k in (6, 11, 13, 15, 17)]
    sing = rng.normal(size=(5, 5))
    sing[4] = sing[0] + sing[1]
    cases += [sing, np.zeros((5, 5)), np.eye(5), np.zeros((5, 5)), np.zeros((5, 5))]
    order = rng.permutation(len(cases))
    compared = failed = 0
    for g in range(0, len(order) - LANES + 1, LANES):
        acc = np.zeros(40 + 40 * LANES)  # an offset, as the fast path's lateral stencils have
        ref = []
        for t, c in enumerate(order[g : g + LANES]):
            sys_ = np.zeros(40)
            for k in range(5):
                sys_[8 * k : 8 * k + 5] = cases[c][k]
                sys_[8 * k + 5 : 8 * k + 8] = rng.normal(size=3)
            acc[40 + 40 * t : 80 + 40 * t] = sys_
            inv5 = np.empty(25)
            x5 = np.empty((5, 3))
            ref.append((solve_gj5_py(sys_, inv5, x5), inv5, x5))
        before = acc.copy()
        out = np.full(GJ8_ROWS * LANES, np.nan)
        _gj8(acc, 40, out)
        assert np.array_equal(acc, before)
        for t, (rc, inv5, x5) in enumerate(ref):
            rc8 = out[GJ8_RC * LANES + t]
            assert rc8 == rc or (np.isnan(rc) and np.isnan(rc8)), (rc8, rc)
            if rc > 0.0:
                inv8 = out[GJ8_INV * LANES + t : (GJ8_INV + 25) * LANES : LANES]
                x8 = out[GJ8_X * LANES + t : (GJ8_X + 15) * LANES : LANES].reshape(5, 3)
                assert np.array_equal(inv8.view(np.int64), inv5.view(np.int64))
                assert np.array_equal(x8.view(np.int64), x5.view(np.int64))
                compared += 1
            else:
                failed += 1
    assert compared > 150 and failed >= 3, (compared, failed)


@numba.njit(cache=True)
def _bucket8(sec, n, lst, stride, cnt):
    bucket8(sec, n, lst, stride, cnt)


@numba.njit(cache=True)
def _bucket_scalar(sec, n, lst, stride, cnt):
    weno._bucket_lateral(sec, n, lst, stride, cnt)


@pytest.mark.parametrize("form", ["vector", "scalar"])
def test_compress_bucketing_gives_the_scalar_loops_lists(rng, form):
    """simd.bucket8 (eight members a step: AVX-512's vector compress, or AVX2's permutes from a
    table, whichever this CPU has) and the scalar fallback for CPUs with neither give, for
    sectors 1..8, the lists and counts of the loop ``lst[s stride + cnt[s]] = m; cnt[s] += 1``,
    entry for entry, for every remainder of n modulo 8; they ignore sectors outside 1..8 and
    everything from n on, and write nothing beyond each list's eight entries of slack."""
    if form == "vector" and not weno.VECTOR_BUCKET:
        pytest.skip("no vector form of bucket8 on this CPU (neither AVX-512 nor AVX2)")
    bucket = _bucket8 if form == "vector" else _bucket_scalar
    sentinel = -12345
    cases = 0
    for n in (0, 1, 5, 7, 8, 9, 15, 16, 17, 63, 64, 65, 212, 213):
        maxrow = n + 5  # the sector array is longer than n: entries from n on must be ignored
        stride = maxrow + 8
        if n > 100:
            # rows like the WENO's: long runs of one sector (cell order), and the rest
            sec = np.repeat(rng.integers(1, 9, maxrow // 10 + 1), 10)[:maxrow]
        else:
            sec = rng.integers(-1, 11, maxrow)
        sec = sec.astype(np.int64)
        lst = np.full(9 * stride, sentinel, np.int64)
        cnt = np.full(10, sentinel, np.int64)
        bucket(sec, n, lst, stride, cnt)
        for s in range(1, 9):
            want = np.flatnonzero(sec[:n] == s)
            assert cnt[s] == want.size, (n, s)
            got = lst[s * stride : s * stride + want.size]
            assert np.array_equal(got, want), (n, s)
            # the slack (8 entries) may hold scratch; past it nothing was written
            assert (lst[s * stride + want.size + 8 : (s + 1) * stride] == sentinel).all()
        assert cnt[0] == sentinel and cnt[9] == sentinel
        assert (lst[:stride] == sentinel).all()  # list 0 (the central one) is not touched
        cases += int(n > 0 and n % 8 != 0)
    assert cases >= 8


@numba.njit(cache=True)
def _gather_row8(P, idx, row0, n, D, xi, zi, q0, q1, q2):
    gather_row8(P, idx, row0, n, D, xi, zi, q0, q1, q2)


def test_vector_row_gather_gives_the_scalar_loops_bits(rng):
    """simd.gather_row8 (eight 64-byte rows loaded and transposed in registers) gives the
    differences, the squared distance and the volume of the scalar loop bit for bit, for every
    remainder of n modulo 8, from any place in the index; it writes nothing past the last
    block of eight columns (scratch from n to there when D has the room, nothing past n in a D
    of exactly n columns, whose last block is masked), and the two padding columns of the
    packed table (NaN here) reach nothing."""
    npt = 300
    P = np.full((npt, 8), np.nan)
    P[:, :6] = rng.normal(size=(npt, 6)) * [3.0, 3.0, 1e-3, 1.0, 0.1, 0.1]
    idx = rng.integers(0, npt, 400).astype(np.int32)
    xi, zi, q0, q1, q2 = rng.normal(size=5)
    for n in (0, 1, 3, 7, 8, 9, 16, 31, 212):
        row0 = int(rng.integers(0, 400 - n + 1))
        D = np.full((7, n + 9), -7.0)
        _gather_row8(P, idx, row0, n, D, xi, zi, q0, q1, q2)
        j = idx[row0 : row0 + n]
        dx = P[j, 0] - xi
        dz = P[j, 1] - zi
        want = [dx, dz, dx * dx + dz * dz, P[j, 2], P[j, 3] - q0, P[j, 4] - q1, P[j, 5] - q2]
        for k in range(7):
            assert np.array_equal(D[k, :n].view(np.int64), want[k].view(np.int64)), (n, k)
        assert (D[:, -(-n // 8) * 8 :] == -7.0).all(), n
        # no room past n: a D of exactly n columns in a longer buffer, the rest untouched
        buf = np.full(7 * n + 16, -7.0)
        D = buf[: 7 * n].reshape(7, n)
        _gather_row8(P, idx, row0, n, D, xi, zi, q0, q1, q2)
        for k in range(7):
            assert np.array_equal(D[k].view(np.int64), want[k].view(np.int64)), (n, k)
        assert (buf[7 * n :] == -7.0).all(), n
    # the periodic caller's form: the origin 0.0 leaves the positions exactly as stored
    D = np.empty((7, 20))
    _gather_row8(P, idx, 5, 20, D, 0.0, 0.0, q0, q1, q2)
    assert np.array_equal(D[0].view(np.int64), P[idx[5:25], 0].view(np.int64))


@numba.njit(cache=True)
def _cols15(C, J, n, W, w0, B):
    gather_cols8(C, J, n, W, w0, B, 15)


@numba.njit(cache=True)
def _cols6(G, J, n, W, w0, B):
    gather_cols8(G, J, n, W, w0, B, 6)


@numba.njit(cache=True)
def _cols8(T, J, n, W, w0, B):
    gather_cols8(T, J, n, W, w0, B, 8)


def test_vector_column_gather_copies_each_partners_numbers(rng):
    """simd.gather_cols8 (eight particles' 15 WENO coefficients, 6 MUSCL gradients or 8-number
    packed rows loaded as vectors and transposed) puts particle J[c]'s numbers in column c of
    the work array's rows, for every remainder of n modulo 8, the last particle of the array
    among them (its 6 gradients are read under a mask, nothing past the array), with int64 and
    int32 particle numbers; no other row is written and nothing past a row's last block of
    eight columns (nothing past n where the row has no room: B = n), whatever J holds past
    n."""
    npt = 90
    C = rng.normal(size=(npt, 3, 5))
    G = rng.normal(size=(npt, 3, 2))
    T = rng.normal(size=(npt, 8))
    w0 = 12
    for n, B in (
        (0, 64),
        (1, 64),
        (6, 64),
        (8, 64),
        (9, 64),
        (15, 64),
        (63, 64),
        (64, 64),
        (13, 13),
        (7, 7),
    ):
        J = rng.integers(0, npt, max(B, 8)).astype(np.int64)
        J[n:] = 10**9  # stale entries past n must not be read as particle numbers
        J[: min(n, 2)] = npt - 1
        cases = ((C, 15, _cols15, J), (G, 6, _cols6, J), (T, 8, _cols8, J.astype(np.int32)))
        for arr, k, f, Jk in cases:
            W = np.full(35 * B, -3.0)
            f(arr, Jk, n, W, w0, B)
            flat = arr.reshape(npt, k)
            for r in range(k):
                got = W[(w0 + r) * B : (w0 + r) * B + n]
                assert np.array_equal(got.view(np.int64), flat[J[:n], r].view(np.int64)), (n, r)
            block = W.reshape(35, B)
            assert (block[w0 : w0 + k, -(-n // 8) * 8 :] == -3.0).all(), n
            assert (block[:w0] == -3.0).all() and (block[w0 + k :] == -3.0).all(), n


@numba.njit(error_model="numpy")
def _loop_wide(a, b, out):
    wide_vectors()
    for k in range(a.size):
        out[k] = (a[k] * b[k] + a[k]) / (1.0 + b[k] * b[k])


@numba.njit(error_model="numpy")
def _loop_plain(a, b, out):
    for k in range(a.size):
        out[k] = (a[k] * b[k] + a[k]) / (1.0 + b[k] * b[k])


def test_wide_vectors_marks_the_function_and_keeps_every_bit(rng):
    """simd.wide_vectors sets LLVM's prefer-vector-width=512 on the function that calls it, and
    only there; the loop's results are the same bits as without it (every lane does the scalar
    operations). On an AVX-512 host the vectorised loop then uses 512-bit registers."""
    a = rng.normal(size=1003)
    b = rng.normal(size=1003)
    o1 = np.empty_like(a)
    o2 = np.empty_like(a)
    _loop_wide(a, b, o1)
    _loop_plain(a, b, o2)
    assert np.array_equal(o1, o2)
    assert np.array_equal(o1, (a * b + a) / (1.0 + b * b))
    (ir_wide,) = _loop_wide.inspect_llvm().values()
    (ir_plain,) = _loop_plain.inspect_llvm().values()
    assert WIDE_ATTRIBUTE in ir_wide and WIDE_ATTRIBUTE not in ir_plain
    if "+avx512f" in llvmlite.binding.get_host_cpu_features().flatten():
        (asm,) = _loop_wide.inspect_asm().values()
        assert "zmm" in asm
