"""Time integration: the two-stage symplectic scheme and the CFL rule (SPEC 6).

The solvers hold preallocated arrays for one particle set (fluid particles 0..nf-1, then
dummies) and advance it with

    predictor  U^{n+1/2} = U^n + dt/2 D(U^n),        r^{n+1/2} = r^n + dt/2 v0^n
    corrector  U^{n+1}   = U^n + dt D(U^{n+1/2}),    r^{n+1}   = r^n + dt (v0^n + v0^{n+1}) / 2

with U = (V, m, P) for Riemann SPH and (rho, v) for standard SPH, whose corrector is
v^{n+1} = v^n + dt F^{n+1/2} and rho^{n+1} = rho^n (2 - e) / (2 + e),
e = -dt drho^{n+1/2} / rho^{n+1/2}.

The step is dt_CFL = CFL min( sqrt(h / max|a|), h / (max(c0, 10 max|v|) + h max visc) ) from
D(U^n), the viscous term only for standard SPH; for RSPH a = (dP/dt - v dm/dt) / m. Steps are
equalised so that each requested output time is hit exactly: dt = (t_out - t) / ceil((t_out - t)
/ dt_CFL).

A ``boundary`` object, if any, places the dummy particles and sets their exact state at each
stage's time (``boundary.apply(t, solver)``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from .fit import FIT_CODES, FORM_CODES, WEIGHT_CODES
from .muscl import LIMITER_CODES, sph_gradients
from .neighbours import build_neighbours, pair_vector
from .riemann import SPEED_CODES
from .schemes import (
    RECON_CODES,
    RECON_MUSCL,
    RECON_WENO,
    grad_partition_vec,
    rsph_rates,
    sph_rates,
)
from .weno import REUSE_NONE, REUSE_READ, REUSE_STORE, weno_coefficients

#: Verlet skin in units of h
SKIN = 0.1


@numba.njit(cache=True)
def max_displacement(x, z, xref, zref, Lx, Lz):
    """max_k |r_k - r_k^ref| with the minimum image in periodic directions."""
    m = 0.0
    for k in range(x.shape[0]):
        dx, dz = pair_vector(xref[k], zref[k], x[k], z[k], Lx, Lz)
        m = max(m, dx * dx + dz * dz)
    return math.sqrt(m)


# Compiled per-step updates: the time loop allocates nothing per step (SPEC: preallocate).


@numba.njit(cache=True)
def _axpy(u, u0, d, a, f):
    """u[:f] = u0[:f] + a d[:f]."""
    for k in range(f):
        u[k] = u0[k] + a * d[k]


@numba.njit(cache=True)
def _trapezoid(x, x0, a, v_n, v_new, f):
    """x[:f] = x0 + a (v_n + v_new): the corrector's position update."""
    for k in range(f):
        x[k] = x0[k] + a * (v_n[k] + v_new[k])


@numba.njit(cache=True)
def _rsph_limits(m, Px, Pz, dm, dPx, dPz, f):
    """max |a| with a = (dP/dt - v dm/dt) / m, and max |v|, over the fluid."""
    a2 = 0.0
    v2 = 0.0
    for k in range(f):
        vx = Px[k] / m[k]
        vz = Pz[k] / m[k]
        ax = (dPx[k] - vx * dm[k]) / m[k]
        az = (dPz[k] - vz * dm[k]) / m[k]
        a2 = max(a2, ax * ax + az * az)
        v2 = max(v2, vx * vx + vz * vz)
    return math.sqrt(a2), math.sqrt(v2)


@numba.njit(cache=True)
def _rsph_bad(m, V, Px, Pz, x, z, f, vlim):
    """True for a non-finite state, rho <= 0, V <= 0 or |v| > vlim anywhere in the fluid."""
    for k in range(f):
        rho = m[k] / V[k]
        if not (
            math.isfinite(rho)
            and math.isfinite(Px[k])
            and math.isfinite(Pz[k])
            and math.isfinite(x[k])
            and math.isfinite(z[k])
        ):
            return True
        if V[k] <= 0.0 or rho <= 0.0:
            return True
        if (Px[k] * Px[k] + Pz[k] * Pz[k]) > vlim * vlim * m[k] * m[k]:
            return True
    return False


