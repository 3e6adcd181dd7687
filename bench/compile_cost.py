"""What a new combination of physics values costs to compile, with one cache shared in order.

    python -m bench.compile_cost

Fresh processes, one thread, one initially empty NUMBA_CACHE_DIR (a temporary folder) shared by
the runs in this order: the default WENO vortex at R/dx 10 (everything compiled), WENO with HLLC
(the pair passes again, for the new solver), WENO with HLLC and viscosity (again, for the new
viscosity), MUSCL with viscosity (its reconstruction and pair passes), and WENO with HLLC and
viscosity once more (all from the cache). Each run's wall seconds from import to the end of the
run. Nothing is asserted; docs/design.md quotes the table.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SNIPPET = """
import json, sys, time
t0 = time.perf_counter()
import engine
spec = {"problem": "vortex", "resolution": 10, "outputs": [0.01], **json.loads(sys.argv[1])}
engine.run(engine.load_case(spec))
print(time.perf_counter() - t0)
"""
RUNS = [
    ("the default WENO, empty cache", {"reconstruction": "weno"}),
    ("then WENO with HLLC", {"reconstruction": "weno", "riemann": "hllc"}),
    (
        "then WENO with HLLC and viscosity",
        {"reconstruction": "weno", "riemann": "hllc", "viscosity": 1e-4},
    ),
    ("then MUSCL with viscosity", {"reconstruction": "muscl", "viscosity": 1e-4}),
    (
        "then WENO with HLLC and viscosity again",
        {"reconstruction": "weno", "riemann": "hllc", "viscosity": 1e-4},
    ),
]


def main() -> int:
    print("| run, in this order | seconds |\n|---|---|")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, NUMBA_NUM_THREADS="1", PYTHONPATH=str(ROOT))
        for label, spec in RUNS:
            out = subprocess.run(
                [sys.executable, "-c", SNIPPET, json.dumps(spec)],
                env=env,
                cwd=ROOT,
                capture_output=True,
                text=True,
                check=True,
            )
            print(f"| {label} | {float(out.stdout.split()[-1]):.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
