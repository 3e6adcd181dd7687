"""The scheme options: one model, one set of defaults, shared by every flow problem's case.

A flow problem's case model inherits these keys (:class:`engine.spec.FlowCase`), so a case file
stays flat (``scheme = "rsph"``, ``reconstruction = "weno"`` next to ``resolution``), and the
schemes read them from :meth:`SchemeOptions.scheme_options` - nowhere else are they declared.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..errors import CaseError
from ..form import RSPH, WENO, ui
from ..numerics.basis import ncoef
from ..numerics.containers import stencil_radii, stencil_scale
from ..numerics.physics import Inviscid, Laminar, Monaghan
from ..numerics.riemann import HLLC, SPEED_CODES, LowDissipation, Rusanov

#: largest power log10(1 / eps) of the WENO weights (see SchemeOptions.option_errors)
MAX_WEIGHT_DECADES = 200.0

RECONSTRUCTIONS = {"constant": "constant", "muscl": "MUSCL", "weno": "WENO"}
#: the keys that belong to one Riemann solver: refused, but at their default, with another
SOLVER_KEYS = {
    "riemann_speed": "rusanov",
    "riemann_limiter": "low_dissipation",
    "riemann_floor": "low_dissipation",
}
#: the form shows the low-dissipation solver's keys with it alone
LOW_DISSIPATION = {"scheme": ["rsph"], "riemann": ["low_dissipation"]}


class SchemeOptions(BaseModel):
    """Discretisation choices (docs/spec.md 3, 6): which scheme, how it reconstructs, its knobs."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)

    scheme: Literal["sph", "rsph"] = Field(
        "rsph",
        description="standard SPH with artificial viscosity, or ALE Riemann SPH",
        title="Scheme",
        json_schema_extra=ui("scheme"),
    )
    reconstruction: Literal["constant", "muscl", "weno"] = Field(
        "weno",
        description="RSPH reconstruction of the Riemann states",
        title="Reconstruction",
        json_schema_extra=ui("scheme", when=RSPH),
    )
    limiter: Literal["minmod", "vanleer"] = Field(
        "minmod",
        description="MUSCL slope limiter",
        title="MUSCL limiter",
        json_schema_extra=ui("scheme", when={**RSPH, "reconstruction": ["muscl"]}),
    )
    fit: Literal["csph", "mls"] = Field(
        "csph",
        description="WENO polynomial coefficients",
        title="WENO fit",
        json_schema_extra=ui("scheme", when=WENO),
    )
    degree: Literal[1, 2, 3] = Field(
        2,
        description="degree of the WENO polynomials (the paper's 2); stencil radii scale with "
        "sqrt(unknowns / 5)",
        title="Polynomial degree",
        json_schema_extra=ui("scheme", when=WENO),
    )
    csph_form: Literal["reduced", "full"] = Field(
        "reduced",
        description="corrected SPH system; 'full' is unreliable inside WENO (docs/design.md)",
        title="Corrected-SPH form",
        json_schema_extra=ui("advanced", when={**WENO, "fit": ["csph"]}),
    )
    mls_weight: Literal["kernel", "uniform"] = Field(
        "kernel",
        description="MLS weight: w = W(r, h_s) or w = 1",
        title="MLS weight",
        json_schema_extra=ui("advanced", when={**WENO, "fit": ["mls"]}),
    )
    transport: Literal["lagrangian", "eulerian", "shifting", "regularised"] = Field(
        "lagrangian",
        description="transport velocity (RSPH): v0 = v, v0 = 0, v0 = v - A h |v| grad C (ALE "
        "shifting, docs/spec.md 5), or v0 = v - B h^2 / dt_ref grad C (particle regularisation)",
        title="Transport",
        json_schema_extra=ui("scheme", when=RSPH),
    )
    regularisation: float = Field(
        0.05,
        ge=0.0,
        le=10.0,
        description="B of the regularising velocity -B h^2 / dt_ref grad C, dt_ref = cfl h / c0: "
        "a displacement of -B h^2 grad C per acoustic time step (Lind et al. 2012)",
        title="Regularisation B",
        json_schema_extra=ui("scheme", when={**RSPH, "transport": ["regularised"]}),
    )
    shift_coefficient: float = Field(
        2.0,
        ge=0.0,
        le=1000.0,
        description="A of the shifting velocity -A h |v| grad C",
        title="Shifting coefficient A",
        json_schema_extra=ui("scheme", when={**RSPH, "transport": ["shifting"]}),
    )
    alpha: float = Field(
        0.05,
        ge=0.0,
        le=10.0,
        description="artificial viscosity (SPH)",
        title="Artificial viscosity alpha",
        json_schema_extra=ui("scheme", when={"scheme": ["sph"]}),
    )
    density_diffusion: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="delta of the delta-SPH density diffusion (SPH; Molteni and Colagrossi 2009 "
        "with the hydrostatic correction of Fourtakas et al. 2019): 0.1 as DualSPHysics runs "
        "free-surface flows, 0 (off) for the paper's cases",
        title="Density diffusion delta",
        json_schema_extra=ui("scheme", when={"scheme": ["sph"]}),
    )
    wall_av: Literal["wall", "extrapolated"] = Field(
        "wall",
        description="the solid wall particles' velocity in standard SPH's artificial viscosity: "
        "wall, the wall's own (as in its continuity equation; a drag on water sliding along a "
        "free-slip wall); extrapolated, the fluid's velocity extrapolated to them by the wall's "
        "slip rule (Adami et al. 2012), as in the viscous force: free-slip walls exert no "
        "tangential force (docs/design.md, Walls). Solid walls only: other boundaries are "
        "unchanged",
        title="Wall velocity in the artificial viscosity",
        json_schema_extra=ui("scheme", when={"scheme": ["sph"]}),
    )
    tensile: bool = Field(
        True,
        description="Monaghan's tensile correction (SPH)",
        title="Tensile correction",
        json_schema_extra=ui("scheme", when={"scheme": ["sph"]}),
    )
    cfl: float = Field(
        0.2,
        ge=1e-4,
        le=1.0,
        description="CFL number",
        title="CFL number",
        json_schema_extra=ui("advanced"),
    )
    integrator: Literal["pc", "pec"] = Field(
        "pc",
        description="time integration: pc, the paper's predictor-corrector (two rate evaluations "
        "a step); pec, the same with the predictor on the previous corrector's rates (one "
        "evaluation a step, as PySPH's PEC integrator; second order, conservative; its stable "
        "CFL is about half: engine.integrator)",
        title="Time integrator",
        json_schema_extra=ui("advanced"),
    )
    reuse_reconstruction: Literal["none", "predictor", "corrector"] = Field(
        "none",
        description="RSPH with MUSCL or WENO, one reconstruction a step: none (each stage its "
        "own); predictor, each predictor reuses the previous corrector's (second order in "
        "time); corrector, the corrector reuses its predictor's (first order in time). The "
        "pc integrator only; engine.schemes.rsph, accuracy in docs/results.md",
        title="Reuse a reconstruction",
        json_schema_extra=ui("advanced", when={**RSPH, "reconstruction": ["muscl", "weno"]}),
    )
    verlet_skin: float = Field(
        0.1,
        ge=0.0,
        le=1.0,
        description="Verlet skin of the neighbour rows, in units of h: rows hold the pairs within "
        "radius + skin and are rebuilt when a particle has moved half of it (0: at every stage; "
        "a speed knob only, the pairs used are the same; docs/performance.md)",
        title="Verlet skin",
        json_schema_extra=ui("advanced", unit="h"),
    )
    riemann: Literal["rusanov", "hllc", "low_dissipation"] = Field(
        "rusanov",
        description="Riemann solver of the RSPH fluxes: Rusanov's (the paper's, eq. 10), the "
        "barotropic HLLC solver (Davis wave speeds; the shear dissipated at the contact speed "
        "instead of the sound speed), or the low-dissipation solver of Zhang, Hu and Adams "
        "2017 (the velocity dissipated only where a pair compresses, at a speed proportional "
        "to its normal velocity jump; for slow free-surface flow)",
        title="Riemann solver",
        json_schema_extra=ui("scheme", when=RSPH),
    )
    riemann_limiter: float = Field(
        3.0,
        gt=0.0,
        le=100.0,
        description="eta of the low-dissipation solver: its velocity dissipation speed is "
        "min(max(eta max(U_L - U_R, 0), floor c), c), U the pair's normal velocities (3 in "
        "Zhang et al. 2017; the low_dissipation solver only)",
        title="Low-dissipation limiter",
        json_schema_extra=ui("advanced", when=LOW_DISSIPATION),
    )
    riemann_floor: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="the low-dissipation solver's smallest velocity dissipation speed, as a "
        "fraction of c (0: Zhang et al.'s limiter, which leaves still water stirring; 0.1 keeps "
        "it still with the constant and MUSCL reconstructions, docs/results.md; 1: Rusanov's "
        "normal velocity dissipation; the low_dissipation solver only)",
        title="Low-dissipation floor",
        json_schema_extra=ui("advanced", when=LOW_DISSIPATION),
    )
    riemann_speed: Literal["c0", "max"] = Field(
        "c0",
        description="Rusanov speed: c0, or max over L, R of |(v - v0) . n| + c0 (the Rusanov "
        "flux only)",
        title="Riemann speed",
        json_schema_extra=ui("advanced", when={"scheme": ["rsph"], "riemann": ["rusanov"]}),
    )
    viscosity: float = Field(
        0.0,
        ge=0.0,
        le=1e6,
        description="kinematic viscosity nu of a laminar viscous force (Morris et al. 1997); 0: "
        "inviscid",
        title="Kinematic viscosity",
        json_schema_extra=ui("problem", unit="m^2/s"),
    )
    viscous_form: Literal["morris", "monaghan"] = Field(
        "morris",
        description="SPH form of the viscous force: Morris et al. 1997's (each pair's "
        "velocity jump), or Monaghan 1997's ((dim + 2) times its projection on the pair "
        "direction), whose dissipation is the strain's: at a free surface Morris's dissipates "
        "half of an irrotational wave's (docs/results.md, the viscous standing wave)",
        title="Viscous force form",
        json_schema_extra=ui("advanced"),
    )
    well_balanced: bool = Field(
        True,
        description="under gravity, the constant reconstruction extrapolates each state to the "
        "face with the hydrostatic gradient rho g / c0^2, so that still water stays still (off: "
        "the paper's first-order states, whose dissipation drives a current in still water)",
        title="Well-balanced constant reconstruction",
        json_schema_extra=ui("advanced", when={**RSPH, "reconstruction": ["constant"]}),
    )
    riemann_dissipation: Literal["full", "sensor", "none"] = Field(
        "full",
        description="Rusanov dissipation: full; scaled by min(1, sensor / weno_sensor) of the "
        "central fit (adaptive WENO); none (the central flux: for diagnostics)",
        title="Riemann dissipation",
        json_schema_extra=ui("advanced", when=RSPH),
    )
    divergence: Literal["standard", "renormalised", "corrected1", "corrected3"] = Field(
        "standard",
        description="divergence operator of the RSPH rates: the paper's sum; the pair-"
        "antisymmetric renormalised gradient (conservative); corrected-SPH fits of degree 1 or "
        "3 of the pair fluxes (exact for linear or cubic fluxes; not conservative)",
        title="Divergence operator",
        json_schema_extra=ui("scheme", when=RSPH),
    )
    sigma: Literal["scaled", "unscaled"] = Field(
        "scaled",
        description="WENO smoothness indicator in the common scaled basis or in x",
        title="Smoothness indicator basis",
        json_schema_extra=ui("advanced", when=WENO),
    )
    weno_lambda: float = Field(
        1e5,
        ge=1e-3,
        le=1e12,
        description="central stencil weight",
        title="Central stencil weight lambda",
        json_schema_extra=ui("advanced", when=WENO),
    )
    weno_eps: float = Field(
        1e-14,
        ge=1e-100,
        le=1.0,
        description="epsilon of eq. (14)",
        title="WENO epsilon",
        json_schema_extra=ui("advanced", when=WENO),
    )
    weno_power: float = Field(
        4.0,
        ge=0.5,
        le=16.0,
        description="power of eq. (14)",
        title="WENO power",
        json_schema_extra=ui("advanced", when=WENO),
    )
    weno_stencils: Literal["all", "central", "adaptive"] = Field(
        "all",
        description="WENO stencils: the paper's nine everywhere; the central one alone (no "
        "WENO); or the nine only where the central fit's sensor exceeds weno_sensor",
        title="WENO stencils",
        json_schema_extra=ui("scheme", when=WENO),
    )
    weno_sensor: float = Field(
        0.3,
        gt=0.0,
        le=10.0,
        description="adaptive WENO: relative residual of the central fit on its own members "
        "above which a particle gets the nine stencils (docs/design.md)",
        title="Adaptive WENO threshold",
        json_schema_extra=ui("scheme", when={**WENO, "weno_stencils": ["adaptive"]}),
    )

    @model_validator(mode="after")
    def _check_scheme(self) -> SchemeOptions:
        for key, solver in SOLVER_KEYS.items():
            default = type(self).model_fields[key].default
            if self.riemann != solver and getattr(self, key) != default:
                msg = (
                    f"{key} is a key of the {solver} solver: with riemann {self.riemann!r} only "
                    f"{default!r} (the default) is allowed"
                )
                raise CaseError([(key, msg)])
        if self.reuse_reconstruction != "none":
            if self.scheme != "rsph" or self.reconstruction == "constant":
                msg = (
                    "only the RSPH reconstructions muscl and weno have a reconstruction to reuse "
                    f"(here scheme {self.scheme!r}, reconstruction {self.reconstruction!r})"
                )
                raise CaseError([("reuse_reconstruction", msg)])
            if self.integrator != "pc":
                msg = (
                    "the pec integrator evaluates the rates once a step: there is no corrector "
                    "reconstruction to save (use integrator 'pc')"
                )
                raise CaseError([("reuse_reconstruction", msg)])
        if self.riemann_dissipation == "sensor" and not (
            self.reconstruction == "weno" and self.weno_stencils == "adaptive"
        ):
            msg = "'sensor' needs the central fit's sensor: weno with weno_stencils 'adaptive'"
            raise CaseError([("riemann_dissipation", msg)])
        return self

    def option_errors(self) -> list[tuple[str, str]]:
        """Checks across the options, as (key, message) pairs.

        The WENO weights hold ((eps + sigma_0) / (eps + sigma_s))^power, which overflows to inf
        (and the weights to NaN) once eps^-power nears 1e308: power log10(1 / eps) is kept
        below 200, leaving a hundred decades for the smoothness indicators themselves.
        """
        decades = self.weno_power * math.log10((1.0 + self.weno_eps) / self.weno_eps)
        if decades > MAX_WEIGHT_DECADES:
            return [
                (
                    "weno_power",
                    f"with weno_eps = {self.weno_eps:g} at most "
                    f"{MAX_WEIGHT_DECADES / math.log10((1.0 + self.weno_eps) / self.weno_eps):.3g}"
                    " (the WENO weights would overflow)",
                )
            ]
        return []

    def row_factor(self) -> float:
        """The radius of the scheme's neighbour rows in units of h, without the Verlet skin:
        4h for WENO's lateral stencils everywhere, else the kernel support 2h; the stencil
        radii scale with sqrt(unknowns / 5) for other degrees
        (:func:`~engine.numerics.containers.stencil_scale`). The one place this rule lives."""
        weno = self.scheme == "rsph" and self.reconstruction == "weno"
        if not weno:
            return 2.0
        central, lateral = stencil_radii(1.0, stencil_scale(ncoef(self.degree)))
        # the lateral stencils everywhere; else the central one or the kernel support 2h
        return lateral if self.weno_stencils == "all" else max(2.0, central)

    def search_radius(self, h: float) -> float:
        """The largest neighbour search radius of this scheme: its rows (:meth:`row_factor`),
        plus the Verlet skin when particles move (engine.particles); adaptive WENO also
        searches 4h (no skin, times the degree's scale) for the particles its sensor flags."""
        rows = self.row_factor() * h + (self.verlet_skin * h if self.moving else 0.0)
        if self.scheme == "rsph" and self.reconstruction == "weno":
            if self.weno_stencils == "adaptive":
                _, lateral = stencil_radii(h, stencil_scale(ncoef(self.degree)))
                return max(rows, lateral)
        return rows

    def scheme_options(self) -> SchemeOptions:
        """These options alone (a flow case is a SchemeOptions plus its problem's keys)."""
        return SchemeOptions(**{k: getattr(self, k) for k in SchemeOptions.model_fields})

    @property
    def moving(self) -> bool:
        """Whether particles move: standard SPH always, RSPH unless Eulerian."""
        return self.scheme == "sph" or self.transport != "eulerian"

    def label(self) -> str:
        """A short human label: 'standard SPH (alpha = 0.05)', 'RSPH WENO, Eulerian', ..."""
        if self.scheme == "sph":
            dd = f", delta = {self.density_diffusion:g}" if self.density_diffusion > 0 else ""
            wall = ", extrapolated wall velocity" if self.wall_av == "extrapolated" else ""
            return f"standard SPH (alpha = {self.alpha:g}{dd}{wall})"
        tr = "" if self.transport == "lagrangian" else f", {self.transport.capitalize()}"
        if self.reconstruction == "constant" and not self.well_balanced:
            tr += ", not well-balanced"
        tr += {"rusanov": "", "hllc": ", HLLC", "low_dissipation": ", low-dissipation"}[
            self.riemann
        ]
        if self.riemann == "low_dissipation" and self.riemann_floor > 0.0:
            tr += f" (floor {self.riemann_floor:g} c)"
        return f"RSPH {RECONSTRUCTIONS[self.reconstruction]}{tr}"


#: the value of each ``riemann`` option (engine.numerics.riemann): a new solver is one entry
RIEMANN_SOLVERS = {
    "rusanov": lambda o: Rusanov(SPEED_CODES[o.riemann_speed]),
    "hllc": lambda o: HLLC(),
    "low_dissipation": lambda o: LowDissipation(float(o.riemann_limiter), float(o.riemann_floor)),
}


def riemann_solver(options: SchemeOptions):
    """The Riemann solver the options name, as the compiled loops take it."""
    return RIEMANN_SOLVERS[options.riemann](options)


#: the value of each ``viscous_form`` option (engine.numerics.physics), given nu > 0
VISCOUS_FORMS = {"morris": Laminar, "monaghan": Monaghan}


def viscosity(options: SchemeOptions, nu: float):
    """The viscous force the options name for a kinematic viscosity nu (Inviscid for 0)."""
    return VISCOUS_FORMS[options.viscous_form](nu) if nu > 0.0 else Inviscid()