@numba.njit(cache=True)
def _sph_limits(vx, vz, dvx, dvz, visc, f):
    """max |dv/dt|, max |v| and max(0, max visc) over the fluid."""
    a2 = 0.0
    v2 = 0.0
    vm = 0.0
    for k in range(f):
        a2 = max(a2, dvx[k] * dvx[k] + dvz[k] * dvz[k])
        v2 = max(v2, vx[k] * vx[k] + vz[k] * vz[k])
        vm = max(vm, visc[k])
    return math.sqrt(a2), math.sqrt(v2), vm


@numba.njit(cache=True)
def _sph_bad(rho, vx, vz, x, z, f, vlim):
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


@numba.njit(cache=True)
def _sph_density(rho, rho_n, drho, dt, f):
    """rho^{n+1} = rho^n (2 - e) / (2 + e), e = -dt drho^{n+1/2} / rho^{n+1/2} (in place)."""
    for k in range(f):
        e = -dt * drho[k] / rho[k]
        rho[k] = rho_n[k] * (2.0 - e) / (2.0 + e)


class BlowUp(RuntimeError):
    """Non-finite or exploding state; the message names the step and time."""


@dataclass(frozen=True)
class SchemeConfig:
    """Everything the rates need besides the particles (integer codes for the pair loops)."""

    scheme: str = "rsph"  # "rsph" | "sph"
    reconstruction: str = "weno"
    limiter: str = "minmod"
    fit: str = "csph"
    csph_form: str = "reduced"
    mls_weight: str = "kernel"
    transport: str = "lagrangian"  # "lagrangian" | "eulerian" | "shifting"
    shift_coefficient: float = 2.0
    riemann_speed: str = "c0"
    sigma: str = "scaled"
    weno_lambda: float = 1e5
    weno_eps: float = 1e-14
    weno_power: float = 4.0
    alpha: float = 0.05
    tensile: bool = True
    c0: float = 1.0
    rho0: float = 1.0
    cfl: float = 0.2

    @property
    def moving(self) -> bool:
        return self.scheme == "sph" or self.transport in ("lagrangian", "shifting")

    @property
    def radius_factor(self) -> float:
        """Neighbour radius in units of h: 4h for WENO's lateral stencils, else the support."""
        return 4.0 if (self.scheme == "rsph" and self.reconstruction == "weno") else 2.0


@dataclass
class Timings:
    neighbours: float = 0.0
    reconstruction: float = 0.0
    rates: float = 0.0
    update: float = 0.0
    boundary: float = 0.0
    stages: int = 0
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict[str, float]:
        d = {
            "neighbours": self.neighbours,
            "reconstruction": self.reconstruction,
            "rates": self.rates,
            "update": self.update,
            "boundary": self.boundary,
        }
        d.update(self.extra)
        return d


