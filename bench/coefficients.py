"""Paper 3.1 timing: all polynomial coefficients, corrected SPH vs MLS, same neighbour lists.

Both fits run compiled (a warm-up call first, so compilation is excluded) in one process on the
same particles and neighbour rows of the Fig. 2 case, interleaved round by round so that machine
noise hits both alike. Prints the median of the per-round ratios next to the paper's 3.5.

    python -m bench.coefficients [--n 320] [--rounds 7] [--threads 1]
"""

from __future__ import annotations

import argparse
import platform
import statistics

import numba
import numpy as np

import engine
from engine.problems.reconstruction import coefficient_timings, setup

PAPER_RATIO = 3.5


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--n", type=int, default=320, help="particles per side")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--threads", type=int, default=1, help="Numba threads (1: no core contention)")
    ap.add_argument("--layout", default="perturbed", choices=["lattice", "perturbed"])
    a = ap.parse_args(argv)
    numba.set_num_threads(a.threads)
    variants = {
        "csph (reduced 5x5)": {"fit": "csph"},
        "csph (full 6x6)": {"fit": "csph", "csph_form": "full"},
        "mls (w = W, SVD)": {"fit": "mls", "mls_weight": "kernel"},
        "mls (w = 1, SVD)": {"fit": "mls", "mls_weight": "uniform"},
    }
    base = {"problem": "reconstruction", "n": a.n, "layout": a.layout}
    cases = {k: engine.load_case({**base, **v}) for k, v in variants.items()}
    s = setup(cases["csph (reduced 5x5)"])  # for the description line only
    times = coefficient_timings(cases, a.rounds)
    ref = "csph (reduced 5x5)"
    print(
        f"coefficients of {s.x.size} particles ({a.layout}, {np.mean(np.diff(s.nb.start)):.1f} "
        f"neighbours each), {a.rounds} interleaved rounds, {a.threads} Numba thread(s), "
        f"{platform.machine()} {platform.processor() or ''}".rstrip()
    )
    print(f"{'method':22s} {'median s':>10s} {'ratio to csph':>14s}")
    for k in cases:
        ratios = [x / y for x, y in zip(times[k], times[ref], strict=True)]
        print(f"{k:22s} {statistics.median(times[k]):10.4f} {statistics.median(ratios):14.2f}")
    print(f"paper (3.1): MLS / corrected SPH = {PAPER_RATIO}")


if __name__ == "__main__":
    main()
