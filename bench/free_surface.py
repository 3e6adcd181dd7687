"""Every scheme on the water problems: the still tank, the standing wave and the dam break.

    python -m bench.free_surface [--problems tank wave dam] [--schemes sph sph-delta constant
        muscl weno] [--tank 20 40 80] [--wave 10 20 40] [--dam 25 50 100]
        [--reynolds 0 500 50] [--jsonl free_surface.jsonl] [--tables-only] [--figure-dir DIR]
        [--maps 25 --figure-dir DIR]

One run per problem, scheme and resolution (and Reynolds number for the wave), each in this
process one after another; ``--jsonl`` appends each run's figures as it finishes and skips the
runs already in the file, so that a long study resumes. Printed per problem, a table of what its
issue asks: the tank's bottom pressure, largest speed and surface flatness at t sqrt(g / H) =
20; the wave's period error and decay against linear theory after three periods; the dam
break's front against the experiments before the impact (and at the buchner geometry the probe
pressure against Buchner's). With ``--figure-dir`` the dam break's front and the wave's amplitude
of every scheme are drawn against the data; ``--maps N`` adds the dam break's particles at N
across the column, coloured by pressure, at t sqrt(g / H) = 0.5, 1, 1.5 and 2 for standard SPH
and each RSPH scheme given (runs of their own: the JSON lines keep no particles). Loop seconds
are the time loop's wall time on this machine (its noise included): they say what a run costs,
not how two schemes compare (bench.versus does that). Nothing is asserted; docs/results.md
quotes the tables.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from bench.records import Records, case_key

SCHEMES = {
    "sph": {"scheme": "sph"},
    "sph-delta": {"scheme": "sph", "density_diffusion": 0.1},
    # the wall particles' extrapolated velocity in the artificial viscosity (wall_av)
    "sph-xav": {"scheme": "sph", "wall_av": "extrapolated"},
    "sph-delta-xav": {"scheme": "sph", "density_diffusion": 0.1, "wall_av": "extrapolated"},
    "constant": {"scheme": "rsph", "reconstruction": "constant"},
    "constant-plain": {"scheme": "rsph", "reconstruction": "constant", "well_balanced": False},
    "muscl": {"scheme": "rsph", "reconstruction": "muscl"},
    "weno": {"scheme": "rsph", "reconstruction": "weno"},
    "weno-regularised": {"scheme": "rsph", "reconstruction": "weno", "transport": "regularised"},
}
#: the low-dissipation Riemann solver (Zhang, Hu and Adams 2017) in place of Rusanov's, with
#: its velocity dissipation's floor at 0.1 c (docs/results.md, the standing wave); NAME@F, e.g.
#: muscl-low@0 for Zhang et al.'s own limiter, sets another floor F
LOW_FLOOR = 0.1
for _rec in ("constant", "muscl", "weno"):
    SCHEMES[f"{_rec}-low"] = {
        "scheme": "rsph",
        "reconstruction": _rec,
        "riemann": "low_dissipation",
        "riemann_floor": LOW_FLOOR,
    }


def scheme_options(name: str) -> dict:
    """The case keys of a scheme's name: SCHEMES', or a low-dissipation one's at floor F
    (NAME@F); a suffix +monaghan sets Monaghan's form of the viscous force (NAME+monaghan,
    NAME@F+monaghan)."""
    full = name
    name, plus, form = name.partition("+")
    if plus and form != "monaghan":
        raise argparse.ArgumentTypeError(f"unknown suffix +{form} of {full!r}: only +monaghan")
    base, _, floor = name.partition("@")
    if base not in SCHEMES or (floor and SCHEMES[base].get("riemann") != "low_dissipation"):
        raise argparse.ArgumentTypeError(
            f"unknown scheme {name!r}: one of {', '.join(SCHEMES)}, or a *-low one with @floor"
        )
    o = dict(SCHEMES[base])
    if floor:
        o["riemann_floor"] = float(floor)
    if plus:
        o["viscous_form"] = form
    return o


TANK_KEYS = (
    "bottom_pressure",
    "pressure_rms",
    "max_speed",
    "surface_flatness",
    "surface_level",
    "penetration",
    "energy_dissipated",
)
WAVE_KEYS = (
    "period_error",
    "decay_rate",
    "decay_rate_error",
    "damping_ratio",
    "energy_decay_rate",
    "penetration",
)
DAM_KEYS = (
    "front_deviation_mm1",
    "front_deviation_mm2",
    "front_deviation_ko",
    "front_scatter",
    "pressure_rms_buchner",
    "impact_time",
    "penetration",
    "dissipated",
)


def cases(args):
    for scheme in args.schemes:
        o = scheme_options(scheme)
        if "tank" in args.problems:
            for n in args.tank:
                yield (
                    scheme,
                    {
                        "problem": "hydrostatic_tank",
                        "resolution": n,
                        "outputs": [1.0, 5.0, 20.0],
                        **o,
                    },
                )
        if "wave" in args.problems:
            for re_ in args.reynolds:
                for n in args.wave:
                    yield (
                        scheme,
                        {
                            "problem": "standing_wave",
                            "resolution": n,
                            "reynolds": re_,
                            "outputs": [3.0],
                            **o,
                        },
                    )
        if "dam" in args.problems:
            for n in args.dam:
                yield (
                    scheme,
                    {
                        "problem": "dam_break",
                        "resolution": n,
                        "geometry": "martin_moyce",
                        "outputs": [1.0, 2.0],
                        **o,
                    },
                )


def key(scheme, case):
    return case_key({"scheme": scheme, **case})


def run_one(scheme, case):
    import engine
    from engine.problems import get
    from engine.spec import validate

    P = get(case["problem"])
    c = validate(P.Case, case)
    t0 = time.perf_counter()
    try:
        r = engine.run(c)
    except Exception as e:  # a blow-up is a result: recorded with its message
        return {"status": f"failed: {e}", "seconds": time.perf_counter() - t0}
    s = r.summary
    out = {
        k: (float(v) if isinstance(v, (int, float)) else v)
        for k, v in s.items()
        if isinstance(v, (int, float))
    }
    out["status"] = "ok"
    out["seconds"] = time.perf_counter() - t0
    out["loop"] = r.timings.get("loop", math.nan)
    out["label"] = c.label()
    if r.history:
        out["history"] = {
            k: np.asarray(v).tolist()
            for k, v in r.history.items()
            if k in ("t_hat", "front", "pressure", "amplitude", "energy")
        }
    return out


def table(rows, problem, keys):
    sel = [r for r in rows if r["case"]["problem"] == problem]
    if not sel:
        return
    extra = "reynolds" if problem == "standing_wave" else None
    head = ["scheme", "res"] + ([extra] if extra else []) + list(keys) + ["steps", "loop s"]
    print(f"\n## {problem}\n")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in sel:
        res = r["result"]
        cells = [r["scheme"], str(r["case"]["resolution"])]
        if extra:
            cells.append(f"{r['case'][extra]:g}")
        if res["status"] != "ok":
            cells += [res["status"][:60]] + [""] * (len(keys) + 1)
        else:
            cells += [f"{res.get(k, math.nan):.3g}" for k in keys]
            cells += [f"{int(res.get('steps', 0))}", f"{res.get('loop', math.nan):.0f}"]
        print("| " + " | ".join(cells) + " |")


def figures(rows, folder):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from engine.problems import get
    from engine.spec import validate

    os.makedirs(folder, exist_ok=True)
    dam = [r for r in rows if r["case"]["problem"] == "dam_break" and r["result"]["status"] == "ok"]
    if dam:
        best = max(r["case"]["resolution"] for r in dam)
        fig, ax = plt.subplots(figsize=(6.4, 4.4))
        for r in dam:
            if r["case"]["resolution"] == best and "history" in r["result"]:
                h = r["result"]["history"]
                ax.plot(h["t_hat"], h["front"], lw=1.0, label=r["result"]["label"])
        P = get("dam_break")
        c = validate(P.Case, dam[0]["case"])
        for k, (lab, t, v) in enumerate(P.references(c)["front"]):
            ax.plot(t, v, "osd"[k % 3], mfc="none", ms=4, label=lab)
        ax.set_xlim(0, 1.5)
        ax.set_ylim(1, 4.2)
        ax.set_xlabel(r"$t \sqrt{g / H}$")
        ax.set_ylabel(r"$x_{front} / a$")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        ax.set_title(f"dam break, {best} particles across the column", fontsize=9)
        fig.savefig(os.path.join(folder, "dam_break_front.png"), dpi=150, bbox_inches="tight")
        plt.close(fig)
    wave = [
        r
        for r in rows
        if r["case"]["problem"] == "standing_wave"
        and r["result"]["status"] == "ok"
        and r["case"]["reynolds"] == 0
    ]
    if wave:
        best = max(r["case"]["resolution"] for r in wave)
        fig, ax = plt.subplots(figsize=(6.4, 4.4))
        for r in wave:
            if r["case"]["resolution"] == best and "history" in r["result"]:
                h = r["result"]["history"]
                ax.plot(h["t_hat"], h["amplitude"], lw=1.0, label=r["result"]["label"])
        t = np.linspace(0, 3, 400)
        ax.plot(t, np.cos(2 * np.pi * t), "k--", lw=1.0, label="linear theory")
        ax.set_xlabel("t / T")
        ax.set_ylabel("velocity amplitude")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        ax.set_title(f"inviscid standing wave, H / dx = {best}", fontsize=9)
        fig.savefig(os.path.join(folder, "standing_wave.png"), dpi=150, bbox_inches="tight")
        plt.close(fig)


MAP_TIMES = (0.5, 1.0, 1.5, 2.0)


def pressure_maps(schemes, n: int, folder: str) -> str:
    """The dam break's fluid particles coloured by p / (rho0 g H), one row per scheme, one
    column per time of MAP_TIMES, with the experiments' front at that time marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import engine
    from engine.problems import get
    from engine.spec import validate

    P = get("dam_break")
    fig, axes = plt.subplots(
        len(schemes), len(MAP_TIMES), figsize=(4.2 * len(MAP_TIMES), 2.3 * len(schemes) + 0.6)
    )
    axes = np.atleast_2d(axes)
    im = None
    for i, scheme in enumerate(schemes):
        spec = {
            "problem": "dam_break",
            "resolution": n,
            "geometry": "martin_moyce",
            "outputs": list(MAP_TIMES),
            **scheme_options(scheme),
        }
        c = validate(P.Case, spec)
        r = engine.run(c)
        ko = P.references(c)["front"][2]
        for j, snap in enumerate(r.snapshots):
            ax = axes[i, j]
            f = snap.fields
            fluid = f["kind"] == 0
            x = f["x"][fluid] / c.column_width
            z = f["z"][fluid] / c.column_width
            im = ax.scatter(
                x, z, c=f["p_hat"][fluid], s=3.0, cmap="viridis", vmin=0.0, vmax=0.8, lw=0
            )
            xk = float(np.interp(snap.t_hat, ko[1], ko[2]))
            if snap.t_hat <= ko[1][-1]:
                ax.axvline(xk, color="k", lw=0.6, ls="--")
            ax.set_xlim(0, 4)
            ax.set_ylim(0, 2.1)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=6)
            if i == 0:
                ax.set_title(f"t sqrt(g/H) = {snap.t_hat:g}", fontsize=8)
            if j == 0:
                ax.set_ylabel(c.label(), fontsize=6)
    fig.colorbar(im, ax=axes, shrink=0.8, label=r"$p / \rho_0 g H$")
    path = os.path.join(folder, "dam_break_pressure.png")
    os.makedirs(folder, exist_ok=True)
    fig.savefig(path, dpi=150, bbox_inches="tight")
    plt.close(fig)
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--problems", nargs="*", default=["tank", "wave", "dam"])
    ap.add_argument(
        "--schemes",
        nargs="+",
        default=["sph", "sph-delta", "constant", "muscl", "weno"],
        help=f"any of {', '.join(SCHEMES)}; NAME@F a low-dissipation one with floor F c; "
        "NAME+monaghan with Monaghan's viscous form",
    )
    ap.add_argument("--tank", nargs="+", type=int, default=[20, 40, 80])
    ap.add_argument("--wave", nargs="+", type=int, default=[10, 20, 40])
    ap.add_argument("--dam", nargs="+", type=int, default=[25, 50, 100])
    ap.add_argument("--reynolds", nargs="+", type=float, default=[0.0])
    ap.add_argument("--jsonl", help="append each run here; skip the runs already in it")
    ap.add_argument(
        "--tables-only",
        action="store_true",
        help="tables and figures from --jsonl, running nothing",
    )
    ap.add_argument("--figure-dir", help="draw the dam break's front and the wave's amplitude here")
    ap.add_argument(
        "--maps", type=int, default=0, help="particles across the column of the pressure maps"
    )
    a = ap.parse_args(argv)
    for name in a.schemes:
        try:
            scheme_options(name)
        except argparse.ArgumentTypeError as e:
            ap.error(str(e))
    done = Records(a.jsonl, lambda r: key(r["scheme"], r["case"]))
    rows = []
    for scheme, case in cases(a):
        k = key(scheme, case)
        if k not in done and a.tables_only:
            continue
        if k not in done:
            res = run_one(scheme, case)
            done.add({"scheme": scheme, "case": case, "result": res})
            print(
                f"{scheme:16s} {case['problem']:16s} {case['resolution']:4d} "
                f"{res['status'][:40]} {res['seconds']:.0f} s",
                flush=True,
            )
        rows.append(done[k])
    table(rows, "hydrostatic_tank", TANK_KEYS)
    table(rows, "standing_wave", WAVE_KEYS)
    table(rows, "dam_break", DAM_KEYS)
    if a.figure_dir:
        figures(rows, a.figure_dir)
        if a.maps:
            print(pressure_maps(a.schemes, a.maps, a.figure_dir))


if __name__ == "__main__":
    main()
