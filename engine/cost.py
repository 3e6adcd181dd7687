"""What a case will cost, known before it runs: particles x steps x a per-scheme factor.

The unit is one particle-step of standard SPH (a "cost unit"): a run of P particles (fluid and
boundary, as ``size()`` counts them) over S time steps whose scheme has the factor F costs
P S F units. A study costs the sum of its runs. A problem without time steps (the
reconstruction study) costs its particle count times the factor of one fit per particle.

The factors are the time per particle-step of each scheme over standard SPH's, measured side by
side in one process (``python -m bench.cost_factors``: the vortex at R/dx = 40, one thread, 3
interleaved rounds, medians) and rounded up (MUSCL 3.3 and WENO 13.1, above the per-step
ratios of Table 1 in docs/results.md at R/dx 80, 2.7-2.8 and 11.5-11.8, so that an estimate
errs long). Measured: constant 1.0, MUSCL 3.1 (Eulerian
2.3), WENO 12 (Eulerian 7.9: its matrices are inverted once, docs/design.md), WENO with MLS fits
60 (Eulerian too), WENO with ALE shifting 12.5; one fit per particle of the reconstruction study
1.8 (corrected SPH) and 5.4 (MLS). A periodic box costs about twice the vortex's per particle-step
(PERIODIC_FACTOR: measured 1.4-2.9 at L/dx = 40 for standard SPH, MUSCL and WENO; every particle
owns a neighbour row there, where the vortex's dummies own none, and every pair vector takes the
minimum image).

``SECONDS_PER_UNIT`` turns units into seconds: Table 1's standard SPH, 0.0212 s per step at
R/dx = 80 (24,313 particles) on the 2-core development machine with 2 threads. On one thread or
a loaded machine a unit took 2-3 times that (1.4e-6 to 2.9e-6 s in bench.cost_factors runs), so
``Cost.seconds`` is an estimate of the wall time, not a promise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

#: time per particle-step over standard SPH's, by scheme_key (bench.cost_factors)
SCHEME_FACTORS: dict[str, float] = {
    "sph": 1.0,
    "rsph constant": 1.0,
    "rsph constant eulerian": 1.0,
    "rsph muscl": 3.3,
    "rsph muscl eulerian": 2.3,
    "rsph weno csph": 13.0,
    "rsph weno csph eulerian": 8.0,
    "rsph weno mls": 60.0,
    "rsph weno mls eulerian": 60.0,
}
#: the WENO fits' polynomial degree multiplies the WENO factor (degree 2 is the paper's, 1):
#: measured side by side at R/dx = 40 (all stencils, 2 threads; degree 3 with adaptive stencils
#: costs 3 times degree 2): corrected SPH 0.68 and 4.7, MLS 2.2 for degree 3 (priced 2.3; MLS
#: degree 1 not measured, priced as corrected SPH's). The reconstruction study's fit factors
#: take the same multipliers.
DEGREE_FACTORS: dict[tuple[str, int], float] = {
    ("csph", 1): 0.7,
    ("csph", 2): 1.0,
    ("csph", 3): 4.7,
    ("mls", 1): 0.7,
    ("mls", 2): 1.0,
    ("mls", 3): 2.3,
}
#: a corrected divergence operator adds its own fit per particle, in standard-SPH units (the
#: same for every reconstruction: measured +1.2 and +3.5 with WENO, +5.1 with MUSCL for
#: corrected3 at R/dx = 40; the largest is taken). The renormalised form's 2 x 2 moment sum and
#: the sensor-scaled dissipation cost under 5 % (docs/performance.md) and add nothing here.
DIVERGENCE_ADD: dict[str, float] = {
    "standard": 0.0,
    "renormalised": 0.0,
    "corrected1": 1.5,
    "corrected3": 5.5,
}
#: the adaptive WENO stencils are priced as the full ones: how many particles the sensor flags
#: is not known before the run, and the budget must bound the worst case

#: a periodic box costs more per particle-step: every particle owns a row (a vortex's dummies
#: own none) and every pair vector takes the minimum image (measured 1.4-2.9 at L/dx = 40)
PERIODIC_FACTOR = 2.0
#: the smoothing length the factors were measured at, in spacings (h = 2 dx, the paper's)
H_OVER_DX_MEASURED = 2.0


def support_factor(h_over_dx: float) -> float:
    """The cost per particle-step at another smoothing length (the water problems'
    ``h_over_dx``) over the factors' own at h = 2 dx: (h / dx) / 2. The rows shrink as
    (h / dx)^2 but a particle's own work does not; measured side by side at h = 1.41 dx
    (the Martin and Moyce column at 50 across, one thread, per particle-step): standard SPH
    0.61, MUSCL 0.58, WENO 0.69, the constant reconstruction 0.69, all below 1.41 / 2 = 0.705,
    so that the estimate errs long as the factors do; the time step, which is proportional to
    h, is in the steps already."""
    return h_over_dx / H_OVER_DX_MEASURED


#: one fit per particle (the reconstruction study) in the same unit
FIT_FACTORS: dict[str, float] = {"csph": 2.0, "mls": 5.5}
#: seconds per cost unit on the 2-core development machine (2 Numba threads)
SECONDS_PER_UNIT = 0.0212 / 24_313


def scheme_key(options: Any) -> str:
    """The SCHEME_FACTORS key of a flow case's scheme options."""
    if options.scheme == "sph":
        return "sph"
    key = f"rsph {options.reconstruction}"
    if options.reconstruction == "weno":
        key += f" {options.fit}"
    if options.transport == "eulerian":
        key += " eulerian"
    return key


