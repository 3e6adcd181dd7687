"""The pair passes of standard weakly compressible SPH (DualSPHysics; docs/spec.md 3.1).

    drho_a/dt = rho_a sum_b (m_b / rho_b) v_ab . grad_a W_ab
    dv_a/dt   = -sum_b m_b ((p_a + p_b) / (rho_a rho_b) + Pi_ab + T_ab) grad_a W_ab
                + (the viscous force) + (the body force)
    Pi_ab     = -alpha c0 mu_ab / rhobar_ab  if v_ab . r_ab < 0,
    mu_ab     = h v_ab . r_ab / (r_ab^2 + 0.01 h^2)
    T_ab      = f^4 (R_a + R_b), f = W(r) / W(h / 1.5),
                R = 0.01 p / rho^2 (p > 0), -0.2 p / rho^2 (p < 0)   (Monaghan 2000)
    and, with delta-SPH, drho_a/dt += 2 delta h c0 sum_b V_b (rho_ba - rho_ba^H) W'(r_ab) / r_ab
    over the fluid partners (:func:`density_diffusion`)

p from the equation of state, the viscous force (Morris et al. 1997) and the density diffusion
are values of :mod:`engine.numerics.physics` (:class:`SPHPhysics`), which select the compiled
code of each loop. Boundary particles enter as neighbours b with the state their boundary gives.

Two forms of the same rates: :func:`sph_rates` with :func:`density_diffusion` (the formulas as
written, the oracle) and :func:`sph_rates_fast` (the packed, vectorised form the scheme uses,
the diffusion in the same pass).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from ..kernel import dw_dr_over_r, dw_dr_over_r_of_q, w, w_of_q
from ..neighbours import EDGE2, pair_vector, pair_vector_near, within_images
from ..physics import NoDiffusion, diffuses, diffusion_constants, pressure, viscous
from ..simd import gather_cols8, wide_vectors

#: rho, vx, vz, m (n,) of all particles
SPHState = namedtuple("SPHState", "rho vx vz m")
#: drho, dvx, dvz, visc (nrow,) written
SPHRates = namedtuple("SPHRates", "drho dvx dvz visc")
#: the discretisation: h, the artificial viscosity's alpha and reference sound speed c0,
#: tensile (bool) Monaghan's correction
SPHParams = namedtuple("SPHParams", "h c0 alpha tensile")
#: the physics (values of engine.numerics.physics): eos, viscosity, the density diffusion
#: (:class:`~engine.numerics.physics.NoDiffusion` unless given)
SPHPhysics = namedtuple("SPHPhysics", "eos viscosity diffusion", defaults=(NoDiffusion(),))


@njit(cache=True, inline="always", error_model="numpy")
def _pair_terms(a, b, r_ab, state, par, eos, viscosity, k):
    """(v_ab . g_a, P_ab g_a with the viscous force, v_ab . r_ab / (r^2 + eta^2)) of one pair,
    g_a = grad_a W_ab; ``r_ab`` = (rx, rz, r^2) with r_ab = r_a - r_b, ``k`` = (W(h / 1.5),
    eta^2, R_a).

    P_ab = (p_a + p_b) / (rho_a rho_b) + Pi_ab + T_ab is symmetric in a and b.
    """
    rx, rz, r2 = r_ab
    wdp, eta2, Ra = k
    rho = state.rho
    vx = state.vx
    vz = state.vz
    h = par.h
    c0 = par.c0
    alpha = par.alpha
    r = math.sqrt(r2)
    f1 = dw_dr_over_r(r, h)
    gx = f1 * rx
    gz = f1 * rz
    vabx = vx[a] - vx[b]
    vabz = vz[a] - vz[b]
    vr = vabx * rx + vabz * rz
    pa = pressure(eos, rho[a])
    pb = pressure(eos, rho[b])
    prs = (pa + pb) / (rho[a] * rho[b])
    dot_rr2 = vr / (r2 + eta2)
    if vr < 0.0:
        mu = h * dot_rr2
        prs += -alpha * c0 * mu / (0.5 * (rho[a] + rho[b]))
    if par.tensile:
        Rb = (0.01 if pb > 0.0 else -0.2) * pb / (rho[b] * rho[b])
        fab = w(r, h) / wdp
        fab *= fab
        prs += fab * fab * (Ra + Rb)
    fx, fz = viscous(
        viscosity,
        (prs * gx, prs * gz),
        (rho[a], vx[a], vz[a]),
        (rho[b], vx[b], vz[b]),
        f1,  # k_ab = (r_ab . grad_a W_ab) / r_ab^2 = W'(r) / r
        1.0 / (rho[a] * rho[b]),
        (rx / r, rz / r),
    )
    return vabx * gx + vabz * gz, fx, fz, dot_rr2


def sph_rates(pts, state, rows, par, phys, out):
    """Standard SPH rates (module docstring) of the row particles: the full-list form.

    Every pair is visited from both of its rows, in slot order, with the formulas as written:
    the reference the vectorised form the scheme uses (:func:`sph_rates_fast`) is tested
    against.

    ``pts`` (:class:`~engine.numerics.containers.Points`: positions; volumes unused),
    ``state`` (:class:`SPHState`), ``rows`` (:class:`~engine.numerics.containers.Rows`),
    ``par`` (:class:`SPHParams`), ``phys`` (:class:`SPHPhysics`). Writes ``out``
    (:class:`SPHRates`): drho, dvx, dvz and visc[a] = max(0, max_b v_ab . r_ab / (r^2 + 0.01
    h^2)) for the time-step rule. Without the density diffusion, which
    :func:`density_diffusion` adds.
    """
    _sph_rates_pass(pts, state, rows, par, phys.eos, phys.viscosity, out)


@njit(cache=True, parallel=True, error_model="numpy")
def _sph_rates_pass(pts, state, rows, par, eos, viscosity, out):
    """:func:`sph_rates`; the physics as its values (Numba cannot compile a parallel loop in a
    function that takes a tuple of tuples)."""
    x = pts.r[0]
    z = pts.r[1]
    rho = state.rho
    m = state.m
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.L[0]
    Lz = rows.L[1]
    h = par.h
    tensile = par.tensile
    drho = out.drho
    dvx = out.dvx
    dvz = out.dvz
    visc = out.visc
    eta2 = 0.01 * h * h
    supp2 = 4.0 * h * h * EDGE2  # W vanishes at 2h: the margin only saves work
    wdp = w(h / 1.5, h)
    for a in prange(start.shape[0] - 1):
        pa = pressure(eos, rho[a])
        Ra = 0.0
        if tensile:
            Ra = (0.01 if pa > 0.0 else -0.2) * pa / (rho[a] * rho[a])
        ad = 0.0
        axx = 0.0
        azz = 0.0
        vm = 0.0
        for s in range(start[a], start[a] + ninner[a]):
            b = idx[s]
            dx, dz = pair_vector(x[a], z[a], x[b], z[b], Lx, Lz)
            rx = -dx  # r_ab = r_a - r_b
            rz = -dz
            r2 = rx * rx + rz * rz
            if r2 > supp2 or r2 == 0.0:
                continue  # outside the support (Verlet skin) or coincident
            u, fx, fz, dot_rr2 = _pair_terms(
                a, b, (rx, rz, r2), state, par, eos, viscosity, (wdp, eta2, Ra)
            )
            ad += m[b] / rho[b] * u
            vm = max(vm, dot_rr2)
            axx -= m[b] * fx
            azz -= m[b] * fz
        drho[a] = rho[a] * ad
        dvx[a] = axx
        dvz[a] = azz
        visc[a] = vm


#: columns a block of the fast form's work array (a longer row takes several blocks)
SBLOCK = 64
#: the packed particle table's columns (:func:`sph_pack`): 64 bytes a particle
T_X, T_Z, T_VX, T_VZ, T_RHO, T_M, T_P, T_IRHO = range(8)
#: the work array's rows: 0-7 the partners' packed rows (their positions, velocities, ...), then
#: the four terms of each pair and its density diffusion's
_S_OUT = 8
_S_ROWS = 13


@njit(cache=True, parallel=True, error_model="numpy")
def sph_pack(pts, state, eos, T):
    """T[k] = (x, z, vx, vz, rho, m, p, 1 / rho) of every particle k, p = p(rho) of the equation
    of state: the partner data of :func:`sph_rates_fast`, one 64-byte row a particle."""
    x = pts.r[0]
    z = pts.r[1]
    rho = state.rho
    vx = state.vx
    vz = state.vz
    m = state.m
    n = x.shape[0]
    if rho.shape[0] != n or vx.shape[0] != n or vz.shape[0] != n or m.shape[0] != n:
        raise ValueError("sph_pack: the state needs a row for every particle")
    if T.shape[0] != n or T.shape[1] != 8:
        raise ValueError("sph_pack: T must be (number of particles, 8)")
    for k in prange(n):
        T[k, T_X] = x[k]
        T[k, T_Z] = z[k]
        T[k, T_VX] = vx[k]
        T[k, T_VZ] = vz[k]
        T[k, T_RHO] = rho[k]
        T[k, T_M] = m[k]
        T[k, T_P] = pressure(eos, rho[k])
        T[k, T_IRHO] = 1.0 / rho[k]


@njit(cache=True, inline="always", error_model="numpy")
def _sph_block(W, n, ti, L, k, viscosity, near, dd, J, nf, gh):
    """Columns 0 .. n-1 of W (partner rows gathered, W's rows 0-7) -> their four terms, W's
    rows _S_OUT ..: V_b (v_ab . g_a), m_b P_ab g_a with the viscous force (two components) and
    v_ab . r_ab / (r^2 + eta^2); zeros outside the support or for a coincident partner. With a
    density diffusion ``dd`` a fifth, -V_b (rho_ba - gh . r_ba) W'(r) / r for a fluid partner
    (``J`` the partners' indices, fluid below ``nf``; ``gh`` the still water's density gradient,
    :func:`~engine.numerics.physics.diffusion_constants`), zero for a boundary one.

    Reads W alone and writes W's result rows; every branch is a select: LLVM vectorises the
    loop. ``ti`` is particle a's (x, z, vx, vz, rho, p, 1 / rho, R_a), ``L`` the periodic
    lengths, ``k`` the constants (h, 1 / h, c0, alpha, tensile, 1 / W(h / 1.5), eta^2, the
    squared support)."""
    B = SBLOCK
    xi, zi, vxi, vzi, rhoi, pa, ia, Ra = ti
    Lx, Lz = L
    h, hinv, c0, alpha, tensile, wdpinv, eta2, supp2 = k
    cvis = -2.0 * alpha * c0 * h
    for c in range(n):
        if near:  # a literal at each call: no image's far branch in the vector lanes
            dx, dz = pair_vector_near(xi, zi, W[T_X * B + c], W[T_Z * B + c], Lx, Lz)
        else:
            dx, dz = pair_vector(xi, zi, W[T_X * B + c], W[T_Z * B + c], Lx, Lz)
        rx = -dx  # r_ab = r_a - r_b
        rz = -dz
        r2 = rx * rx + rz * rz
        r = math.sqrt(r2)
        q = r * hinv
        f1 = dw_dr_over_r_of_q(q, h)
        gx = f1 * rx
        gz = f1 * rz
        vabx = vxi - W[T_VX * B + c]
        vabz = vzi - W[T_VZ * B + c]
        rhob = W[T_RHO * B + c]
        mb = W[T_M * B + c]
        pb = W[T_P * B + c]
        ib = W[T_IRHO * B + c]
        vr = vabx * rx + vabz * rz
        prs = (pa + pb) * (ia * ib)
        # Pi_ab = -alpha c0 h (v_ab . r_ab) / ((r^2 + eta^2) rhobar_ab): one division for Pi and
        # for the time-step rule's v_ab . r_ab / (r^2 + eta^2)
        tv = vr / ((r2 + eta2) * (rhoi + rhob))
        prs += cvis * tv if vr < 0.0 else 0.0
        if tensile:
            Rb = (0.01 if pb > 0.0 else -0.2) * pb * (ib * ib)
            fab = w_of_q(q, h) * wdpinv
            fab *= fab
            prs += fab * fab * (Ra + Rb)
        # m_b P_ab g_a, then the viscous force with m_b / (rho_a rho_b) its scale
        fx, fz = viscous(
            viscosity,
            (mb * prs * gx, mb * prs * gz),
            (rhoi, vxi, vzi),
            (rhob, W[T_VX * B + c], W[T_VZ * B + c]),
            f1,  # k_ab = W'(r) / r
            mb * (ia * ib),
            (rx / r, rz / r),
        )
        out = (r2 > supp2) | (r2 == 0.0)  # outside the support (Verlet skin) or coincident
        W[_S_OUT * B + c] = 0.0 if out else mb * ib * (vabx * gx + vabz * gz)
        W[(_S_OUT + 1) * B + c] = 0.0 if out else fx
        W[(_S_OUT + 2) * B + c] = 0.0 if out else fz
        W[(_S_OUT + 3) * B + c] = 0.0 if out else tv * (rhoi + rhob)
        if diffuses(dd):  # a constant of the compiled code: no such lines without diffusion
            # r_ba = r_b - r_a = (dx, dz); V_b = m_b / rho_b
            drh = rhob - rhoi - (gh[0] * dx + gh[1] * dz)
            skip = out | (J[c] >= nf)
            W[(_S_OUT + 4) * B + c] = 0.0 if skip else -(mb * ib) * drh * f1


@njit(cache=True, error_model="numpy", _nrt=False)
def _sph_rows(lo, hi, T, rows, nf, near, par, viscosity, dd, W, out):
    """:func:`sph_rates_fast` for rows lo .. hi-1 (W the chunk's work array, ``out`` the
    :class:`SPHRates`). Compiled without reference counting (it allocates nothing), so that the
    slices of ``idx`` and the inlined helpers add no calls to the loops."""
    B = SBLOCK
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.L[0]
    Lz = rows.L[1]
    drho = out.drho
    dvx = out.dvx
    dvz = out.dvz
    visc = out.visc
    h = par.h
    c0 = par.c0
    alpha = par.alpha
    tensile = par.tensile
    eta2 = 0.01 * h * h
    supp2 = 4.0 * h * h * EDGE2  # W vanishes at 2h: the margin only saves work
    wdpinv = 1.0 / w(h / 1.5, h)
    hinv = 1.0 / h
    ds, gh = diffusion_constants(dd)
    # no periodic direction: the block loop's copy without the minimum image, whose selects
    # LLVM otherwise computes in every lane (a division and a rounding a slot)
    open_box = Lx == 0.0 and Lz == 0.0
    for a in range(lo, hi):
        rhoi = T[a, T_RHO]
        pa = T[a, T_P]
        ia = T[a, T_IRHO]
        Ra = (0.01 if pa > 0.0 else -0.2) * pa * (ia * ia) if tensile else 0.0
        ti = (T[a, T_X], T[a, T_Z], T[a, T_VX], T[a, T_VZ], rhoi, pa, ia, Ra)
        ad = 0.0
        axx = 0.0
        azz = 0.0
        vm = 0.0
        dif = 0.0
        e = start[a] + ninner[a]
        for b0 in range(start[a], e, B):
            n = min(B, e - b0)
            gather_cols8(T, idx[b0:], n, W, 0, B, 8)
            # three copies of the block loop, each with constants LLVM folds: no periodic
            # direction (no image code), positions within 1.25 periods (the image's selects
            # alone), and the general image
            k = (h, hinv, c0, alpha, tensile, wdpinv, eta2, supp2)
            J = idx[b0:]
            if open_box:
                _sph_block(W, n, ti, (0.0, 0.0), k, viscosity, False, dd, J, nf, gh)
            elif near:
                _sph_block(W, n, ti, (Lx, Lz), k, viscosity, True, dd, J, nf, gh)
            else:
                _sph_block(W, n, ti, (Lx, Lz), k, viscosity, False, dd, J, nf, gh)
            for c in range(n):  # in slot order, as the reference
                ad += W[_S_OUT * B + c]
                axx -= W[(_S_OUT + 1) * B + c]
                azz -= W[(_S_OUT + 2) * B + c]
                vm = max(vm, W[(_S_OUT + 3) * B + c])
            if diffuses(dd):
                for c in range(n):
                    dif += W[(_S_OUT + 4) * B + c]
        drho[a] = rhoi * ad
        if diffuses(dd):
            drho[a] += ds * dif
        dvx[a] = axx
        dvz[a] = azz
        visc[a] = vm


def sph_rates_fast(T, rows, par, phys, out):
    """The rates of :func:`sph_rates`, with :func:`density_diffusion` added where ``phys`` has
    one (the same sums, every pair from both of its rows, in slot order), the form the scheme
    uses: each row's partners gathered from the packed table ``T``
    (:func:`sph_pack`) eight at a time, SBLOCK a block, their terms computed by a vectorised
    loop (:func:`_sph_block`, 512-bit vectors), then summed in slot order.

    It differs from :func:`sph_rates` in round-off alone: q = r (1 / h) for r / h; (p_a + p_b)
    (1 / rho_a)(1 / rho_b) for (p_a + p_b) / (rho_a rho_b); m_b (1 / rho_b) for m_b / rho_b;
    the viscosity's and the time-step rule's divisions by r^2 + eta^2 and by rhobar as one,
    tv = v_ab . r_ab / ((r^2 + eta^2)(rho_a + rho_b)), Pi_ab = -2 alpha c0 h tv; the tensile
    term's R_b = +-p_b (1 / rho_b)^2 and f = W(r) (1 / W(h / 1.5)). Every factor symmetric in
    a and b is computed by commutative operations alone, so the two rows of a pair compute the
    same P_ab and opposite gradients, and each row's sum does not depend on the threads. Tested
    against :func:`sph_rates` (tests/test_pairs.py, tests/test_schemes.py). Where every
    position lies within 1.25 periods of every other (:func:`within_images`, one pass a call)
    the pair vectors come from :func:`pair_vector_near`, the same numbers without the far
    branch's division in every lane.
    """
    _sph_fast_pass(T, rows, par, phys.viscosity, phys.diffusion, out)


@njit(cache=True, parallel=True, error_model="numpy")
def _sph_fast_pass(T, rows, par, viscosity, diffusion, out):
    """:func:`sph_rates_fast` in chunks of rows (:func:`_sph_rows`); the viscosity and the
    diffusion as values of their own (Numba cannot compile a parallel loop in a function that
    takes a tuple of tuples). The partners past the rows are the boundary particles, which the
    diffusion leaves out."""
    start = rows.start
    nrow = start.shape[0] - 1
    nchunk = max(1, min(nrow, 256))
    per = (nrow + nchunk - 1) // nchunk
    near = within_images(T[:, T_X], T[:, T_Z], rows.L[0], rows.L[1])
    for ch in prange(nchunk):
        wide_vectors()
        W = np.zeros(_S_ROWS * SBLOCK)
        lo = ch * per
        hi = min(nrow, (ch + 1) * per)
        _sph_rows(lo, hi, T, rows, nrow, near, par, viscosity, diffusion, W, out)


@njit(cache=True, parallel=True, error_model="numpy")
def density_diffusion(pts, rho, rows, nf, dd, drho):
    """drho_a/dt += delta h c0 2 sum_b V_b (rho_ba - rho_ba^H) (r_ab . grad_a W_ab) / |r_ab|^2
    over the fluid partners b (b < nf), in place, r_ab = r_a - r_b, rho_ba = rho_b - rho_a.

    The Laplacian of Brookshaw (1985) of the density, so delta h c0 nabla^2 rho: the diffusive
    term of Molteni and Colagrossi (2009), which damps the density noise of standard SPH. Its
    hydrostatic part rho_ba^H = rho0 g . (r_b - r_a) / c0^2 (the density difference of still
    water, linear equation of state) is taken out, as Fourtakas et al. (Comput. Fluids 190,
    2019) do, so that still water is not diffused out of balance. Boundary particles do not
    enter (their density is a construct of the wall: DualSPHysics' choice for its fluid-only
    diffusion). V_b = m_b / rho_b is the particle volume. ``dd`` a
    :class:`~engine.numerics.physics.DensityDiffusion`.

    The formula as written, pair by pair: the reference of the diffusion that
    :func:`sph_rates_fast` computes in its own pass (tests/test_pairs.py).
    """
    x = pts.r[0]
    z = pts.r[1]
    V = pts.V
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.L[0]
    Lz = rows.L[1]
    h = dd.h
    gx = dd.g[0]
    gz = dd.g[1]
    k = 2.0 * dd.delta * dd.h * dd.c0
    kh = dd.rho0 / (dd.c0 * dd.c0)
    supp2 = 4.0 * h * h * EDGE2
    for a in prange(start.shape[0] - 1):
        acc = 0.0
        for s in range(start[a], start[a] + ninner[a]):
            b = idx[s]
            if b >= nf:
                continue
            dx, dz = pair_vector(x[a], z[a], x[b], z[b], Lx, Lz)  # r_b - r_a
            r2 = dx * dx + dz * dz
            if r2 > supp2 or r2 == 0.0:
                continue
            # r_ab . grad_a W_ab / r^2 = W'(r) / r
            f = dw_dr_over_r(math.sqrt(r2), h)
            dr = rho[b] - rho[a] - kh * (gx * dx + gz * dz)
            acc -= V[b] * dr * f
        drho[a] += k * acc


@njit(cache=True, parallel=True, error_model="numpy")
def wall_viscosity(pts, state, rows, targets, nf, ghost, viscosity, par, av, out):
    """The fluid-wall pairs' viscous terms with the wall particles' extrapolated velocity
    (Adami et al. 2012: ``ghost`` = (vx, vz), (nb,) each) instead of the wall's own, which
    :func:`sph_rates_fast` used (the wall particles carry the wall's velocity in the continuity
    equation): the difference, added in place to ``out``'s dvx, dvz of the fluid particles.
    The viscous force always (a no-op for :class:`~engine.numerics.physics.Inviscid`); with
    ``av`` the artificial viscosity Pi_ab too (the ``wall_av = "extrapolated"`` option), and
    then ``out.visc``, the time-step rule's largest v_ab . r_ab / (r^2 + eta^2), takes the
    extrapolated velocity's where it is larger. ``state`` (:class:`SPHState`) the velocities
    the rates saw, ``par`` (:class:`SPHParams`) h, c0 and alpha; ``targets`` the rows that
    hold a boundary particle (the others have no work here; the scheme takes them from the
    transposed wall rows, :func:`engine.numerics.walls.wall_rows`).

    Pi_ab = -alpha c0 h (v_ab . r_ab) / ((r^2 + eta^2) rhobar_ab) where v_ab . r_ab < 0, as in
    the pair pass: with the wall's velocity (at rest) a particle sliding along the wall
    approaches the wall particles ahead of it, and their Pi_ab brakes it whatever the slip
    rule; with a free-slip wall's extrapolated velocity (the fluid's tangential velocity, its
    normal one mirrored) only the motion towards the wall is resisted.
    """
    x = pts.r[0]
    z = pts.r[1]
    rho = state.rho
    vx = state.vx
    vz = state.vz
    m = state.m
    gx_ = ghost[0]
    gz_ = ghost[1]
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.L[0]
    Lz = rows.L[1]
    h = par.h
    cav = -par.alpha * par.c0 * h
    eta2 = 0.01 * h * h
    supp2 = 4.0 * h * h * EDGE2
    dvx = out.dvx
    dvz = out.dvz
    visc = out.visc
    for k in prange(targets.shape[0]):
        a = targets[k]
        ax = 0.0
        az = 0.0
        vm = visc[a]
        qa = (rho[a], vx[a], vz[a])
        for s in range(start[a], start[a] + ninner[a]):
            b = idx[s]
            if b < nf:
                continue
            dx, dz = pair_vector(x[a], z[a], x[b], z[b], Lx, Lz)
            r2 = dx * dx + dz * dz
            if r2 > supp2 or r2 == 0.0:
                continue
            r = math.sqrt(r2)
            f1 = dw_dr_over_r(r, h)
            sc = m[b] / (rho[a] * rho[b])
            n = (dx / r, dz / r)
            gbx = gx_[b - nf]
            gbz = gz_[b - nf]
            w1 = viscous(viscosity, (0.0, 0.0), qa, (rho[b], gbx, gbz), f1, sc, n)
            w0 = viscous(viscosity, (0.0, 0.0), qa, (rho[b], vx[b], vz[b]), f1, sc, n)
            ax -= w1[0] - w0[0]
            az -= w1[1] - w0[1]
            if av:
                # r_ab = r_a - r_b = -(dx, dz)
                vr1 = -((vx[a] - gbx) * dx + (vz[a] - gbz) * dz) / (r2 + eta2)
                vr0 = -((vx[a] - vx[b]) * dx + (vz[a] - vz[b]) * dz) / (r2 + eta2)
                rbar = 0.5 * (rho[a] + rho[b])
                p1 = cav * vr1 / rbar if vr1 < 0.0 else 0.0
                p0 = cav * vr0 / rbar if vr0 < 0.0 else 0.0
                # -m_b Pi_ab grad_a W_ab, grad_a W_ab = W'(r) / r r_ab
                ax += m[b] * (p1 - p0) * f1 * dx
                az += m[b] * (p1 - p0) * f1 * dz
                vm = max(vm, vr1)
        dvx[a] += ax
        dvz[a] += az
        visc[a] = vm


__all__ = [
    "wall_viscosity",
    "density_diffusion",
    "SPHParams",
    "SPHPhysics",
    "SPHRates",
    "SPHState",
    "sph_pack",
    "sph_rates",
    "sph_rates_fast",
]
