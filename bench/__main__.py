"""The benchmark suite: every figure of docs/performance.md, measured side by side in one run.

    python -m bench                 # everything (about 10 minutes on 2 cores)
    python -m bench --quick         # small sizes (a smoke check, a few minutes)
    python -m bench --only table1 threads

Sections (``--only`` picks some): ``machine`` (CPU, measured dgemm peak), ``compile`` (cold and
warm Numba compilation, in fresh processes), ``table1`` (per-step time of every scheme relative
to standard SPH at R/dx 80, Lagrangian and Eulerian, exact and adaptive WENO), ``table2`` (the
paper's equal-error comparison: standard SPH at R/dx 160 against WENO at R/dx 52),
``consistency`` (per-step cost of the divergence forms, dissipation, transport and degree),
``throughput`` (particle-steps and pair interactions per second at R/dx 40, 80, 160),
``threads`` (1 against 2 threads, interleaved rounds), ``memory`` (bytes per particle of every
array a running simulation holds, R/dx 160), ``gflops`` (the exact WENO reconstruction's
achieved GFLOP/s against the measured peak and bandwidth) and ``skin`` (per-step time of four
schemes against the Verlet skin, the case key ``verlet_skin``); on demand only, ``--only
accuracy`` (bench.accuracy: each scheme's error against its time on the vortex, the time to 1e-2
and 1e-3, the ratio to standard SPH).

Times are wall-clock seconds per step of the time loop (compilation excluded: every variant runs
once first), the minimum over interleaved rounds: the machine is shared, and only ratios measured
side by side in one run mean something. A ratio is printed only when at least three rounds
measured it and every round's own ratio lies within 10 % of their median; otherwise its cell says
"unresolved" with the rounds' range (``ratio_cell``), so that a quick run on a busy machine does
not print an ordering it did not measure. Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

import engine
from engine.problems import get

ROOT = Path(__file__).resolve().parents[1]

#: the schemes of Table 1 and the throughput table (label -> case overrides)
SCHEMES = {
    "standard SPH": {"scheme": "sph", "alpha": 0.05},
    "MUSCL": {"reconstruction": "muscl"},
    "WENO": {"reconstruction": "weno"},
    "WENO adaptive": {"reconstruction": "weno", "weno_stencils": "adaptive"},
    "MUSCL Eulerian": {"reconstruction": "muscl", "transport": "eulerian"},
    "WENO Eulerian": {"reconstruction": "weno", "transport": "eulerian"},
    "WENO adaptive Eulerian": {
        "reconstruction": "weno",
        "transport": "eulerian",
        "weno_stencils": "adaptive",
    },
}
PAPER_TABLE1 = {"MUSCL": 2.5, "WENO": 10.9}


def vortex(resolution: int, t_hat: float, **kw):
    return engine.load_case(
        {"problem": "vortex", "resolution": resolution, "outputs": [t_hat], **kw}
    )


def per_step(case, rounds: int = 2) -> tuple[float, dict]:
    """Minimum over rounds of the time loop's seconds per step, and the last summary."""
    best, summary = float("inf"), {}
    for _ in range(rounds):
        r = engine.run(case)
        best = min(best, r.timings["loop"] / max(1, r.summary["steps"]))
        summary = r.summary
    return best, summary


def interleaved(cases: dict, rounds: int, per_round: list | None = None) -> dict[str, float]:
    """Per-step times of several cases, run round by round (noise hits them alike): the
    minimum over the rounds; each round's times are appended to ``per_round`` if given."""
    for c in cases.values():  # compile and warm every variant first
        engine.run(c.model_copy(update={"outputs": (0.005,)}))
    best = {k: float("inf") for k in cases}
    for _ in range(rounds):
        this = {k: per_step(c, 1)[0] for k, c in cases.items()}
        for k, t in this.items():
            best[k] = min(best[k], t)
        if per_round is not None:
            per_round.append(this)
    return best


#: a ratio is printed only when at least this many interleaved rounds measured it ...
MIN_ROUNDS = 3
#: ... and every round's own ratio lies within this fraction of their median
RATIO_SPREAD = 0.10


