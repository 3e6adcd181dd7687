"""Where the exact WENO reconstruction's time goes: its fast path cut short after each stage.

    python -m bench.weno_stages [--resolution 80] [--rounds 5]

One thread, every fluid particle of the vortex at the given resolution (after one rates
evaluation, so the rows are those of a run), the fast path's per-particle loop
(:func:`engine.numerics.weno._weno_rows_fast`) run five times: stopped after the row gather,
after the member tables, after the bucketing into the nine stencil lists, after the nine 5 x 8
sums and after the solves (the eight lateral ones together and the central one). Each stage's
cost is the difference of the minimum times over interleaved rounds, in microseconds a
particle. The weights and the combination (about 0.1 microseconds) are not in it. Prints
whether the CPU has AVX-512, which picks some of the stages' forms
(:mod:`engine.numerics.simd`). Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

import engine
from engine.numerics import weno as W
from engine.numerics.fit import min_stencil, solve_gj5
from engine.numerics.neighbours import EDGE2, point_table
from engine.numerics.simd import HAS_AVX2, HAS_AVX512, solve_gj5x8, wide_vectors

STAGES = ("row gather", "member tables", "bucketing", "stencil sums", "solves")


@njit(error_model="numpy", _nrt=False)
def _cut(stop, nq, P, start, idx, ninner, Lx, Lz, h, G8, sol, cnt, sect, D, TC, TL, L, ACC, I5):
    """The fast path's stages 1 .. stop for particles 0 .. nq-1 (as _weno_rows_fast does them);
    returns a sum of what the last stage wrote, so that nothing is optimised away."""
    wide_vectors()
    hl = 2.0 * h
    c2 = hl * hl * EDGE2
    l2 = 4.0 * hl * hl * EDGE2
    inv_h = 1.0 / h
    stride = L.shape[0] // W.NSTENCIL
    nmin = min_stencil(5)
    s = 0.0
    for k in range(nq):
        row0 = start[k]
        n = start[k + 1] - row0
        W._gather_row(k, row0, n, P, idx, Lx, Lz, D)
        if stop == 1:
            s += D[0, n - 1]
            continue
        nc = ninner[k]
        W._member_table(n, nc, D, TC, TL, sect, inv_h, True, l2)
        if stop == 2:
            s += TL[3, n - 1]
            continue
        W._bucket(n, nc, D, sect, c2, L, stride, cnt)
        if stop == 3:
            s += cnt[3]
            continue
        for t in range(W.NSTENCIL):
            if cnt[t] >= nmin:
                W._sum_stencil(TC if t == 0 else TL, D, L, ACC, t, cnt[t], stride)
        if stop == 4:
            s += ACC[17]
            continue
        solve_gj5x8(ACC, 40, G8)
        s += solve_gj5(ACC, 0, I5, sol) + G8[7]
    return s


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m bench.weno_stages", description=__doc__)
    ap.add_argument("--resolution", type=int, default=80)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    case = {"problem": "vortex", "resolution": args.resolution, "outputs": [0.1]}
    sim = engine.simulation(engine.load_case({**case, "reconstruction": "weno"}))
    s = sim.scheme
    s.rates(0.0)
    pts = s.particles.points()
    rows = s.lists.current()
    nq = rows.start.shape[0] - 1
    w = W._scratch(int(np.diff(rows.start).max()), 5, 3, 5)
    P = point_table(pts, s.Q, 1)
    Lx, Lz = rows.L
    cut_args = (nq, P, rows.start, rows.idx, rows.ninner, Lx, Lz, s.particles.h)
    cut_args += (w.G8, w.sol, w.cnt, w.sect, w.D, w.TC, w.TL, w.L, w.ACC, w.I5)
    stops = range(1, len(STAGES) + 1)
    for stop in stops:  # compile and warm
        _cut(stop, *cut_args)
    best = dict.fromkeys(stops, float("inf"))
    for _ in range(args.rounds):
        for stop in stops:
            t0 = time.perf_counter()
            _cut(stop, *cut_args)
            best[stop] = min(best[stop], time.perf_counter() - t0)
    isa = (
        "AVX-512"
        if HAS_AVX512
        else ("AVX2, no AVX-512" if HAS_AVX2 else "neither AVX2 nor AVX-512")
    )
    head = f"R/dx = {args.resolution}, {nq} particles, one thread, {isa}"
    print(f"{head}; minimum of {args.rounds} rounds\n")
    print("| stage | microseconds a particle |\n|---|---|")
    prev = 0.0
    for stop, name in zip(stops, STAGES, strict=True):
        print(f"| {name} | {1e6 * (best[stop] - prev) / nq:.3f} |")
        prev = best[stop]
    print(f"| total | {1e6 * prev / nq:.3f} |")


if __name__ == "__main__":
    main()
