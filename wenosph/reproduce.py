"""``wenosph reproduce``: every case of the paper's Figs. 2-6 and Tables 1-2 into one folder.

Writes PNG figures, CSV tables and ``report.md`` (our numbers beside the paper's). Resumable:
each run is stored under ``runs/<hash>.pkl`` (hash of the validated spec and engine version) and
is not computed again. Table 1 is a timing and is always measured afresh, its three schemes
interleaved in this process.

``--quick`` is a smoke check into its own folder (``out/reproduce-quick``): the paper's items and
two cheap studies beyond it (:data:`SMOKE`) at low resolution, 10-13 s on 2 cores once the
kernels are compiled; ``QUICK_BUDGET`` bounds its runs, time steps and cost units, and a test
counts them. ``--quick --only ITEM ...`` runs any item at its low resolution.

``--jobs N`` (the command line's default: the cores available) runs the untimed runs first in N
worker processes of one thread each (:func:`prefill`), into the same cache; the seconds the
items report are then those of one-thread runs side by side, and report.md says so.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

import engine
from engine.problems.reconstruction import coefficient_timings

from .output.files import atomic_path, write_csv
from .output.plots import (
    convergence,
    line_points,
    line_profile,
    observable_plot,
    particle_map,
    radial_profile,
    run_label,
)

CASES = Path(__file__).resolve().parents[1] / "cases"

PAPER = {
    "fig2_order": 3.0,
    "timing_ratio": 3.5,
    "fig5_eulerian_order": 2.7,
    "fig6_dvol_percent": 3.0,
    "table1": {"MUSCL": 2.5, "WENO": 10.9},
    "table2": {"sph_error": 0.020532, "weno_error": 0.020878, "time_ratio": 0.75},
}


@dataclass
class Item:
    key: str
    title: str
    files: list[str]
    quick: dict[str, Any]
    make: Callable[..., str]
    repeat: int = 1  # times the item runs each of its cases (Table 1: twice, interleaved)
    extra: Callable[[bool], int] | None = None  # further steps of the item (quick -> count)

    def cases(self, rn: Runner) -> list:
        """The item's cases (each study expanded into its runs), as many times as it runs them."""
        out = []
        for k, name in enumerate(self.files):
            over = self.quick
            if self.key == "table2":
                over = self.quick.get(("sph", "weno")[k], {})
            elif self.key == "blast":
                over = self.quick.get(("weak", "mls", "strong")[k], {})
            elif "files" in self.quick:
                over = self.quick["files"][k]
            case = rn.load(name, over)
            out += [c for _, _, c in case.expand()] if case.problem == "study" else [case]
        return out * self.repeat

    def planned(self, rn: Runner) -> int:
        """Steps of the overall progress bar: the runs of the item's cases, and its extras."""
        return len(self.cases(rn)) + (self.extra(rn.quick) if self.extra else 0)


