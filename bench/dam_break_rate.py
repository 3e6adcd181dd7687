"""Standard SPH's particle-steps a second on DualSPHysics's dam-break geometry, at this engine's
settings and at DualSPHysics's.

    python -m bench.dam_break_rate [--resolution 95] [--steps 200] [--rounds 3] [--start 0]

The case: Martin and Moyce's column (a wide, 2a high) in a 4a x 3a tank (``geometry =
"martin_moyce"``), the geometry of DualSPHysics's 2-D dam-break example; ``--resolution``
particles across the column (95: 18,050 fluid particles and about 21,000 with the walls, the
example's count). Standard SPH in four settings, each an in-process simulation on one Numba
thread, advanced to t sqrt(g / H) = ``--start`` (0: from the column at rest; 1: the surge near
the far wall, where the neighbour lists are rebuilt more often), then stepped ``--steps`` steps
after a compiled first one, the settings alternating within each of ``--rounds`` rounds (the
minimum of the rounds is kept):

- ``h/dx 2, pc``: this engine's defaults (the paper's predictor-corrector, two rate
  evaluations a step; about 50 neighbours within the support 2h);
- ``h/dx 2, pec``: one rate evaluation a step;
- ``h/dx 1.41, pec``: DualSPHysics's defaults as far as this engine has them: its smoothing
  length (h = 1.41 dx, about 25 neighbours) and one evaluation a step (its Verlet scheme);
- ``h/dx 1.41, pec, delta-SPH``: the same with density diffusion 0.1.

Printed per setting: the particles (all: fluid and walls, as DualSPHysics counts them), the
fluid's mean row length (its neighbours within 2h plus the Verlet skin), seconds a step,
particle-steps a second and row visits a second (the fluid's rows, times the rate evaluations a
step), and the ratios between the settings, measured side by side. DualSPHysics itself is not
run here (its build is not part of this project): its figure, 1.24e6 particle-steps a second on
one thread for its 21,001-particle example on the same 2-core machine (DualSPHysics 5.4's CPU
solver, its own makefile, -O3 -ffast-math), is the one the project's performance issue records,
and the ratio to it is printed as such, not as a side-by-side measurement. Nothing is asserted;
docs/performance.md quotes the table.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

#: DualSPHysics 5.4's CPU solver, one thread, its 2-D dam-break example (21,001 particles): the
#: particle-steps a second the performance issue records for this machine (not measured here)
DUALSPHYSICS_RATE = 1.24e6

SETTINGS = (
    ("h/dx 2, pc", {"integrator": "pc"}),
    ("h/dx 2, pec", {"integrator": "pec"}),
    ("h/dx 1.41, pec", {"integrator": "pec", "h_over_dx": 1.41}),
    (
        "h/dx 1.41, pec, delta-SPH",
        {"integrator": "pec", "h_over_dx": 1.41, "density_diffusion": 0.1},
    ),
)


def case(resolution: int, extra: dict) -> dict:
    return {
        "problem": "dam_break",
        "geometry": "martin_moyce",
        "resolution": resolution,
        "scheme": "sph",
        "outputs": [2.5],
        **extra,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m bench.dam_break_rate",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--resolution", type=int, default=95, help="particles across the column")
    ap.add_argument("--steps", type=int, default=200, help="steps timed a round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--start", type=float, default=0.0, help="t sqrt(g / H) the timing starts at")
    a = ap.parse_args(argv)
    if not 0.0 <= a.start <= 2.0:
        ap.error(f"--start must be in [0, 2], got {a.start}")
    for name, lo in (("--resolution", 4), ("--steps", 1), ("--rounds", 1)):
        if getattr(a, name[2:]) < lo:
            ap.error(f"{name} must be at least {lo}")

    import numba

    import engine

    numba.set_num_threads(1)
    sims = {}
    for label, extra in SETTINGS:
        c = engine.load_case(case(a.resolution, extra))
        sim = engine.simulation(c)
        sim.step(1e9)  # compile and warm
        if a.start > 0.0:
            sim.advance_to(a.start * math.sqrt(c.column_height / c.gravity))
        sims[label] = sim
    best = {label: math.inf for label in sims}
    for k in range(a.rounds):
        order = list(sims) if k % 2 == 0 else list(reversed(list(sims)))
        for label in order:
            sim = sims[label]
            t0 = time.perf_counter()
            for _ in range(a.steps):
                sim.step(1e9)
            best[label] = min(best[label], (time.perf_counter() - t0) / a.steps)
    print(
        f"\n## Standard SPH, Martin and Moyce dam break, {a.resolution} across, one thread, "
        f"{a.steps} steps from t sqrt(g / H) = {a.start:g}, best of {a.rounds} rounds\n"
    )
    print(
        "| setting | particles (fluid) | row length | s per step | particle-steps/s "
        "| row visits/s | to the first | to DualSPHysics's 1.24e6 (recorded) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    first = None
    for label, extra in SETTINGS:
        sim = sims[label]
        n, nf = int(sim.scheme.particles.n), int(sim.scheme.nf)
        nb = float(sim.scheme.lists.mean_neighbours)
        per = best[label]
        rate = n / per
        evals = 1 if extra["integrator"] == "pec" else 2
        first = first or rate
        print(
            f"| {label} | {n} ({nf}) | {nb:.1f} | {per:.4g} | {rate:.3g} | "
            f"{nf * nb * evals / per:.3g} | {rate / first:.2f} | {rate / DUALSPHYSICS_RATE:.2f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