class _Solver:
    """Shared machinery: particle arrays, neighbour lists, landing on output times."""

    def __init__(
        self,
        x,
        z,
        nf: int,
        h: float,
        cfg: SchemeConfig,
        box=(0.0, 0.0),
        origin=(0.0, 0.0),
        boundary=None,
        par=None,
    ):
        self.x = np.array(x, dtype=np.float64)
        self.z = np.array(z, dtype=np.float64)
        self.n = self.x.size
        self.nf = int(nf)
        self.h = float(h)
        self.cfg = cfg
        self.box = (float(box[0]), float(box[1]))
        self.origin = origin
        self.boundary = boundary
        self.par = np.zeros(4) if par is None else np.asarray(par, dtype=np.float64)
        self.nb = None
        self.timings = Timings()
        self.t = 0.0
        self.step_count = 0
        self.nchunk = max(1, 8 * numba.get_num_threads())
        # Verlet skin of the neighbour lists (SPEC 6 asks for lists valid at every stage; see
        # neighbours()); 0.1 h costs ~10 % more pair visits and saves most rebuilds
        self.skin = SKIN * self.h if cfg.moving else 0.0
        self.rebuilds = 0
        self._xref = self.x
        self._zref = self.z

    def neighbours(self, force: bool = False):
        """Neighbour rows at (radius + skin), rebuilt only when a particle may have crossed it.

        A Verlet skin: the lists hold every pair within radius + skin at build time, so they
        hold every pair within the radius for as long as no particle has moved more than
        skin / 2. The compiled loops apply the exact criteria (|r_ij| <= 2h for the kernel and
        the central stencil, <= 4h for the lateral ones), so the pairs used are exactly those
        of a list rebuilt at every stage; only the summation order can differ (round-off).
        """
        rebuild = self.nb is None or force
        if not rebuild and self.cfg.moving:
            t0 = time.perf_counter()
            if self.box[0] > 0.0 or self.box[1] > 0.0:
                self._wrap()
            moved = max_displacement(self.x, self.z, self._xref, self._zref, *self.box)
            rebuild = 2.0 * moved > self.skin
            self.timings.neighbours += time.perf_counter() - t0
        if rebuild:
            t0 = time.perf_counter()
            if self.box[0] > 0.0 or self.box[1] > 0.0:
                self._wrap()
            self.nb = build_neighbours(
                self.x,
                self.z,
                self.cfg.radius_factor * self.h + self.skin,
                inner=2.0 * self.h + self.skin,
                nquery=self.nf,
                box=self.box,
                origin=self.origin,
            )
            self._xref = self.x.copy()
            self._zref = self.z.copy()
            self.rebuilds += 1
            self.timings.neighbours += time.perf_counter() - t0
        return self.nb

    def _wrap(self):
        for arr, L, o in (
            (self.x, self.box[0], self.origin[0]),
            (self.z, self.box[1], self.origin[1]),
        ):
            if L > 0.0:
                np.subtract(arr, o, out=arr)
                np.mod(arr, L, out=arr)
                np.add(arr, o, out=arr)

    def _blowup_message(self, stage: str) -> str:
        if stage:
            return (
                f"non-finite or exploding state in the {stage}step {self.step_count + 1} "
                f"from t = {self.t:.6g}"
            )
        return f"non-finite or exploding state after step {self.step_count} at t = {self.t:.6g}"

    @staticmethod
    def landing_dt(t: float, t_out: float, dt_cfl: float) -> tuple[float, bool]:
        """Equal steps onto t_out: (dt, last step?)."""
        rem = t_out - t
        k = math.ceil(rem / dt_cfl)
        if k <= 1:
            return rem, True
        return rem / k, False

    def advance_to(self, t_out: float, on_step=None) -> None:
        """Step until t == t_out exactly; ``on_step()`` is called after each step."""
        while self.t < t_out:
            self.step(t_out)
            if on_step is not None:
                on_step()