class Cache:
    """Finished runs by case hash (pickled :class:`engine.Result`), written atomically."""

    def __init__(self, folder: Path):
        self.folder = folder / "runs"
        self.folder.mkdir(parents=True, exist_ok=True)

    def path(self, case) -> Path:
        return self.folder / f"{engine.case_hash(case)[:24]}.pkl"

    def get(self, case):
        p = self.path(case)
        if p.exists():
            try:
                with p.open("rb") as fh:
                    return pickle.load(fh)
            except Exception:  # a damaged entry is recomputed
                p.unlink(missing_ok=True)
        return None

    def put(self, case, result) -> None:
        p = self.path(case)
        fd, tmp = tempfile.mkstemp(dir=p.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            pickle.dump(result, fh)
        os.replace(tmp, p)


class Runner:
    """Runs the items' cases through the cache, advancing one overall progress bar."""

    def __init__(self, out: Path, quick: bool, quiet: bool):
        self.out = out
        self.quick = quick
        self.cache = Cache(out)
        self.quiet = quiet
        self.spent = 0.0  # compute seconds of the runs used (cached runs: when they ran)
        self.bar: Any = None  # the one progress bar of the reproduction (tqdm)
        self.done = 0  # finished steps of the bar
        self.item = ""
        self.notice: Any = None  # wenosph.kernels.CompileNotice while reproducing
        self.prefilled: set[str] = set()  # hashes of runs done by prefill's processes, unread

    def say(self, message: str) -> None:
        if not self.quiet:
            tqdm.write(message)

    def advance(self, label: str = "", fraction: float = 1.0) -> None:
        """Move the bar to ``done + fraction`` (a run's progress), or one step on (1.0)."""
        if self.bar is None:
            return
        if fraction >= 1.0:
            self.done += 1
            fraction = 0.0
        if self.done + fraction > self.bar.total:
            self.bar.total = self.done + 1
        self.bar.n = self.done + fraction
        self.bar.set_postfix_str(f"{self.item}: {label[-50:]}", refresh=False)
        self.bar.update(0)

    def load(self, name: str, quick: dict[str, Any]):
        spec = dict(_toml(CASES / name))
        spec.setdefault("name", Path(name).stem)
        if self.quick:
            spec.update(quick)
        return engine.load_case(spec)

    def run(self, case, cache: bool = True):
        """One case (a study goes run by run through the cache), with a progress bar."""
        if case.problem == "study":
            runner = engine.LocalExecutor(lambda c, _progress: self.run(c, cache))
            return engine.run_study(case, None, runner)
        if cache:
            hit = self.cache.get(case)
            if hit is not None:
                self.spent += hit.timings.get("total", 0.0)
                h = engine.case_hash(case) if self.prefilled else ""
                if h in self.prefilled:  # counted on the bar when its process finished it
                    self.prefilled.discard(h)
                else:
                    self.advance(f"{case.name} (cached)")
                return hit

        def progress(p):
            self.advance(f"{case.name} {p.message}", min(p.fraction, 0.999))

        self.advance(case.name, 0.0)
        r = engine.run(case, progress)
        self.advance(case.name)
        if cache:
            self.cache.put(case, r)
        self.spent += r.timings.get("total", 0.0)
        return r


#: items whose tables report a run's own time: their runs are left to the main process, alone
TIMED = ("table1", "table2")


def family(case) -> tuple:
    """Which compiled kernels a run needs, roughly: its problem and its categorical options
    (strings, flags) and whether each number is zero (a viscosity switched on compiles a viscous
    pass, a different alpha does not). Runs of one family share their kernels, so
    :func:`prefill` runs a family's first case alone and its others after it. Only the order of
    the work depends on this grouping, never a result."""
    out = [("problem", case.problem)]
    for k, v in sorted(case.model_dump().items()):
        if k in ("name", "outputs", "seed"):
            continue
        if isinstance(v, str | bool) or v is None:
            out.append((k, v))
        elif isinstance(v, int | float):
            out.append((k, v == 0))
    return tuple(out)


def _worker_init() -> None:
    import numba

    numba.set_num_threads(1)  # one process a core: each run on one thread


def _prefill_one(case, out: str) -> tuple[str, float, str]:
    """In a worker process: run ``case`` into the reproduction's cache; (hash, compile s,
    error). A failure is returned, not raised: the main process runs that case again itself
    and reports the error the way a serial reproduction would."""
    from .kernels import compile_notice

    h = engine.case_hash(case)
    with compile_notice(lambda _m: None) as notice:  # silent here: only its seconds are kept
        try:
            Cache(Path(out)).put(case, engine.run(case))
        except Exception as exc:  # reported by the serial pass
            return h, notice.seconds, f"{type(exc).__name__}: {exc}"
    return h, notice.seconds, ""


def prefill(rn: Runner, chosen: list[Item], jobs: int) -> None:
    """Run the chosen items' cases in ``jobs`` worker processes of one thread each, into the
    cache that the items then read: all but those cached already and those of :data:`TIMED`'s
    items (left to the main process, alone, even where another item shares them). Each compile
    family (:func:`family`) goes first with one case, the rest of the family queued once it is
    done, so that two processes seldom compile the same kernels at once; the largest families
    start first. A run that fails in a process, or a process that dies, leaves its runs to the
    main process, which runs them as a serial reproduction would; an interruption cancels the
    queued runs."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    timed = {engine.case_hash(c) for it in chosen if it.key in TIMED for c in it.cases(rn)}
    todo: dict[str, Any] = {}
    for it in chosen:
        if it.key in TIMED:
            continue
        for c in it.cases(rn):
            h = engine.case_hash(c)
            if h not in todo and h not in timed and not rn.cache.path(c).exists():
                todo[h] = c
    if len(todo) < 2:
        return
    groups: dict[tuple, list] = {}
    for c in todo.values():
        groups.setdefault(family(c), []).append(c)
    order = sorted(groups.values(), key=len, reverse=True)
    rn.say(
        f"   {len(todo)} runs in {jobs} processes of one thread each "
        f"({len(order)} compile families, each family's first run alone)"
    )
    compiled = 0.0
    ctx = mp.get_context("spawn")  # a fork would copy this process's threading layer
    pool = ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_worker_init)
    try:
        running = {pool.submit(_prefill_one, g[0], str(rn.out)): g for g in order}
        while running:
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for f in done:
                g = running.pop(f)
                h, seconds, error = f.result()
                compiled += seconds
                if not error:
                    rn.prefilled.add(h)
                    rn.advance(f"{todo[h].name} (process)")
                if g[0] is todo[h]:  # the family's first: its kernels are compiled now
                    for c in g[1:]:
                        running[pool.submit(_prefill_one, c, str(rn.out))] = [c]
    except BrokenProcessPool as exc:
        rn.say(f"   a worker process died ({exc}): the runs left go in this process")
    except BaseException:  # an interruption: drop the queue, leave the running ones
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True, cancel_futures=True)
    if compiled > 0:
        rn.say(f"   the processes compiled kernels for {compiled:.1f} s (cached from now on)")


def _toml(path: Path) -> dict[str, Any]:
    import tomllib

    return tomllib.loads(path.read_text())


def _save_fig(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


def _csv(path: Path, rows: list[dict[str, Any]]) -> None:
    write_csv(path, rows)


def _plot_spec(case, stem: str):
    """The problem's own figure called ``stem`` (:meth:`engine.problems.Problem.describe`)."""
    d = engine.problems.get(case.problem).describe(case)
    return next(p for p in d.plots if p.stem == stem)


def _fmt(v: Any, spec: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec) if isinstance(v, float) else str(v)


def _md_table(rows: list[dict[str, Any]], keys: list[str], spec: str = ".4g") -> str:
    head = "| " + " | ".join(keys) + " |\n|" + "---|" * len(keys) + "\n"
    return head + "\n".join(
        "| " + " | ".join(_fmt(r.get(k), spec) for k in keys) + " |" for r in rows
    )


# ---------------------------------------------------------------------------------------------
# items


def fig2(rn: Runner, item: Item) -> str:
    study = rn.load(item.files[0], item.quick)
    res = rn.run(study)
    _save_fig(convergence(res), rn.out / "fig2.png")
    _csv(rn.out / "fig2.csv", res.table)
    n_time = 80 if rn.quick else 320
    base = {"problem": "reconstruction", "n": n_time, "layout": "perturbed"}
    variants = {
        "csph": engine.load_case({**base, "fit": "csph"}),
        "mls_w": engine.load_case({**base, "fit": "mls", "mls_weight": "kernel"}),
        "mls_1": engine.load_case({**base, "fit": "mls", "mls_weight": "uniform"}),
    }
    t = coefficient_timings(variants, rounds=5)
    ratio_w = statistics.median(a / b for a, b in zip(t["mls_w"], t["csph"], strict=True))
    ratio_1 = statistics.median(a / b for a, b in zip(t["mls_1"], t["csph"], strict=True))
    timing = [
        {
            "method": k,
            "median_s": statistics.median(v),
            "ratio_to_csph": statistics.median(a / b for a, b in zip(v, t["csph"], strict=True)),
        }
        for k, v in t.items()
    ]
    _csv(rn.out / "timing31.csv", timing)
    by = {}
    for r in res.table:
        by.setdefault(r["series"], []).append(r)
    lines = [
        "![Fig. 2](fig2.png)\n",
        _md_table(res.table, ["series", "n", "dx", "l2", "order"]),
        "",
    ]
    last = {s: rows[-1]["l2"] for s, rows in by.items()}
    orders = [r["order"] for r in res.table if r["order"] is not None and math.isfinite(r["order"])]
    lines.append(
        f"- Third order (paper: ~3): observed orders {min(orders):.2f} to {max(orders):.2f}."
    )
    for lay in ("lattice", "perturbed"):
        c = last.get(f"corrected SPH, {lay}")
        mw = last.get(f"MLS (w = W), {lay}")
        m1 = last.get(f"MLS (w = 1), {lay}")
        if c and mw and m1:
            lines.append(
                f"- Finest {lay}: error(csph) / error(MLS, w = W) = {c / mw:.3f}; "
                f"error(csph) / error(MLS, w = 1) = {c / m1:.3f} "
                "(< 1 means corrected SPH is more accurate)."
            )
    lines.append(
        f"- Coefficient time (n = {n_time}, perturbed, compiled, 5 interleaved rounds): "
        f"MLS (w = W) / csph = {ratio_w:.2f}, MLS (w = 1) / csph = {ratio_1:.2f} "
        f"(paper: {PAPER['timing_ratio']})."
    )
    return "\n".join(lines)


def fig3(rn: Runner, item: Item) -> str:
    runs = []
    rows = []
    for f in item.files:
        case = rn.load(f, item.quick)
        r = rn.run(case)
        runs.append((run_label(case), case, r.snapshots[-1]))
        s = r.summary
        x, p = line_points(case, r.snapshots[-1], "p_hat", "x")
        centre = float(p[abs(x).argmin()]) if len(p) else float("nan")
        rows.append(
            {
                "scheme": run_label(case),
                "R/dx": case.resolution,
                "p_l2_rms": s["p_l2_rms"],
                "p_linf": s["p_linf"],
                "p_hat_at_centre": centre,
            }
        )
    case0 = runs[0][1]
    title = (
        rf"$\hat p$ on $\hat z = 0$ at $\hat t$ = {runs[0][2].t_hat:g}, "
        f"R/dx = {case0.resolution}"
    )
    _save_fig(line_profile(runs, "p_hat", r"$\hat p$", "x", title), rn.out / "fig3.png")
    _csv(rn.out / "fig3.csv", rows)
    return "![Fig. 3](fig3.png)\n\n" + _md_table(rows, list(rows[0]))


def fig4_fig6(rn: Runner, item: Item) -> str:
    case = rn.load(item.files[0], item.quick)
    r = rn.run(case)
    snap = r.snapshots[-1]
    _save_fig(particle_map(case, snap, _plot_spec(case, "grad_c")), rn.out / "fig4.png")
    _save_fig(particle_map(case, snap, _plot_spec(case, "volume_variation")), rn.out / "fig6.png")
    rows = [
        {
            "t_hat": s.t_hat,
            "step": s.step,
            **{k: s.observables[k] for k in ("p_l2_rms", "gradc_mean", "gradc_max", "dvol_maxabs")},
        }
        for s in r.snapshots
    ]
    _csv(rn.out / "fig4_fig6.csv", rows)
    dv = 100 * snap.observables["dvol_maxabs"]
    return (
        "![Fig. 4](fig4.png) ![Fig. 6](fig6.png)\n\n"
        + _md_table(rows, list(rows[0]))
        + f"\n\n- Largest |volume variation| at t_hat = {snap.t_hat:g}: {dv:.2f} % "
        f"(paper: below {PAPER['fig6_dvol_percent']:g} %). "
        f"{r.summary['steps']} steps, {r.timings['total']:.0f} s."
    )


def fig5(rn: Runner, item: Item) -> str:
    study = rn.load(item.files[0], item.quick)
    res = rn.run(study)
    _save_fig(convergence(res), rn.out / "fig5.png")
    _csv(rn.out / "fig5.csv", res.table)
    keys = ["series", "resolution", "p_l2_rms", "p_l2_integral", "order", "gradc_mean", "seconds"]
    eul = [r["order"] for r in res.table if r["series"] == "RSPH WENO Eulerian"][1:]
    best = max((p for p in eul if p is not None and math.isfinite(p)), default=float("nan"))
    return (
        "![Fig. 5](fig5.png)\n\n"
        + _md_table(res.table, keys)
        + f"\n\n- Highest observed order of Eulerian WENO: {best:.2f} "
        f"(paper: ~{PAPER['fig5_eulerian_order']})."
    )


def table1(rn: Runner, item: Item) -> str:
    cases = [rn.load(f, item.quick) for f in item.files]
    per_step: dict[str, list[float]] = {c.name: [] for c in cases}
    for _ in range(2):  # interleaved; the minimum per scheme drops first-call effects
        for c in cases:
            r = rn.run(c, cache=False)
            per_step[c.name].append(r.timings["loop"] / max(1, r.summary["steps"]))
    ref = min(per_step[cases[0].name])
    rows = []
    for c, label in zip(cases, ["standard SPH", "MUSCL", "WENO"], strict=True):
        t = min(per_step[c.name])
        rows.append(
            {
                "scheme": label,
                "R/dx": c.resolution,
                "s_per_step": t,
                "ratio_to_sph": t / ref,
                "paper": PAPER["table1"].get(label, 1.0),
            }
        )
    _csv(rn.out / "table1.csv", rows)
    return _md_table(rows, list(rows[0]), ".3g")


def table2(rn: Runner, item: Item) -> str:
    sph = rn.load(item.files[0], item.quick.get("sph", {}))
    weno = rn.load(item.files[1], item.quick.get("weno", {}))
    rs, rw = rn.run(sph), rn.run(weno)
    t_ref = rs.timings["loop"]
    rows = [
        {
            "scheme": "standard SPH (alpha 0.6)",
            "R/dx": sph.resolution,
            "p_l2_rms": rs.summary["p_l2_rms"],
            "p_l2_integral": rs.summary["p_l2_integral"],
            "time_ratio": 1.0,
            "paper_error": PAPER["table2"]["sph_error"],
            "paper_time": 1.0,
        },
        {
            "scheme": "WENO-RSPH",
            "R/dx": weno.resolution,
            "p_l2_rms": rw.summary["p_l2_rms"],
            "p_l2_integral": rw.summary["p_l2_integral"],
            "time_ratio": rw.timings["loop"] / t_ref,
            "paper_error": PAPER["table2"]["weno_error"],
            "paper_time": PAPER["table2"]["time_ratio"],
        },
    ]
    _csv(rn.out / "table2.csv", rows)
    return _md_table(rows, list(rows[0]), ".4g")


def sph_tensile(rn: Runner, item: Item) -> str:
    study = rn.load(item.files[0], item.quick)
    res = rn.run(study)
    _save_fig(convergence(res), rn.out / "extra_sph_tensile.png")
    _csv(rn.out / "extra_sph_tensile.csv", res.table)
    keys = ["series", "resolution", "p_l2_rms", "p_linf", "order"]
    return "![tensile](extra_sph_tensile.png)\n\n" + _md_table(res.table, keys)


def shifting(rn: Runner, item: Item) -> str:
    study = rn.load(item.files[0], item.quick)
    res = rn.run(study)
    _save_fig(convergence(res), rn.out / "extra_shifting.png")
    _csv(rn.out / "extra_shifting.csv", res.table)
    keys = ["series", "resolution", "p_l2_rms", "order", "gradc_mean", "dvol_maxabs"]
    return "![shifting](extra_shifting.png)\n\n" + _md_table(res.table, keys)


#: the free-surface item's tables: the figures of each problem its issue asks for
FREE_SURFACE_KEYS = {
    "hydrostatic_tank": [
        "series",
        "resolution",
        "t_hat",
        "bottom_pressure",
        "pressure_rms",
        "max_speed",
        "surface_flatness",
        "penetration",
    ],
    "standing_wave": [
        "series",
        "resolution",
        "period_error",
        "decay_rate",
        "decay_rate_error",
        "damping_ratio",
        "penetration",
    ],
    "dam_break": [
        "series",
        "resolution",
        "front_deviation_ko",
        "front_deviation_mm2",
        "front_scatter",
        "pressure_rms_buchner",
        "impact_time",
        "dissipated",
        "penetration",
    ],
}


def free_surface(rn: Runner, item: Item) -> str:
    """Walls, gravity and the free surface: the still tank, the standing wave (inviscid, Re 500
    and 50) and the dam break (Martin and Moyce's front, Buchner's probe pressure), every
    scheme; each study's table at its last output time, and the probes against the data."""
    from .output.plots import history_plot

    parts = []
    for k, name in enumerate(item.files):
        over = item.quick["files"][k] if rn.quick else {}
        study = rn.load(name, over)
        res = rn.run(study)
        stem = Path(name).stem
        problem = study.base["problem"]
        last = {}
        for row in res.table:
            last[(row["series"], row["resolution"])] = row
        rows = list(last.values())
        _csv(rn.out / f"{stem}.csv", res.table)
        keys = [c for c in FREE_SURFACE_KEYS[problem] if any(c in r for r in rows)]
        text = f"### {stem}\n\n" + _md_table(rows, keys)
        spec_names = {"standing_wave": "amplitude", "dam_break": "front"}
        if problem == "dam_break" and study.base.get("geometry") == "buchner":
            spec_names["dam_break"] = "pressure"
        if problem in spec_names:
            top = max(v for _, v, _ in res.runs)
            runs = [(label, r) for label, v, r in res.runs if v == top]
            from engine.problems import get as _get

            spec = next(
                p
                for p in _get(problem).describe(runs[0][1].case).plots
                if p.kind == "history" and p.field == spec_names[problem]
            )
            _save_fig(
                history_plot(runs, spec, title=f"{stem}, resolution {top}"),
                rn.out / f"{stem}_{spec.field}.png",
            )
            text = f"![{stem}]({stem}_{spec.field}.png)\n\n" + text
        parts.append(text)
    return "\n\n".join(parts)


def recon_values(quick: bool) -> list[int]:
    return [16, 24, 32] if quick else [20, 40, 80, 160, 240, 320]


def recon_vortex(rn: Runner, item: Item) -> str:
    """WENO reconstruction error of the exact vortex state at the pair midpoints."""
    from engine.numerics.norms import observed_order
    from engine.problems.vortex import midpoint_reconstruction_error, steady_residual

    values = recon_values(rn.quick)
    rows = []
    for n in values:
        case = engine.load_case({"problem": "vortex", "resolution": n})
        t0 = time.perf_counter()
        e = midpoint_reconstruction_error(case)
        r = steady_residual(case.model_copy(update={"transport": "eulerian"}))
        rn.spent += time.perf_counter() - t0
        rn.advance(f"R/dx {n}")
        row = {"resolution": n, "rho": e["rho"], "rho_u": e["rho_u"], **r}
        if rows:
            prev = rows[-1]
            for k in ("rho", "rho_u", "mass_rate", "momentum_rate"):
                row[f"order_{k}"] = observed_order(prev[k], row[k], 1 / prev["resolution"], 1 / n)
        rows.append(row)
    _csv(rn.out / "extra_recon_vortex.csv", rows)
    keys = [
        "resolution",
        "rho",
        "order_rho",
        "rho_u",
        "order_rho_u",
        "mass_rate",
        "order_mass_rate",
        "momentum_rate",
        "order_momentum_rate",
    ]
    return _md_table(rows, keys)


def acoustic(rn: Runner, item: Item) -> str:
    """The acoustic pulse: error, dissipation and dispersion of every scheme (docs/spec.md 7.1)."""
    from engine.numerics.norms import observed_order

    study = rn.load(item.files[0], item.quick)
    res = rn.run(study)
    _save_fig(convergence(res), rn.out / "acoustic_convergence.png")
    amp = observable_plot(res, "amplitude_ratio", "ring peak amplitude / exact")
    _save_fig(amp, rn.out / "acoustic_amplitude.png")
    n_prof = study.values[-2]
    runs = [(lab, r.case, r.snapshots[-1]) for lab, v, r in res.runs if v == n_prof]
    t_hat = runs[0][2].t_hat
    title = f"p / eps against r at t_hat = {t_hat:g}, L/dx = {n_prof} (means over bins of dx)"
    prof = radial_profile(runs, "p_hat", r"$p / \epsilon$", title=title, binned=True)
    _save_fig(prof, rn.out / "acoustic_profiles.png")
    keys = [
        "series",
        "resolution",
        "p_l2_rms",
        "order",
        "amplitude_ratio",
        "energy_ratio",
        "peak_shift",
        "seconds",
    ]
    _csv(rn.out / "acoustic.csv", res.table)
    # is the amplitude small enough? halve it at the finest resolution (WENO Eulerian)
    fine = study.values[-1]
    ref = next(r for lab, v, r in res.runs if v == fine and lab == "RSPH WENO Eulerian")
    half = rn.run(ref.case.model_copy(update={"amplitude": 0.5 * ref.case.amplitude}))
    e1, e2 = ref.summary["p_l2_rms"], half.summary["p_l2_rms"]
    amp_err = {
        lab: [1.0 - r["amplitude_ratio"] for r in res.table if r["series"] == lab]
        for lab in study.labels()
    }
    lines = [
        "![convergence](acoustic_convergence.png) ![amplitude](acoustic_amplitude.png)",
        "![profiles](acoustic_profiles.png)\n",
        _md_table(res.table, keys),
        "",
        f"- Amplitude {ref.case.amplitude:g} halved at L/dx = {fine} (WENO Eulerian): RMS "
        f"error {e1:.6g} -> {e2:.6g}, relative change {e2 / e1 - 1:+.2e} (the pulse is linear).",
    ]
    n1, n2 = study.values[-2], study.values[-1]
    for lab, errs in amp_err.items():
        if len(errs) >= 2 and errs[-2] > 0 and errs[-1] > 0:
            p = observed_order(errs[-2], errs[-1], 1.0 / n1, 1.0 / n2)
            lines.append(f"- {lab}: amplitude error order {p:.2f} between the two finest.")
    return "\n".join(lines)


def _scatter_grid(runs, title: str):
    """One panel per run (label, case, snapshot): every fluid particle's rho against r over the
    reference (the radial scatter of the blast wave, docs/results.md)."""
    from .output.plots import new_figure

    n = len(runs)
    cols = 4 if n > 6 else 3
    rows = math.ceil(n / cols)
    fig = new_figure((3.2 * cols, 2.5 * rows + 0.4))
    axes = fig.subplots(rows, cols, sharex=True, sharey=True, squeeze=False)
    case0, snap0 = runs[0][1], runs[0][2]
    problem = engine.problems.get(case0.problem)
    L = problem.describe(case0).length_scale
    rr = np.linspace(0.0, math.sqrt(2.0) * case0.half_width, 2001)
    ex = problem.exact(case0, rr, np.zeros_like(rr), snap0.time)["rho"]
    for k, (lab, _case, snap) in enumerate(runs):
        ax = axes[k // cols][k % cols]
        f = snap.fields
        fl = f["kind"] == 0
        ax.plot(np.hypot(f["x"][fl], f["z"][fl]) / L, f["rho"][fl], ".", ms=1.0, alpha=0.4)
        ax.plot(rr / L, ex, "k-", lw=0.8)
        ax.set_title(lab, fontsize=7)
        ax.grid(alpha=0.3)
        ax.set_xlim(0.0, 4.0)
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel(r"$r / r_b$")
    for row in axes:
        row[0].set_ylabel(r"$\rho$")
    fig.suptitle(title, fontsize=9)
    return fig


def _blast_timing(cases: list, rn: Runner | None = None) -> list[dict[str, Any]]:
    """Seconds per step of each case over a few steps, two interleaved rounds (the minimum)."""
    per: dict[int, list[float]] = {k: [] for k in range(len(cases))}
    for _ in range(2):
        for k, (lab, c) in enumerate(cases):
            r = engine.run(c)
            per[k].append(r.timings["loop"] / max(1, r.summary["steps"]))
            if rn is not None:
                rn.advance(f"timing {lab}")
    ref = min(per[0])
    return [
        {
            "series": lab,
            "particles": c.size()["particles"],
            "s_per_step": min(per[k]),
            "ratio_to_first": min(per[k]) / ref,
        }
        for k, (lab, c) in enumerate(cases)
    ]


def blast(rn: Runner, item: Item) -> str:
    """The circular blast wave: which scheme keeps the jump sharp without oscillating."""
    from engine.problems import blast_reference as br
    from engine.problems.blast_wave import reference_params

    study = rn.load(item.files[0], item.quick.get("weak", {}))
    res = rn.run(study)
    _save_fig(convergence(res), rn.out / "blast_convergence.png")
    _csv(rn.out / "blast.csv", res.table)
    n_fig = study.values[-2]
    runs = [(lab, r.case, r.snapshots[-1]) for lab, v, r in res.runs if v == n_fig]
    t_hat = runs[0][2].t_hat
    _save_fig(
        _scatter_grid(runs, f"rho against r at t_hat = {t_hat:g}, L/dx = {n_fig}"),
        rn.out / "blast_scatter.png",
    )
    weno = next(r for lab, v, r in res.runs if v == n_fig and lab == "RSPH WENO")
    mid = next((s for s in weno.snapshots if s.t_hat == 1.0), weno.snapshots[-1])
    _save_fig(
        particle_map(weno.case, mid, _plot_spec(weno.case, "density_map")), rn.out / "blast_map.png"
    )
    keys = [
        "series",
        "resolution",
        "p_l1",
        "order",
        "p_rms",
        "shock_error",
        "symmetry_rms",
        "rho_min",
        "seconds",
    ]
    # oscillations at every output time of the figure's resolution
    osc = []
    for lab, v, r in res.runs:
        if v != n_fig:
            continue
        for row in r.table:
            osc.append(
                {
                    "series": lab,
                    **{
                        k: row[k]
                        for k in (
                            "t_hat",
                            "p_l1",
                            "shock_overshoot",
                            "shock_undershoot",
                            "tail_overshoot",
                            "tail_undershoot",
                            "symmetry_rms",
                            "shock_error",
                        )
                    },
                }
            )
    _csv(rn.out / "blast_oscillations.csv", osc)
    # lateral stencils against the central one alone, every resolution and output
    lat = []
    for lab, v, r in res.runs:
        if lab.startswith("RSPH WENO"):
            for row in r.table:
                lat.append(
                    {
                        "series": lab,
                        "resolution": v,
                        **{
                            k: row[k]
                            for k in (
                                "t_hat",
                                "p_l1",
                                "shock_overshoot",
                                "shock_undershoot",
                                "tail_overshoot",
                                "tail_undershoot",
                            )
                        },
                    }
                )
    _csv(rn.out / "blast_lateral.csv", lat)
    # the reference's self-convergence at the study's parameters (4 resolutions)
    ref_rows = []
    for name, case in (("weak", runs[0][1]),):
        p = reference_params(case)
        for row in br.self_convergence(p, levels=4):
            ref_rows.append({"case": name, "t_hat": case.outputs[-1], **row})
    mls = rn.run(rn.load(item.files[1], item.quick.get("mls", {})))
    _csv(rn.out / "blast_mls.csv", mls.table)
    strong = rn.run(rn.load(item.files[2], item.quick.get("strong", {})))
    _csv(rn.out / "blast_strong.csv", strong.table)
    ns = strong.case.values[-1]
    sruns = [(lab, r.case, r.snapshots[-1]) for lab, v, r in strong.runs if v == ns]
    _save_fig(
        _scatter_grid(
            sruns,
            f"strong case (jump 1): rho against r at t_hat = {sruns[0][2].t_hat:g}, L/dx = {ns}",
        ),
        rn.out / "blast_strong_scatter.png",
    )
    sp = reference_params(sruns[0][1])
    for row in br.self_convergence(sp, levels=4):
        ref_rows.append({"case": "strong", "t_hat": sruns[0][1].outputs[-1], **row})
    _csv(rn.out / "blast_reference.csv", ref_rows)
    sosc = [
        {
            "series": lab,
            **{
                k: row[k]
                for k in (
                    "t_hat",
                    "p_l1",
                    "shock_overshoot",
                    "shock_undershoot",
                    "tail_overshoot",
                    "tail_undershoot",
                    "rho_min",
                    "rho_min_ref",
                )
            },
        }
        for lab, v, r in strong.runs
        if v == ns
        for row in r.table
    ]
    # cost per step: a few steps of every series at the figure's resolution, interleaved
    t0 = time.perf_counter()
    timing_cases = [
        (lab, c.model_copy(update={"outputs": (0.25,)}))
        for lab, v, c in study.expand()
        if v == n_fig
    ]
    timing_cases.append(
        (
            "RSPH WENO MLS",
            next(
                c
                for lab, v, c in rn.load(item.files[1], item.quick.get("mls", {})).expand()
                if lab == "RSPH WENO MLS"
            ).model_copy(update={"resolution": n_fig, "outputs": (0.25,)}),
        )
    )
    cost = _blast_timing(timing_cases, rn)
    rn.spent += time.perf_counter() - t0
    _csv(rn.out / "blast_cost.csv", cost)
    lines = [
        "![convergence](blast_convergence.png) ![map](blast_map.png)",
        "![scatter](blast_scatter.png)",
        "![strong](blast_strong_scatter.png)\n",
        f"L1 and RMS errors at t_hat = {study.base['outputs'][-1]:g} (orders from L1):\n",
        _md_table(res.table, keys),
        f"\nOscillations at L/dx = {n_fig} (over the shock's jump; tail: over the initial jump):\n",
        _md_table(osc, list(osc[0])),
        "\nWENO with MLS fits:\n",
        _md_table(mls.table, ["series", "resolution", "p_l1", "order", "seconds"]),
        f"\nStrong case at L/dx = {ns}:\n",
        _md_table(sosc, list(sosc[0])),
        "\nThe reference's self-convergence (L1 differences of rho between successive "
        "resolutions, over the initial jump; cells per r_b):\n",
        _md_table(ref_rows, list(ref_rows[0]) + (["order"] if "order" not in ref_rows[0] else [])),
        f"\nCost per step at L/dx = {n_fig} (a few steps each, two interleaved rounds, minimum):\n",
        _md_table(cost, list(cost[0]), ".3g"),
    ]
    return "\n".join(lines)


def degrees(rn: Runner, item: Item) -> str:
    """Fig. 2's reconstruction study for each polynomial degree (1, 2, 3)."""
    res = rn.run(rn.load(item.files[0], item.quick))
    _save_fig(convergence(res), rn.out / "degrees.png")
    _csv(rn.out / "degrees.csv", res.table)
    lines = ["![degrees](degrees.png)\n", _md_table(res.table, ["series", "n", "l2", "order"]), ""]
    by: dict[str, list] = {}
    for r in res.table:
        by.setdefault(r["series"], []).append(r)
    for lab, rows in by.items():
        orders = [r["order"] for r in rows if r["order"] is not None and math.isfinite(r["order"])]
        if orders:
            lines.append(f"- {lab}: orders {min(orders):.2f} to {max(orders):.2f}.")
    return "\n".join(lines)


def consistency(rn: Runner, item: Item) -> str:
    """The vortex's convergence with each divergence operator, dissipation and degree: which
    restore the high order."""
    keys = ["series", "resolution", "p_l2_rms", "order", "gradc_mean", "dvol_maxabs", "seconds"]
    table: list[dict] = []
    lines = []
    for name in item.files:  # degree 2, the other forms, degree 3 (a study: at most 12 series)
        res = rn.run(rn.load(name, item.quick))
        stem = Path(name).stem.replace("_vortex", "")
        _save_fig(convergence(res), rn.out / f"{stem}.png")
        table += res.table
        lines.append(f"![{stem}]({stem}.png)\n")
    _csv(rn.out / "consistency.csv", table)
    last = {}
    for r in table:
        last[r["series"]] = r
    lines += [_md_table(table, keys), ""]
    for lab, r in last.items():
        lines.append(
            f"- {lab}: error {r['p_l2_rms']:.3g} at R/dx {r['resolution']}, last order "
            f"{_fmt(r['order'], '.2f')}."
        )
    return "\n".join(lines)


def operators(rn: Runner, item: Item) -> str:
    """The steady residual of each divergence form on the exact vortex, split into its parts."""
    from engine.numerics.norms import observed_order
    from engine.problems.vortex import operator_residual

    from .output.plots import new_figure

    values = [16, 24, 32] if rn.quick else [20, 40, 80, 160, 320]
    forms = ["standard", "renormalised", "corrected1", "corrected3"]
    parts = ["exact", "central", "sensor", "full"]
    rows = []
    for pert in (0.0, 0.1):
        for form in forms:
            for part in parts:
                prev = None
                for n in values:
                    case = engine.load_case(
                        {
                            "problem": "vortex",
                            "resolution": n,
                            "transport": "eulerian",
                            "divergence": form,
                            "perturbation": pert,
                            "seed": 1,
                        }
                    )
                    t0 = time.perf_counter()
                    r = operator_residual(case, part)
                    rn.spent += time.perf_counter() - t0
                    row = {
                        "layout": "lattice" if pert == 0 else "perturbed 10 %",
                        "divergence": form,
                        "part": part,
                        "resolution": n,
                        **r,
                    }
                    if prev is not None:
                        for k in ("mass_rate", "momentum_rate"):
                            row[f"order_{k}"] = observed_order(
                                prev[k], r[k], 1 / prev["resolution"], 1 / n
                            )
                    rows.append(row)
                    prev = row
    _csv(rn.out / "operators.csv", rows)
    fig = new_figure((11.0, 4.6))
    for k, (lay, ax) in enumerate(
        zip(("lattice", "perturbed 10 %"), fig.subplots(1, 2), strict=True)
    ):
        for form, ls in zip(forms, ("-", "--", "-.", ":"), strict=True):
            for part, mk in zip(parts, ("o", "s", "D", "^"), strict=True):
                sel = [
                    r
                    for r in rows
                    if r["layout"] == lay and r["divergence"] == form and r["part"] == part
                ]
                ax.loglog(
                    [r["resolution"] for r in sel],
                    [r["momentum_rate"] for r in sel],
                    ls=ls,
                    marker=mk,
                    mfc="none",
                    lw=0.9,
                    label=f"{form}, {part}",
                )
        ax.set_xlabel(r"$R/\Delta x$")
        ax.set_ylabel("RMS momentum residual |dP/dt| / V" if k == 0 else "")
        ax.set_title(f"exact vortex, Eulerian, {lay}", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    fig.axes[0].legend(fontsize=6, ncol=2)
    _save_fig(fig, rn.out / "operators.png")
    keys = [
        "layout",
        "divergence",
        "part",
        "resolution",
        "mass_rate",
        "order_mass_rate",
        "momentum_rate",
        "order_momentum_rate",
    ]
    return "![operators](operators.png)\n\n" + _md_table(rows, keys)


def long_runs(rn: Runner, item: Item) -> str:
    """Figs. 4 and 6's long run with the consistent operators, beside the paper's scheme."""
    rows = []
    for name in ["fig4_fig6_weno_r92.toml", *item.files]:
        case = rn.load(name, item.quick)
        r = rn.run(case)
        label = "paper's WENO (Lagrangian)" if name.startswith("fig4") else run_label(case)
        if not name.startswith("fig4"):
            label = f"{case.transport}, renormalised, sensor"
            snap = r.snapshots[-1]
            stem = Path(name).stem
            _save_fig(
                particle_map(case, snap, _plot_spec(case, "grad_c")), rn.out / f"{stem}_gradc.png"
            )
            _save_fig(
                particle_map(case, snap, _plot_spec(case, "volume_variation")),
                rn.out / f"{stem}_dvol.png",
            )
        for s in r.snapshots:
            rows.append(
                {
                    "run": label,
                    "t_hat": s.t_hat,
                    "step": s.step,
                    **{
                        k: s.observables.get(k, math.nan)
                        for k in (
                            "p_l2_rms",
                            "gradc_mean",
                            "gradc_max",
                            "dvol_maxabs",
                            "transport_rms",
                        )
                    },
                }
            )
    _csv(rn.out / "long_runs.csv", rows)
    figs = " ".join(
        f"![{Path(f).stem}]({Path(f).stem}_{k}.png)" for f in item.files for k in ("gradc", "dvol")
    )
    return figs + "\n\n" + _md_table(rows, list(rows[0]))


#: the items ``--quick`` runs without ``--only``: the paper's, and two cheap studies beyond it
SMOKE = ("fig2", "fig3", "fig5", "table1", "table2", "fig4_fig6", "sph_tensile", "degrees")

#: what those items may take at their quick sizes, counted before they run (tests/test_cli.py):
#: runs, time steps over all runs, particles of the largest run, and cost units (particles x
#: steps x the scheme's factor, engine.cost; about 1e-6 s a unit on 2 cores)
QUICK_BUDGET = {"runs": 90, "steps": 1400, "particles": 6500, "units": 1.8e7}


def items() -> list[Item]:
    q20 = {"resolution": 20}
    return [
        Item(
            "fig2",
            "Fig. 2 and the 3.1 timing: reconstruction of sin(pi x) sin(pi y)",
            ["fig2_reconstruction.toml"],
            {"values": [16, 32, 64]},
            fig2,
        ),
        Item(
            "fig3",
            "Fig. 3: pressure on z_hat = 0 at t_hat = 0.37",
            ["fig3_sph_alpha005.toml", "fig3_rsph_constant.toml", "fig3_rsph_weno.toml"],
            q20,
            fig3,
        ),
        Item(
            "fig5",
            "Fig. 5: convergence of the pressure error",
            ["fig5_convergence.toml"],
            {"values": [12, 16, 24]},
            fig5,
        ),
        Item(
            "table1",
            "Table 1: CPU time relative to standard SPH",
            ["table1_sph.toml", "table1_muscl.toml", "table1_weno.toml"],
            {"resolution": 16},
            table1,
            repeat=2,
        ),
        Item(
            "table2",
            "Table 2: standard SPH at R/dx 160 vs WENO-RSPH at R/dx 52",
            ["table2_sph_alpha06_r160.toml", "table2_weno_r52.toml"],
            {"sph": {"resolution": 36}, "weno": {"resolution": 12}},
            table2,
        ),
        Item(
            "fig4_fig6",
            "Figs. 4 and 6: particles at t_hat = 3.7 (R/dx 92)",
            ["fig4_fig6_weno_r92.toml"],
            {"resolution": 16},
            fig4_fig6,
        ),
        Item(
            "sph_tensile",
            "Beyond the paper: standard SPH with and without the tensile correction",
            ["extra_sph_tensile.toml"],
            {"values": [12, 16, 24]},
            sph_tensile,
        ),
        Item(
            "shifting",
            "Beyond the paper: ALE shifting against Lagrangian and Eulerian WENO",
            ["extra_shifting.toml"],
            {"values": [16, 24, 32]},
            shifting,
        ),
        Item(
            "acoustic",
            "Beyond the paper: the acoustic pulse, each scheme's dissipation and dispersion",
            ["acoustic_pulse.toml"],
            {"values": [16, 24, 32], "base": {"problem": "acoustic_pulse", "outputs": [2.0]}},
            acoustic,
            extra=lambda quick: 1,  # the pulse at half the amplitude
        ),
        Item(
            "blast",
            "Beyond the paper: the circular blast wave against a converged 1-D reference",
            ["blast_wave.toml", "blast_wave_mls.toml", "blast_wave_strong.toml"],
            {
                "weak": {
                    "values": [20, 24, 28],
                    "base": {
                        "problem": "blast_wave",
                        "outputs": [0.5, 1.0],
                        "reference_cells": 256,
                    },
                },
                "mls": {
                    "values": [20, 24],
                    "base": {
                        "problem": "blast_wave",
                        "outputs": [0.5, 1.0],
                        "reference_cells": 256,
                    },
                },
                "strong": {
                    "values": [20, 24],
                    "base": {
                        "problem": "blast_wave",
                        "jump": 1.0,
                        "outputs": [0.5, 1.0],
                        "reference_cells": 256,
                    },
                },
            },
            blast,
            extra=lambda quick: 2 * 12,  # the interleaved timing: twelve schemes, two rounds
        ),
        Item(
            "free-surface",
            "Beyond the paper: walls, gravity and the free surface (still tank, standing wave, "
            "dam break)",
            [
                "hydrostatic_tank.toml",
                "standing_wave.toml",
                "standing_wave_re500.toml",
                "standing_wave_re50.toml",
                "dam_break.toml",
                "dam_break_buchner.toml",
            ],
            {
                "files": [
                    {"values": [8, 10], "base": {"problem": "hydrostatic_tank", "outputs": [1.0]}},
                    {"values": [8, 10], "base": {"problem": "standing_wave", "outputs": [1.0]}},
                    {
                        "values": [8, 10],
                        "base": {
                            "problem": "standing_wave",
                            "reynolds": 500.0,
                            "viscous_form": "monaghan",
                            "outputs": [1.0],
                        },
                    },
                    {
                        "values": [8, 10],
                        "base": {
                            "problem": "standing_wave",
                            "reynolds": 50.0,
                            "viscous_form": "monaghan",
                            "outputs": [1.0],
                        },
                    },
                    {"values": [8, 10], "base": {"problem": "dam_break", "outputs": [1.0]}},
                    {
                        "values": [8, 10],
                        "base": {"problem": "dam_break", "geometry": "buchner", "outputs": [3.0]},
                    },
                ]
            },
            free_surface,
        ),
        Item(
            "degrees",
            "Beyond the paper: the reconstruction study for polynomial degrees 1, 2 and 3",
            ["degrees_reconstruction.toml"],
            {"values": [16, 32]},
            degrees,
        ),
        Item(
            "consistency",
            "Beyond the paper: corrected operators, sensor-scaled dissipation, regularisation",
            [
                "consistency_vortex.toml",
                "consistency_vortex_forms.toml",
                "consistency_vortex_degree3.toml",
            ],
            {"values": [16, 24, 32]},
            consistency,
        ),
        Item(
            "long_runs",
            "Beyond the paper: Figs. 4 and 6's long run with the consistent operators",
            ["extra_long_lagrangian.toml", "extra_long_regularised.toml"],
            {"resolution": 16},
            long_runs,
            extra=lambda quick: 1,  # the paper's run (cached by the fig4_fig6 item)
        ),
        Item(
            "operators",
            "Beyond the paper: each divergence form's residual on the exact vortex, by part",
            [],
            {},
            operators,
        ),
        Item(
            "recon_vortex",
            "Beyond the paper: WENO reconstruction error and operator residual on the exact vortex",
            [],
            {},
            recon_vortex,
            extra=lambda quick: len(recon_values(quick)),
        ),
    ]


def reproduce(
    out: Path,
    quick: bool = False,
    only: list[str] | None = None,
    quiet: bool = False,
    jobs: int = 1,
) -> int:
    """Run the items (all, or ``only``), write figures, tables and report.md into ``out``;
    with ``jobs`` > 1 the runs go first through :func:`prefill`'s worker processes."""
    if not CASES.is_dir():
        print(f"wenosph: case files not found at {CASES}", file=sys.stderr)
        return 2
    if quick and out == Path("out/reproduce"):
        out = Path("out/reproduce-quick")
    out.mkdir(parents=True, exist_ok=True)
    rn = Runner(out, quick, quiet)
    if only:
        chosen = [i for i in items() if i.key in only]
    else:
        chosen = [i for i in items() if not quick or i.key in SMOKE]
    unknown = set(only or []) - {i.key for i in items()}
    if unknown:
        print(
            f"wenosph: unknown items {sorted(unknown)}; choose from {[i.key for i in items()]}",
            file=sys.stderr,
        )
        return 2
    # sections of items not run in this invocation are kept from earlier ones
    store = out / "sections.json"
    sections = {}
    if store.exists():
        try:
            sections = {k: tuple(v) for k, v in json.loads(store.read_text()).items()}
        except (ValueError, TypeError):
            sections = {}
    report = out / "report.md"
    from .kernels import compile_notice

    total = sum(it.planned(rn) for it in chosen)
    if not quiet:
        what = "at low resolution (a smoke check)" if quick else "at the paper's resolutions"
        n = len(chosen)
        print(f"reproduce: {n} item{'s' * (n != 1)} {what}, {total} runs, into {out}/")
        if quick and not only:
            rest = " ".join(i.key for i in items() if i.key not in SMOKE)
            print(f"  (the other studies at low resolution: --quick --only {rest})")
    with (
        compile_notice(rn.say) as rn.notice,
        tqdm(
            total=total,
            desc="reproduce",
            unit="run",
            disable=quiet,
            mininterval=1.0,
            bar_format="{l_bar}{bar}| {n:.0f}/{total} runs {elapsed}<{remaining} {postfix}",
        ) as rn.bar,
    ):
        if jobs > 1:
            prefill(rn, chosen, jobs)
        for it in chosen:
            t0 = time.perf_counter()
            rn.spent = 0.0
            rn.item = it.key
            rn.say(f"== {it.title}")
            text = it.make(rn, it)
            sections[it.key] = (it.title, text, max(rn.spent, 0.0))
            order = [i.key for i in items()]
            sections = {k: sections[k] for k in order if k in sections}
            store.write_text(json.dumps(sections))
            _write_report(report, sections, quick, jobs)
            rn.say(f"   done in {time.perf_counter() - t0:.0f} s")
        rn.bar.n = rn.bar.total = max(rn.done, 1)
        rn.bar.refresh()
        rn.notice.report()
    rn.bar = rn.notice = None
    if not quiet:
        print(f"reproduce: done; figures, CSV tables and report.md in {out}/")
    return 0


QUICK_NOTE = "QUICK MODE (low-resolution smoke check): not the paper's resolutions."


def _write_report(path: Path, sections: dict, quick: bool, jobs: int = 1) -> None:
    v = engine.result.versions()
    head = [
        "# wenosph reproduction of Antona et al. (Water 2021)",
        "",
        QUICK_NOTE if quick else "Full resolutions (the paper's).",
        "",
        "Software: " + ", ".join(f"{k} {x}" for k, x in v.items()),
        "",
    ]
    if jobs > 1:
        head += [
            f"Runs: in {jobs} worker processes of one Numba thread each, side by side (those of "
            "Tables 1 and 2 alone in the main process), so the seconds below are one-thread "
            "times beside other runs.",
            "",
        ]
    body = []
    for title, text, secs in sections.values():
        body += [
            f"## {title}",
            "",
            text,
            "",
            f"_(runs of this item: {secs:.0f} s of computing)_",
            "",
        ]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(head + body))


__all__ = ["reproduce", "items"]
