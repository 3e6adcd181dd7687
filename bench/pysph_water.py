"""This engine beside PySPH on the water cases: the dam break's front (Martin and Moyce's column),
the probe pressure (Buchner's column) and the still tank, at equal particle spacing.

    python -m bench.pysph_water --pysph /path/to/pysph-venv/bin/python [--dam 25 50]
        [--buchner 50] [--tank 20] [--schemes sph sph-delta muscl weno]
        [--pysph-schemes wcsph edac] [--jsonl pysph_water.jsonl] [--figure FILE]
        [--timing 25] [--rounds 3] [--skip-accuracy] [--tables-only]

PySPH (1.0b2, its own virtual environment: README, "Benchmarks") runs its own examples through
``bench/pysph_water_driver.py`` under its interpreter: ``dam_break_2d`` and
``dam_break/db_2d_buchner`` with its WCSPH and EDAC schemes, and ``hydrostatic_tank`` (Adami's wall
condition), each as the example sets it up except the particle spacing (the driver's docstring
says what it changes and why). This engine runs its ``dam_break`` (geometries martin_moyce and
buchner) and ``hydrostatic_tank`` problems at the same spacing with its own defaults. What
differs between the two set-ups, besides the schemes, is printed with the tables (kernel, h / dx,
sound speed, equation of state, tank, time integration).

Both codes' results go through the same measurement, this engine's: the front is the fluid's
largest x plus dx / 2 from the left wall's face (PySPH's tank faces are half a spacing inside its
innermost wall layer, like this engine's), over the column's nominal width; the probe pressure is
``engine.problems._water.probe_pressure`` (a Shepard average of the fluid within this engine's 2h
of the probe, each particle's pressure carried to the probe's height) at the far wall's face,
0.2 H above the bottom's; the deviations from the experiments are ``DamBreak.analyse`` on both
codes' series. The tank: the bottom pressure at the middle by the same probe, over the weight of
the water each code holds (PySPH's starts at rho0 everywhere and ramps gravity in, this engine's
starts from the exact compressed column: each code's exact bottom pressure is its water's weight
per unit width), the largest speed and the surface's flatness at t sqrt(g / H) = 20.

Time: ``--timing N`` measures, on the Martin and Moyce dam break at N particles across the column,
one thread each, alternating rounds (the minimum of ``--rounds``): PySPH's wall seconds over the
steps after its first 20 (code generation and compilation excluded), this engine's over steps
after a compiled first one, with both of its integrators (``pc``, the paper's predictor-corrector,
and ``pec``). Printed per code: seconds per step, fluid particle-steps per second, force
evaluations per step (PySPH's PEC integrator and ``pec``: one; ``pc``: two),
the mean time step in units of sqrt(H / g) (each code's own column height H: PySPH's is 2 m,
this engine's case 1 m, the same dimensionless case), and the wall seconds per unit of
t sqrt(g / H) of simulated time (what a user waits for). The accuracy runs' loop seconds are
also printed, with the caveat that they ran with whatever else the machine was doing (and this
engine's on Numba's threads, PySPH's on one). Nothing is asserted; docs/results.md quotes
the tables.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from bench.free_surface import SCHEMES, run_one
from bench.records import Records, case_key

DRIVER = os.path.join(os.path.dirname(os.path.abspath(__file__)), "pysph_water_driver.py")
T_HAT_DAM = 2.0  # the Martin and Moyce runs, as bench.free_surface's
T_HAT_BUCHNER = 7.4  # Buchner's record ends at 7.36
T_HAT_TANK = 20.0


# ---------------------------------------------------------------- PySPH


def pysph_run(python, case, scheme, dx, tf, sample, radius=0.0, max_steps=0) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "run.npz")
        cmd = [python, DRIVER, "--case", case, "--scheme", scheme, "--dx", repr(dx)]
        cmd += ["--tf", repr(tf), "--sample", repr(sample), "--out", out, "--dir", tmp]
        if radius:
            cmd += ["--probe-radius", repr(radius)]
        if max_steps:
            cmd += ["--max-steps", str(max_steps)]
        env = dict(os.environ, OMP_NUM_THREADS="1")
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            why = p.stderr.strip().splitlines()[-1:] or [f"exit status {p.returncode}"]
            res = {"status": f"failed: {why[0][:80]}", "seconds": wall}
            if os.path.exists(out + ".series"):  # how far it got
                rows = np.loadtxt(out + ".series", ndmin=2)
                if rows.size:
                    res["failed_at_t"] = float(rows[-1, 0])
                    res["t"], res["x_max"] = rows[:, 0], rows[:, 1]
            return res
        d = np.load(out)
        res = {k: d[k] for k in d.files if k != "meta"}
        res["meta"] = json.loads(str(d["meta"]))
        res["status"] = "ok"
        res["seconds"] = wall
        return res


def faces(r) -> tuple[float, float, float]:
    """The left, right and bottom wall faces of a PySPH tank: half a spacing inside the innermost
    layer of its wall particles."""
    dx = r["meta"]["dx"]
    bx, by = r["bx"], r["by"]
    mid = 0.5 * (bx.min() + bx.max())
    bottom = by[np.abs(bx - mid) < dx].max() + 0.5 * dx  # the middle column: bottom wall only
    side = by > bottom + dx  # the side walls, above the bottom's layers
    left = bx[side & (bx < mid)].max() + 0.5 * dx
    right = bx[side & (bx > mid)].min() - 0.5 * dx
    return float(left), float(right), float(bottom)


def our_case(problem, **kw):
    from engine.problems import get
    from engine.spec import validate

    P = get(problem)
    return P, validate(P.Case, {"problem": problem, **kw})


def pysph_dam(r, n: int) -> dict:
    """PySPH's Martin and Moyce run through this engine's front measure and analysis."""
    # PySPH's column is 2 high (a = 1): the same dimensionless case as this engine's H = 1
    P, c = our_case(
        "dam_break", resolution=n, geometry="martin_moyce", column_height=2.0, outputs=[T_HAT_DAM]
    )
    left, _, _ = faces(r)
    dx = r["meta"]["dx"]
    t_hat = r["t"] * math.sqrt(c.gravity / c.column_height)
    front = (r["x_max"] + 0.5 * dx - left) / c.column_width
    h = {"t_hat": t_hat, "front": front, "pressure": np.zeros_like(t_hat)}
    out = {k: v for k, v in P.analyse(c, h).items() if "front" in k}
    out["history"] = {"t_hat": t_hat.tolist(), "front": front.tolist()}
    return out


def pysph_buchner(r, n: int) -> dict:
    from engine.problems._water import probe_pressure

    P, c = our_case("dam_break", resolution=n, geometry="buchner", outputs=[T_HAT_BUCHNER])
    left, right, bottom = faces(r)
    H, g = c.column_height, c.gravity
    near, off = r["near"], r["near_offsets"]
    pp = np.zeros(len(off) - 1)
    for k in range(len(off) - 1):
        x, y, p, rho = near[:, off[k] : off[k + 1]]
        v = probe_pressure(x, y, p, rho, g, c.h, right, bottom + 0.2 * H)[0]
        pp[k] = v / (c.rho0 * g * H) if math.isfinite(v) else 0.0
    t_hat = r["t"] * math.sqrt(g / H)
    h = {"t_hat": t_hat, "front": np.full_like(t_hat, np.nan), "pressure": pp}
    a = P.analyse(c, h)
    out = {k: a[k] for k in ("pressure_rms_buchner", "impact_time") if k in a}
    out["history"] = {"t_hat": t_hat.tolist(), "pressure": pp.tolist()}
    return out


def pysph_tank(r) -> dict:
    from engine.problems._water import probe_pressure, surface_elevation

    left, right, bottom = faces(r)
    dx = r["meta"]["dx"]
    x, y = r["x"] - left, r["y"] - bottom
    B = right - left
    g, rho0 = 1.0, 1000.0  # the example's
    n_f = r["meta"]["n_fluid"]
    H = n_f * dx * dx / B  # the depth its water would have at rho0
    _, c = our_case("hydrostatic_tank", resolution=round(H / dx), outputs=[T_HAT_TANK])
    weight = n_f * dx * dx * rho0 * g / B
    bottom_p = probe_pressure(x, y, r["p"], r["rho"], g, c.h, B / 2, 0.0)[0]
    cols = dx * (0.5 + np.arange(round(B / dx)))
    cols = cols[(cols > 2 * c.h) & (cols < B - 2 * c.h)]
    eta = surface_elevation(x, y, dx, cols)
    return {
        "bottom_over_weight": float(bottom_p / weight),
        "max_speed": float(np.hypot(r["u"], r["v"]).max() / math.sqrt(g * H)),
        "surface_flatness": float((np.nanmax(eta) - np.nanmin(eta)) / dx),
        "penetration": float(
            max(0.0, -x.min(), x.max() - B, -y.min()) / dx if x.size else math.nan
        ),
    }


# ---------------------------------------------------------------- this engine


def engine_cases(kind: str, n: int, scheme: str) -> dict:
    o = SCHEMES[scheme]
    if kind == "dam":
        return {
            "problem": "dam_break",
            "resolution": n,
            "geometry": "martin_moyce",
            "outputs": [1.0, T_HAT_DAM],
            **o,
        }
    if kind == "buchner":
        return {
            "problem": "dam_break",
            "resolution": n,
            "geometry": "buchner",
            "outputs": [2.0, 4.0, T_HAT_BUCHNER],
            **o,
        }
    return {"problem": "hydrostatic_tank", "resolution": n, "outputs": [1.0, 5.0, T_HAT_TANK], **o}


def engine_tank_extra(res: dict) -> dict:
    """The tank's bottom pressure over the water's weight: this engine's water is the exact
    compressed column, whose weight per width is rho0 g H times the exact bottom pressure."""
    out = dict(res)
    b, e = res.get("bottom_pressure"), res.get("bottom_pressure_error")
    if b is not None and e is not None:
        out["bottom_over_weight"] = b / (b - e)
    return out


# ---------------------------------------------------------------- the runs


def pysph_spacing(kind: str, n: int) -> tuple[float, float]:
    """(dx, tf) of the PySPH run at the spacing of this engine's resolution n."""
    if kind == "dam":
        return 1.0 / n, T_HAT_DAM * math.sqrt(2.0 / 9.81)
    if kind == "buchner":
        return 2.0 / n, T_HAT_BUCHNER * math.sqrt(1.0 / 9.81)
    return 0.9 / n, T_HAT_TANK * math.sqrt(0.9 / 1.0)