class RSPHSolver(_Solver):
    """ALE Riemann SPH (eqs. 5, 6, 10) with constant, MUSCL or WENO reconstruction."""

    def __init__(self, x, z, V, m, Px, Pz, nf, h, cfg: SchemeConfig, **kw):
        super().__init__(x, z, nf, h, cfg, **kw)
        n, f = self.n, self.nf
        if self.boundary is None and f != n:
            # rsph_rates reads reconstructions of every neighbour j; only a boundary object
            # (exact states for j >= nf) makes particles without a row legitimate
            raise ValueError("particles beyond nf need a boundary that sets their exact state")
        self.V = np.array(V, dtype=np.float64)
        self.m = np.array(m, dtype=np.float64)
        self.Px = np.array(Px, dtype=np.float64)
        self.Pz = np.array(Pz, dtype=np.float64)
        self.Q = np.empty((n, 3))
        self.v0x = np.zeros(n)
        self.v0z = np.zeros(n)
        self.C = np.zeros((f, 3, 5))
        self.grad = np.zeros((f, 3, 2))
        self.fallback = np.zeros(f, np.int8)
        self.fallbacks = 0
        self.D = [np.zeros(f) for _ in range(4)]  # dV, dm, dPx, dPz
        self.U0 = [np.zeros(f) for _ in range(4)]
        self.x0 = np.zeros(f)
        self.z0 = np.zeros(f)
        self.v0x_n = np.zeros(f)
        self.v0z_n = np.zeros(f)
        c = cfg
        self._recon = RECON_CODES[c.reconstruction]
        self._codes = (FIT_CODES[c.fit], FORM_CODES[c.csph_form], WEIGHT_CODES[c.mls_weight])
        self._limiter = LIMITER_CODES[c.limiter]
        self._speed = SPEED_CODES[c.riemann_speed]
        self._lagrangian = c.transport in ("lagrangian", "shifting")
        self._shifting = c.transport == "shifting"
        self.shift_x = np.zeros(f)
        self.shift_z = np.zeros(f)
        self._stored = False
        self._Icache = np.zeros((1, 1, 1, 1))
        self._rcache = np.zeros((1, 1))

    def _weno_reuse(self) -> int:
        """Keep the WENO matrices' inverses when no particle ever moves (Eulerian transport).

        Positions and volumes are then fixed (dV/dt = 0 exactly with v0 = 0 everywhere), so
        the corrected-SPH matrices of every stencil are constant; 9 x 25 numbers a particle
        (145 MB at R/dx = 160).
        """
        c = self.cfg
        if c.moving or c.fit != "csph":
            return REUSE_NONE
        if self._stored:
            return REUSE_READ
        nsys = 6 if c.csph_form == "full" else 5
        self._Icache = np.zeros((self.nf, 9, nsys, nsys))
        self._rcache = np.zeros((self.nf, 9))
        return REUSE_STORE

    # state -> Q and v0 of the fluid particles
    def _primitive(self):
        f = self.nf
        np.divide(self.m[:f], self.V[:f], out=self.Q[:f, 0])
        np.divide(self.Px[:f], self.V[:f], out=self.Q[:f, 1])
        np.divide(self.Pz[:f], self.V[:f], out=self.Q[:f, 2])
        if self._lagrangian:
            np.divide(self.Px[:f], self.m[:f], out=self.v0x[:f])
            np.divide(self.Pz[:f], self.m[:f], out=self.v0z[:f])
            if self._shifting:
                # v0 = v + dv_shift; the shift is the one of the latest stage (SPEC 6: at the
                # corrector v0^{n+1} is implicit and takes the value at n + 1/2)
                self.v0x[:f] += self.shift_x
                self.v0z[:f] += self.shift_z
        else:
            self.v0x[:f] = 0.0
            self.v0z[:f] = 0.0

    def _update_shift(self, nb) -> None:
        """ALE shifting velocity dv = -A h |v| grad C_i at the current positions (SPEC 5).

        Written as a velocity, so it does not grow as 1 / dt: particles drift from dense to
        sparse regions at a fraction A h grad C of their own speed (the form of DualSPHysics'
        shifting; Lind et al. 2012 for its Fickian origin). Dummies are not shifted.
        """
        f = self.nf
        grad_partition_vec(
            self.x,
            self.z,
            self.V,
            nb.start,
            nb.idx,
            nb.ninner,
            f,
            self.h,
            self.box[0],
            self.box[1],
            self.shift_x,
            self.shift_z,
        )
        speed = np.hypot(self.Px[:f], self.Pz[:f])
        np.divide(speed, self.m[:f], out=speed)
        k = -self.cfg.shift_coefficient * self.h
        self.shift_x *= k * speed
        self.shift_z *= k * speed

    def rates(self, t: float):
        """D(U) at time t into self.D (the dummies are placed first)."""
        tm = self.timings
        if self.boundary is not None:
            t0 = time.perf_counter()
            self.boundary.apply(t, self)
            tm.boundary += time.perf_counter() - t0
        nb = self.neighbours()
        if self._shifting:
            self._update_shift(nb)
        self._primitive()
        c = self.cfg
        Lx, Lz = self.box
        t0 = time.perf_counter()
        if self._recon == RECON_WENO:
            reuse = self._weno_reuse()
            self.fallbacks += weno_coefficients(
                self.x,
                self.z,
                self.V,
                self.Q,
                nb.start,
                nb.idx,
                nb.ninner,
                self.nf,
                self.h,
                Lx,
                Lz,
                *self._codes,
                c.weno_lambda,
                1.0,
                c.weno_eps,
                c.weno_power,
                c.sigma == "scaled",
                self.C,
                self.fallback,
                self.nchunk,
                reuse,
                self._Icache,
                self._rcache,
            )
            if reuse == REUSE_STORE:
                self._stored = True
        elif self._recon == RECON_MUSCL:
            sph_gradients(
                self.x,
                self.z,
                self.V,
                self.Q,
                nb.start,
                nb.idx,
                nb.ninner,
                self.nf,
                self.h,
                Lx,
                Lz,
                self.grad,
            )
        t1 = time.perf_counter()
        dV, dm, dPx, dPz = self.D
        rsph_rates(
            self.x,
            self.z,
            self.V,
            self.Q,
            self.v0x,
            self.v0z,
            self.nf,
            nb.start,
            nb.idx,
            nb.ninner,
            self.h,
            Lx,
            Lz,
            self._recon,
            self.C,
            self.grad,
            self._limiter,
            c.c0,
            c.rho0,
            self._speed,
            self.par,
            self.boundary is not None,
            dV,
            dm,
            dPx,
            dPz,
        )
        tm.reconstruction += t1 - t0
        tm.rates += time.perf_counter() - t1
        tm.stages += 1

    def dt_cfl(self) -> float:
        _, dm, dPx, dPz = self.D
        amax, vmax = _rsph_limits(self.m, self.Px, self.Pz, dm, dPx, dPz, self.nf)
        h, c = self.h, self.cfg
        dt_f = math.sqrt(h / amax) if amax > 0.0 else math.inf
        dt_cv = h / max(c.c0, 10.0 * vmax)
        return c.cfl * min(dt_f, dt_cv)

    def step(self, t_out: float) -> float:
        f = self.nf
        self.rates(self.t)
        dt, last = self.landing_dt(self.t, t_out, self.dt_cfl())
        t0 = time.perf_counter()
        U = (self.V, self.m, self.Px, self.Pz)
        for u, u0, d in zip(U, self.U0, self.D, strict=True):
            u0[:] = u[:f]
            _axpy(u, u0, d, 0.5 * dt, f)
        self.x0[:] = self.x[:f]
        self.z0[:] = self.z[:f]
        self.v0x_n[:] = self.v0x[:f]
        self.v0z_n[:] = self.v0z[:f]
        _axpy(self.x, self.x0, self.v0x_n, 0.5 * dt, f)
        _axpy(self.z, self.z0, self.v0z_n, 0.5 * dt, f)
        self.timings.update += time.perf_counter() - t0
        self.check(stage="predictor of ")
        self.rates(self.t + 0.5 * dt)
        t0 = time.perf_counter()
        for u, u0, d in zip(U, self.U0, self.D, strict=True):
            _axpy(u, u0, d, dt, f)
        self._primitive()
        _trapezoid(self.x, self.x0, 0.5 * dt, self.v0x_n, self.v0x, f)
        _trapezoid(self.z, self.z0, 0.5 * dt, self.v0z_n, self.v0z, f)
        self.t = t_out if last else self.t + dt
        self.step_count += 1
        self.timings.update += time.perf_counter() - t0
        self.check()
        return dt

    def check(self, stage: str = ""):
        if _rsph_bad(self.m, self.V, self.Px, self.Pz, self.x, self.z, self.nf, 10.0 * self.cfg.c0):
            raise BlowUp(self._blowup_message(stage))

    def totals(self) -> tuple[float, float, float]:
        f = self.nf
        return float(self.m[:f].sum()), float(self.Px[:f].sum()), float(self.Pz[:f].sum())

    def density(self) -> np.ndarray:
        return self.m / self.V

    def velocity(self) -> tuple[np.ndarray, np.ndarray]:
        return self.Px / self.m, self.Pz / self.m


