"""This checkout's engine against another checkout's, per step, alternating fresh processes.

    python -m bench.versus /path/to/other/checkout [--resolution 80] [--rounds 4]

For each scheme (standard SPH, MUSCL, WENO, and, when the other checkout has the plug-in layout,
the constant reconstruction, the adaptive and the Eulerian WENO, the sensor-scaled dissipation
with the renormalised divergence, degree 3 with the corrected divergence)
each round runs the vortex to t_hat 0.05 in a fresh
process with each checkout on PYTHONPATH in turn, the order alternating from round to round
(ABBA; both engines take the same case keys for these schemes); the minimum per-step time of the
rounds is printed with the ratio of the minima and that of the medians (a noisy machine moves
single steps by tens of per cent: the two ratios agreeing is the sign of a real difference).
The other checkout must be installed enough to import (its dependencies are this
environment's). docs/performance.md compares the engine before the plug-in redesign (commit
c4db671) this way.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SNIPPET = """
import json, sys, engine
spec = json.loads(sys.argv[1])
base = {"problem": "vortex", "resolution": int(sys.argv[2])}
engine.run(engine.load_case({**base, "outputs": [0.005], **spec}))
r = engine.run(engine.load_case({**base, "outputs": [0.05], **spec}))
print(r.timings["loop"] / r.summary["steps"])
"""
SCHEMES = {
    "standard SPH": {"scheme": "sph", "alpha": 0.05},
    "MUSCL": {"reconstruction": "muscl"},
    "WENO": {"reconstruction": "weno"},
}
#: schemes the older checkout must also know (the engine before the redesign has no adaptive WENO,
#: no divergence forms, no sensor)
OPTIONAL = {
    "WENO adaptive": {"reconstruction": "weno", "weno_stencils": "adaptive"},
    "constant": {"reconstruction": "constant"},
    "WENO Eulerian": {"reconstruction": "weno", "transport": "eulerian"},
    "WENO adaptive, sensor, renormalised": {
        "reconstruction": "weno",
        "weno_stencils": "adaptive",
        "riemann_dissipation": "sensor",
        "divergence": "renormalised",
    },
    "WENO degree 3, corrected3, sensor": {
        "reconstruction": "weno",
        "degree": 3,
        "weno_stencils": "adaptive",
        "riemann_dissipation": "sensor",
        "divergence": "corrected3",
    },
}


def per_step(checkout: Path, spec: dict, resolution: int) -> float:
    env = dict(os.environ, PYTHONPATH=str(checkout))
    out = subprocess.run(
        [sys.executable, "-c", SNIPPET, json.dumps(spec), str(resolution)],
        env=env,
        cwd=checkout,
        capture_output=True,
        text=True,
        check=True,
    )
    return float(out.stdout.split()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.versus", description=__doc__)
    ap.add_argument("other", type=Path, help="the other checkout's root folder")
    ap.add_argument("--resolution", type=int, default=80)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--only", nargs="+", default=None, help="these schemes' labels alone")
    args = ap.parse_args(argv)
    if args.rounds < 1 or args.resolution < 4:
        ap.error("--rounds must be >= 1 and --resolution >= 4")
    if not (args.other / "engine" / "__init__.py").is_file():
        ap.error(f"other: {args.other} has no engine/ package")
    print(
        "| scheme | other s per step | this s per step | other / this (minima) "
        "| other / this (medians) |"
    )
    print("|---|---|---|---|---|")
    schemes = dict(SCHEMES)
    if (args.other / "engine" / "numerics" / "weno.py").is_file():
        schemes.update(OPTIONAL)  # the other checkout has the plug-in layout and its options
    if args.only:
        schemes = {k: v for k, v in schemes.items() if k in args.only}
    for label, spec in schemes.items():
        times: dict[str, list[float]] = {"other": [], "this": []}
        for k in range(args.rounds):
            # ABBA: the order alternates, so that a drift of the machine within a round (the
            # second process of a pair often ran in another state than the first) hits both
            order = [("other", args.other), ("this", ROOT)]
            for key, path in order if k % 2 == 0 else order[::-1]:
                times[key].append(per_step(path, spec, args.resolution))
        lo = {k: min(v) for k, v in times.items()}
        med = {k: statistics.median(v) for k, v in times.items()}
        print(
            f"| {label} | {lo['other']:.4g} | {lo['this']:.4g} | "
            f"{lo['other'] / lo['this']:.2f} | {med['other'] / med['this']:.2f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