def ratio_cell(per_round: list[dict], key, ref, best: dict[str, float]) -> str | float:
    """The ratio best[key] / best[ref] (minima over the rounds), or why it is not printed: too
    few rounds to see the noise, or rounds whose own ratios disagree by more than
    ``RATIO_SPREAD`` of their median (a noisy machine: a quick run's MUSCL can come out slower
    than WENO)."""
    own = sorted(r[key] / r[ref] for r in per_round)
    if len(own) < MIN_ROUNDS:
        return f"unresolved ({len(own)} round{'s' if len(own) != 1 else ''})"
    mid = statistics.median(own)
    if own[0] < (1 - RATIO_SPREAD) * mid or own[-1] > (1 + RATIO_SPREAD) * mid:
        return f"unresolved (rounds {own[0]:.3g}-{own[-1]:.3g})"
    return best[key] / best[ref]


def table(rows: list[dict], keys: list[str]) -> str:
    def cell(v):
        if isinstance(v, float):
            return f"{v:.3g}"
        return str(v)

    out = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    out += ["| " + " | ".join(cell(r.get(k, "")) for k in keys) + " |" for r in rows]
    return "\n".join(out)


# ---- sections ---------------------------------------------------------------------------------


def machine(args) -> str:
    """CPU, threads and the measured double-precision peak (NumPy's dgemm, all threads)."""
    n = 1000 if args.quick else 3000
    a = np.random.default_rng(0).standard_normal((n, n))
    a @ a
    t = min(_timed(lambda: a @ a) for _ in range(3))
    peak = 2.0 * n**3 / t / 1e9
    args.peak = peak
    bw = _triad_bandwidth(2_000_000 if args.quick else 16_000_000)
    cpu = _cpu_name()
    return (
        f"- CPU: {cpu}, {os.cpu_count()} cores, Numba {numba.__version__} with "
        f"{numba.get_num_threads()} threads, NumPy {np.__version__}, Python "
        f"{platform.python_version()}\n"
        f"- measured peak: dgemm {n} x {n} reaches {peak:.1f} GFLOP/s\n"
        f"- measured memory bandwidth: a parallel triad a = b + s c reaches {bw:.1f} GB/s "
        f"(the roofline's ridge at {peak / bw:.1f} flop/byte)"
    )


@numba.njit(parallel=True, cache=True)
def _triad(a, b, c, s):
    for i in numba.prange(a.size):
        a[i] = b[i] + s * c[i]


def _triad_bandwidth(n: int) -> float:
    """STREAM-style triad on three arrays far larger than the caches: GB/s moved (24 bytes a
    element, write-allocate not counted, as STREAM reports it)."""
    a, b, c = np.zeros(n), np.ones(n), np.full(n, 2.0)
    _triad(a, b, c, 3.0)
    t = min(_timed(lambda: _triad(a, b, c, 3.0)) for _ in range(5))
    return 24.0 * n / t / 1e9


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _timed(f) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


COMPILE_SNIPPET = """
import time
t0 = time.perf_counter()
import engine
for spec in ({"scheme": "sph"}, {"reconstruction": "muscl"}, {"reconstruction": "weno"},
             {"reconstruction": "weno", "weno_stencils": "adaptive"}):
    engine.run(engine.load_case({"problem": "vortex", "resolution": 10, "outputs": [0.01],
                                 **spec}))
print(time.perf_counter() - t0)
"""


