"""wenosph's schemes on PySPH's Taylor-Green vortex: errors, decay rate, orders and cost per case.

    python -m bench.taylor_green [--schemes sph weno weno-hllc best] [--re 100 1000]
        [--nx 25 50 100] [--tf 1.0] [--json tg.json] [--jsonl tg.jsonl]
        [--pysph-json pysph_taylor_green.json] [--figure taylor_green.png]

The same case as ``bench/pysph_taylor_green.py`` runs in PySPH (its example's set-up: periodic
unit square, U = rho0 = 1, c0 = 10 U, nu = U L / Re, the lattice at dx / 2; wenosph's
``taylor_green`` problem is that set-up), with the same definitions: at t = tf the l1 error of
|v| (PySPH's ``l1``) and the mean-free pressure error ``p_l1_mean``; the decay rate of max |v|
fitted over [0.1, tf] from outputs every tf / ``--outputs`` and its error against 8 pi^2 / Re;
the time per particle-step (the time loop's seconds over particles x steps; two evaluations of
the rates a step, one thread unless NUMBA_NUM_THREADS says otherwise). With ``--pysph-json``
(the JSON ``bench/pysph_taylor_green.py`` writes) PySPH's cases are printed in the same table,
for the same nx and Re. A run that blows up is a row with its status, left out of the orders
and the figure; ``--jsonl`` appends each case as it finishes and skips the cases already in it,
so that a long study resumes. Nothing is asserted; docs/results.md quotes the tables.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from bench.pysph_taylor_green import fit_decay_rate, observed_orders
from bench.records import Records, case_key

#: the schemes compared (the case keys of each)
SCHEMES = {
    "sph": {"scheme": "sph", "alpha": 0.0},
    "muscl": {"reconstruction": "muscl"},
    "weno": {"reconstruction": "weno"},
    "weno-hllc": {"reconstruction": "weno", "riemann": "hllc"},
    "weno-eulerian": {"reconstruction": "weno", "transport": "eulerian"},
    "weno-central": {
        "reconstruction": "weno",
        "transport": "eulerian",
        "riemann_dissipation": "none",
    },
    "eulerian-sensor": {
        "reconstruction": "weno",
        "weno_stencils": "adaptive",
        "riemann_dissipation": "sensor",
        "divergence": "renormalised",
        "transport": "eulerian",
    },
    "eulerian-sensor-hllc": {
        "reconstruction": "weno",
        "weno_stencils": "adaptive",
        "riemann_dissipation": "sensor",
        "divergence": "renormalised",
        "transport": "eulerian",
        "riemann": "hllc",
    },
    "best": {
        "reconstruction": "weno",
        "weno_stencils": "adaptive",
        "riemann_dissipation": "sensor",
        "divergence": "renormalised",
    },
    "best-hllc": {
        "reconstruction": "weno",
        "weno_stencils": "adaptive",
        "riemann_dissipation": "sensor",
        "divergence": "renormalised",
        "riemann": "hllc",
    },
}
LABELS = {
    "sph": "standard SPH (alpha 0)",
    "muscl": "RSPH MUSCL",
    "weno": "RSPH WENO",
    "weno-hllc": "RSPH WENO, HLLC",
    "weno-eulerian": "RSPH WENO Eulerian",
    "weno-central": "RSPH WENO Eulerian, central flux",
    "eulerian-sensor": "RSPH WENO adaptive, sensor, renormalised, Eulerian",
    "eulerian-sensor-hllc": "RSPH WENO adaptive, sensor, renormalised, Eulerian, HLLC",
    "best": "RSPH WENO adaptive, sensor, renormalised",
    "best-hllc": "RSPH WENO adaptive, sensor, renormalised, HLLC",
}


def run_case(name: str, nx: int, re: float, tf: float, outputs: int) -> dict:
    """One wenosph run with outputs every tf / outputs, and its summary numbers."""
    import engine

    times = [tf * (k + 1) / outputs for k in range(outputs)]
    spec = {"problem": "taylor_green", "resolution": nx, "reynolds": re, "outputs": times}
    spec.update(SCHEMES[name])
    t0 = time.perf_counter()
    try:
        r = engine.run(engine.load_case(spec))
    except engine.RunFailed as e:
        # a run that blows up is a result, not a crash of the study
        return {
            "code": "wenosph",
            "scheme": name,
            "label": LABELS[name],
            "re": re,
            "nx": nx,
            "status": f"failed: {e}",
        }
    wall = time.perf_counter() - t0
    rows = r.table
    exact = 8.0 * math.pi**2 / re
    t = np.array([row["t_hat"] for row in rows])
    # max |v| from the rows' decay error: (max |v| - e^{bt}) / e^{bt}
    vmax = np.array([(1.0 + row["decay_error"]) * math.exp(-exact * row["t_hat"]) for row in rows])
    rate = fit_decay_rate(t, vmax, 0.1, tf)
    last = rows[-1]
    steps = r.summary["steps"]
    return {
        "code": "wenosph",
        "scheme": name,
        "label": LABELS[name],
        "re": re,
        "nx": nx,
        "status": "ok",
        "particles": nx * nx,
        "steps": steps,
        "l1": last["v_l1"],
        "p_l1_mean": last["p_l1"],
        "decay_rate": rate,
        "decay_rate_rel_err": rate / exact - 1.0,
        "mode_decay_rate_error": last["decay_rate_error"],
        "wall_seconds": wall,
        "us_per_particle_step": 1e6 * r.timings["loop"] / (nx * nx * max(steps, 1)),
    }


def _orders(cases: list[dict]) -> None:
    groups: dict = {}
    for c in _ok(cases):
        groups.setdefault((c["code"], c["scheme"], c["re"]), []).append(c)
    for group in groups.values():
        group.sort(key=lambda c: c["nx"])
        orders = observed_orders(
            np.array([c["nx"] for c in group]), np.array([c["l1"] for c in group])
        )
        for c, o in zip(group, [math.nan, *orders], strict=True):
            c["l1_order"] = o


def _pysph_cases(path: str, nx: list[int], re: list[float]) -> list[dict]:
    data = json.loads(open(path).read())
    out = []
    for c in data["cases"]:
        if c.get("status", "ok") != "ok" or c["nx"] not in nx or c["re"] not in re:
            continue
        timing = c.get("us_per_particle_step_solve") or c.get("us_per_particle_step")
        out.append(
            {
                "code": "PySPH",
                "scheme": c["scheme"],
                "label": f"PySPH {c['scheme'].upper()}",
                "re": c["re"],
                "nx": c["nx"],
                "l1": c["l1"],
                "p_l1_mean": c.get("p_l1_mean", math.nan),
                "decay_rate_rel_err": c["decay_rate_rel_err"],
                "us_per_particle_step": timing if timing is not None else math.nan,
            }
        )
    return out


def _read_cases(path: str) -> list[dict]:
    """The cases of a --json file (one list) or a --jsonl file (a case a line)."""
    text = open(path).read()
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return [json.loads(line) for line in text.splitlines() if line.strip()]


def _ok(cases: list[dict]) -> list[dict]:
    return [c for c in cases if c.get("status", "ok") == "ok"]


def markdown(cases: list[dict]) -> str:
    head = (
        "| code, scheme | Re | nx | l1 at tf | l1 order | decay rate error | p_l1_mean |"
        " us / particle-step |\n|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    key = sorted(cases, key=lambda c: (c["re"], c["code"] != "wenosph", c["label"], c["nx"]))
    for c in key:
        if c.get("status", "ok") != "ok":
            lines.append(f"| {c['label']} | {c['re']:g} | {c['nx']} | {c['status']} |||||")
            continue
        lines.append(
            f"| {c['label']} | {c['re']:g} | {c['nx']} | {c['l1']:.3g} | "
            f"{c.get('l1_order', math.nan):.2f} | {100 * c['decay_rate_rel_err']:+.1f} % | "
            f"{c['p_l1_mean']:.3g} | {c['us_per_particle_step']:.2f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.taylor_green", description=__doc__)
    ap.add_argument("--schemes", nargs="+", default=list(SCHEMES), choices=list(SCHEMES))
    ap.add_argument("--re", type=float, nargs="+", default=[100.0, 1000.0])
    ap.add_argument("--nx", type=int, nargs="+", default=[25, 50, 100])
    ap.add_argument("--tf", type=float, default=1.0)
    ap.add_argument("--outputs", type=int, default=20)
    ap.add_argument("--json", default=None, help="write the cases here")
    ap.add_argument(
        "--jsonl",
        default=None,
        help="append each case to this file as it finishes; cases already in it are not rerun",
    )
    ap.add_argument("--pysph-json", default=None, help="PySPH's cases to print beside")
    ap.add_argument(
        "--from-json",
        default=None,
        help="take wenosph's cases from this --json or --jsonl file (no runs)",
    )
    ap.add_argument("--figure", default=None, help="draw l1 against nx, one panel a Re (PNG)")
    args = ap.parse_args(argv)
    cases = []
    if args.from_json:
        cases = [c for c in _read_cases(args.from_json) if c["code"] == "wenosph"]
        for c in cases:
            c["label"] = LABELS.get(c["scheme"], c["label"])
    else:
        done = Records(args.jsonl, lambda c: case_key([c["scheme"], c["re"], c["nx"]]))
        for re in args.re:
            for name in args.schemes:
                for nx in args.nx:
                    k = case_key([name, re, nx])
                    if k not in done:
                        c = done.add(run_case(name, nx, re, args.tf, args.outputs))
                        print(json.dumps(c), flush=True, file=sys.stderr)
                    c = dict(done[k])
                    c["label"] = LABELS.get(c["scheme"], c["label"])
                    cases.append(c)
    if args.pysph_json:
        cases += _pysph_cases(args.pysph_json, args.nx, args.re)
    _orders(cases)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(cases, f, indent=1)
    print(markdown(cases))
    if args.figure:
        figure(cases, args.figure)
    return 0


def figure(cases: list[dict], path: str) -> None:
    """The l1 error at tf against nx, a panel a Reynolds number, a line a code and scheme (one
    colour each across the panels, PySPH's dashed), the legend below the panels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = _ok(cases)
    res = sorted({c["re"] for c in ok})
    labels = sorted({c["label"] for c in ok}, key=lambda s: (s.startswith("PySPH"), s))
    colours = dict(zip(labels, plt.get_cmap("tab20").colors, strict=False))
    fig, axes = plt.subplots(1, len(res), figsize=(5.6 * len(res), 5.6), squeeze=False)
    for ax, re in zip(axes[0], res, strict=True):
        for label in labels:
            group = sorted(
                (c for c in ok if c["re"] == re and c["label"] == label), key=lambda c: c["nx"]
            )
            if not group:
                continue
            pysph = group[0]["code"] == "PySPH"
            ax.loglog(
                [c["nx"] for c in group],
                [c["l1"] for c in group],
                "--" if pysph else "-",
                marker="s" if pysph else "o",
                color=colours[label],
                label=label,
            )
        nxs = sorted({c["nx"] for c in ok})
        ax.set_xticks(nxs, [str(n) for n in nxs])
        ax.minorticks_off()
        ax.set_title(f"Taylor-Green vortex, Re = {re:g}, t = 1")
        ax.set_xlabel("nx (particles along L)")
        ax.set_ylabel("l1 error of |v|")
        ax.grid(True, which="major", alpha=0.3)
    handles, names = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.2, 1, 1))
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
