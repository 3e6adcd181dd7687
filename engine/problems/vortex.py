"""The 2-D weakly compressible vortex (paper 3.2; SPEC 2): set-up, boundary, diagnostics, run.

Resolution n = R/dx. Fluid particles sit on the lattice nodes (i dx, k dx) with
i^2 + k^2 <= n^2 (membership decided in integers), dummies on the nodes with
n^2 < i^2 + k^2 <= (n + 8)^2, so that the widest WENO stencil (4h = 8 dx) of every fluid particle
is full. All start with V = dx^2 and the exact state.

Dummies follow the exact solution at every stage: with Lagrangian transport they move on exact
circles (angular speed u_theta / r), with Eulerian transport they stay put; their transport
velocity is the exact velocity or 0 accordingly, consistent with the fluid's, so no spurious
volume change appears at r = R.

Non-dimensional variables (eq. 23): x_hat = x / r0, t_hat = t u_theta(r0) / r0,
p_hat = p / (rho0 u_theta(r0)^2), v_hat = v / u_theta(r0); the scales are computed from the
parameters, never hard-coded.

Errors over fluid particles, e_i = p_hat_i - p_hat_exact(|r_i|): RMS
sqrt(sum V e^2 / sum V) (the primary figure) and the integral form sqrt(sum (V / r0^2) e^2),
which is sqrt(pi R^2 / r0^2) = 12.4 times the RMS here; plus Linf, and the same for density and
for |v - v_exact| / u_theta(r0).
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import exact
from ..case import VortexCase
from ..integrator import BlowUp, RSPHSolver, SchemeConfig, SPHSolver
from ..neighbours import build_neighbours
from ..norms import integral_l2, linf, rms
from ..result import Result, Snapshot
from ..schemes import grad_partition


def count_lattice(n: int) -> int:
    """Number of lattice nodes with i^2 + k^2 <= n^2."""
    i = np.arange(-n, n + 1)
    I2 = i[:, None] ** 2 + i[None, :] ** 2
    return int(np.count_nonzero(I2 <= n * n))


def u_ref(case: VortexCase) -> float:
    """u_theta(r0), the velocity scale."""
    return float(exact.u_theta_np(case.r0, case.c0, case.rho0, case.rho_max, case.r0))


def time_scale(case: VortexCase) -> float:
    """Seconds per unit of t_hat: r0 / u_theta(r0)."""
    return case.r0 / u_ref(case)


def pressure_scale(case: VortexCase) -> float:
    """rho0 u_theta(r0)^2."""
    return case.rho0 * u_ref(case) ** 2


def lattice(n: int, layers: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Integer lattice indices (i, k) of fluid then dummy particles, and the fluid count."""
    m = n + layers
    i = np.arange(-m, m + 1)
    I, K = np.meshgrid(i, i, indexing="ij")
    I, K = I.ravel(), K.ravel()
    r2 = I * I + K * K
    fluid = r2 <= n * n
    dummy = (r2 > n * n) & (r2 <= m * m)
    return (
        np.concatenate([I[fluid], I[dummy]]),
        np.concatenate([K[fluid], K[dummy]]),
        int(np.count_nonzero(fluid)),
    )


class VortexBoundary:
    """Places the dummies (exact rotation or fixed) and sets their exact state at time t."""

    def __init__(
        self,
        x0: np.ndarray,
        z0: np.ndarray,
        nf: int,
        dx: float,
        par: np.ndarray,
        moving: bool,
        lagrangian_v0: bool,
    ):
        self.x0 = x0[nf:].copy()
        self.z0 = z0[nf:].copy()
        self.nf = nf
        self.dx = dx
        self.par = par
        self.moving = moving
        self.lagrangian_v0 = lagrangian_v0
        nd = self.x0.size
        self.rho = np.empty(nd)
        self.vx = np.empty(nd)
        self.vz = np.empty(nd)
        self.xt = self.x0.copy()
        self.zt = self.z0.copy()
        self._t = None

    def apply(self, t: float, solver) -> None:
        f = self.nf
        if self._t != t:
            if self.moving:
                exact.rotate(self.x0, self.z0, self.par, t, self.xt, self.zt)
            exact.fill_state(self.xt, self.zt, self.par, self.rho, self.vx, self.vz)
            self._t = t
        solver.x[f:] = self.xt
        solver.z[f:] = self.zt
        V = self.dx * self.dx
        if isinstance(solver, RSPHSolver):
            solver.V[f:] = V
            solver.m[f:] = self.rho * V
            solver.Px[f:] = self.rho * V * self.vx
            solver.Pz[f:] = self.rho * V * self.vz
            solver.Q[f:, 0] = self.rho
            solver.Q[f:, 1] = self.rho * self.vx
            solver.Q[f:, 2] = self.rho * self.vz
            if self.lagrangian_v0:
                solver.v0x[f:] = self.vx
                solver.v0z[f:] = self.vz
            else:
                solver.v0x[f:] = 0.0
                solver.v0z[f:] = 0.0
        else:
            solver.rho[f:] = self.rho
            solver.vx[f:] = self.vx
            solver.vz[f:] = self.vz
            solver.mass[f:] = self.rho * V
            solver.V[f:] = V