def compile_times(args) -> str:
    """Import and first runs of every scheme in fresh processes: an empty cache, then a warm one."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
        out = []
        for label in ("cold (empty cache)", "warm (cached)"):
            t = subprocess.run(
                [sys.executable, "-c", COMPILE_SNIPPET],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            ).stdout.split()[-1]
            out.append({"cache": label, "seconds": float(t)})
    return (
        "import + the first run of SPH, MUSCL, WENO and adaptive WENO (R/dx 10), fresh process:\n\n"
        + table(out, ["cache", "seconds"])
    )


def table1(args) -> str:
    n = 40 if args.quick else 80
    rounds = MIN_ROUNDS if args.quick else 5
    cases = {k: vortex(n, 0.05, **v) for k, v in SCHEMES.items()}
    per_round: list[dict[str, float]] = []
    t = interleaved(cases, rounds, per_round)
    rows = []
    for k, v in t.items():
        ratios = sorted(r[k] / r["standard SPH"] for r in per_round)
        rows.append(
            {
                "scheme": k,
                "s per step": v,
                "ratio to SPH": ratio_cell(per_round, k, "standard SPH", t),
                "ratio per round, min-max": f"{ratios[0]:.3g}-{ratios[-1]:.3g}",
                "paper": PAPER_TABLE1.get(k, ""),
            }
        )
    args.table1 = t
    return (
        f"R/dx = {n}, t_hat 0.05, minimum of {rounds} interleaved rounds (and the spread of the "
        "ratio over the rounds):\n\n"
        + table(rows, ["scheme", "s per step", "ratio to SPH", "ratio per round, min-max", "paper"])
    )


def table2(args) -> str:
    """Standard SPH (alpha 0.6) at R/dx 160 against WENO at R/dx 52 to t_hat 0.37: Table 2."""
    n_sph, n_weno = (48, 16) if args.quick else (160, 52)
    sph = vortex(n_sph, 0.37, scheme="sph", alpha=0.6)
    rows = []
    r = engine.run(sph.model_copy(update={"outputs": (0.005,)}))
    rs = engine.run(sph)
    rows.append(
        {
            "run": f"standard SPH alpha 0.6, R/dx {n_sph}",
            "p_l2_rms": rs.summary["p_l2_rms"],
            "loop s": rs.timings["loop"],
            "time ratio": 1.0,
        }
    )
    for label, kw in (("WENO", {}), ("WENO adaptive", {"weno_stencils": "adaptive"})):
        c = vortex(n_weno, 0.37, reconstruction="weno", **kw)
        engine.run(c.model_copy(update={"outputs": (0.005,)}))
        r = engine.run(c)
        rows.append(
            {
                "run": f"{label}, R/dx {n_weno}",
                "p_l2_rms": r.summary["p_l2_rms"],
                "loop s": r.timings["loop"],
                "time ratio": r.timings["loop"] / rs.timings["loop"],
            }
        )
    return "paper: 0.020532 vs 0.020878, time ratio 0.75\n\n" + table(
        rows, ["run", "p_l2_rms", "loop s", "time ratio"]
    )


def consistency(args) -> str:
    """Per-step cost of the divergence forms, the dissipation and the transport."""
    n = 40 if args.quick else 80
    base = {"reconstruction": "weno", "weno_stencils": "adaptive"}
    variants = {
        "standard, full dissipation": {},
        "standard, sensor dissipation": {"riemann_dissipation": "sensor"},
        "renormalised, sensor": {"divergence": "renormalised", "riemann_dissipation": "sensor"},
        "corrected1, sensor": {"divergence": "corrected1", "riemann_dissipation": "sensor"},
        "corrected3, sensor": {"divergence": "corrected3", "riemann_dissipation": "sensor"},
        "renormalised, sensor, regularised": {
            "divergence": "renormalised",
            "riemann_dissipation": "sensor",
            "transport": "regularised",
        },
        "renormalised, sensor, degree 3": {
            "divergence": "renormalised",
            "riemann_dissipation": "sensor",
            "degree": 3,
        },
        "corrected3, sensor, degree 3": {
            "divergence": "corrected3",
            "riemann_dissipation": "sensor",
            "degree": 3,
        },
    }
    cases = {"standard SPH": vortex(n, 0.05, **SCHEMES["standard SPH"])}
    cases |= {k: vortex(n, 0.05, **base, **v) for k, v in variants.items()}
    per_round: list[dict[str, float]] = []
    t = interleaved(cases, MIN_ROUNDS, per_round)
    rows = [
        {
            "variant": k,
            "s per step": v,
            "ratio to standard SPH": ratio_cell(per_round, k, "standard SPH", t),
            "ratio to adaptive WENO": ratio_cell(per_round, k, "standard, full dissipation", t),
        }
        for k, v in t.items()
    ]
    return (
        f"R/dx = {n}, Lagrangian adaptive WENO, t_hat 0.05, min of interleaved rounds:\n\n"
        + table(rows, ["variant", "s per step", "ratio to standard SPH", "ratio to adaptive WENO"])
    )


def _pairs_in_support(sim) -> int:
    """Ordered pairs (i, j) of the fluid's rows within the kernel support 2h."""
    s = sim.scheme
    p = s.particles
    rows = s.lists.current()
    h2 = (2.0 * p.h) ** 2 * (1 + 2e-9)
    count = 0
    for i in range(s.nf):
        sl = rows.idx[rows.start[i] : rows.start[i] + rows.ninner[i]]
        d2 = (p.x[sl] - p.x[i]) ** 2 + (p.z[sl] - p.z[i]) ** 2
        count += int(np.count_nonzero(d2 <= h2))
    return count


