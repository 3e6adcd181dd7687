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
from ..numerics.kernel import dw_dr_over_r, w
from ..numerics.neighbours import EDGE2, pair_vector
from ..numerics.pairs import build_pairs, first_owned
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

    Every pair is visited from both of its rows (the reference the half-pair form,
    :func:`sph_pair_terms` and :func:`sph_gather`, which the scheme uses, is tested against).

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


@njit(cache=True, parallel=True, error_model="numpy")
def sph_pair_terms(pts, state, rows, par, pairs, F):
    """First pass of the half-pair rates: F[p] = (v_ab . g_a, P_ab g_a, visc) for owner a.

    Row a's owned pairs are the tail of its sorted inner part, with consecutive ids
    (:func:`~engine.numerics.pairs.first_owned`): the loop visits those slots only.
    """
    x = pts.x
    z = pts.z
    rho = state.rho
    vx = state.vx
    vz = state.vz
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
    ioff = pairs.ioff
    pid = pairs.pid
    eta2 = 0.01 * h * h
    supp2 = 4.0 * h * h * EDGE2
    wdp = w(h / 1.5, h)
    for a in prange(start.shape[0] - 1):
        pa = c0 * c0 * (rho[a] - rho0)
        Ra = 0.0
        if tensile:
            Ra = (0.01 if pa > 0.0 else -0.2) * pa / (rho[a] * rho[a])
        s0 = start[a]
        e = s0 + ninner[a]
        k0 = first_owned(idx, s0, e, a)
        if k0 == e:
            continue  # owns no pair (and pid[ioff[a] + ninner[a]] is the next row's)
        p = pid[ioff[a] + (k0 - s0)]
        for s in range(k0, e):
            b = idx[s]
            dx, dz = pair_vector(x[a], z[a], x[b], z[b], Lx, Lz)
            rx = -dx  # r_ab = r_a - r_b
            rz = -dz
            r2 = rx * rx + rz * rz
            if r2 > supp2 or r2 == 0.0:
                F[p, 0] = 0.0
                F[p, 1] = 0.0
                F[p, 2] = 0.0
                F[p, 3] = 0.0
            else:
                u, fx, fz, vm = _pair_terms(
                    a, b, rx, rz, r2, rho, vx, vz, h, c0, rho0, alpha, tensile, wdp, eta2, Ra
                )
                F[p, 0] = u
                F[p, 1] = fx
                F[p, 2] = fz
                F[p, 3] = vm
            p += 1


@njit(cache=True, parallel=True, error_model="numpy")
def sph_gather(state, rows, pairs, F, out):
    """Second pass: with g_b = -g_a and v_ba = -v_ab, particle b gets m_a / rho_a (v_ab . g_a)
    in its density rate and +m_a P_ab g_a in its acceleration (a gets -m_b P_ab g_a).

    Each row in slot order: first the pairs it does not own (ids looked up), then its owned
    tail (consecutive ids), so no slot tests ``owner``."""
    rho = state.rho
    m = state.m
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    ioff = pairs.ioff
    pid = pairs.pid
    drho = out.drho
    dvx = out.dvx
    dvz = out.dvz
    visc = out.visc
    for a in prange(start.shape[0] - 1):
        ad = 0.0
        axx = 0.0
        azz = 0.0
        vm = 0.0
        s0 = start[a]
        e = s0 + ninner[a]
        k0 = first_owned(idx, s0, e, a)
        o = ioff[a] - s0
        for s in range(s0, k0):
            b = idx[s]
            p = pid[o + s]
            ad += m[b] / rho[b] * F[p, 0]
            axx += m[b] * F[p, 1]
            azz += m[b] * F[p, 2]
            vm = max(vm, F[p, 3])
        p0 = pid[o + k0] - k0 if k0 < e else 0
        for s in range(k0, e):
            b = idx[s]
            p = p0 + s
            ad += m[b] / rho[b] * F[p, 0]
            axx -= m[b] * F[p, 1]
            azz -= m[b] * F[p, 2]
            vm = max(vm, F[p, 3])
        drho[a] = rho[a] * ad
        dvx[a] = axx
        dvz[a] = azz
        visc[a] = vm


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
        self._pairs_version = -1
        self.pairs = None
        self.F = np.zeros((0, 4))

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
        if self._pairs_version != self.lists.version:
            self.pairs = build_pairs(rows.start, rows.idx, rows.ninner)
            self.F = np.empty((self.pairs.npairs, 4))
            self._pairs_version = self.lists.version
        state = SPHState(self.rho, self.vx, self.vz, self.mass)
        # each pair's terms once, then every particle gathers its own (engine.numerics.pairs)
        sph_pair_terms(self.particles.points(), state, rows, self.par, self.pairs, self.F)
        sph_gather(state, rows, self.pairs, self.F, self._out)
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
