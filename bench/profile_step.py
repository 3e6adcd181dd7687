"""Where a scheme's steps spend their time, by function, on one thread and on two.

    python -m bench.profile_step [--scheme muscl] [--resolution 80] [--rounds 2] [--top 20]

The vortex is run to t_hat 0.005 (compiling every kernel and building the first rows), then
profiled by cProfile from there to t_hat 0.05, alternately with one and two Numba threads,
``--rounds`` times each. The table gives each function's self time (a Numba kernel's is its
whole compiled body; NumPy's calls are inside the Python function that makes them), the minimum
over the rounds, and its speed-up on two threads: the functions whose speed-up stays near 1 are
the step's serial parts. The window's step and rebuild counts are printed with it. Run it with
another checkout on PYTHONPATH to compare engines function by function. Nothing here asserts a
time.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats

import numba

import engine

SCHEMES = {
    "sph": {"scheme": "sph", "alpha": 0.05},
    "muscl": {"reconstruction": "muscl"},
    "weno": {"reconstruction": "weno"},
    "adaptive": {"reconstruction": "weno", "weno_stencils": "adaptive"},
}


def profile_once(spec: dict, resolution: int, threads: int) -> tuple[dict[str, float], int, int]:
    """Self seconds by function over the window, its steps and its neighbour rebuilds."""
    numba.set_num_threads(threads)
    case = engine.load_case({"problem": "vortex", "resolution": resolution, "outputs": [0.05]})
    case = engine.load_case({**case.model_dump(), **spec})
    sim = engine.simulation(case)
    sim.advance_to(0.005)
    steps0, version0 = sim.step_count, sim.scheme.lists.version
    prof = cProfile.Profile()
    prof.enable()
    sim.advance_to(0.05)
    prof.disable()
    self_time: dict[str, float] = {}
    for (path, _line, name), (_cc, _nc, tt, _ct, _callers) in pstats.Stats(prof).stats.items():
        key = f"{path.rsplit('/', 1)[-1]}:{name}"
        self_time[key] = self_time.get(key, 0.0) + tt
    return self_time, sim.step_count - steps0, sim.scheme.lists.version - version0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.profile_step", description=__doc__)
    ap.add_argument("--scheme", choices=sorted(SCHEMES), default="muscl")
    ap.add_argument("--resolution", type=int, default=80)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--top", type=int, default=20)
    args = ap.parse_args(argv)
    if args.rounds < 1 or args.top < 1 or args.resolution < 4:
        ap.error("--rounds and --top must be >= 1, --resolution >= 4")
    counts = sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)})
    old = numba.get_num_threads()
    best: dict[int, dict[str, float]] = {k: {} for k in counts}
    steps = rebuilds = 0
    try:
        for _ in range(args.rounds):
            for k in counts:
                t, steps, rebuilds = profile_once(SCHEMES[args.scheme], args.resolution, k)
                for name, sec in t.items():
                    best[k][name] = min(best[k].get(name, sec), sec)
    finally:
        numba.set_num_threads(old)
    one, two = best[1], best[counts[-1]]
    print(
        f"{args.scheme}, R/dx {args.resolution}, t_hat 0.005 to 0.05: {steps} steps, "
        f"{rebuilds} neighbour rebuilds; self seconds, minimum of {args.rounds} rounds"
    )
    print(f"total: 1 thread {sum(one.values()):.3f}, {counts[-1]} threads {sum(two.values()):.3f}")
    print()
    print(f"| function | 1 thread s | {counts[-1]} threads s | speed-up |")
    print("|---|---|---|---|")
    for name in sorted(one, key=lambda n: -one[n])[: args.top]:
        a, b = one[name], two.get(name, float("nan"))
        ratio = f"{a / b:.2f}" if b > 0 else "-"
        print(f"| {name} | {a:.4f} | {b:.4f} | {ratio} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