def throughput(args) -> str:
    res = (20, 40) if args.quick else (40, 80, 160)
    rows = []
    for label in ("standard SPH", "MUSCL", "WENO", "WENO adaptive"):
        for n in res:
            case = vortex(n, 0.02, **SCHEMES[label])
            t, summ = per_step(case, 1 if args.quick else 2)
            sim = engine.simulation(case)
            sim.scheme.rates(0.0)
            pairs = _pairs_in_support(sim)
            nf = summ["particles_fluid"]
            rows.append(
                {
                    "scheme": label,
                    "R/dx": n,
                    "fluid": nf,
                    "s per step": t,
                    "particle-steps/s": nf / t,
                    "pair interactions/s": 2 * pairs / t,  # two stages per step
                }
            )
    return (
        "pair interactions: ordered pairs within 2h, two stages a step (each stage evaluates "
        "every pair's flux or force once per side; standard SPH computes each pair from both "
        "of its rows, the RSPH half pair list once):\n\n"
        + table(
            rows,
            ["scheme", "R/dx", "fluid", "s per step", "particle-steps/s", "pair interactions/s"],
        )
    )


@numba.njit(parallel=True, cache=True, fastmath=True)
def _madd_loop(a, reps, out):
    """Multiply-adds on a cache-resident array, one chunk a thread, as a reduction LLVM may
    reorder (fastmath): vectorised, several accumulators, the vector units busy - what the cores
    deliver to throughput-bound code."""
    for c in numba.prange(out.shape[0]):
        s = 0.0
        for _ in range(reps):
            for k in range(a.shape[0]):
                s += a[k] * a[k]
        out[c] = s


def _scaling_row(label: str, t: dict[int, list[float]]) -> dict:
    """A row of the threads table from the rounds' 1- and 2-thread times t[1], t[2] (measured
    one after the other in each round): the minima's speed-up and efficiency, and the median of
    the rounds' own efficiencies (a slow episode of one core in one round moves the first, not
    the second: the two agreeing is the sign of a steady reading)."""
    t1, t2 = min(t[1]), min(t[2])
    per_round = [a / (2 * b) for a, b in zip(t[1], t[2], strict=True)]
    return {
        "scheme": label,
        "1 thread s": t1,
        "2 threads s": t2,
        "speed-up": t1 / t2,
        "efficiency": t1 / (2 * t2),
        "efficiency, median of rounds": statistics.median(per_round),
    }


def _machine_scaling(quick: bool) -> list[dict]:
    """The machine's own 1- against 2-thread speed-up, interleaved: a compute-bound loop and a
    memory-bound triad. Virtual cores need not scale like physical ones: these rows bound what
    the schemes can reach."""
    a = np.random.default_rng(1).random(2048)
    out = np.zeros(2)
    n = 2_000_000 if quick else 16_000_000
    ta, tb, tc = np.zeros(n), np.ones(n), np.full(n, 2.0)
    work = {
        "reference: compute-bound loop": lambda: _madd_loop(a, 2000 if quick else 40000, out),
        "reference: memory-bound triad": lambda: _triad(ta, tb, tc, 3.0),
    }
    rows = []
    old = numba.get_num_threads()
    for label, f in work.items():
        t: dict[int, list[float]] = {1: [], 2: []}
        try:
            for _ in range(3 if quick else 7):
                for k in (1, 2):
                    numba.set_num_threads(k)
                    t[k].append(_timed(f))
        finally:
            numba.set_num_threads(old)
        rows.append(_scaling_row(label, t))
    return rows


def threads(args) -> str:
    n = 40 if args.quick else 80
    if numba.config.NUMBA_NUM_THREADS < 2:
        return "only one Numba thread available"
    old = numba.get_num_threads()
    rows = []
    try:
        rows += _machine_scaling(args.quick)
        for label in ("standard SPH", "MUSCL", "WENO", "WENO adaptive"):
            case = vortex(n, 0.05, **SCHEMES[label])
            t: dict[int, list[float]] = {1: [], 2: []}
            for k in (1, 2):  # compile both thread counts' dispatch once
                numba.set_num_threads(k)
                per_step(case.model_copy(update={"outputs": (0.005,)}), 1)
            for r in range(1 if args.quick else 4):  # interleaved: noise hits both alike
                for k in (1, 2) if r % 2 == 0 else (2, 1):
                    numba.set_num_threads(k)
                    t[k].append(per_step(case, 1)[0])
            rows.append(_scaling_row(label, t))
    finally:
        numba.set_num_threads(old)
    cols = ["scheme", "1 thread s", "2 threads s", "speed-up", "efficiency"]
    return (
        f"R/dx = {n}, per step (the two reference rows: per call of their kernel), the minima of "
        "interleaved rounds, and the median of the rounds' own efficiencies:\n\n"
        + table(rows, cols + ["efficiency, median of rounds"])
    )