def scheme_config(case: VortexCase) -> SchemeConfig:
    keys = SchemeConfig.__dataclass_fields__
    return SchemeConfig(**{k: getattr(case, k) for k in keys})


def build_solver(case: VortexCase) -> RSPHSolver | SPHSolver:
    """The particle set of a case at t = 0, ready to step."""
    n = case.resolution
    dx = case.dx
    h = 2.0 * dx
    I, K, nf = lattice(n, case.dummy_layers)
    x = I * dx
    z = K * dx
    par = exact.params(case.c0, case.rho0, case.rho_max, case.r0)
    rho = np.empty(x.size)
    vx = np.empty(x.size)
    vz = np.empty(x.size)
    exact.fill_state(x, z, par, rho, vx, vz)
    V = np.full(x.size, dx * dx)
    m = rho * V
    cfg = scheme_config(case)
    moving = cfg.moving
    boundary = VortexBoundary(
        x,
        z,
        nf,
        dx,
        par,
        moving=moving,
        lagrangian_v0=(case.scheme == "sph" or case.transport != "eulerian"),
    )
    if case.scheme == "sph":
        return SPHSolver(x, z, rho, vx, vz, m, nf, h, cfg, boundary=boundary, par=par)
    return RSPHSolver(x, z, V, m, m * vx, m * vz, nf, h, cfg, boundary=boundary, par=par)


