"""Standard SPH against PySPH's WCSPH Taylor-Green vortex, same particle count, alternating.

    python -m bench.pysph_compare --pysph /path/to/pysph-venv/bin/python [--nx 50 100] [--rounds 3]

PySPH lives in its own virtual environment (README, "Benchmarks"): its Cython build pins its own
Cython and NumPy, which must not leak into wenosph's. This script runs in wenosph's environment
and starts PySPH's interpreter as a subprocess.

What is measured, per force evaluation (one evaluation of every pair's force) and per step:

- PySPH: ``pysph.examples.taylor_green --scheme wcsph`` on an nx x nx periodic lattice, run to
  ``--max-steps`` k1 and k2 with output disabled; the per-step time is the difference of the two
  wall-clock times over k2 - k1 steps (start-up, code generation and compilation cancel; PySPH's
  compiled extension is cached after the first run, which is discarded). The WCSPH scheme's
  integrator is PySPH's ``PECIntegrator`` (``WCSPHScheme.configure_solver``'s default, which
  the example keeps): predict, evaluate, correct, one force evaluation a step (its
  ``one_timestep`` calls ``compute_accelerations`` once; the first step's rates come from the
  evaluation at start-up).
- wenosph: ``scheme = "sph"`` on the periodic ``acoustic_pulse`` box with the same nx x nx
  particles (the flow does not change the cost of a pair), time loop seconds per step (the
  minimum of the rounds, compilation excluded), with each integrator of ``--integrators``: the
  predictor-corrector (``pc``, the paper's and the default) evaluates the forces twice a step,
  ``pec`` once (docs/results.md, "One rate evaluation a step"), as PySPH's does.

Pair interactions a stage: ordered pairs (i, j), i != j, within the kernel's support, counted on
the lattice (PySPH: quintic spline, support 3h, h = hdx dx; wenosph: cubic spline, support 2h,
h = 2 dx). Both include the neighbour search each code does in a step. Threads: PySPH with
``--openmp`` and OMP_NUM_THREADS, wenosph with NUMBA_NUM_THREADS, both set to ``--threads``.
Nothing here asserts a time; the numbers mean something only side by side, in one run.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import engine

#: force evaluations a step (module docstring): PySPH's, and wenosph's by integrator
EVALUATIONS = {"PySPH": 1, "pc": 2, "pec": 1}


def lattice_pairs(nx: int, support_in_dx: float) -> int:
    """Ordered neighbour pairs (self excluded) of an nx x nx periodic lattice within a radius."""
    r = int(np.ceil(support_in_dx))
    off = np.arange(-r, r + 1)
    d2 = off[:, None] ** 2 + off[None, :] ** 2
    per = int(np.count_nonzero((d2 > 0) & (d2 <= support_in_dx**2 * (1 + 1e-12))))
    return nx * nx * per


def pysph_seconds(python: str, nx: int, steps: int, threads: int, hdx: float) -> float:
    """Wall-clock seconds of one PySPH run of ``steps`` steps (output off)."""
    with tempfile.TemporaryDirectory() as out:
        cmd = [
            python,
            "-m",
            "pysph.examples.taylor_green",
            "--scheme",
            "wcsph",
            "--nx",
            str(nx),
            "--hdx",
            str(hdx),
            "--max-steps",
            str(steps),
            "--disable-output",
            "-q",
            "-d",
            out,
        ]
        if threads > 1:
            cmd.append("--openmp")
        env = dict(os.environ, OMP_NUM_THREADS=str(threads))
        t0 = time.perf_counter()
        subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
        return time.perf_counter() - t0


def pysph_per_step(python: str, nx: int, k1: int, k2: int, threads: int, hdx: float) -> float:
    return (
        pysph_seconds(python, nx, k2, threads, hdx) - pysph_seconds(python, nx, k1, threads, hdx)
    ) / (k2 - k1)


def wenosph_per_step(nx: int, steps: int, integrator: str = "pc") -> float:
    case = engine.load_case(
        {
            "problem": "acoustic_pulse",
            "resolution": nx // 2,
            "scheme": "sph",
            "integrator": integrator,
            "outputs": [1.0],
        }
    )
    sim = engine.simulation(case)
    far = 1e9  # one stable step at a time toward a far time: never shortened to land on it
    sim.step(far)  # compile and warm
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(far)
    return (time.perf_counter() - t0) / steps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m bench.pysph_compare",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--pysph",
        default=os.environ.get("PYSPH_PYTHON"),
        help="the Python interpreter of PySPH's virtual environment (or $PYSPH_PYTHON)",
    )
    ap.add_argument("--nx", type=int, nargs="+", default=[50, 100, 200])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--hdx", type=float, default=1.0, help="PySPH's h / dx (its example's default)")
    ap.add_argument("--steps", type=int, nargs=2, default=[20, 120], metavar=("K1", "K2"))
    ap.add_argument(
        "--integrators",
        nargs="+",
        choices=("pc", "pec"),
        default=["pc", "pec"],
        help="wenosph's integrators to time (pc: two force evaluations a step; pec: one)",
    )
    args = ap.parse_args(argv)
    if not args.pysph:
        ap.error("--pysph: the path of PySPH's interpreter is required (README, 'Benchmarks')")
    for nx in args.nx:
        if nx < 32 or nx % 2:
            ap.error(f"--nx: {nx} must be even and at least 32")
    os.environ.setdefault("NUMBA_NUM_THREADS", str(args.threads))
    k1, k2 = args.steps
    if not 0 < k1 < k2:
        ap.error("--steps: need 0 < K1 < K2")

    print(f"# standard SPH: wenosph against PySPH WCSPH ({args.threads} threads)\n")
    print(
        "| nx | particles | code | s per step | particle-steps/s | evaluations a step "
        "| pairs an evaluation | pair interactions/s |"
    )
    print("|---|---|---|---|---|---|---|---|")
    mine = [f"wenosph {i}" for i in args.integrators]
    for nx in args.nx:
        pysph_seconds(args.pysph, nx, 2, args.threads, args.hdx)  # build and cache its extension
        best = dict.fromkeys(["PySPH", *mine], float("inf"))
        for _ in range(args.rounds):  # alternating: noise hits every code alike
            best["PySPH"] = min(
                best["PySPH"], pysph_per_step(args.pysph, nx, k1, k2, args.threads, args.hdx)
            )
            for code, integ in zip(mine, args.integrators, strict=True):
                best[code] = min(best[code], wenosph_per_step(nx, k2 - k1, integ))
        rate, steps = {}, {}
        for code in best:
            pysph = code == "PySPH"
            e = EVALUATIONS["PySPH" if pysph else code.split()[1]]
            pairs = lattice_pairs(nx, 3.0 * args.hdx if pysph else 4.0)
            rate[code] = pairs / (best[code] / e)
            steps[code] = nx * nx / best[code]
            print(
                f"| {nx} | {nx * nx} | {code} | {best[code]:.4g} | {steps[code]:.3g} | {e} | "
                f"{pairs} | {rate[code]:.3g} |"
            )
        for code in mine:
            print(
                f"| {nx} | | ratio {code} / PySPH | | {steps[code] / steps['PySPH']:.2f} | | | "
                f"{rate[code] / rate['PySPH']:.2f} |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
