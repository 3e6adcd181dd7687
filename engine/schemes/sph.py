"""Standard weakly compressible SPH with artificial viscosity (DualSPHysics; docs/spec.md 3.1).

    drho_a/dt = rho_a sum_b (m_b / rho_b) v_ab . grad_a W_ab
    dv_a/dt   = -sum_b m_b ((p_a + p_b) / (rho_a rho_b) + Pi_ab + T_ab) grad_a W_ab
    Pi_ab     = -alpha c0 mu_ab / rhobar_ab  if v_ab . r_ab < 0,
    mu_ab     = h v_ab . r_ab / (r_ab^2 + 0.01 h^2)
    T_ab      = f^4 (R_a + R_b), f = W(r) / W(h / 1.5),
                R = 0.01 p / rho^2 (p > 0), -0.2 p / rho^2 (p < 0)   (Monaghan 2000)

Masses are fixed (m = rho V at t = 0); particles move with their velocity (v0 = v); boundary
particles enter as neighbours b with the state their boundary gives. The corrector of the
symplectic scheme updates the density as rho^{n+1} = rho^n (2 - e) / (2 + e),
e = -dt (drho/dt)^{n+1/2} / rho^{n+1/2} (docs/spec.md 6).
"""

from __future__ import annotations

import math
import time
from collections import namedtuple

import numpy as np
from numba import njit, prange

from ..numerics.containers import SPHParams
from ..numerics.kernel import dw_dr_over_r, dw_dr_over_r_of_q, w, w_of_q
from ..numerics.neighbours import EDGE2, pair_vector, pair_vector_near, within_images
from ..numerics.simd import gather_cols8, wide_vectors
from .base import Scheme

#: rho, vx, vz, m (n,) of all particles
SPHState = namedtuple("SPHState", "rho vx vz m")
#: drho, dvx, dvz, visc (nrow,) written
SPHRates = namedtuple("SPHRates", "drho dvx dvz visc")


@njit(cache=True, inline="always", error_model="numpy")
def _pair_terms(a, b, rx, rz, r2, rho, vx, vz, h, c0, rho0, alpha, tensile, wdp, eta2, Ra):
    """(v_ab . g_a, P_ab g_a, v_ab . r_ab / (r^2 + eta^2)) of one pair, g_a = grad_a W_ab.

    P_ab = (p_a + p_b) / (rho_a rho_b) + Pi_ab + T_ab is symmetric in a and b.
    """
    r = math.sqrt(r2)
    f1 = dw_dr_over_r(r, h)
    gx = f1 * rx
    gz = f1 * rz
    vabx = vx[a] - vx[b]
    vabz = vz[a] - vz[b]
    vr = vabx * rx + vabz * rz
    pa = c0 * c0 * (rho[a] - rho0)
    pb = c0 * c0 * (rho[b] - rho0)
    prs = (pa + pb) / (rho[a] * rho[b])
    dot_rr2 = vr / (r2 + eta2)
    if vr < 0.0:
        mu = h * dot_rr2
        prs += -alpha * c0 * mu / (0.5 * (rho[a] + rho[b]))
    if tensile:
        Rb = (0.01 if pb > 0.0 else -0.2) * pb / (rho[b] * rho[b])
        fab = w(r, h) / wdp
        fab *= fab
        prs += fab * fab * (Ra + Rb)
    return vabx * gx + vabz * gz, prs * gx, prs * gz, dot_rr2


@njit(cache=True, parallel=True, error_model="numpy")
def sph_rates(pts, state, rows, par, out):
    """Standard SPH rates (module docstring) of the row particles: the full-list form.

    Every pair is visited from both of its rows, in slot order, with the formulas as written:
    the reference the vectorised form the scheme uses (:func:`sph_rates_fast`) is tested
    against.

    ``pts`` (:class:`~engine.numerics.containers.Points`: positions; volumes unused),
    ``state`` (:class:`SPHState`), ``rows`` (:class:`~engine.numerics.containers.Rows`),
    ``par`` (:class:`~engine.numerics.containers.SPHParams`). Writes ``out``
    (:class:`SPHRates`): drho, dvx, dvz and visc[a] = max(0, max_b v_ab . r_ab / (r^2 + 0.01
    h^2)) for the time-step rule.
    """
    x = pts.x
    z = pts.z
    rho = state.rho
    vx = state.vx
    vz = state.vz
    m = state.m
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.Lx
    Lz = rows.Lz
    h = par.h
    c0 = par.c0
    rho0 = par.rho0
    alpha = par.alpha
    tensile = par.tensile
    drho = out.drho
    dvx = out.dvx
    dvz = out.dvz
    visc = out.visc
    eta2 = 0.01 * h * h
    supp2 = 4.0 * h * h * EDGE2  # W vanishes at 2h: the margin only saves work
    wdp = w(h / 1.5, h)
    for a in prange(start.shape[0] - 1):
        pa = c0 * c0 * (rho[a] - rho0)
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
                a, b, rx, rz, r2, rho, vx, vz, h, c0, rho0, alpha, tensile, wdp, eta2, Ra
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
#: the four terms of each pair
_S_OUT = 8
_S_ROWS = 12


