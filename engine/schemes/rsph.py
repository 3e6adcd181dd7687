"""ALE Riemann SPH (paper eqs. 5, 6, 10; docs/spec.md 3.2): the scheme, a conductor.

State per particle: position r, volume V, mass m = V rho, momentum P = V rho v. The rates and
their pair passes are :mod:`engine.numerics.layer.rsph`; this module holds the state, builds
the physics once from the options (the Riemann solver, the equation of state, the viscosity, the
wall rule, the body force: values of :mod:`engine.numerics.physics` and
:mod:`engine.numerics.riemann`), and at each stage fills what the passes read (the
reconstruction, the face states, the renormalisation, the dissipation factors) and calls them.

Reconstructions: constant, MUSCL (:mod:`engine.numerics.muscl`) or WENO
(:mod:`engine.numerics.weno`). Transport: Lagrangian v0 = v, Eulerian v0 = 0, ALE shifting
v0 = v - A h |v| grad C, or the particle regularisation v0 = v - B (h^2 / dt_ref) grad C
(docs/design.md).

Boundary particles have no reconstruction of their own: each fluid-boundary pair is a face
whose Q_R the wall rule gives from the face's data: the state the boundary prescribes at the
pair midpoint (:class:`~engine.numerics.physics.FaceStates`, with MUSCL and WENO) or the
boundary particle's own state (:class:`~engine.numerics.physics.OwnState`, with the constant
reconstruction).
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from ..numerics.basis import ncoef
from ..numerics.containers import Faces, WenoParams, no_faces, stencil_scale
from ..numerics.fit import FIT_CODES, FORM_CODES, WEIGHT_CODES
from ..numerics.layer.forces import add_body_force
from ..numerics.layer.rsph import (
    DIV_CORRECTED1,
    DIV_RENORMALISED,
    DIVERGENCE_CODES,
    RECON_CODES,
    RECON_CONSTANT,
    RECON_MUSCL,
    RECON_WENO,
    TENSOR_FORMS,
    Recon,
    RSPHParams,
    RSPHPhysics,
    RSPHRates,
    RSPHState,
    face_midpoints,
    face_offsets,
    hydrostatic_slopes,
    make_stage,
    particle_fluxes,
    renormalisation,
    rsph_fit_divergence,
    rsph_gather,
    rsph_pair_terms,
)
from ..numerics.muscl import LIMITER_CODES, sph_gradients
from ..numerics.operators import grad_partition_vec
from ..numerics.pairs import build_pairs
from ..numerics.physics import (
    USES_FACES,
    USES_WALL_DATA,
    FaceStates,
    OwnState,
    WallMirror,
    viscous_dt,
)
from ..numerics.surface import LAMBDA_INTERIOR, drop_sparse_gradients, project_tangential
from ..numerics.walls import FluidState
from ..numerics.weno import (
    REUSE_NONE,
    REUSE_READ,
    REUSE_STORE,
    STENCIL_CODES,
    STENCILS_ADAPTIVE,
    STENCILS_ALL,
    STENCILS_CENTRAL,
    adaptive_coefficients,
    central_coefficients,
    weno_coefficients,
)
from .base import BlowUp, Scheme, put_state


@njit(cache=True, error_model="numpy")
def rsph_limits(m, Px, Pz, dm, dPx, dPz, f):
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


@njit(cache=True, error_model="numpy")
def rsph_bad(m, V, Px, Pz, x, z, f, vlim):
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


class RSPH(Scheme):
    """ALE Riemann SPH with constant, MUSCL or WENO reconstruction; see the module docstring."""

    name = "rsph"
    state_keys = ("m", "Px", "Pz", "shift_x", "shift_z")
    counter_keys = ("fallbacks", "flagged", "surface_count", "reconstructions", "dropped")

    def __init__(self, setup, options):
        super().__init__(setup, options)
        o = options
        p = self.particles
        n = p.n
        f = p.nf
        rho = np.asarray(setup.rho, dtype=np.float64)
        self.m = rho * p.V
        self.Px = self.m * np.asarray(setup.vx, dtype=np.float64)
        self.Pz = self.m * np.asarray(setup.vz, dtype=np.float64)
        self.Q = np.empty((n, 3))
        self.v0 = np.zeros((2, n))  # the transport velocity, a row a dimension
        self.nc = ncoef(o.degree)
        self.C = np.zeros((f, 3, self.nc))
        self.grad = np.zeros((f, 3, 2))
        self.fallback = np.zeros(f, np.int8)
        self.D = [np.zeros(f) for _ in range(4)]  # dV, dm, dPx, dPz
        self._out = RSPHRates(*self.D)
        self._recon = RECON_CODES[o.reconstruction]
        self._divergence = DIVERGENCE_CODES[o.divergence]
        h = p.h
        # under a body force the constant reconstruction extrapolates each state to the face
        # with the hydrostatic gradient (well-balanced: still water stays still), a linear
        # reconstruction the pair passes evaluate like WENO's coefficients (hydrostatic_slopes)
        self._hydrostatic = self._recon == RECON_CONSTANT and self.forced and o.well_balanced
        recon = RECON_WENO if self._hydrostatic else self._recon
        self.par = RSPHParams(h, recon, LIMITER_CODES[o.limiter], self._divergence)
        # the physics, once: at a solid wall Q_R is the fluid's state mirrored in it; else, with
        # MUSCL or WENO a boundary particle's Q_R is the state its boundary prescribes at the
        # face, with the constant reconstruction its own state
        if self.boundary.follows_fluid:
            wall = WallMirror()
        elif self._recon == RECON_CONSTANT:
            wall = OwnState()
        else:
            wall = FaceStates()
        self.physics = RSPHPhysics(self.riemann, self.eos, self.viscosity, wall)
        self._face_data = isinstance(wall, USES_FACES)
        self._wall_data = isinstance(wall, USES_WALL_DATA)
        # each particle's dissipation factor (riemann_dissipation) and renormalisation matrix
        self.phi = np.ones(n) if o.riemann_dissipation != "none" else np.zeros(n)
        self.L = np.zeros((f if self._divergence == DIV_RENORMALISED else 1, 2, 2))
        self._tensor = self._divergence in TENSOR_FORMS
        self._fit_nc = 2 if self._divergence == DIV_CORRECTED1 else 9
        self._Y = np.zeros((f if self._tensor else 0, 8))
        self.weno = WenoParams(
            h,
            FIT_CODES[o.fit],
            FORM_CODES[o.csph_form],
            WEIGHT_CODES[o.mls_weight],
            o.weno_lambda,
            1.0,
            o.weno_eps,
            o.weno_power,
            o.sigma == "scaled",
            STENCIL_CODES[o.weno_stencils],
            o.weno_sensor,
            stencil_scale(ncoef(o.degree)),
        )
        self._stencils = STENCIL_CODES[o.weno_stencils]
        self.sensor = np.zeros(f)
        self._targets = np.arange(f, dtype=np.int64)
        self.flagged = 0  # particles given the nine stencils, summed over stages (adaptive)
        self._lagrangian = o.transport in ("lagrangian", "shifting", "regularised")
        self._shifting = o.transport in ("shifting", "regularised")
        # the free surface enters the rates through the shifting's projection and MUSCL's
        # fallback only (WENO's sectors count their own members): otherwise it is detected for
        # the summary and the snapshots alone, as standard SPH does
        self.surface_in_rates = self._shifting or self._recon == RECON_MUSCL
        self.shift_x = np.zeros(f)
        self.shift_z = np.zeros(f)
        # reuse_reconstruction: the stage that made the latest C / grad (_reuses); None when
        # there is none to reuse (before the first, after a restore without one, or made
        # outside a step)
        self._reuse = o.reuse_reconstruction
        self._recon_stage: str | None = None
        self.reconstructions = 0  # reconstructions done, summed over the run
        self.dropped = 0  # WENO's lateral stencils left out of a combination, summed
        self._dropped = np.zeros(1, np.int64)
        self._stored = False
        self._cache = (REUSE_NONE, np.zeros((1, 1, 1, 1)), np.zeros((1, 1)))
        # every fluid-boundary pair is a face, whose data the wall rule reads
        self._needs_faces = self.boundary.count > 0
        if self._needs_faces and self._face_data and not self.boundary.has_faces:
            raise ValueError(
                f"{o.reconstruction} needs face states of the boundary particles, which "
                f"{type(self.boundary).__name__} does not give"
            )
        self.faces: Faces = no_faces()
        self._faces_version = -1
        self._pairs_version = -1
        self.pairs = None
        self.F = np.zeros((0, 4))
        self.refresh()

    @property
    def v0x(self) -> np.ndarray:
        return self.v0[0]

    @property
    def v0z(self) -> np.ndarray:
        return self.v0[1]

    @property
    def radius_factor(self) -> float:
        """The rows' radius in units of h (:meth:`~engine.schemes.options.SchemeOptions.
        row_factor`: WENO's lateral stencils everywhere, or the kernel support; the adaptive
        WENO builds 4h rows for the particles that need them, stage by stage)."""
        return self.options.row_factor()

    def conserved(self):
        return [self.particles.V, self.m, self.Px, self.Pz]

    def transport(self):
        return self.v0x, self.v0z

    def set_boundary(self, bs):
        p = self.particles
        f = p.nf
        p.V[f:] = bs.V
        self.m[f:] = bs.rho * bs.V
        self.Px[f:] = self.m[f:] * bs.vx
        self.Pz[f:] = self.m[f:] * bs.vz
        self.Q[f:, 0] = bs.rho
        self.Q[f:, 1] = bs.rho * bs.vx
        self.Q[f:, 2] = bs.rho * bs.vz
        self.v0x[f:] = bs.v0x
        self.v0z[f:] = bs.v0z

    def wall_fluid(self):
        Q = self.Q
        return FluidState(Q[:, 0], Q[:, 1], Q[:, 2], True)

    def refresh(self):
        """Q and v0 of the fluid particles from (V, m, P)."""
        f = self.nf
        V = self.particles.V
        np.divide(self.m[:f], V[:f], out=self.Q[:f, 0])
        np.divide(self.Px[:f], V[:f], out=self.Q[:f, 1])
        np.divide(self.Pz[:f], V[:f], out=self.Q[:f, 2])
        if self._lagrangian:
            np.divide(self.Px[:f], self.m[:f], out=self.v0x[:f])
            np.divide(self.Pz[:f], self.m[:f], out=self.v0z[:f])
            if self._shifting:
                # v0 = v + dv_shift; the shift is the one of the latest stage (docs/spec.md 6:
                # at the corrector v0^{n+1} is implicit and takes the value at n + 1/2)
                self.v0x[:f] += self.shift_x
                self.v0z[:f] += self.shift_z
        else:
            self.v0x[:f] = 0.0
            self.v0z[:f] = 0.0

    #: the stage that reuses, and the stage whose reconstruction it reuses
    _REUSE_FROM = {"predictor": ("predictor", "corrector"), "corrector": ("corrector", "predictor")}

    def _reuses(self) -> bool:
        """Whether this stage keeps the latest reconstruction (``reuse_reconstruction``)
        instead of computing its own: its C (WENO) or grad (MUSCL) about each particle, added
        to the stage's own Q_i at the stage's positions.

        "corrector": the corrector reuses its predictor's, made from U^n: the slopes are off by
        O(dt), the corrector's rates by O(dt) and the step by O(dt^2), first order in time (on
        the reconstruction's part of the rates alone). "predictor": each predictor reuses the
        previous step's corrector's, made from U^(n-1/2): the predictor's rates are off by
        O(dt), its state U^(n+1/2) by O(dt^2), the corrector's rates by O(dt^2) and the step by
        O(dt^3), second order as the pec integrator is (engine.integrator). Either way one
        reconstruction a step. A stage reuses only a reconstruction the other stage made: an
        evaluation outside a step (stage None) reconstructs and is never reused, and so does
        the first step's predictor ("predictor") and a predictor after a restore from a state
        without the saved reconstruction."""
        if self._reuse == "none" or self._recon_stage is None:
            return False
        stage, made_by = self._REUSE_FROM[self._reuse]
        return self.stage_name == stage and self._recon_stage == made_by

    #: the reconstruction a "predictor" reuse carries from one step to the next
    _recon_keys = ("C", "grad", "sensor")

    def state_arrays(self):
        """With ``reuse_reconstruction = "predictor"`` the latest reconstruction is part of the
        state between steps (the next predictor reads it): saved, so that a resumed run is the
        uninterrupted one."""
        out = super().state_arrays()
        if self._reuse == "predictor" and self._recon_stage == "corrector":
            out.update({f"recon.{k}": getattr(self, k).copy() for k in self._recon_keys})
        return out

    def restore(self, arrays):
        super().restore(arrays)
        self._recon_stage = None
        saved = {f"recon.{k}": getattr(self, k) for k in self._recon_keys}
        if self._reuse == "predictor" and set(saved) <= set(arrays):
            put_state(arrays, saved)
            self._recon_stage = "corrector"

    def _weno_cache(self):
        """Keep the WENO matrices' inverses when no particle ever moves (Eulerian transport).

        Positions and volumes are then fixed (dV/dt = 0 exactly with v0 = 0 everywhere), so
        the corrected-SPH matrices of every stencil are constant; 9 x 25 numbers a particle
        (145 MB at R/dx = 160).
        """
        o = self.options
        if self.moving or o.fit != "csph" or o.weno_stencils != "all":
            return self._cache
        if self._stored:
            return (REUSE_READ, self._cache[1], self._cache[2])
        nsys = self.nc + 1 if o.csph_form == "full" else self.nc
        self._cache = (REUSE_STORE, np.zeros((self.nf, 9, nsys, nsys)), np.zeros((self.nf, 9)))
        return self._cache

    def _update_shift(self, rows) -> None:
        """ALE shifting velocity dv = -A h |v| grad C_i at the current positions (docs/spec.md 5).

        Written as a velocity, so it does not grow as 1 / dt: particles drift from dense to
        sparse regions at a fraction A h grad C of their own speed (the form of DualSPHysics'
        shifting; Lind et al. 2012 for its Fickian origin). Boundary particles are not shifted.
        """
        f = self.nf
        grad_partition_vec(self.particles.points(), rows, self.h, self.shift_x, self.shift_z)
        o = self.options
        if o.transport == "regularised":
            # a displacement -B h^2 grad C per acoustic step dt_ref = cfl h / c0, as a velocity:
            # independent of the flow speed, so that particles at rest are regularised too
            k = -o.regularisation * self.h * self.fluid.c0 / o.cfl
            self.shift_x *= k
            self.shift_z *= k
        else:
            speed = np.hypot(self.Px[:f], self.Pz[:f])
            np.divide(speed, self.m[:f], out=speed)
            k = -o.shift_coefficient * self.h
            self.shift_x *= k * speed
            self.shift_z *= k * speed
        if self.surface is not None:
            # no component normal to the free surface in its layer (Lind et al. 2012, Sun et
            # al. 2017): grad C points into the fluid there, and would carry particles out
            project_tangential(self.surface, LAMBDA_INTERIOR, self.shift_x, self.shift_z)

    def stats(self) -> dict[str, float]:
        out = super().stats()
        if self._recon == RECON_WENO and self._stencils == STENCILS_ADAPTIVE:
            done = max(self.reconstructions, 1)
            out["weno_flagged_fraction"] = self.flagged / (done * max(self.nf, 1))
        if self._recon == RECON_WENO and self._stencils != STENCILS_CENTRAL:
            # of the eight lateral stencils, how many a particle's reconstruction left out (too
            # few members, as across a free surface, or ill-conditioned), on the mean over the
            # fluid particles (with adaptive stencils only the flagged ones have lateral
            # stencils; a particle whose central fit failed is not counted)
            done = max(self.reconstructions, 1)
            out["weno_lateral_dropped"] = self.dropped / (done * max(self.nf, 1))
        return out

    def _fill_faces(self, t, rows) -> None:
        """The wall rule's data at every fluid-boundary face of the rows: the boundary's
        states at the pair midpoints, or the boundary particles' own states."""
        t0 = time.perf_counter()
        pts = self.particles.points()
        fresh = self._faces_version != self.lists.version
        if fresh:
            start = face_offsets(rows)
            nface = int(start[-1])
            self.faces = Faces(start, np.empty((nface, 3)))
            self._xm = np.empty(nface)
            self._zm = np.empty(nface)
            self._jf = np.empty(nface, np.int64)
            self._faces_version = self.lists.version
        own_hydrostatic = self._hydrostatic and not (self._face_data or self._wall_data)
        if fresh or self._face_data or own_hydrostatic:
            # the midpoints move with the particles; the faces' boundary particles change only
            # with the rows
            face_midpoints(pts, rows, self.faces.start, self._xm, self._zm, self._jf)
        Qf = self.faces.Q
        if self._wall_data:
            np.take(self.boundary.face_data(t), self._jf - self.nf, axis=0, out=Qf)
        elif self._face_data:
            rho, vx, vz = self.boundary.face_states(t, self._xm, self._zm)
            Qf[:, 0] = rho
            np.multiply(rho, vx, out=Qf[:, 1])
            np.multiply(rho, vz, out=Qf[:, 2])
        else:
            np.take(self.Q, self._jf, axis=0, out=Qf)
            if own_hydrostatic:
                # the boundary particle's state carried to the face as the fluid's is
                # (hydrostatic_slopes), so that the two sides of a still face agree
                p = self.particles
                g = self.force.g
                c0 = self.fluid.c0
                up = np.zeros(self._xm.size)
                for k, (mid, pos) in enumerate(((self._xm, p.x), (self._zm, p.z))):
                    d = mid - pos[self._jf]
                    period = p.box.lengths[k]
                    if period > 0.0:
                        d -= period * np.round(d / period)
                    up += g[k] * d
                Qf *= (1.0 + up / (c0 * c0))[:, None]
        self.timings.boundary += time.perf_counter() - t0

    def _half_pairs(self, rows) -> None:
        """Number the pairs of freshly built rows (sorting their inner parts: before any use)."""
        if self._pairs_version != self.lists.version:
            self.pairs = build_pairs(rows.start, rows.idx, rows.ninner)
            width = 4
            if self._tensor:
                width = 10 if self.viscous else 8
            self.F = np.empty((self.pairs.npairs, width))
            self._pairs_version = self.lists.version

    def _reconstruct(self, pts, rows) -> None:
        """The reconstruction's coefficients (WENO) or gradients (MUSCL) of every fluid particle."""
        if self._recon == RECON_WENO and self._stencils == STENCILS_ALL:
            cache = self._weno_cache()
            self.fallbacks += weno_coefficients(
                pts,
                self.Q,
                rows,
                self._targets,
                self.weno,
                cache,
                self.C,
                self.fallback,
                self.nchunk,
                self._dropped,
            )
            if cache[0] == REUSE_STORE:
                self._stored = True
        elif self._recon == RECON_WENO and self._stencils == STENCILS_ADAPTIVE:
            # the nine stencils only where the central fit's sensor asks for them, on 4h rows
            # built for those particles alone (engine.numerics.weno.adaptive_coefficients)
            nfail, flagged = adaptive_coefficients(
                pts,
                self.Q,
                rows,
                self.weno,
                self.C,
                self.fallback,
                self.sensor,
                self.nchunk,
                self.particles.box.origin,
                self._dropped,
            )
            self.fallbacks += nfail
            self.flagged += flagged.size
        elif self._recon == RECON_WENO:
            self.fallbacks += central_coefficients(
                pts,
                self.Q,
                rows,
                self.weno,
                self.C,
                self.fallback,
                self.sensor,
                self.nchunk,
                np.zeros(3),
            )
        elif self._recon == RECON_MUSCL:
            sph_gradients(pts, self.Q, rows, self.h, self.grad)
            if self.surface is not None:
                # a surface particle with too few members for a gradient (lambda <=
                # LAMBDA_SURFACE) falls back to its own state
                self.fallbacks += drop_sparse_gradients(self.surface, self.grad)
        elif self._hydrostatic:
            hydrostatic_slopes(self.Q, self.force, self.eos, pts, self.h, self.C)
        self.dropped += int(self._dropped[0])
        self._dropped[0] = 0

    def compute_rates(self, t, rows):
        self._half_pairs(rows)
        if self._shifting:
            self._update_shift(rows)
        self.refresh()
        pts = self.particles.points()
        tm = self.timings
        t0 = time.perf_counter()
        if not self._reuses():
            self._reconstruct(pts, rows)
            self._recon_stage = self.stage_name
            self.reconstructions += 1
        elif self._recon == RECON_MUSCL and self.surface is not None:
            # this stage's surface, not the reused one's: a particle now too sparse for a
            # gradient falls back to its own state (as in _reconstruct)
            self.fallbacks += drop_sparse_gradients(self.surface, self.grad)
        t1 = time.perf_counter()
        if self._needs_faces:
            self._fill_faces(t, rows)
        t2 = time.perf_counter()
        if self._divergence == DIV_RENORMALISED:
            renormalisation(pts, rows, self.h, self.L)
        if self.options.riemann_dissipation == "sensor":
            # the solver's dissipation where the central fit is rough, less where it is smooth
            f = self.nf
            np.minimum(1.0, self.sensor / self.options.weno_sensor, out=self.phi[:f])
            self.phi[f:] = 1.0
        state = RSPHState(self.Q, self.v0, self.phi, self.L)
        stage = make_stage(pts, rows, self.pairs, state, Recon(self.C, self.grad), self.faces)
        self.stage = stage  # the latest stage's inputs (diagnostics of the operator)
        # each pair's flux once, then every particle gathers its own (engine.numerics.pairs)
        rsph_pair_terms(stage, self.par, self.physics, self.F)
        if self._tensor:
            particle_fluxes(stage, self.eos, self._Y)
            rsph_fit_divergence(stage, self.F, self._Y, self.par, self._fit_nc, self._out)
        else:
            rsph_gather(stage, self.F, self._out)
        if self.forced:
            # dP/dt += m g
            _, _, dPx, dPz = self.D
            add_body_force(self.force, pts, self.m, dPx, dPz)
        tm.reconstruction += t1 - t0
        tm.rates += time.perf_counter() - t2

    def dt_cfl(self) -> float:
        _, dm, dPx, dPz = self.D
        amax, vmax = rsph_limits(self.m, self.Px, self.Pz, dm, dPx, dPz, self.nf)
        h = self.h
        o = self.options
        dt_f = math.sqrt(h / amax) if amax > 0.0 else math.inf
        dt_cv = h / max(self.fluid.c0, 10.0 * vmax)
        return min(o.cfl * min(dt_f, dt_cv), viscous_dt(self.viscosity, h))

    def bad(self) -> bool:
        p = self.particles
        return rsph_bad(self.m, p.V, self.Px, self.Pz, p.x, p.z, self.nf, 10.0 * self.fluid.c0)

    def primitive(self):
        return self.m / self.particles.V, self.Px / self.m, self.Pz / self.m

    def totals(self):
        f = self.nf
        return {
            "mass": float(self.m[:f].sum()),
            "momentum_x": float(self.Px[:f].sum()),
            "momentum_z": float(self.Pz[:f].sum()),
        }


__all__ = ["DIVERGENCE_CODES", "RECON_CODES", "RSPH", "BlowUp"]