def record_key(r: dict) -> str:
    """A record's run: PySPH's by its kind, size and scheme; this engine's as bench.free_surface
    names it (the same file can hold both scripts' runs)."""
    if r.get("code") == "pysph":
        return case_key({k: r[k] for k in ("code", "kind", "n", "scheme")})
    return case_key({"scheme": r["scheme"], **r["case"]})


def accuracy(a, done: Records) -> list[dict]:
    rows = []
    plan = [("dam", n) for n in a.dam] + [("buchner", n) for n in a.buchner]
    plan += [("tank", n) for n in a.tank]
    for kind, n in plan:
        peers = ["adami"] if kind == "tank" else a.pysph_schemes
        for ps in peers:
            k = case_key({"code": "pysph", "kind": kind, "n": n, "scheme": ps})
            if k not in done and a.tables_only:
                continue
            if k not in done:
                dx, tf = pysph_spacing(kind, n)
                _, c = (
                    our_case("dam_break", resolution=n, geometry="buchner", outputs=[1.0])
                    if kind == "buchner"
                    else (None, None)
                )
                radius = 2.0 * c.h + 2.0 * dx if c is not None else 0.0
                g_over_h = {"dam": 9.81 / 2.0, "buchner": 9.81, "tank": 1.0 / 0.9}
                sample = (0.02 if kind != "tank" else 0.5) / math.sqrt(g_over_h[kind])
                scheme = "wcsph" if kind == "tank" else ps  # the tank has one formulation
                r = pysph_run(a.pysph, kind, scheme, dx, tf, sample, radius)
                res = {"status": r["status"], "seconds": r["seconds"]}
                if "failed_at_t" in r:
                    crash = r["failed_at_t"] * math.sqrt(g_over_h[kind])
                    res["status"] += f" at t_hat {crash:.3g}"
                    # deterministic: the same run stopped short of the crash gives the series
                    # up to it (analysed over the data's times it covers)
                    short = 0.98 * r["failed_at_t"]
                    r2 = pysph_run(a.pysph, kind, scheme, dx, short, sample, radius)
                    if r2["status"] == "ok":
                        r2["status"] = f"ok to t_hat {0.98 * crash:.3g} (PySPH {res['status']})"
                        r2["seconds"] += r["seconds"]
                        r = r2
                        res = {"status": r["status"], "seconds": r["seconds"]}
                if r["status"].startswith("ok"):
                    m = r["meta"]
                    res.update(
                        steps=m["steps"],
                        n_fluid=m["n_fluid"],
                        loop=m["timed_seconds"] * m["steps"] / max(1, m["timed_steps"]),
                    )
                    res.update(
                        pysph_dam(r, n)
                        if kind == "dam"
                        else pysph_buchner(r, n)
                        if kind == "buchner"
                        else pysph_tank(r)
                    )
                done.add({"code": "pysph", "kind": kind, "n": n, "scheme": ps, "result": res})
                print(f"PySPH {ps:6s} {kind:8s} {n:4d} {res['status'][:40]} {r['seconds']:.0f} s")
            rows.append(done[k])
        for s in a.schemes:
            case = engine_cases(kind, n, s)
            k = case_key({"scheme": s, **case})  # bench.free_surface's key
            if k not in done and a.tables_only:
                continue
            if k not in done:
                res = run_one(s, case)
                done.add({"scheme": s, "case": case, "result": res})
                print(
                    f"wenosph {s:12s} {kind:8s} {n:4d} {res['status'][:40]} {res['seconds']:.0f} s"
                )
            r = done[k]
            res = engine_tank_extra(r["result"]) if kind == "tank" else r["result"]
            rows.append({"code": "wenosph", "kind": kind, "n": n, "scheme": s, "result": res})
    return rows