def diagnostics(case: VortexCase, solver) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Fields (all particles, fluid first) and error norms / totals at the current time."""
    f = solver.nf
    dx = case.dx
    if solver.boundary is not None:
        # after a corrector the dummies still stand where the last stage (t + dt/2) put them
        solver.boundary.apply(solver.t, solver)
    rho = solver.density().copy()
    vx, vz = (v.copy() for v in solver.velocity())
    x = solver.x.copy()
    z = solver.z.copy()
    V = solver.V.copy()
    r = np.hypot(x, z)
    args = (case.c0, case.rho0, case.rho_max, case.r0)
    ps = pressure_scale(case)
    u0 = u_ref(case)
    p_hat = case.c0**2 * (rho - case.rho0) / ps
    e_p = p_hat[:f] - exact.pressure_np(r[:f], *args) / ps
    e_rho = rho[:f] - exact.density_np(r[:f], *args)
    ut = exact.u_theta_np(r[:f], *args)
    with np.errstate(invalid="ignore", divide="ignore"):
        ex_vx = np.where(r[:f] > 0, -ut * z[:f] / np.where(r[:f] > 0, r[:f], 1.0), 0.0)
        ex_vz = np.where(r[:f] > 0, ut * x[:f] / np.where(r[:f] > 0, r[:f], 1.0), 0.0)
    e_v = np.hypot(vx[:f] - ex_vx, vz[:f] - ex_vz) / u0
    Vf = V[:f]
    # a list of its own, so that measuring never changes the solver's list (nor the run)
    nb = build_neighbours(x, z, 2.0 * solver.h, nquery=f)
    gc = np.full(x.size, np.nan)
    gcf = np.empty(f)
    grad_partition(
        solver.x, solver.z, solver.V, nb.start, nb.idx, nb.ninner, f, solver.h, 0.0, 0.0, gcf
    )
    gc[:f] = gcf * case.r0
    dvol = (V - dx * dx) / (dx * dx)
    kind = np.zeros(x.size, np.int8)
    kind[f:] = 1
    mass, mom_x, mom_z = solver.totals()
    obs = {
        "p_l2_rms": rms(e_p, Vf),
        "p_l2_integral": integral_l2(e_p, Vf, case.r0),
        "p_linf": linf(e_p),
        "rho_l2_rms": rms(e_rho, Vf),
        "rho_linf": linf(e_rho),
        "v_l2_rms": rms(e_v, Vf),
        "v_linf": linf(e_v),
        "gradc_max": float(np.max(gcf) * case.r0) if f else math.nan,
        "gradc_mean": float(np.mean(gcf) * case.r0) if f else math.nan,
        "dvol_maxabs": float(np.max(np.abs(dvol[:f]))) if f else math.nan,
        "mass": mass,
        "momentum_x": mom_x,
        "momentum_z": mom_z,
    }
    fields = {
        "x": x,
        "z": z,
        "V": V,
        "rho": rho,
        "vx": vx,
        "vz": vz,
        "p_hat": p_hat,
        "kind": kind,
        "grad_c": gc,
        "dvol": dvol,
    }
    return fields, obs


def run_vortex(case: VortexCase, progress=None) -> Result:
    """Run one vortex case to each output time; see :func:`engine.run`."""
    from ..runner import Progress, RunCancelled, RunFailed

    wall0 = time.perf_counter()
    solver = build_solver(case)
    tscale = time_scale(case)
    outs = [t * tscale for t in case.outputs]
    t_end = outs[-1]
    setup_s = time.perf_counter() - wall0
    snaps: list[Snapshot] = []
    rows: list[dict] = []
    diag_s = 0.0

    def on_step():
        if progress is None:
            return
        th = solver.t / tscale
        frac = solver.t / t_end if t_end > 0 else 1.0
        stop = progress(
            Progress(
                step=solver.step_count,
                time=solver.t,
                t_hat=th,
                fraction=min(1.0, frac),
                message=f"step {solver.step_count}, t_hat = {th:.4f}",
            )
        )
        if stop:
            raise RunCancelled(f"stopped at step {solver.step_count}, t_hat = {th:.4f}")

    loop0 = time.perf_counter()
    for t_hat, t_out in zip(case.outputs, outs, strict=True):
        try:
            solver.advance_to(t_out, on_step)
        except BlowUp as e:
            raise RunFailed(f"{case.name}: {e} (t_hat = {solver.t / tscale:.4f})") from None
        d0 = time.perf_counter()
        fields, obs = diagnostics(case, solver)
        obs["fallbacks"] = int(solver.fallbacks)
        diag_s += time.perf_counter() - d0
        snaps.append(
            Snapshot(
                step=solver.step_count, time=solver.t, t_hat=t_hat, fields=fields, observables=obs
            )
        )
        rows.append(
            {
                "resolution": case.resolution,
                "dx": case.dx,
                "t_hat": t_hat,
                "step": solver.step_count,
                **obs,
            }
        )
    loop_s = time.perf_counter() - loop0 - diag_s
    steps = max(solver.step_count, 1)
    timings = {
        "setup": setup_s,
        "loop": loop_s,
        "diagnostics": diag_s,
        "per_step": loop_s / steps,
        **solver.timings.as_dict(),
        "total": time.perf_counter() - wall0,
    }
    summary = {
        "particles_fluid": solver.nf,
        "particles_dummy": solver.n - solver.nf,
        "steps": solver.step_count,
        "neighbours_mean": float(np.mean(np.diff(solver.nb.start))) if solver.nb else 0.0,
        **rows[-1],
    }
    return Result(case=case, summary=summary, table=rows, snapshots=snaps, timings=timings)


def midpoint_reconstruction_error(case: VortexCase) -> dict[str, float]:
    """RMS error of the WENO left states at the pair midpoints, for the exact initial state.

    Isolates the reconstruction's own accuracy on the vortex (no time stepping): particle i's
    polynomial, evaluated at each kernel-support midpoint (r_i + r_j) / 2, minus the exact
    (rho, rho u, rho w) there; RMS over all fluid pairs, per component. Used to read the
    convergence order the WENO reconstruction can deliver at a given resolution (docs/results.md).
    """
    s = build_solver(case)
    s.rates(0.0)
    nb = s.nb
    f = s.nf
    h = s.h
    par = exact.params(case.c0, case.rho0, case.rho_max, case.r0)
    sq = np.zeros(3)
    count = 0
    for i in range(f):
        row = nb.idx[nb.start[i] : nb.start[i + 1]]
        dx = s.x[row] - s.x[i]
        dz = s.z[row] - s.z[i]
        inside = dx * dx + dz * dz <= 4.0 * h * h
        dx, dz = dx[inside], dz[inside]
        mx, mz = s.x[i] + 0.5 * dx, s.z[i] + 0.5 * dz
        rho = np.empty(mx.size)
        vx = np.empty(mx.size)
        vz = np.empty(mx.size)
        exact.fill_state(mx, mz, par, rho, vx, vz)
        hx, hz = 0.5 * dx / h, 0.5 * dz / h
        B = np.stack([hx, hz, hx * hx, hz * hz, hx * hz])
        ql = s.Q[i][:, None] + s.C[i] @ B
        ex = np.stack([rho, rho * vx, rho * vz])
        sq += ((ql - ex) ** 2).sum(axis=1)
        count += mx.size
    e = np.sqrt(sq / max(count, 1))
    return {"rho": float(e[0]), "rho_u": float(e[1]), "rho_w": float(e[2]), "pairs": count}


def steady_residual(case: VortexCase) -> dict[str, float]:
    """RMS of the rates dm/dt / V and |dP/dt| / V at t = 0 over the fluid particles.

    The exact vortex is steady, so these rates, computed from the exact initial state, are the
    spatial truncation error of the scheme's operator (reconstruction, Riemann flux and the SPH
    sum of eq. 5 together); for an Eulerian case the particles sit on the lattice.
    """
    s = build_solver(case)
    s.rates(0.0)
    f = s.nf
    dm, dPx, dPz = s.D[-3:]
    V = s.V[:f]
    return {
        "mass_rate": float(np.sqrt(np.mean((dm / V) ** 2))),
        "momentum_rate": float(np.sqrt(np.mean((dPx / V) ** 2 + (dPz / V) ** 2))),
    }