def array_bytes(obj, seen: set | None = None) -> int:
    """Bytes of every NumPy array reachable from ``obj`` (each buffer counted once)."""
    seen = set() if seen is None else seen
    if isinstance(obj, np.ndarray):
        base = obj
        while isinstance(base.base, np.ndarray):
            base = base.base
        if id(base) in seen:
            return 0
        seen.add(id(base))
        return int(base.nbytes)
    if id(obj) in seen or isinstance(obj, str | bytes | int | float | bool | type(None)):
        return 0
    seen.add(id(obj))
    if isinstance(obj, dict):
        return sum(array_bytes(v, seen) for v in obj.values())
    if isinstance(obj, list | tuple | set):
        return sum(array_bytes(v, seen) for v in obj)
    if hasattr(obj, "__dict__") and not callable(obj):
        return sum(array_bytes(v, seen) for v in vars(obj).values())
    return 0


def memory(args) -> str:
    """Arrays held by a running simulation (scheme, neighbour rows, pairs, caches, integrator)."""
    n = 40 if args.quick else 160
    rows = []
    for label, kw in SCHEMES.items():
        sim = engine.simulation(vortex(n, 0.1, **kw))
        for _ in range(2):
            sim.step(1.0)
        b = array_bytes(sim)
        nb = sim.scheme.lists.nb
        rows.append(
            {
                "scheme": label,
                "particles": sim.scheme.particles.n,
                "MB": b / 2**20,
                "bytes per particle": b / sim.scheme.particles.n,
                "of which neighbour rows": (nb.idx.nbytes + nb.start.nbytes + nb.ninner.nbytes)
                / sim.scheme.particles.n,
            }
        )
    return (
        f"R/dx = {n} after two steps, every array the simulation holds (per particle of the set, "
        "fluid and dummies; a stage's transient work arrays, a few MB, not included):\n\n"
        + table(
            rows, ["scheme", "particles", "MB", "bytes per particle", "of which neighbour rows"]
        )
    )


def gflops(args) -> str:
    """The exact WENO reconstruction alone: flops counted from the stencils, time measured."""
    from engine.numerics.weno import weno_coefficients

    n = 40 if args.quick else 80
    sim = engine.simulation(vortex(n, 0.1, reconstruction="weno"))
    s = sim.scheme
    s.rates(0.0)
    pts = s.particles.points()
    rows = s.lists.current()
    targets = np.arange(s.nf, dtype=np.int64)
    cache = s._cache
    flops = weno_flops(s)
    out = []
    old = numba.get_num_threads()
    try:
        for k in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
            numba.set_num_threads(k)

            def once():
                weno_coefficients(pts, s.Q, rows, targets, s.weno, cache, s.C, s.fallback, s.nchunk)

            once()
            t = min(_timed(once) for _ in range(5))
            out.append(
                {
                    "threads": k,
                    "seconds": t,
                    "GFLOP/s": flops / t / 1e9,
                    "of peak": flops / t / 1e9 / getattr(args, "peak", float("nan")),
                }
            )
    finally:
        numba.set_num_threads(old)
    return (
        f"R/dx = {n}, {s.nf} particles, {flops / s.nf:.0f} flops a particle (counted: "
        "engine/bench formula in bench/__main__.py:weno_flops), one call of "
        "weno_coefficients:\n\n" + table(out, ["threads", "seconds", "GFLOP/s", "of peak"])
    )