def table(rows, kind, keys, title):
    sel = [r for r in rows if r["kind"] == kind]
    if not sel:
        return
    print(f"\n## {title}\n")
    head = ["code", "scheme", "res"] + list(keys) + ["steps", "loop s"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in sel:
        res = r["result"]
        cells = [r["code"], r["scheme"], str(r["n"])]
        if not res["status"].startswith("ok"):
            cells += [res["status"][:60]] + [""] * (len(keys) + 1)
        else:
            cells += [f"{res.get(k, math.nan):.3g}" for k in keys]
            cells += [f"{int(res.get('steps', 0))}", f"{res.get('loop', math.nan):.0f}"]
        print("| " + " | ".join(cells) + " |")
    for r in sel:  # runs analysed short of their end
        st = r["result"]["status"]
        if st.startswith("ok") and st != "ok":
            print(f"\n{r['code']} {r['scheme']} {r['n']}: {st}")


DIFFERENCES = (
    ("", "PySPH 1.0b2 examples", "this engine"),
    (
        "kernel, h / dx",
        "WCSPH Wendland C2, EDAC quintic spline, h = 1.3 dx (tank: quintic, 1.2 dx)",
        "cubic spline, h = 2 dx (WENO's stencils 4h)",
    ),
    ("sound speed", "dam breaks 10 sqrt(2 g H), tank 10 sqrt(g H)", "the same"),
    (
        "equation of state",
        "Tait, gamma 7 (tank: gamma 1; EDAC: pressure evolved)",
        "linear, p = c0^2 (rho - rho0)",
    ),
    (
        "walls",
        "4 layers of dummies (WCSPH: dynamic boundary; EDAC, tank: Adami 2012)",
        "layers as deep as the stencils, Adami 2012 state",
    ),
    (
        "start",
        "rho0 everywhere (tank: gravity ramped in over t = 1)",
        "exact hydrostatic column",
    ),
    (
        "time integration",
        "PEC, one force evaluation a step (WCSPH adaptive dt)",
        "predictor-corrector, two evaluations a step",
    ),
    ("Martin-Moyce tank", "4 x 4, column 1 x 2 (the block trimmed: driver)", "4 x 3, column 1 x 2"),
    ("still tank", "2 x 0.9 deep, g = 1, artificial viscosity 0.24", "2 H wide"),
)


def timing(a) -> None:
    import numba

    import engine

    n = a.timing
    dx, _ = pysph_spacing("dam", n)
    k_py, k_en = 400, 200
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    sims = {}
    for s in a.schemes:
        for integ in ("pc", "pec"):  # the paper's two evaluations a step, and one
            c = engine.load_case({**engine_cases("dam", n, s), "integrator": integ})
            sims[(s, integ)] = (c, engine.simulation(c))
            sims[(s, integ)][1].step(1e9)  # compile and warm
    best: dict[str, dict] = {}
    for _ in range(a.rounds):
        for ps in a.pysph_schemes:
            r = pysph_run(a.pysph, "dam", ps, dx, 10.0, 1.0, max_steps=20 + k_py)
            if r["status"] != "ok":
                print(f"PySPH {ps}: {r['status']}")
                continue
            m = r["meta"]
            per = m["timed_seconds"] / m["timed_steps"]
            b = best.setdefault(f"PySPH {ps}", {"per": math.inf})
            if per < b["per"]:
                # PySPH's column is 2 m high: t_hat = t sqrt(g / 2)
                b.update(per=per, n=m["n_fluid"], dt=m["dt_mean"] / math.sqrt(2.0 / 9.81), evals=1)
        for (s, integ), (c, sim) in sims.items():
            t_a = sim.t
            t0 = time.perf_counter()
            for _ in range(k_en):
                sim.step(1e9)
            per = (time.perf_counter() - t0) / k_en
            # this engine's column is its case's H high
            dt = (sim.t - t_a) / k_en / math.sqrt(c.column_height / c.gravity)
            b = best.setdefault(f"wenosph {s}, {integ}", {"per": math.inf})
            if per < b["per"]:
                b.update(per=per, n=int(sim.scheme.nf), dt=dt, evals=2 if integ == "pc" else 1)
    numba.set_num_threads(old)
    print(f"\n## Time per step, Martin and Moyce dam break, {n} across, one thread\n")
    print(
        "| code | fluid particles | s per step | particle-steps/s | force evaluations a step "
        "| mean dt sqrt(g / H) | wall s per unit t_hat |"
    )
    print("|---|---|---|---|---|---|---|")
    for name, b in best.items():
        if not math.isfinite(b["per"]):
            continue
        print(
            f"| {name} | {b['n']} | {b['per']:.3g} | {b['n'] / b['per']:.3g} | {b['evals']} | "
            f"{b['dt']:.3g} | {b['per'] / b['dt']:.3g} |"
        )


def figure(rows, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from engine.problems import get

    dams = [r for r in rows if r["kind"] == "dam" and r["result"]["status"].startswith("ok")]
    bus = [r for r in rows if r["kind"] == "buchner" and r["result"]["status"].startswith("ok")]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    P = get("dam_break")
    if dams:  # the resolution with the most runs (ties: the finest)
        n = max({r["n"] for r in dams}, key=lambda k: (sum(r["n"] == k for r in dams), k))
        ax = axes[0]
        for r in dams:
            h = r["result"].get("history")
            if r["n"] == n and h:
                ls = "--" if r["code"] == "pysph" else "-"
                ax.plot(h["t_hat"], h["front"], ls, lw=1.0, label=f"{r['code']} {r['scheme']}")
        _, c = our_case("dam_break", resolution=n, geometry="martin_moyce", outputs=[1.0])
        for k, (lab, t, v) in enumerate(P.references(c)["front"]):
            ax.plot(t, v, "osd"[k % 3], mfc="none", ms=4, color="k", label=lab)
        ax.set_xlim(0, 1.5)
        ax.set_ylim(1, 4.2)
        ax.set_xlabel(r"$t \sqrt{g / H}$")
        ax.set_ylabel(r"$x_{front} / a$")
        ax.set_title(f"front, {n} particles across the column", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    if bus:
        n = max({r["n"] for r in bus}, key=lambda k: (sum(r["n"] == k for r in bus), k))
        ax = axes[1]
        for r in bus:
            h = r["result"].get("history")
            if r["n"] == n and h:
                ls = "--" if r["code"] == "pysph" else "-"
                ax.plot(h["t_hat"], h["pressure"], ls, lw=0.8, label=f"{r['code']} {r['scheme']}")
        _, c = our_case("dam_break", resolution=n, geometry="buchner", outputs=[1.0])
        for lab, t, v in P.references(c)["pressure"]:
            ax.plot(t, v, "o", mfc="none", ms=3, color="k", label=lab)
        ax.set_xlim(1.5, 7.5)
        ax.set_ylim(-1.0, 3.0)  # the impact's spikes (up to 20 rho0 g H) are clipped
        ax.set_xlabel(r"$t \sqrt{g / H}$")
        ax.set_ylabel(r"$p / (\rho_0 g H)$ at (5.366 H, 0.2 H)")
        ax.set_title(f"probe pressure, {n} particles across the column", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=150, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m bench.pysph_water",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--pysph", default=os.environ.get("PYSPH_PYTHON"))
    ap.add_argument("--dam", nargs="*", type=int, default=[25, 50])
    ap.add_argument("--buchner", nargs="*", type=int, default=[50])
    ap.add_argument("--tank", nargs="*", type=int, default=[20])
    ap.add_argument(
        "--schemes", nargs="*", default=["sph", "sph-delta", "muscl", "weno"], choices=SCHEMES
    )
    ap.add_argument("--pysph-schemes", nargs="*", default=["wcsph", "edac"])
    ap.add_argument("--jsonl", help="append each run here; skip the runs already in it")
    ap.add_argument("--figure", help="the front and the probe pressure of both codes")
    ap.add_argument("--timing", type=int, default=25, help="particles across (0: no timing)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--skip-accuracy", action="store_true")
    ap.add_argument(
        "--tables-only", action="store_true", help="tables and figure from --jsonl, running nothing"
    )
    a = ap.parse_args(argv)
    if not a.pysph:
        ap.error("--pysph: the path of PySPH's interpreter is required (README, 'Benchmarks')")
    for name in ("dam", "buchner", "tank"):
        for n in getattr(a, name):
            if n < 10:
                ap.error(f"--{name}: {n} particles across is below 10")
    done = Records(a.jsonl, record_key)
    if not a.skip_accuracy:
        rows = accuracy(a, done)
        print()
        for k, row in enumerate(DIFFERENCES):
            print("| " + " | ".join(row) + " |")
            if k == 0:
                print("|---|---|---|")
        table(
            rows,
            "dam",
            ("front_deviation_ko", "front_deviation_mm2", "front_rms_ko"),
            "Dam break (Martin and Moyce's column): front against the experiments",
        )
        table(
            rows,
            "buchner",
            ("pressure_rms_buchner", "impact_time"),
            "Dam break (Buchner's column): probe pressure against the experiment",
        )
        table(
            rows,
            "tank",
            ("bottom_over_weight", "max_speed", "surface_flatness"),
            f"Still tank at t sqrt(g / H) = {T_HAT_TANK:g}",
        )
        if a.figure:
            figure(rows, a.figure)
    if a.timing:
        timing(a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
