"""A barotropic shock tube on a periodic strip: the Riemann solvers against the exact solution.

The weakly compressible fluid of eq. (7), p = c0^2 (rho - rho0), is an isothermal gas (its sound
speed is c0 at every density), whose Riemann problem has an exact solution (Toro 2009, ch. 4,
with the isothermal wave curves): across a shock from a state K to the star state,
u_* = u_K -/+ c0 (rho_* - rho_K) / sqrt(rho_* rho_K); across a rarefaction,
u_* = u_K -/+ c0 ln(rho_* / rho_K) (- on the left, + on the right); rho_* solves the two curves'
intersection, and inside a fan u -/+ c0 = x / t with the Riemann invariant u +/- c0 ln(rho)
constant. The planar solution is the blast wave's oracle
(:func:`engine.problems.blast_reference.star_state` and ``riemann_sample``). The tangential
velocity w is carried by the contact: w_L behind it (x / t < u_*), w_R ahead. That is the shear
layer the HLLC solver keeps and Rusanov's smears.

Particles fill the periodic strip [-1, 1) x [0, W) on a lattice (dx = 1 / resolution, W =
``rows`` dx); the state is (rho_L, u_L, w_L) on |x| < 1/2 and (rho_R, u_R, w_R) outside, so
that the strip holds two Riemann problems, (L | R) at x = 1/2 and (R | L) at x = -1/2, whose
waves do not meet while every wave speed times t stays below 1/2: the reference is the exact
solution of each on its half (x > 0: the one at 1/2; x < 0: the one at -1/2). Nothing depends
on z: each row of particles is the same 1-D problem, and the strip only gives the 2-D schemes
their neighbours. Output times are t_hat = c0 t (the sound's travel, in units of the tube's
half-length 1), at most 1/2 divided by the fastest wave speed over c0 (checked).

Diagnostics at each output time, over the fluid particles: ``rho_rms`` (the RMS error of rho
over the jump |rho_L - rho_R|), ``rho_l1`` (the L1 error of rho over the L1 norm of the jump,
(1 / 2) integral |rho - rho_exact| dx / |rho_L - rho_R|), ``u_l1``
and ``w_l1`` (the velocities' L1 errors in units of c0), ``rho_overshoot`` (the largest
(rho - max(rho_L, rho_R)) / |rho_L - rho_R|, 0 if none), ``shear_width`` (the width over
which w goes from 10 % to 90 % of its jump, in units of dx: a shear layer's smearing).
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from ..boundary import Periodic
from ..form import ui
from ..numerics.kernel import smoothing_length
from ..particles import Box, Fluid
from ..setup import Setup
from ..spec import FlowCase, step_estimate
from .base import Description, FlowProblem, FlowView, PlotSpec
from .blast_reference import riemann_sample, star_state


class ShockTubeCase(FlowCase):
    """A barotropic Riemann problem (two, mirrored) on a periodic strip, against the exact one.

    Output times are t_hat = c0 t; rho in units of rho0, velocities in units of c0.
    """

    max_output: ClassVar[float] = 0.5

    problem: Literal["shock_tube"]
    resolution: int = Field(
        ge=10,
        le=5000,
        description="1 / dx: particles per unit length",
        title="Resolution 1/dx",
        json_schema_extra=ui("problem"),
    )
    rows: int = Field(
        24,
        ge=4,
        le=200,
        description="rows of particles across the strip (its width W / dx)",
        title="Rows across the strip",
        json_schema_extra=ui("advanced"),
    )
    outputs: tuple[float, ...] = Field(
        (0.25,),
        min_length=1,
        max_length=50,
        description="output times t_hat = c0 t, strictly increasing",
        title="Output times",
        json_schema_extra=ui("outputs", unit="t_hat"),
    )
    rho_left: float = Field(
        1.1,
        ge=0.1,
        le=10.0,
        description="rho_L / rho0 (|x| < 1/2)",
        title="Density left rho_L",
        json_schema_extra=ui("problem", unit="rho0"),
    )
    rho_right: float = Field(
        1.0,
        ge=0.1,
        le=10.0,
        description="rho_R / rho0 (|x| > 1/2)",
        title="Density right rho_R",
        json_schema_extra=ui("problem", unit="rho0"),
    )
    u_left: float = Field(
        0.0,
        ge=-2.0,
        le=2.0,
        description="u_L / c0",
        title="Velocity left u_L",
        json_schema_extra=ui("problem", unit="c0"),
    )
    u_right: float = Field(
        0.0,
        ge=-2.0,
        le=2.0,
        description="u_R / c0",
        title="Velocity right u_R",
        json_schema_extra=ui("problem", unit="c0"),
    )
    w_left: float = Field(
        0.0,
        ge=-2.0,
        le=2.0,
        description="w_L / c0, the tangential velocity",
        title="Tangential velocity left w_L",
        json_schema_extra=ui("problem", unit="c0"),
    )
    w_right: float = Field(
        0.0,
        ge=-2.0,
        le=2.0,
        description="w_R / c0",
        title="Tangential velocity right w_R",
        json_schema_extra=ui("problem", unit="c0"),
    )
    c0: float = Field(
        1.0,
        ge=1e-3,
        le=1e3,
        description="speed of sound, m/s",
        title="Speed of sound c0",
        json_schema_extra=ui("problem", unit="m/s"),
    )
    rho0: float = Field(
        1.0,
        ge=1e-3,
        le=1e4,
        description="reference density, kg/m^2",
        title="Reference density rho0",
        json_schema_extra=ui("problem", unit="kg/m^2"),
    )

    def case_errors(self) -> list[tuple[str, str]]:
        try:
            sol = solve(self)
        except ValueError as e:  # no star state: a vacuum between the two rarefactions
            return [("u_right", str(e))]
        if self.outputs[-1] * sol.fastest > 0.5:
            hi = 0.5 / sol.fastest
            return [("outputs", f"must be at most {hi:.4g}: the waves of the two problems meet")]
        return []

    @property
    def dx(self) -> float:
        return 1.0 / self.resolution


class Solution:
    """The exact Riemann problem of (rho_L, u_L, w_L | rho_R, u_R, w_R), p = c0^2 (rho - rho0),
    in units of rho0 and c0 (c = 1): see the module docstring."""

    def __init__(self, rl: float, ul: float, wl: float, rr: float, ur: float, wr: float):
        self.rl, self.ul, self.wl, self.rr, self.ur, self.wr = rl, ul, wl, rr, ur, wr
        # the star state of the planar problem (the Lax curves in ln rho, Newton):
        # engine/problems/blast_reference.py, the blast wave's oracle
        self.rs, self.us = star_state(rl, ul, rr, ur, 1.0)
        self.fastest = max(abs(s) for s in self.wave_speeds())

    def wave_speeds(self) -> list[float]:
        """The speeds of the fronts (shocks; heads and tails of rarefactions), c = 1."""
        out = []
        for rk, uk, sign in ((self.rl, self.ul, -1.0), (self.rr, self.ur, 1.0)):
            if self.rs > rk:
                out.append((self.rs * self.us - rk * uk) / (self.rs - rk))
            else:
                out += [uk + sign, self.us + sign]
        return out

    def sample(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rho, u, w) at the similarity coordinate s = x / t (x from the discontinuity): the
        planar solution of :func:`engine.problems.blast_reference.riemann_sample`, and w carried
        by the contact."""
        s = np.asarray(s, dtype=np.float64)
        rho, u = riemann_sample(self.rl, self.ul, self.rr, self.ur, 1.0, s)
        w = np.where(s < self.us, self.wl, self.wr)
        return rho, u, w