def scheme_factor(options: Any) -> float:
    """Cost of one particle-step of a flow case's scheme, in standard-SPH particle-steps (a
    periodic box's factor not included): the scheme's factor, times the WENO fits' degree
    factor, plus the corrected divergence's own fit."""
    f = SCHEME_FACTORS[scheme_key(options)]
    if options.scheme == "sph":
        return f
    if options.reconstruction == "weno":
        f *= DEGREE_FACTORS[(options.fit, options.degree)]
    return f + DIVERGENCE_ADD[options.divergence]


@dataclass(frozen=True)
class Cost:
    """The estimate of one case: ``units`` = particles x max(steps, 1) x factor, summed over a
    study's runs (``particles`` then the largest run's, ``steps`` the sum)."""

    units: float
    particles: int
    steps: int
    runs: int

    @property
    def seconds(self) -> float:
        """Estimated wall time on the development machine (SECONDS_PER_UNIT)."""
        return self.units * SECONDS_PER_UNIT


def factor(case: Any) -> float:
    """The cost factor of one (non-study) case: its scheme's, or its problem's own."""
    return case.cost_factor()


def estimate(case: Any) -> Cost:
    """The cost of a validated case or study; finite whatever the case (sizes are capped)."""
    # a study (engine.case.StudyCase, above this module) is the case that expands into runs
    if hasattr(case, "expand"):
        parts = [estimate(c) for _, _, c in case.expand()]
        return Cost(
            units=math.fsum(p.units for p in parts),
            particles=max(p.particles for p in parts),
            steps=sum(p.steps for p in parts),
            runs=len(parts),
        )
    size = case.size()
    units = float(size["particles"]) * float(max(1, size["steps"])) * factor(case)
    return Cost(units=units, particles=size["particles"], steps=size["steps"], runs=1)


__all__ = [
    "DEGREE_FACTORS",
    "DIVERGENCE_ADD",
    "FIT_FACTORS",
    "PERIODIC_FACTOR",
    "SCHEME_FACTORS",
    "SECONDS_PER_UNIT",
    "Cost",
    "support_factor",
    "estimate",
    "scheme_factor",
    "scheme_key",
]
