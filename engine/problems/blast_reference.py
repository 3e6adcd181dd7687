"""Reference solution of the circular blast wave: a 1-D radial finite-volume solver.

The blast wave (:mod:`engine.problems.blast_wave`) is radially symmetric, so the 2-D weakly
compressible Euler equations with the linear equation of state p = c0^2 (rho - rho0) (eq. 7)
reduce to one dimension in r, with the geometric source term of cylindrical symmetry:

    d/dt (r rho)   + d/dr (r rho u)           = 0
    d/dt (r rho u) + d/dr (r (rho u^2 + p))   = p

(``alpha = 1``; ``alpha = 0`` is the planar problem, which the tests use against the exact
Riemann solution). No SPH code is involved: this is a standard finite-volume discretisation.

* Cells of equal width dr on [0, R], the blast radius r_b on a face; cell "volumes"
  A_i = (r_{i+1/2}^2 - r_{i-1/2}^2) / 2 (per radian), face weights r_{i+1/2}. The unknowns are
  the cell averages of (rho, rho u) weighted by r, so the total mass sum A_i rho_i changes only
  by the fluxes through r = R (zero while the wave is inside: checked) - to round-off.
* Second order: MUSCL reconstruction of the primitive variables (rho, u) with the monotonised
  central limiter (``minmod`` as an option), the HLLE flux (Einfeldt's speeds; for this EOS the
  sound speed is c0 everywhere, so the Roe average of u with sqrt(rho) weights and +-c0 give the
  speeds), SSP-RK2 (Heun) in time at CFL 0.4.
* Well balanced: the momentum update is written as
  A_i d(rho u)_i/dt = -[r_{i+1/2} (F_{i+1/2} - p_i) - r_{i-1/2} (F_{i-1/2} - p_i)] + (advective
  part inside F), i.e. the source p_i (r_{i+1/2} - r_{i-1/2}) is folded into the flux
  differences. For a fluid at rest (uniform rho, u = 0) every reconstructed state equals the
  cell's, the HLLE flux (written as a central average plus a dissipation proportional to the
  state jump) returns exactly (0, p_i), and both brackets vanish exactly: rest stays rest
  bit for bit (tested), whatever r.
* Boundaries: r = 0 by symmetry (its face weight is 0; ghost cells mirror rho and flip u for the
  reconstruction), r = R transmissive (zero-gradient ghosts). R is chosen so that nothing reaches
  it before the last output (checked: the outer cells are still at rest).
* The rarefaction's tail is tracked as a characteristic: it leaves r_b with the speed u* - c0 of
  the planar Riemann problem at t = 0 (:func:`star_state`), then follows dr/dt = u(r, t) - c0
  (Heun, with the solver's own steps and u interpolated between cell centres); on reaching the
  axis it reflects into the outgoing family dr/dt = u + c0.

:func:`reference` runs the solver for a set of parameters and caches the result as an ``.npz``
file keyed by the parameters (``$WENOSPH_CACHE_DIR``, else ``$XDG_CACHE_HOME/wenosph`` or
``~/.cache/wenosph``; never in the repository), and in memory. :func:`self_convergence` runs
it at several resolutions and returns the L1 differences between successive ones and their
orders (about 1 with a shock).

The exact solution of the planar barotropic Riemann problem (:func:`star_state`,
:func:`riemann_sample`) is the test oracle: the Lax curves of p = c0^2 (rho - rho0) are, with
y = ln rho,

    rarefaction:  u* = u_K -+ c0 (y - y_K)                       (rho* <= rho_K)
    shock:        u* = u_K -+ 2 c0 sinh((y - y_K) / 2)           (rho* >  rho_K)
                  (= c0 (rho* - rho_K) / sqrt(rho* rho_K); shock speed u_K -+ c0 sqrt(rho*/rho_K))

(- for the left wave, + for the right), and the star density solves
phi_L(y) + phi_R(y) + u_R - u_L = 0 with phi_K(y) = c0 (y - y_K) or 2 c0 sinh((y - y_K)/2):
an increasing convex function of y (no vacuum can form: the rarefaction curve reaches
rho = 0 only at infinite velocity). Newton's method started at the two-rarefaction root (exact
when both waves are rarefactions, otherwise to the right of the root, as phi >= its tangent)
converges monotonically.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
from numba import njit

#: bump when the discretisation changes: cached results of other versions are not used
SOLVER_VERSION = 1
LIMITER_MINMOD = 0
LIMITER_MC = 1
LIMITERS = {"minmod": LIMITER_MINMOD, "mc": LIMITER_MC}
CFL = 0.4


# ---- the exact planar Riemann problem ---------------------------------------------------------


@njit(cache=True)
def _wave_curve(y, yk, c0):
    """(phi, dphi/dy) of one wave: c0 (y - yk) (rarefaction) or 2 c0 sinh((y - yk)/2) (shock)."""
    d = y - yk
    if d <= 0.0:
        return c0 * d, c0
    return 2.0 * c0 * math.sinh(0.5 * d), c0 * math.cosh(0.5 * d)


@njit(cache=True)
def star_state(rhoL, uL, rhoR, uR, c0):
    """Star-region (rho*, u*) of the planar barotropic Riemann problem (module docstring)."""
    yL = math.log(rhoL)
    yR = math.log(rhoR)
    du = uR - uL
    y = 0.5 * (yL + yR) - 0.5 * du / c0  # the two-rarefaction root: at or right of the root
    for _ in range(200):
        fL, dL = _wave_curve(y, yL, c0)
        fR, dR = _wave_curve(y, yR, c0)
        g = fL + fR + du
        step = g / (dL + dR)
        y -= step
        if abs(step) <= 1e-15 * max(1.0, abs(y)):
            break
    fL, _ = _wave_curve(y, yL, c0)
    fR, _ = _wave_curve(y, yR, c0)
    return math.exp(y), 0.5 * (uL + uR) + 0.5 * (fR - fL)


def riemann_sample(rhoL, uL, rhoR, uR, c0, xi):
    """Exact (rho, u) of the planar Riemann problem at the similarity variable xi = x / t."""
    xi = np.asarray(xi, dtype=np.float64)
    rs, us = star_state(rhoL, uL, rhoR, uR, c0)
    rho = np.empty_like(xi)
    u = np.empty_like(xi)
    # left wave
    if rs > rhoL:
        s = uL - c0 * math.sqrt(rs / rhoL)
        left = xi < s
        rho[left], u[left] = rhoL, uL
        fan = np.zeros_like(left)
    else:
        head, tail = uL - c0, us - c0
        left = xi < head
        fan = (xi >= head) & (xi < tail)
        rho[left], u[left] = rhoL, uL
        u[fan] = xi[fan] + c0
        rho[fan] = rhoL * np.exp((uL - u[fan]) / c0)
    done = left | fan
    # right wave
    if rs > rhoR:
        s = uR + c0 * math.sqrt(rs / rhoR)
        right = (xi > s) & ~done
        rfan = np.zeros_like(right)
    else:
        head, tail = uR + c0, us + c0
        right = (xi > head) & ~done
        rfan = (xi > tail) & (xi <= head) & ~done
        u[rfan] = xi[rfan] - c0
        rho[rfan] = rhoR * np.exp((u[rfan] - uR) / c0)
    rho[right], u[right] = rhoR, uR
    star = ~(done | right | rfan)
    rho[star], u[star] = rs, us
    return rho, u


# ---- the finite-volume solver ------------------------------------------------------------------


@njit(cache=True, inline="always")
def _limit(a, b, code):
    """Limited slope from the backward and forward differences a, b."""
    if a * b <= 0.0:
        return 0.0
    if code == LIMITER_MINMOD:
        return a if abs(a) < abs(b) else b
    # monotonised central: minmod(2a, (a + b)/2, 2b)
    c = 0.5 * (a + b)
    m = min(abs(2.0 * a), abs(c), abs(2.0 * b))
    return m if a > 0.0 else -m


@njit(cache=True, inline="always")
def _hlle(rL, uL, rR, uR, c0, rho0):
    """HLLE flux (mass, momentum) of p = c0^2 (rho - rho0), in central + dissipation form.

    Equal states give exactly F(U) (the jump terms vanish and 0.5 (F + F) = F): a fluid at rest
    stays at rest.
    """
    c2 = c0 * c0
    mL = rL * uL
    mR = rR * uR
    fL0 = mL
    fR0 = mR
    fL1 = mL * uL + c2 * (rL - rho0)
    fR1 = mR * uR + c2 * (rR - rho0)
    sl = math.sqrt(rL)
    sr = math.sqrt(rR)
    ut = (sl * uL + sr * uR) / (sl + sr)  # Roe average (the sound speed is c0 everywhere)
    sL = min(uL - c0, ut - c0)
    sR = max(uR + c0, ut + c0)
    if sL >= 0.0:
        return fL0, fL1
    if sR <= 0.0:
        return fR0, fR1
    # F = (sR FL - sL FR + sL sR (UR - UL)) / (sR - sL), rewritten around the average
    a = (sR + sL) / (sR - sL)
    b = sL * sR / (sR - sL)
    f0 = 0.5 * (fL0 + fR0) - 0.5 * a * (fR0 - fL0) + b * (rR - rL)
    f1 = 0.5 * (fL1 + fR1) - 0.5 * a * (fR1 - fL1) + b * (mR - mL)
    return f0, f1


@njit(cache=True)
def _rates(rho, m, face_w, vol, cyl, c0, rho0, limiter, drho, dm, work):
    """Semi-discrete rates of the cell averages (rho, rho u); see the module docstring."""
    n = rho.shape[0]
    # primitive variables with two ghost cells on each side
    R = work[0]
    U = work[1]
    for i in range(n):
        R[i + 2] = rho[i]
        U[i + 2] = m[i] / rho[i]
    if cyl:
        # the axis: mirror rho, flip u (symmetry)
        R[1], U[1] = R[2], -U[2]
        R[0], U[0] = R[3], -U[3]
    else:
        R[1], U[1] = R[2], U[2]
        R[0], U[0] = R[2], U[2]
    R[n + 2], U[n + 2] = R[n + 1], U[n + 1]
    R[n + 3], U[n + 3] = R[n + 1], U[n + 1]
    F0 = work[2]
    F1 = work[3]
    # face k (k = 0..n) lies between cells k - 1 and k (extended index k + 1 and k + 2)
    for k in range(n + 1):
        a = k + 1
        b = k + 2
        sra = _limit(R[a] - R[a - 1], R[a + 1] - R[a], limiter)
        sua = _limit(U[a] - U[a - 1], U[a + 1] - U[a], limiter)
        srb = _limit(R[b] - R[b - 1], R[b + 1] - R[b], limiter)
        sub = _limit(U[b] - U[b - 1], U[b + 1] - U[b], limiter)
        f0, f1 = _hlle(
            R[a] + 0.5 * sra, U[a] + 0.5 * sua, R[b] - 0.5 * srb, U[b] - 0.5 * sub, c0, rho0
        )
        F0[k] = f0
        F1[k] = f1
    c2 = c0 * c0
    for i in range(n):
        wl = face_w[i]
        wr = face_w[i + 1]
        drho[i] = -(wr * F0[i + 1] - wl * F0[i]) / vol[i]
        if cyl:
            # well balanced: the source p_i (wr - wl) folded into the flux differences
            p = c2 * (rho[i] - rho0)
            dm[i] = -(wr * (F1[i + 1] - p) - wl * (F1[i] - p)) / vol[i]
        else:
            dm[i] = -(F1[i + 1] - F1[i]) / vol[i]


@njit(cache=True, inline="always")
def _u_at(r, m, rho, dr):
    """u at radius r >= 0, linear between cell centres (odd extension through the axis)."""
    n = rho.shape[0]
    s = r / dr - 0.5
    if s <= 0.0:
        # between the mirror cell (-u_0 at -dr/2) and cell 0
        u0 = m[0] / rho[0]
        return u0 * (r / (0.5 * dr))
    k = int(s)
    if k >= n - 1:
        return m[n - 1] / rho[n - 1]
    w = s - k
    return (1.0 - w) * m[k] / rho[k] + w * m[k + 1] / rho[k + 1]


@njit(cache=True)
def _advance(state, grid, par, window, chars):
    """SSP-RK2 steps from t onto t_out (equal steps, the last lands on t_out); returns steps.

    ``state`` = (rho, m) advanced in place; ``grid`` = (face_w, vol, cylindrical, dr);
    ``par`` = (c0, rho0, limiter, cfl); ``window`` = (t, t_out); ``chars`` = (track, family):
    track (k,) radii of tracked characteristics, family (k,) -1 (dr/dt = u - c0) or +1 (u +
    c0), updated in place (Heun, reflected at the axis).
    """
    rho, m = state
    face_w, vol, cyl, dr = grid
    c0, rho0, limiter, cfl = par
    t, t_out = window
    track, family = chars
    n = rho.shape[0]
    work = np.empty((4, n + 4))
    d0 = np.empty(n)
    d1 = np.empty(n)
    r1 = np.empty(n)
    m1 = np.empty(n)
    steps = 0
    while t < t_out:
        smax = 0.0
        for i in range(n):
            smax = max(smax, abs(m[i] / rho[i]) + c0)
        dt_cfl = cfl * dr / smax
        rem = t_out - t
        k = math.ceil(rem / dt_cfl)
        dt = rem / k if k > 1 else rem
        # tracked characteristics, first slope at t^n
        nt = track.shape[0]
        k1 = np.empty(nt)
        for j in range(nt):
            k1[j] = _u_at(track[j], m, rho, dr) + family[j] * c0
        _rates(rho, m, face_w, vol, cyl, c0, rho0, limiter, d0, d1, work)
        for i in range(n):
            r1[i] = rho[i] + dt * d0[i]
            m1[i] = m[i] + dt * d1[i]
        _rates(r1, m1, face_w, vol, cyl, c0, rho0, limiter, d0, d1, work)
        for i in range(n):
            rho[i] = 0.5 * (rho[i] + r1[i] + dt * d0[i])
            m[i] = 0.5 * (m[i] + m1[i] + dt * d1[i])
        for j in range(nt):
            rp = track[j] + dt * k1[j]
            if rp < 0.0:
                # through the axis: the incoming characteristic leaves as an outgoing one (an
                # Euler step for this one step, u ~ 0 there)
                track[j] = -rp
                family[j] = -family[j]
                continue
            k2 = _u_at(rp, m, rho, dr) + family[j] * c0
            track[j] = max(0.0, track[j] + 0.5 * dt * (k1[j] + k2))
        t = t_out if k <= 1 else t + dt
        steps += 1
    return steps


def smooth_step(r, r_b: float, width: float) -> np.ndarray:
    """1 inside r_b, 0 outside; with width > 0 the C1 ramp 0.5 (1 - sin(pi (r - r_b) / width))
    over |r - r_b| <= width / 2 (with width 0, exactly 1/2 at r = r_b)."""
    r = np.asarray(r, dtype=np.float64)
    if width <= 0.0:
        return np.where(r < r_b, 1.0, np.where(r > r_b, 0.0, 0.5))
    xi = np.clip((r - r_b) / width, -0.5, 0.5)
    return 0.5 * (1.0 - np.sin(np.pi * xi))


@dataclass(frozen=True)
class Params:
    """What a reference solution depends on (its cache key)."""

    c0: float = 1.0
    rho0: float = 1.0
    radius: float = 0.25  # r_b
    jump: float = 0.05  # (rho_in - rho0) / rho0
    width: float = 0.0  # smoothing width of the initial step (absolute), 0: sharp
    times: tuple[float, ...] = (0.25,)  # output times, seconds
    cells: int = 2048  # cells per r_b
    limiter: str = "mc"
    geometry: str = "cylindrical"  # or "planar" (tests)
    version: int = field(default=SOLVER_VERSION)

    @property
    def dr(self) -> float:
        return self.radius / self.cells

    @property
    def outer(self) -> float:
        """R: beyond every wave until the last output (the shock is slower than
        c0 sqrt(rho_in / rho0), the speed of the initial planar shock's upper bound)."""
        reach = self.c0 * math.sqrt(1.0 + self.jump) * max(self.times) * 1.1
        return self.radius + 0.5 * self.width + reach + 0.25 * self.radius

    def key(self) -> str:
        blob = json.dumps(asdict(self), sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:24]


@dataclass
class Reference:
    """A reference solution: cell centres r, and rho, u at each output time."""

    params: Params
    r: np.ndarray
    rho: np.ndarray  # (ntimes, ncells)
    u: np.ndarray
    tail: np.ndarray  # (ntimes,) radius of the rarefaction's tail
    mass: np.ndarray  # (ntimes + 1,) sum A_i rho_i at t = 0 and each output
    steps: int

    def index(self, t: float) -> int:
        times = np.asarray(self.params.times)
        k = int(np.argmin(np.abs(times - t)))
        if not math.isclose(times[k], t, rel_tol=1e-12, abs_tol=1e-15):
            raise KeyError(f"no reference at t = {t}; computed at {self.params.times}")
        return k

    def at(self, t: float, r) -> tuple[np.ndarray, np.ndarray]:
        """(rho, u) at radii r (linear between cell centres; rest beyond the grid)."""
        k = self.index(t)
        p = self.params
        r = np.asarray(r, dtype=np.float64)
        # u is odd through the axis, rho even: extend by the mirror cell
        rr = np.concatenate(([-self.r[0]], self.r))
        rho = np.interp(r, rr, np.concatenate(([self.rho[k, 0]], self.rho[k])), right=p.rho0)
        u = np.interp(r, rr, np.concatenate(([-self.u[k, 0]], self.u[k])), right=0.0)
        return rho, u

    def shock(self, t: float) -> tuple[float, float]:
        """(shock radius, density just behind it) of the reference at time t.

        The outermost cell whose density differs from rho0 by more than 1 % of the initial
        jump is the shock's foot; the largest density within 0.05 r_b inside it is the
        post-shock state rho_s; the radius where rho crosses (rho0 + rho_s) / 2 (linear between
        cells) is the shock's.
        """
        k = self.index(t)
        p = self.params
        rho = self.rho[k]
        d = np.abs(rho - p.rho0)
        big = np.flatnonzero(d > 0.01 * abs(p.jump) * p.rho0)
        if big.size == 0:
            return math.nan, p.rho0
        foot = int(big[-1])
        lo = max(0, foot - max(4, int(round(0.05 * p.cells))))
        post = float(rho[lo : foot + 1].max())
        half = 0.5 * (post + p.rho0)
        j = foot
        while j > lo and rho[j] < half:
            j -= 1
        # rho[j] >= half > rho[j + 1]
        r0, r1 = self.r[j], self.r[j + 1]
        f0, f1 = rho[j], rho[j + 1]
        rs = r0 + (half - f0) / (f1 - f0) * (r1 - r0) if f1 != f0 else r0
        return float(rs), post


def grid(n: int, dr: float, cylindrical: bool):
    """(faces, centres, face weights, cell volumes) of n cells of width dr from r = 0."""
    faces = dr * np.arange(n + 1)
    r = 0.5 * (faces[:-1] + faces[1:])
    if cylindrical:
        return faces, r, faces.copy(), 0.5 * (faces[1:] ** 2 - faces[:-1] ** 2)
    return faces, r, np.ones(n + 1), np.full(n, dr)


def evolve(
    rho: np.ndarray,
    u: np.ndarray,
    dr: float,
    times,
    c0: float,
    rho0: float,
    cylindrical: bool = True,
    limiter: str = "mc",
    track: tuple[float, float, float] | None = None,
):
    """Advance cell averages (rho, u) on cells of width dr from r = 0 to each output time.

    ``track`` = (r, family, speed): a characteristic (family -1: dr/dt = u - c0, +1: u + c0)
    leaving r with the given speed for the first 4 dr / c0 (a fan starts at a point), then
    following the flow. Returns (rho (ntimes, n), u (ntimes, n), tracked radii (ntimes,),
    mass sum A_i rho_i at t = 0 and at each output (ntimes + 1,), steps).
    """
    rho = np.array(rho, dtype=np.float64)
    m = rho * np.asarray(u, dtype=np.float64)
    n = rho.size
    _, _, face_w, vol = grid(n, dr, cylindrical)
    times = tuple(float(t) for t in times)
    if times[0] < 0.0 or any(b <= a for a, b in zip(times, times[1:], strict=False)):
        raise ValueError(f"output times must be >= 0 and strictly increasing, got {times}")
    lim = LIMITERS[limiter]
    none = np.zeros(0)
    trk = np.array([track[0] if track else 0.0])
    fam = np.array([track[1] if track else -1.0])
    t_start = 4.0 * dr / c0 if track else 0.0
    out_rho, out_u, tails, mass = [], [], [], [float(np.sum(vol * rho))]
    t = 0.0
    steps = 0
    for t_out in times:
        if t < t_start:
            # the characteristic's first cells at its initial speed
            t1 = min(t_out, t_start)
            steps += _advance(
                (rho, m),
                (face_w, vol, cylindrical, dr),
                (c0, rho0, lim, CFL),
                (t, t1),
                (none, none),
            )
            trk[0] = track[0] + track[2] * t1
            t = t1
        tr, fa = (trk, fam) if track else (none, none)
        steps += _advance(
            (rho, m), (face_w, vol, cylindrical, dr), (c0, rho0, lim, CFL), (t, t_out), (tr, fa)
        )
        t = t_out
        out_rho.append(rho.copy())
        out_u.append(m / rho)
        tails.append(float(trk[0]) if track else math.nan)
        mass.append(float(np.sum(vol * rho)))
    return np.array(out_rho), np.array(out_u), np.array(tails), np.array(mass), steps


def solve(p: Params) -> Reference:
    """Run the solver for ``p`` (no cache); see the module docstring."""
    if p.geometry not in ("cylindrical", "planar"):
        raise ValueError(f"geometry must be cylindrical or planar, got {p.geometry!r}")
    cyl = p.geometry == "cylindrical"
    dr = p.dr
    n = int(math.ceil(p.outer / dr))
    faces, r, _, _ = grid(n, dr, cyl)
    rho = p.rho0 * (1.0 + p.jump * _cell_step(faces, p.radius, p.width, cyl))
    # the tail of the rarefaction leaves r_b with u* - c0 of the planar problem at t = 0
    _, us = star_state(p.rho0 * (1.0 + p.jump), 0.0, p.rho0, 0.0, p.c0)
    out_rho, out_u, tails, mass, steps = evolve(
        rho, np.zeros(n), dr, p.times, p.c0, p.rho0, cyl, p.limiter, (p.radius, -1.0, us - p.c0)
    )
    edge = slice(int(0.95 * n), n)
    moved = np.max(np.abs(out_rho[-1, edge] - p.rho0)) + np.max(np.abs(out_u[-1, edge]))
    if moved > 1e-12 * max(p.jump, 1e-3):
        raise RuntimeError(f"the wave reached the outer boundary r = {faces[-1]:g}")
    return Reference(p, r, out_rho, out_u, tails, mass, steps)


def _cell_step(faces: np.ndarray, r_b: float, width: float, cyl: bool) -> np.ndarray:
    """Cell averages (r-weighted) of smooth_step over each cell, by 8-point Gauss quadrature."""
    xg, wg = np.polynomial.legendre.leggauss(8)
    a, b = faces[:-1, None], faces[1:, None]
    rq = 0.5 * (a + b) + 0.5 * (b - a) * xg[None, :]
    w = wg[None, :] * (rq if cyl else 1.0)
    # a sharp step sits on a face (r_b = cells * dr): each cell is entirely in or out
    return np.sum(w * smooth_step(rq, r_b, width), axis=1) / np.sum(w, axis=1)


# ---- cache ------------------------------------------------------------------------------------


def cache_dir() -> Path:
    """Where reference solutions are kept (never the repository)."""
    env = os.environ.get("WENOSPH_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "wenosph"


def _path(p: Params) -> Path:
    return cache_dir() / "blast_reference" / f"{p.key()}.npz"


def _load(path: Path, p: Params) -> Reference | None:
    try:
        with np.load(path) as d:
            return Reference(p, d["r"], d["rho"], d["u"], d["tail"], d["mass"], int(d["steps"]))
    except (OSError, KeyError, ValueError):
        return None


def _save(path: Path, ref: Reference) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
        with os.fdopen(fd, "wb") as fh:
            np.savez(
                fh, r=ref.r, rho=ref.rho, u=ref.u, tail=ref.tail, mass=ref.mass, steps=ref.steps
            )
        os.replace(tmp, path)
    except OSError:  # a read-only cache only costs recomputation
        pass


@lru_cache(maxsize=32)
def reference(p: Params) -> Reference:
    """The reference solution for ``p``: from memory, from the cache directory, or computed."""
    path = _path(p)
    if path.exists():
        ref = _load(path, p)
        if ref is not None and ref.rho.shape[0] == len(p.times):
            return ref
    ref = solve(p)
    _save(path, ref)
    return ref


# ---- self-convergence -------------------------------------------------------------------------


def restrict(fine: np.ndarray, vol_fine: np.ndarray) -> np.ndarray:
    """Volume-weighted averages of pairs of fine cells (the coarse grid's cell averages)."""
    n = fine.shape[-1] // 2
    a = (fine[..., : 2 * n] * vol_fine[: 2 * n]).reshape(*fine.shape[:-1], n, 2).sum(-1)
    return a / vol_fine[: 2 * n].reshape(n, 2).sum(-1)


def self_convergence(p: Params, levels: int = 4) -> list[dict]:
    """Runs at cells / 2^(levels-1) ... cells per r_b; L1 differences of rho between each
    resolution and the next finer (restricted onto the coarser grid) at the last output time,
    relative to the initial jump: ``l1_diff`` the area-weighted mean over the grid's disc,
    ``l1_integral`` the integral over the plane; with their orders."""
    runs = []
    for k in range(levels):
        q = Params(**{**asdict(p), "cells": p.cells // 2 ** (levels - 1 - k)})
        runs.append(reference(q))
    cyl = p.geometry == "cylindrical"
    rows = []
    for k in range(levels - 1):
        c, f = runs[k], runs[k + 1]
        vol_f = grid(f.r.size, f.params.dr, cyl)[3]
        fr = restrict(f.rho[-1], vol_f)
        nc = min(c.r.size, fr.size)
        vol_c = grid(nc, c.params.dr, cyl)[3]
        diff = np.abs(c.rho[-1, :nc] - fr[:nc])
        jump = p.jump * p.rho0
        l1 = float(np.sum(vol_c * diff) / np.sum(vol_c)) / jump
        # the same as an integral over the plane (2 pi sum A_i |d_i|), comparable with a 2-D
        # run's box-mean error times the box's area
        integral = (2.0 * math.pi if cyl else 1.0) * float(np.sum(vol_c * diff)) / jump
        rows.append(
            {
                "cells": c.params.cells,
                "finer": f.params.cells,
                "l1_diff": l1,
                "l1_integral": integral,
            }
        )
    for k in range(1, len(rows)):
        rows[k]["order"] = math.log2(rows[k - 1]["l1_diff"] / rows[k]["l1_diff"])
    return rows


__all__ = [
    "Params",
    "Reference",
    "cache_dir",
    "reference",
    "riemann_sample",
    "self_convergence",
    "smooth_step",
    "solve",
    "star_state",
]
