"""Time to a given accuracy: each scheme's error against its wall time, and the time it needs to
reach fixed error levels.

    python -m bench.accuracy [--quick] [--cases vortex acoustic taylor_green standing_wave]
        [--threads 1 2] [--schemes LABEL ...] [--jsonl accuracy.jsonl] [--figure FILE]

Each case runs every scheme of SCHEMES at each resolution of its ladder, the schemes interleaved
at each resolution and thread count (the machine's drift hits them alike), and records the
case's primary error and the time loop's wall seconds (compilation excluded: every variant runs
once at a small size first). From a scheme's (seconds, error) points, ordered by resolution,
the time to an error level is interpolated on log-log between the two resolutions whose errors
bracket it; past the finest resolution it is extrapolated from the last two points when the error
still falls there faster than seconds^-0.2 (an order 0.6 in dx, the time growing as (R/dx)^3;
printed with a ~), and "never" when it does not (the error levels off); below the coarsest,
"<= " its time. The ratio is to the case's reference scheme: standard SPH with Table 2's alpha =
0.6 on the vortex and the acoustic pulse; on the Taylor-Green vortex (Re 100, PySPH's l1 of |v|
at t = 1) standard SPH with alpha 0 and the physical viscosity alone, as PySPH runs it; on the
inviscid standing wave (the damping ratio's magnitude over three periods: the numerical
dissipation, exactly 0 in linear theory) standard SPH with alpha 0.05. The last two run their own
schemes (VISCOUS, WATER: no Eulerian transport with a free surface). Nothing is asserted;
docs/performance.md quotes the tables.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import dataclass, field

from bench.records import Records, case_key

#: label -> case overrides (integrator "pc", the paper's, unless named)
SCHEMES = {
    "standard SPH, alpha 0.6": {"scheme": "sph", "alpha": 0.6},
    "standard SPH, alpha 0.05": {"scheme": "sph", "alpha": 0.05},
    "WENO Lagrangian": {"reconstruction": "weno", "weno_stencils": "adaptive"},
    "WENO Eulerian": {"reconstruction": "weno", "transport": "eulerian"},
    "WENO Eulerian + sensor": {
        "reconstruction": "weno",
        "transport": "eulerian",
        "weno_stencils": "adaptive",
        "riemann_dissipation": "sensor",
    },
    "WENO Eulerian + sensor, pec": {
        "reconstruction": "weno",
        "transport": "eulerian",
        "weno_stencils": "adaptive",
        "riemann_dissipation": "sensor",
        "integrator": "pec",
    },
    # the paper's two-evaluation step at twice the CFL number (as many evaluations as pec at
    # 0.2), and the same with each predictor reusing the last corrector's reconstruction
    "WENO Eulerian + sensor, CFL 0.4": {
        "reconstruction": "weno",
        "transport": "eulerian",
        "weno_stencils": "adaptive",
        "riemann_dissipation": "sensor",
        "cfl": 0.4,
    },
    "WENO Eulerian + sensor, CFL 0.4, reuse": {
        "reconstruction": "weno",
        "transport": "eulerian",
        "weno_stencils": "adaptive",
        "riemann_dissipation": "sensor",
        "cfl": 0.4,
        "reuse_reconstruction": "predictor",
    },
    "renormalised + sensor, Lagrangian": {
        "reconstruction": "weno",
        "weno_stencils": "adaptive",
        "divergence": "renormalised",
        "riemann_dissipation": "sensor",
    },
}
REFERENCE = "standard SPH, alpha 0.6"

#: schemes for the cases with a physical viscosity or a free surface (SCHEMES' Eulerian transport
#: has no free surface; Table 2's alpha 0.6 would swamp a Reynolds number of 100)
WATER = {
    "standard SPH, alpha 0.05": {"scheme": "sph", "alpha": 0.05},
    "standard SPH, delta-SPH": {"scheme": "sph", "alpha": 0.05, "density_diffusion": 0.1},
    "RSPH constant": {"reconstruction": "constant"},
    "RSPH MUSCL": {"reconstruction": "muscl"},
    "RSPH WENO": {"reconstruction": "weno"},
}
VISCOUS = {
    "standard SPH, alpha 0": {"scheme": "sph", "alpha": 0.0},
    "RSPH MUSCL": {"reconstruction": "muscl"},
    "WENO Lagrangian": SCHEMES["WENO Lagrangian"],
    "WENO Eulerian": SCHEMES["WENO Eulerian"],
    "WENO Eulerian + sensor": SCHEMES["WENO Eulerian + sensor"],
    "WENO Eulerian, central flux": {
        "reconstruction": "weno",
        "transport": "eulerian",
        "riemann_dissipation": "none",
    },
}


@dataclass(frozen=True)
class Case:
    """One problem of the ladder: its base spec, the summary key of its error (taken in
    absolute value), resolutions (full and --quick), error levels, schemes (label -> overrides)
    and the scheme the ratios are to."""

    base: dict
    norm: str
    ladder: list
    quick: list
    levels: tuple = (1e-2, 1e-3)
    schemes: dict = field(default_factory=lambda: SCHEMES)
    reference: str = REFERENCE
    error: str = "RMS pressure error"


CASES = {
    "vortex": Case(
        {"problem": "vortex", "outputs": [0.37]}, "p_l2_rms", [20, 40, 80, 160], [8, 12]
    ),
    "acoustic": Case(
        {"problem": "acoustic_pulse", "outputs": [2.0]}, "p_l2_rms", [20, 40, 80, 160], [16, 24]
    ),
    # PySPH's Taylor-Green vortex at Re 100 to U t / L = 1 (cases/taylor_green.toml), its l1
    "taylor_green": Case(
        {"problem": "taylor_green", "reynolds": 100.0, "outputs": [1.0]},
        "v_l1",
        [25, 50, 100, 150],
        [10, 14],
        levels=(2e-2, 5e-3),
        schemes=VISCOUS,
        reference="standard SPH, alpha 0",
        error="l1 of |v| (PySPH's)",
    ),
    # the inviscid standing wave over three periods: the damping ratio is the numerical
    # dissipation (exact: 0), the paper's claim for WENO with a free surface
    "standing_wave": Case(
        {"problem": "standing_wave", "outputs": [3.0]},
        "damping_ratio",
        [10, 20, 40],
        [6, 8],
        levels=(1e-2, 3e-3),
        schemes=WATER,
        reference="standard SPH, alpha 0.05",
        error="|damping ratio| (exact 0)",
    ),
}


def time_to(points: list[tuple[float, float]], level: float) -> tuple[float, str]:
    """(seconds, how) to reach ``level`` from (seconds, error) points ordered by resolution:
    how is "interpolated", "extrapolated", "at most" (the coarsest already reaches it) or
    "never" (the error does not fall towards it; seconds is then nan)."""
    pts = [(t, e) for t, e in points if t > 0 and e > 0 and math.isfinite(e)]
    if not pts:
        return math.nan, "never"
    if pts[0][1] <= level:
        return pts[0][0], "at most"
    for (t0, e0), (t1, e1) in zip(pts, pts[1:], strict=False):
        if e0 >= level >= e1 and e1 < e0:
            s = (math.log(level) - math.log(e0)) / (math.log(e1) - math.log(e0))
            return math.exp(math.log(t0) + s * (math.log(t1) - math.log(t0))), "interpolated"
    if len(pts) >= 2:
        (t0, e0), (t1, e1) = pts[-2], pts[-1]
        if t1 > t0:
            slope = (math.log(e1) - math.log(e0)) / (math.log(t1) - math.log(t0))
            if slope < -0.2:
                return t1 * (level / e1) ** (1.0 / slope), "extrapolated"
    return math.nan, "never"


def fmt_time(t: float, how: str, floor: float) -> str:
    if how == "never":
        return f"never (levels off at {floor:.3g})"
    if how == "at most":
        return f"<= {t:.3g}"
    return ("~" if how == "extrapolated" else "") + f"{t:.3g}"


def run_one(spec: dict, norm: str) -> dict:
    import engine

    r = engine.run(engine.load_case(spec))
    return {
        "error": abs(float(r.summary[norm])),
        "loop": float(r.timings["loop"]),
        "steps": int(r.summary["steps"]),
    }


def measure(a, done: Records) -> dict:
    import numba

    import engine

    out: dict = {}
    for case in a.cases:
        cs = CASES[case]
        base, norm = cs.base, cs.norm
        res = a.ladder or (cs.quick if a.quick else cs.ladder)
        schemes = {s: cs.schemes[s] for s in (a.schemes or cs.schemes) if s in cs.schemes}
        for over in schemes.values():  # compile every variant at a small size first
            engine.run(engine.load_case({**base, **over, "resolution": res[0], "outputs": [0.01]}))
        for threads in a.threads:
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
            for n in res:
                for s, over in schemes.items():
                    spec = {**base, **over, "resolution": n}
                    key = case_key({"threads": threads, **spec})
                    if key not in done:
                        r = done.add({"key": key, "result": run_one(spec, norm)})["result"]
                        print(
                            f"  {case} {s:36s} {n:4d} {threads}t {r['error']:.3g} "
                            f"{r['loop']:.1f} s",
                            file=sys.stderr,
                            flush=True,
                        )
                    out.setdefault((case, threads, s), []).append((n, done[key]["result"]))
    return out


def tables(out: dict) -> str:
    lines = []
    for case, threads in dict.fromkeys((c, t) for c, t, _ in out):
        cs = CASES[case]
        levels = cs.levels
        lines.append(f"\n### {case}, {threads} thread{'s' if threads > 1 else ''}\n")
        head = ["scheme", "resolution: error (loop s)"] + [f"time to {lv:g}" for lv in levels]
        head += [f"ratio to {cs.reference} at {lv:g}" for lv in levels]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "---|" * len(head))
        ref = {}
        rows = {}
        for (c, t, s), pts in out.items():
            if (c, t) != (case, threads):
                continue
            tp = [(r["loop"], r["error"]) for _, r in pts]
            floor = min(e for _, e in tp)
            tt = [time_to(tp, lv) for lv in levels]
            rows[s] = (pts, tt, floor)
            if s == cs.reference:
                ref = {lv: v for lv, v in zip(levels, tt, strict=True)}
        for s, (pts, tt, floor) in rows.items():
            cells = [s, ", ".join(f"{n}: {r['error']:.3g} ({r['loop']:.2g})" for n, r in pts)]
            cells += [fmt_time(t, how, floor) for t, how in tt]
            for lv, (t, how) in zip(levels, tt, strict=True):
                rt = ref.get(lv, (math.nan, "never"))[0]
                ok = math.isfinite(t) and math.isfinite(rt) and how != "at most"
                cells.append(f"{t / rt:.3g}" if ok else "-")
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figure(out: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(dict.fromkeys((c, t) for c, t, _ in out))
    fig, axes = plt.subplots(1, len(keys), figsize=(6.0 * len(keys), 4.4), squeeze=False)
    for ax, (case, threads) in zip(axes[0], keys, strict=True):
        for (c, t, s), pts in out.items():
            if (c, t) == (case, threads):
                ax.loglog([r["loop"] for _, r in pts], [r["error"] for _, r in pts], "o-", label=s)
        for lv in CASES[case].levels:
            ax.axhline(lv, color="0.6", lw=0.6, ls="--")
        ax.set_xlabel("wall seconds of the time loop")
        ax.set_ylabel(CASES[case].error)
        ax.set_title(f"{case}, {threads} thread{'s' if threads > 1 else ''}", fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m bench.accuracy",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--quick", action="store_true", help="two small resolutions: a smoke check")
    ap.add_argument(
        "--cases",
        nargs="+",
        default=["vortex", "acoustic"],
        choices=list(CASES),
        help="the problems (default: vortex acoustic; also taylor_green, standing_wave)",
    )
    ap.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    ap.add_argument(
        "--schemes",
        nargs="+",
        default=None,
        choices=sorted({k for c in CASES.values() for k in c.schemes}),
        metavar="LABEL",
        help="the schemes to run, by their labels (default: each case's own: SCHEMES, and "
        "VISCOUS and WATER for the Taylor-Green vortex and the standing wave)",
    )
    ap.add_argument(
        "--ladder", nargs="+", type=int, help="the resolutions (default: each case's own ladder)"
    )
    ap.add_argument("--jsonl", help="append each run here; skip the runs already in it")
    ap.add_argument("--figure", help="the work-precision figure (error against time)")
    a = ap.parse_args(argv)
    for t in a.threads:
        if t < 1:
            ap.error(f"--threads: {t} is below 1")
    for case in a.cases if a.schemes else ():
        if not set(a.schemes) & set(CASES[case].schemes):
            ap.error(
                f"--schemes: none of them is one of {case}'s: {', '.join(CASES[case].schemes)}"
            )
    t0 = time.perf_counter()
    out = measure(a, Records(a.jsonl))
    print("## Time to a given accuracy" + (" (quick)" if a.quick else ""))
    print(tables(out))
    print(f"\n_({time.perf_counter() - t0:.0f} s)_")
    if a.figure:
        figure(out, a.figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())
