"""How a compiled pair loop takes its physics: three bindings, compile time and speed side by side.

    python -m bench.binding [--pairs 2000000] [--rounds 5]

One loop, the Riemann flux F . g of every pair of random states (the inner work of the RSPH
pair passes), bound to its solver three ways:

* ``types`` - the engine's: the solver is a value (a named tuple) whose class picks the compiled
  function when the loop is typed (:mod:`engine.numerics.physics`); one specialisation a
  solver class, cached on disk like any signature;
* ``codes`` - an integer code, branched on inside the loop (every solver compiled into the one
  loop; what the engine did for its reconstructions and divergence forms);
* ``first-class`` - the solver's compiled function passed to the loop as an argument (Numba's
  dispatcher type): a specialisation per function, which Numba's cache does not keep.

For each, in fresh processes with an empty cache directory: the cold start (compile and run
once), the start with the cache the first one left (load and run once), then the warm loop's
time per pair (the minimum of ``--rounds``), for Rusanov and for HLLC. Nothing is asserted;
the figures mean something side by side, in one run (docs/design.md quotes them).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap

KERNELS = """
import numpy as np
from numba import njit
from engine.numerics.physics import LinearEOS
from engine.numerics.riemann import HLLC, Rusanov, flux_dot, hllc_dissipation, rusanov_dot
from engine.numerics.riemann import central_dot


@njit(cache=True, inline="always")
def _hllc_full(solver, eos, QL, QR, v0, g, n, phi):
    c_rho, c_mx, c_mz = central_dot(eos, QL, QR, v0, g)
    d_rho, d_mx, d_mz = hllc_dissipation(solver, eos, QL, QR, v0, n)
    ng = phi * (n[0] * g[0] + n[1] * g[1])
    return c_rho + d_rho * ng, c_mx + d_mx * ng, c_mz + d_mz * ng


@njit(cache=True, inline="always")
def _pair(k, S):
    QL = (S[k, 0], S[k, 1], S[k, 2])
    QR = (S[k, 3], S[k, 4], S[k, 5])
    return QL, QR, (S[k, 6], S[k, 7]), (S[k, 8], S[k, 9]), (S[k, 10], S[k, 11])


@njit(cache=True)
def loop_types(solver, eos, S, out):
    for k in range(S.shape[0]):
        QL, QR, v0, g, n = _pair(k, S)
        a, b, c = flux_dot(solver, eos, QL, QR, v0, g, n, 1.0)
        out[k] = a + b + c


@njit(cache=True)
def loop_codes(code, eos, S, out):
    for k in range(S.shape[0]):
        QL, QR, v0, g, n = _pair(k, S)
        if code == 0:
            a, b, c = rusanov_dot(Rusanov(0), eos, QL, QR, v0, g, n, 1.0)
        else:
            a, b, c = _hllc_full(HLLC(), eos, QL, QR, v0, g, n, 1.0)
        out[k] = a + b + c


@njit(cache=True)
def loop_first_class(fn, solver, eos, S, out):
    for k in range(S.shape[0]):
        QL, QR, v0, g, n = _pair(k, S)
        a, b, c = fn(solver, eos, QL, QR, v0, g, n, 1.0)
        out[k] = a + b + c
"""

DRIVER = """
import json, sys, time
t0 = time.perf_counter()
import numpy as np
sys.path.insert(0, {folder!r})
import kernels as K
from engine.numerics.physics import LinearEOS
from engine.numerics.riemann import HLLC, Rusanov
npairs, rounds, strategy, timed = {npairs}, {rounds}, {strategy!r}, {timed}
rng = np.random.default_rng(0)
S = np.empty((npairs, 12))
S[:, [0, 3]] = 1 + 0.01 * rng.standard_normal((npairs, 2))
S[:, [1, 2, 4, 5, 6, 7]] = 0.05 * rng.standard_normal((npairs, 6))
t = rng.uniform(0, 2 * np.pi, npairs)
S[:, 10], S[:, 11] = np.cos(t), np.sin(t)
S[:, 8], S[:, 9] = 2.0 * S[:, 10], 2.0 * S[:, 11]
out = np.empty(npairs)
eos = LinearEOS(1.0, 1.0)
calls = {{
    "types": [
        lambda: K.loop_types(Rusanov(0), eos, S, out),
        lambda: K.loop_types(HLLC(), eos, S, out),
    ],
    "codes": [lambda: K.loop_codes(0, eos, S, out), lambda: K.loop_codes(1, eos, S, out)],
    "first-class": [
        lambda: K.loop_first_class(K.rusanov_dot, Rusanov(0), eos, S, out),
        lambda: K.loop_first_class(K._hllc_full, HLLC(), eos, S, out),
    ],
}}[strategy]
for c in calls:
    c()
start = time.perf_counter() - t0
per = []
if timed:
    for c in calls:
        best = float("inf")
        for _ in range(rounds):
            t1 = time.perf_counter()
            c()
            best = min(best, time.perf_counter() - t1)
        per.append(1e9 * best / npairs)
print(json.dumps({{"start": start, "ns_per_pair": per}}))
"""


def _run(folder: str, cache: str, strategy: str, npairs: int, rounds: int, timed: bool) -> dict:
    code = DRIVER.format(
        folder=folder, npairs=npairs, rounds=rounds, strategy=strategy, timed=timed
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "NUMBA_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.binding", description=__doc__)
    ap.add_argument("--pairs", type=int, default=2_000_000)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        with open(os.path.join(tmp, "kernels.py"), "w") as f:
            f.write(textwrap.dedent(KERNELS))
        for strategy in ("types", "codes", "first-class"):
            cache = os.path.join(tmp, f"cache-{strategy}")
            cold = _run(tmp, cache, strategy, 1000, 1, False)
            warm = _run(tmp, cache, strategy, args.pairs, args.rounds, True)
            rows.append((strategy, cold["start"], warm["start"], *warm["ns_per_pair"]))
    print(f"{args.pairs} pairs, one thread, minimum of {args.rounds} rounds\n")
    print("| binding | cold start (s) | start, cache kept (s) | Rusanov ns/pair | HLLC ns/pair |")
    print("|---|---|---|---|---|")
    for name, cold, warm, r, h in rows:
        print(f"| {name} | {cold:.2f} | {warm:.2f} | {r:.2f} | {h:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