class SPHSolver(_Solver):
    """Standard weakly compressible SPH with artificial viscosity (SPEC 3.1)."""

    def __init__(self, x, z, rho, vx, vz, mass, nf, h, cfg: SchemeConfig, **kw):
        super().__init__(x, z, nf, h, cfg, **kw)
        f = self.nf
        self.rho = np.array(rho, dtype=np.float64)
        self.vx = np.array(vx, dtype=np.float64)
        self.vz = np.array(vz, dtype=np.float64)
        self.mass = np.array(mass, dtype=np.float64)
        self.V = self.mass / self.rho
        self.D = [np.zeros(f) for _ in range(3)]  # drho, dvx, dvz
        self.visc = np.zeros(f)
        self.U0 = [np.zeros(f) for _ in range(3)]
        self.x0 = np.zeros(f)
        self.z0 = np.zeros(f)
        self.fallbacks = 0

    def rates(self, t: float):
        tm = self.timings
        if self.boundary is not None:
            t0 = time.perf_counter()
            self.boundary.apply(t, self)
            tm.boundary += time.perf_counter() - t0
        nb = self.neighbours()
        t0 = time.perf_counter()
        c = self.cfg
        sph_rates(
            self.x,
            self.z,
            self.rho,
            self.vx,
            self.vz,
            self.mass,
            self.nf,
            nb.start,
            nb.idx,
            nb.ninner,
            self.h,
            self.box[0],
            self.box[1],
            c.c0,
            c.rho0,
            c.alpha,
            c.tensile,
            *self.D,
            self.visc,
        )
        tm.rates += time.perf_counter() - t0
        tm.stages += 1

    def dt_cfl(self) -> float:
        _, ax, az = self.D
        amax, vmax, visc = _sph_limits(self.vx, self.vz, ax, az, self.visc, self.nf)
        h, c = self.h, self.cfg
        dt_f = math.sqrt(h / amax) if amax > 0.0 else math.inf
        dt_cv = h / (max(c.c0, 10.0 * vmax) + h * visc)
        return c.cfl * min(dt_f, dt_cv)

    def step(self, t_out: float) -> float:
        f = self.nf
        self.rates(self.t)
        dt, last = self.landing_dt(self.t, t_out, self.dt_cfl())
        t0 = time.perf_counter()
        U = (self.rho, self.vx, self.vz)
        for u, u0, d in zip(U, self.U0, self.D, strict=True):
            u0[:] = u[:f]
            _axpy(u, u0, d, 0.5 * dt, f)
        self.x0[:] = self.x[:f]
        self.z0[:] = self.z[:f]
        _axpy(self.x, self.x0, self.U0[1], 0.5 * dt, f)
        _axpy(self.z, self.z0, self.U0[2], 0.5 * dt, f)
        self.timings.update += time.perf_counter() - t0
        self.check(stage="predictor of ")
        self.rates(self.t + 0.5 * dt)
        t0 = time.perf_counter()
        drho, dvx, dvz = self.D
        _sph_density(self.rho, self.U0[0], drho, dt, f)  # self.rho holds rho^{n+1/2} here
        _axpy(self.vx, self.U0[1], dvx, dt, f)
        _axpy(self.vz, self.U0[2], dvz, dt, f)
        _trapezoid(self.x, self.x0, 0.5 * dt, self.U0[1], self.vx, f)
        _trapezoid(self.z, self.z0, 0.5 * dt, self.U0[2], self.vz, f)
        np.divide(self.mass[:f], self.rho[:f], out=self.V[:f])
        self.t = t_out if last else self.t + dt
        self.step_count += 1
        self.timings.update += time.perf_counter() - t0
        self.check()
        return dt

    def check(self, stage: str = ""):
        if _sph_bad(self.rho, self.vx, self.vz, self.x, self.z, self.nf, 10.0 * self.cfg.c0):
            raise BlowUp(self._blowup_message(stage))

    def totals(self) -> tuple[float, float, float]:
        f = self.nf
        m = self.mass[:f]
        return float(m.sum()), float((m * self.vx[:f]).sum()), float((m * self.vz[:f]).sum())

    def density(self) -> np.ndarray:
        return self.rho

    def velocity(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vx, self.vz
