"""This checkout's engine against another checkout's, per step, alternating fresh processes.

    python -m bench.versus /path/to/other/checkout [--resolution 80] [--rounds 2]

For each scheme (standard SPH, MUSCL, WENO, and adaptive WENO when the other checkout has it)
each round runs the vortex to t_hat 0.05 in a fresh
process with each checkout on PYTHONPATH in turn (both engines take the same case keys for these
schemes); the minimum per-step time of the rounds is printed with the ratio. The other checkout
must be installed enough to import (its dependencies are this environment's). docs/performance.md
compares the engine before the plug-in redesign (commit c4db671) this way.
"""

from __future__ import annotations

import argparse
import json
import os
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
#: schemes the older checkout must also know (the engine before the redesign has no adaptive WENO)
OPTIONAL = {"WENO adaptive": {"reconstruction": "weno", "weno_stencils": "adaptive"}}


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
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args(argv)
    if not (args.other / "engine" / "__init__.py").is_file():
        ap.error(f"other: {args.other} has no engine/ package")
    print("| scheme | other s per step | this s per step | other / this |")
    print("|---|---|---|---|")
    schemes = dict(SCHEMES)
    if (args.other / "engine" / "numerics" / "weno.py").is_file():
        schemes.update(OPTIONAL)  # the other checkout has the plug-in layout and its options
    for label, spec in schemes.items():
        best = {"other": float("inf"), "this": float("inf")}
        for _ in range(args.rounds):
            for key, path in (("other", args.other), ("this", ROOT)):
                best[key] = min(best[key], per_step(path, spec, args.resolution))
        print(
            f"| {label} | {best['other']:.4g} | {best['this']:.4g} | "
            f"{best['other'] / best['this']:.2f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