@njit(cache=True, parallel=True, error_model="numpy")
def sph_pack(x, z, state, c0, rho0, T):
    """T[k] = (x, z, vx, vz, rho, m, p, 1 / rho) of every particle k, p = c0^2 (rho - rho0): the
    partner data of :func:`sph_rates_fast`, one 64-byte row a particle."""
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
        T[k, T_P] = c0 * c0 * (rho[k] - rho0)
        T[k, T_IRHO] = 1.0 / rho[k]


@njit(cache=True, inline="always", error_model="numpy")
def _sph_block(W, n, ti, Lx, Lz, h, hinv, c0, alpha, tensile, wdpinv, eta2, supp2, near):
    """Columns 0 .. n-1 of W (partner rows gathered, W's rows 0-7) -> their four terms, W's
    rows _S_OUT ..: V_b (v_ab . g_a), m_b P_ab g_a (two components) and
    v_ab . r_ab / (r^2 + eta^2); zeros outside the support or for a coincident partner.

    Reads W alone and writes W's result rows; every branch is a select: LLVM vectorises the
    loop. ``ti`` is particle a's (x, z, vx, vz, rho, p, 1 / rho, R_a)."""
    B = SBLOCK
    xi, zi, vxi, vzi, rhoi, pa, ia, Ra = ti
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
        out = (r2 > supp2) | (r2 == 0.0)  # outside the support (Verlet skin) or coincident
        W[_S_OUT * B + c] = 0.0 if out else mb * ib * (vabx * gx + vabz * gz)
        W[(_S_OUT + 1) * B + c] = 0.0 if out else mb * prs * gx
        W[(_S_OUT + 2) * B + c] = 0.0 if out else mb * prs * gz
        W[(_S_OUT + 3) * B + c] = 0.0 if out else tv * (rhoi + rhob)


@njit(cache=True, error_model="numpy", _nrt=False)
def _sph_rows(lo, hi, T, start, idx, ninner, Lx, Lz, near, par, W, drho, dvx, dvz, visc):
    """:func:`sph_rates_fast` for rows lo .. hi-1 (W the chunk's work array). Compiled without
    reference counting (it allocates nothing), so that the slices of ``idx`` and the inlined
    helpers add no calls to the loops."""
    B = SBLOCK
    h = par.h
    c0 = par.c0
    alpha = par.alpha
    tensile = par.tensile
    eta2 = 0.01 * h * h
    supp2 = 4.0 * h * h * EDGE2  # W vanishes at 2h: the margin only saves work
    wdpinv = 1.0 / w(h / 1.5, h)
    hinv = 1.0 / h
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
        e = start[a] + ninner[a]
        for b0 in range(start[a], e, B):
            n = min(B, e - b0)
            gather_cols8(T, idx[b0:], n, W, 0, B, 8)
            # three copies of the block loop, each with constants LLVM folds: no periodic
            # direction (no image code), positions within 1.25 periods (the image's selects
            # alone), and the general image
            if open_box:
                _sph_block(
                    W, n, ti, 0.0, 0.0, h, hinv, c0, alpha, tensile, wdpinv, eta2, supp2, False
                )
            elif near:
                _sph_block(W, n, ti, Lx, Lz, h, hinv, c0, alpha, tensile, wdpinv, eta2, supp2, True)
            else:
                _sph_block(
                    W, n, ti, Lx, Lz, h, hinv, c0, alpha, tensile, wdpinv, eta2, supp2, False
                )
            for c in range(n):  # in slot order, as the reference
                ad += W[_S_OUT * B + c]
                axx -= W[(_S_OUT + 1) * B + c]
                azz -= W[(_S_OUT + 2) * B + c]
                vm = max(vm, W[(_S_OUT + 3) * B + c])
        drho[a] = rhoi * ad
        dvx[a] = axx
        dvz[a] = azz
        visc[a] = vm