def solve(case: ShockTubeCase) -> Solution:
    return Solution(
        case.rho_left, case.u_left, case.w_left, case.rho_right, case.u_right, case.w_right
    )


def exact_state(case: ShockTubeCase, x, t: float):
    """Exact (rho, u, w) at x (the strip's coordinate, periodic in [-1, 1)) and time t (s)."""
    x = np.asarray(x, dtype=np.float64)
    xs = ((x + 1.0) % 2.0) - 1.0
    ct = case.c0 * t
    sol = solve(case)
    if ct <= 0.0:
        inner = np.abs(xs) < 0.5
        rho = np.where(inner, case.rho_left, case.rho_right)
        u = np.where(inner, case.u_left, case.u_right)
        w = np.where(inner, case.w_left, case.w_right)
    else:
        # x >= 0: the problem (L | R) at 1/2; x < 0: (R | L) at -1/2
        rho = np.empty_like(xs)
        u = np.empty_like(xs)
        w = np.empty_like(xs)
        right = xs >= 0.0
        rho[right], u[right], w[right] = sol.sample((xs[right] - 0.5) / ct)
        left_sol = Solution(
            case.rho_right, case.u_right, case.w_right, case.rho_left, case.u_left, case.w_left
        )
        rho[~right], u[~right], w[~right] = left_sol.sample((xs[~right] + 0.5) / ct)
    return case.rho0 * rho, case.c0 * u, case.c0 * w


