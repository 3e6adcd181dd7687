"""The job service's cost factors: seconds per particle-step of each scheme over standard SPH.

Every variant runs the same vortex case (R/dx = 40 unless --resolution, a few steps) in one
process, compiled (one warm-up run each), interleaved round by round so that machine noise hits
them alike; the time of the loop per step is divided by the particle count (fluid and dummies,
as ``size()`` counts them). The reconstruction study (no time steps) is one pass of its fit per
particle, reported per particle in the same unit. Prints the median ratio of each to standard
SPH: the factors of :mod:`engine.cost` are these, rounded.

    python -m bench.cost_factors [--resolution 40] [--rounds 3] [--threads 1]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numba

import engine
from engine.cost import FIT_FACTORS, SCHEME_FACTORS, scheme_key

VARIANTS = {
    "sph": {"scheme": "sph"},
    "rsph constant": {"reconstruction": "constant"},
    "rsph muscl": {"reconstruction": "muscl"},
    "rsph weno": {"reconstruction": "weno"},
    "rsph weno mls": {"reconstruction": "weno", "fit": "mls"},
    "rsph constant eulerian": {"reconstruction": "constant", "transport": "eulerian"},
    "rsph muscl eulerian": {"reconstruction": "muscl", "transport": "eulerian"},
    "rsph weno eulerian": {"reconstruction": "weno", "transport": "eulerian"},
    "rsph weno mls eulerian": {"reconstruction": "weno", "fit": "mls", "transport": "eulerian"},
    "rsph weno shifting": {"reconstruction": "weno", "transport": "shifting"},
}


def per_particle_step(case) -> float:
    r = engine.run(case)
    return r.timings["per_step"] / case.size()["particles"]


def per_particle_fit(case) -> float:
    t0 = time.perf_counter()
    r = engine.run(case)
    return r.timings.get("coefficients", time.perf_counter() - t0) / case.size()["particles"]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--resolution", type=int, default=40)
    ap.add_argument("--outputs", type=float, default=0.05, help="t_hat of the run")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    numba.set_num_threads(a.threads)
    base = {"problem": "vortex", "resolution": a.resolution, "outputs": [a.outputs]}
    cases = {k: engine.load_case({**base, **v}) for k, v in VARIANTS.items()}
    fits = {
        f: engine.load_case({"problem": "reconstruction", "n": 8 * a.resolution, "fit": f})
        for f in ("csph", "mls")
    }
    for c in cases.values():
        per_particle_step(c)  # compile or load from the cache
    for c in fits.values():
        per_particle_fit(c)
    times: dict[str, list[float]] = {k: [] for k in [*cases, *(f"fit {f}" for f in fits)]}
    for _ in range(a.rounds):
        for k, c in cases.items():
            times[k].append(per_particle_step(c))
        for f, c in fits.items():
            times[f"fit {f}"].append(per_particle_fit(c))
    sph = statistics.median(times["sph"])
    print(
        f"R/dx = {a.resolution}, {a.rounds} rounds, {a.threads} thread(s); standard SPH "
        f"{sph:.3g} s per particle-step"
    )
    print(f"{'variant':28s} {'ratio':>7s} {'engine.cost':>12s}")
    for k, ts in times.items():
        if k.startswith("fit "):
            used = FIT_FACTORS[k.split()[1]]
        else:
            used = SCHEME_FACTORS[scheme_key(cases[k])]
        print(f"{k:28s} {statistics.median(ts) / sph:7.2f} {used:12.1f}")


if __name__ == "__main__":
    main()