@njit(cache=True, parallel=True, error_model="numpy")
def sph_rates_fast(T, rows, par, out):
    """The rates of :func:`sph_rates` (the same sums, every pair from both of its rows, in slot
    order), the form the scheme uses: each row's partners gathered from the packed table ``T``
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
    start = rows.start
    nrow = start.shape[0] - 1
    nchunk = max(1, min(nrow, 256))
    per = (nrow + nchunk - 1) // nchunk
    near = within_images(T[:, T_X], T[:, T_Z], rows.Lx, rows.Lz)
    for ch in prange(nchunk):
        wide_vectors()
        W = np.zeros(_S_ROWS * SBLOCK)
        _sph_rows(
            ch * per,
            min(nrow, (ch + 1) * per),
            T,
            start,
            rows.idx,
            rows.ninner,
            rows.Lx,
            rows.Lz,
            near,
            par,
            W,
            out.drho,
            out.dvx,
            out.dvz,
            out.visc,
        )


@njit(cache=True, error_model="numpy")
def sph_limits(vx, vz, dvx, dvz, visc, f):
    """max |dv/dt|, max |v| and max(0, max visc) over the fluid."""
    a2 = 0.0
    v2 = 0.0
    vm = 0.0
    for k in range(f):
        a2 = max(a2, dvx[k] * dvx[k] + dvz[k] * dvz[k])
        v2 = max(v2, vx[k] * vx[k] + vz[k] * vz[k])
        vm = max(vm, visc[k])
    return math.sqrt(a2), math.sqrt(v2), vm


@njit(cache=True, error_model="numpy")
def sph_bad(rho, vx, vz, x, z, f, vlim):
    """True for a non-finite state, rho <= 0 or |v| > vlim anywhere in the fluid."""
    for k in range(f):
        if not (
            math.isfinite(rho[k])
            and math.isfinite(vx[k])
            and math.isfinite(vz[k])
            and math.isfinite(x[k])
            and math.isfinite(z[k])
        ):
            return True
        if rho[k] <= 0.0 or vx[k] * vx[k] + vz[k] * vz[k] > vlim * vlim:
            return True
    return False


@njit(cache=True, error_model="numpy")
def sph_density(rho, rho_n, drho, dt, f):
    """rho^{n+1} = rho^n (2 - e) / (2 + e), e = -dt drho^{n+1/2} / rho^{n+1/2} (in place)."""
    for k in range(f):
        e = -dt * drho[k] / rho[k]
        rho[k] = rho_n[k] * (2.0 - e) / (2.0 + e)


class SPH(Scheme):
    """Standard SPH; see the module docstring."""

    name = "sph"
    state_keys = ("rho", "vx", "vz", "mass")

    def __init__(self, setup, options):
        super().__init__(setup, options)
        f = self.nf
        p = self.particles
        self.rho = np.array(setup.rho, dtype=np.float64)
        self.vx = np.array(setup.vx, dtype=np.float64)
        self.vz = np.array(setup.vz, dtype=np.float64)
        self.mass = self.rho * p.V
        np.divide(self.mass, self.rho, out=p.V)
        self.D = [np.zeros(f) for _ in range(3)]  # drho, dvx, dvz
        self.visc = np.zeros(f)
        self._out = SPHRates(*self.D, self.visc)
        o = options
        self.par = SPHParams(p.h, self.fluid.c0, self.fluid.rho0, o.alpha, o.tensile)
        self.T = np.empty((p.x.shape[0], 8))  # the packed table (sph_pack)

    @property
    def moving(self) -> bool:
        return True

    def conserved(self):
        return [self.rho, self.vx, self.vz]

    def transport(self):
        return self.vx, self.vz

    def set_boundary(self, t):
        p = self.particles
        f = p.nf
        bs = self.boundary.state(t, p.x[f:], p.z[f:])
        self.rho[f:] = bs.rho
        self.vx[f:] = bs.vx
        self.vz[f:] = bs.vz
        self.mass[f:] = bs.rho * bs.V
        p.V[f:] = bs.V

    def compute_rates(self, t, rows):
        t0 = time.perf_counter()
        p = self.particles
        if self.T.shape[0] != p.x.shape[0]:
            self.T = np.empty((p.x.shape[0], 8))
        state = SPHState(self.rho, self.vx, self.vz, self.mass)
        par = self.par
        sph_pack(p.x, p.z, state, par.c0, par.rho0, self.T)
        sph_rates_fast(self.T, rows, par, self._out)
        self.timings.rates += time.perf_counter() - t0

    def correct(self, U0, D, dt):
        from ..integrator import axpy

        f = self.nf
        drho, dvx, dvz = D
        sph_density(self.rho, U0[0], drho, dt, f)  # self.rho holds rho^{n+1/2} here
        axpy(self.vx, U0[1], dvx, dt, f)
        axpy(self.vz, U0[2], dvz, dt, f)

    def refresh(self):
        f = self.nf
        np.divide(self.mass[:f], self.rho[:f], out=self.particles.V[:f])

    def dt_cfl(self) -> float:
        _, ax, az = self.D
        amax, vmax, visc = sph_limits(self.vx, self.vz, ax, az, self.visc, self.nf)
        h = self.h
        dt_f = math.sqrt(h / amax) if amax > 0.0 else math.inf
        dt_cv = h / (max(self.fluid.c0, 10.0 * vmax) + h * visc)
        return self.options.cfl * min(dt_f, dt_cv)

    def bad(self) -> bool:
        p = self.particles
        return sph_bad(self.rho, self.vx, self.vz, p.x, p.z, self.nf, 10.0 * self.fluid.c0)

    def primitive(self):
        return self.rho, self.vx, self.vz

    def totals(self):
        f = self.nf
        m = self.mass[:f]
        return {
            "mass": float(m.sum()),
            "momentum_x": float((m * self.vx[:f]).sum()),
            "momentum_z": float((m * self.vz[:f]).sum()),
        }