def weno_flops(s) -> float:
    """Floating-point operations of one exact WENO reconstruction of every fluid particle.

    Counted per stencil member: the pair vector, distance and direction (9), the kernel's
    gradient and Hessian (20), the member terms (10 products) and its 5 x 8 row sums (80: one
    multiply and one add each), for the lateral stencil and, within 2h, for the central one too;
    the sector test (about 8); per stencil the Gauss-Jordan inverse with norms (2 n^3 + 4 n^2 =
    350 for n = 5) and three solves (3 x 2 n^2 = 150); per component the nine indicators,
    weights and the combination (9 x (10 + 6) + 5 x 18 = 234).
    """
    p = s.particles
    rows = s.lists.current()
    h = p.h
    lateral = central = 0
    for i in range(s.nf):
        sl = rows.idx[rows.start[i] : rows.start[i + 1]]
        d2 = (p.x[sl] - p.x[i]) ** 2 + (p.z[sl] - p.z[i]) ** 2
        lateral += int(np.count_nonzero(d2 <= 16 * h * h))
        central += int(np.count_nonzero(d2 <= 4 * h * h))
    per_member = 9 + 20 + 10 + 80
    return (
        lateral * (per_member + 8) + central * (per_member - 9) + s.nf * (9 * (350 + 150) + 3 * 234)
    )


SKINS = (0.05, 0.1, 0.2, 0.3)


def skin(args) -> str:
    """Per-step time against the Verlet skin (the case key ``verlet_skin``), interleaved: a wider
    skin rebuilds the rows less often and makes every pass visit more slots."""
    n = 40 if args.quick else 80
    rounds = 1 if args.quick else MIN_ROUNDS  # quick: every ratio says it is unresolved
    schemes = ("standard SPH", "MUSCL", "WENO", "WENO adaptive")
    cases = {
        (k, sk): vortex(n, 0.05, verlet_skin=sk, **SCHEMES[k]) for k in schemes for sk in SKINS
    }
    per_round: list[dict] = []
    t = interleaved(cases, rounds, per_round)
    rows = []
    for sk in SKINS:
        row = {"skin / h": sk}
        for k in schemes:
            row[f"{k} s"] = t[(k, sk)]
            row[f"{k} / at 0.1 h"] = ratio_cell(per_round, (k, sk), (k, 0.1), t)
        row["WENO / SPH"] = ratio_cell(per_round, ("WENO", sk), ("standard SPH", sk), t)
        rows.append(row)
    keys = ["skin / h"] + [f"{k} {c}" for k in schemes for c in ("s", "/ at 0.1 h")]
    return (
        f"R/dx = {n}, t_hat 0.05, seconds per step, minimum of {rounds} interleaved rounds (the "
        "engine's default skin is 0.1 h):\n\n" + table(rows, keys + ["WENO / SPH"])
    )


def accuracy_section(args) -> str:
    """bench.accuracy's time to a given accuracy on the vortex (on demand: ``--only accuracy``;
    the full ladder runs for about an hour, ``python -m bench.accuracy`` has its options)."""
    from bench import accuracy as acc

    ns = argparse.Namespace(
        quick=args.quick, cases=["vortex"], threads=[1] if args.quick else [1, 2], ladder=None
    )
    return acc.tables(acc.measure(ns, lambda key, result: None, {}))


SECTIONS = {
    "machine": ("The machine", machine),
    "compile": ("Compilation", compile_times),
    "table1": ("Table 1: time per step relative to standard SPH", table1),
    "table2": ("Table 2: equal-error comparison", table2),
    "consistency": ("The consistency options: cost per step", consistency),
    "throughput": ("Throughput", throughput),
    "threads": ("1 against 2 threads", threads),
    "memory": ("Memory per particle (the arrays a simulation holds)", memory),
    "gflops": ("The exact WENO reconstruction against the peak", gflops),
    "skin": ("The Verlet skin: cost per step", skin),
    "accuracy": ("Time to a given accuracy", accuracy_section),
}
#: sections run only when named with --only (their full runs take an hour)
ON_DEMAND = ("accuracy",)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m bench",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--quick", action="store_true", help="small sizes: a smoke check")
    ap.add_argument("--only", nargs="*", choices=list(SECTIONS), help="only these sections")
    args = ap.parse_args(argv)
    chosen = args.only or [k for k in SECTIONS if k not in ON_DEMAND]
    if "gflops" in chosen and "machine" not in chosen:
        chosen.insert(0, "machine")
    print(
        f"# wenosph benchmarks ({'quick' if args.quick else 'full'}), engine "
        f"{engine.__version__}, {time.strftime('%Y-%m-%d %H:%M')}\n",
        flush=True,
    )
    for key in chosen:
        title, fn = SECTIONS[key]
        t0 = time.perf_counter()
        text = fn(args)
        print(f"## {title}\n\n{text}\n\n_({time.perf_counter() - t0:.0f} s)_\n", flush=True)
    get("vortex")  # the registry is what every case above went through
    return 0


if __name__ == "__main__":
    sys.exit(main())