class ShockTube(FlowProblem):
    name = "shock_tube"
    title = "Barotropic shock tube: the Riemann solvers against the exact solution"
    Case = ShockTubeCase
    resolution_key = "resolution"
    primary_error = "rho_rms"
    norms = {"rms": "rho_rms", "l1": "rho_l1", "shear": "w_l1"}
    example = {"resolution": 16, "outputs": [0.0, 0.05]}

    def build(self, case: ShockTubeCase) -> Setup:
        dx = case.dx
        gx = -1.0 + dx * (0.5 + np.arange(2 * case.resolution))
        gz = dx * (0.5 + np.arange(case.rows))
        X, Z = np.meshgrid(gx, gz, indexing="ij")
        x, z = X.ravel(), Z.ravel()
        rho, u, w = exact_state(case, x, 0.0)
        V = np.full(x.size, dx * dx)
        boundary = Periodic(2.0, case.rows * dx, (-1.0, 0.0))
        fluid = Fluid(case.c0, case.rho0, case.viscosity)
        return Setup(x, z, V, rho, u, w, x.size, smoothing_length(dx), fluid, boundary)

    def time_scale(self, case: ShockTubeCase) -> float:
        return 1.0 / case.c0

    def exact(self, case: ShockTubeCase, x, z, t):
        rho, u, w = exact_state(case, x, t)
        return {"rho": rho, "vx": u, "vz": w}

    def diagnostics(self, case: ShockTubeCase, v: FlowView):
        f = v.nf
        x = v.x[:f]
        rho_e, u_e, w_e = exact_state(case, x, v.t)
        jump = abs(case.rho_left - case.rho_right) * case.rho0
        dw = abs(case.w_left - case.w_right) * case.c0
        width = case.rows * case.dx
        # integrals over the strip's length, per unit width: sum V |e| / W
        l1 = float(np.sum(v.V[:f] * np.abs(v.rho[:f] - rho_e)) / width)
        top = max(case.rho_left, case.rho_right) * case.rho0
        rms = float(np.sqrt(np.sum(v.V[:f] * (v.rho[:f] - rho_e) ** 2) / np.sum(v.V[:f])))
        obs = {
            "rho_rms": rms / jump if jump > 0 else rms,
            "rho_l1": 0.5 * l1 / jump if jump > 0 else l1,
            "u_l1": float(np.sum(v.V[:f] * np.abs(v.vx[:f] - u_e)) / width / case.c0),
            "w_l1": float(np.sum(v.V[:f] * np.abs(v.vz[:f] - w_e)) / width / case.c0),
            "rho_overshoot": max(0.0, float((v.rho[:f].max() - top) / jump)) if jump else 0.0,
            "shear_width": _shear_width(case, x, v.vz[:f], dw),
        }
        n = v.particles.n
        err = np.full(n, np.nan)
        err[:f] = (v.rho[:f] - rho_e) / (jump if jump else case.rho0)
        return {"rho_error": err}, obs

    def describe(self, case: ShockTubeCase) -> Description:
        W = case.rows * case.dx
        return Description(
            problem=self.name,
            title=self.title,
            box=Box(2.0, W, (-1.0, 0.0)),
            extent=(-1.0, 0.0, 1.0, W),
            fields={"rho_error": "(rho - rho_exact) / |rho_L - rho_R|"},
            observables={
                "rho_rms": "RMS error of rho over the strip, in units of the jump",
                "rho_l1": "L1 error of rho over the tube, in units of the jump",
                "u_l1": "L1 error of u, in units of c0",
                "w_l1": "L1 error of the tangential velocity w, in units of c0",
                "rho_overshoot": "largest rho above both states, in units of the jump",
                "shear_width": "width of w's 10-90 % rise at the contact, in dx",
                "mass": "total mass",
                "momentum_x": "total x momentum",
                "momentum_z": "total z momentum",
                "fallbacks": "WENO particles that fell back to the constant reconstruction",
            },
            plots=(
                PlotSpec(
                    "error_map",
                    "map",
                    "rho_error",
                    r"$\rho$ error / jump",
                    cmap="coolwarm",
                    symmetric=True,
                ),
            ),
            length_scale=1.0,
            length_label="x",
            time_label="t_hat",
            convergence_axis="resolution",
            resolution_label=r"$1/\Delta x$",
            error_label=r"RMS error of $\rho$ / jump",
            has_exact=True,
            reference_order=1.0,
        )

    def size(self, case: ShockTubeCase) -> dict[str, int]:
        n = 2 * case.resolution * case.rows
        h = smoothing_length(case.dx)
        t_end = case.outputs[-1] * self.time_scale(case)
        speed = case.c0 * solve(case).fastest
        dt = case.cfl * h / max(case.c0, 10.0 * (speed - case.c0))
        return {"particles": n, "fluid": n, "steps": step_estimate(t_end, dt)}


def _shear_width(case: ShockTubeCase, x: np.ndarray, w: np.ndarray, dw: float) -> float:
    """The width (in dx) over which w rises from 10 % to 90 % of its jump at the contact of the
    problem at x = 1/2 (x in [0, 1)): from the row-averaged profile; NaN without a jump."""
    if dw == 0.0:
        return math.nan
    right = (x >= 0.0) & (x < 1.0)
    order = np.argsort(x[right])
    xs = x[right][order]
    ws = w[right][order]
    # average the rows (the same x on every row)
    ux, inv = np.unique(np.round(xs / case.dx, 6), return_inverse=True)
    prof = np.bincount(inv, weights=ws) / np.bincount(inv)
    xp = ux * case.dx
    lo, hi = sorted((case.w_left * case.c0, case.w_right * case.c0))
    frac = (prof - lo) / (hi - lo)
    if case.w_right < case.w_left:
        frac = 1.0 - frac
    # first crossings of 10 % and 90 % moving right from the contact region's left edge
    a = np.flatnonzero(frac >= 0.1)
    b = np.flatnonzero(frac >= 0.9)
    if a.size == 0 or b.size == 0:
        return math.nan
    return float((xp[b[0]] - xp[a[0]]) / case.dx)


PROBLEM = ShockTube()
