"""What a Riemann solver costs a step: Rusanov against HLLC on the vortex, every reconstruction.

    python -m bench.riemann_cost [--resolution 80] [--rounds 3]

For each reconstruction (constant, MUSCL, WENO, the Eulerian WENO) the vortex runs to t_hat
0.005 once with each solver (compilation and warm-up), then ``--rounds`` times to t_hat 0.05,
the two solvers' order alternating from round to round in the one process; the minimum of the
loop's seconds a step is printed for each, with their ratio. One thread unless
NUMBA_NUM_THREADS says otherwise. Nothing is asserted; docs/results.md quotes the table.
"""

from __future__ import annotations

import argparse
import sys

RECONSTRUCTIONS = {
    "constant": {"reconstruction": "constant"},
    "MUSCL": {"reconstruction": "muscl"},
    "WENO": {"reconstruction": "weno"},
    "WENO Eulerian": {"reconstruction": "weno", "transport": "eulerian"},
}
SOLVERS = ("rusanov", "hllc")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.riemann_cost", description=__doc__)
    ap.add_argument("--resolution", type=int, default=80)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    import engine

    base = {"problem": "vortex", "resolution": args.resolution}

    def per_step(keys: dict, solver: str, t: float) -> float:
        case = engine.load_case({**base, "outputs": [t], **keys, "riemann": solver})
        r = engine.run(case)
        return r.timings["loop"] / r.summary["steps"]

    for keys in RECONSTRUCTIONS.values():
        for solver in SOLVERS:
            per_step(keys, solver, 0.005)
    best: dict = {}
    for k in range(args.rounds):
        for name, keys in RECONSTRUCTIONS.items():
            for solver in SOLVERS if k % 2 == 0 else SOLVERS[::-1]:
                t = per_step(keys, solver, 0.05)
                best[name, solver] = min(best.get((name, solver), t), t)
    print("| reconstruction | Rusanov ms / step | HLLC ms / step | HLLC / Rusanov |")
    print("|---|---|---|---|")
    for name in RECONSTRUCTIONS:
        a, b = best[name, "rusanov"], best[name, "hllc"]
        print(f"| {name} | {1e3 * a:.2f} | {1e3 * b:.2f} | {b / a:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
