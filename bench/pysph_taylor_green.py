"""PySPH's 2-D Taylor-Green vortex as a peer: errors, decay rate, orders and cost per case.

    python pysph_taylor_green.py --pysph /path/to/pysph-venv/bin/python \
        [--schemes wcsph edac tvf] [--re 100 1000] [--nx 25 50 100] [--tf 1.0] \
        [--json pysph_taylor_green.json] [--md table.md]

PySPH lives in its own virtual environment (``pip install pysph`` there; its build pins its own
Cython and NumPy). This script runs in wenosph's environment, needs only NumPy, and starts
PySPH's interpreter as a subprocess on its example ``pysph.examples.taylor_green``, one
temporary output directory per case, with the example's own defaults (periodic unit square,
U = 1, rho0 = 1, c0 = 10 U, nu = U L / Re, quintic spline, h = hdx dx with hdx = 1) and
``--tf`` and ``--pfreq`` so that there are about ``--outputs`` snapshots. The example's
post-processing writes ``results.npz`` (t, decay = max |v|, linf, l1, p_l1, ke, ...), which is
read here. (It then plots with matplotlib; a PySPH environment without matplotlib fails after
``results.npz`` is written, which is accepted with a warning.)

For every case: particles and dt (as PySPH prints them), steps (the last snapshot's counter),
the example's l1, linf and p_l1 at t = tf, a mean-free pressure error ``p_l1_mean`` computed
here from the last snapshot, the decay rate of max |v| fitted over [--fit-from, tf] and its
error against the exact 8 pi^2 / Re, force evaluations per step (PySPH's own profile), the wall
time of the run and the time per particle-step. (The example's p_l1 subtracts from p its mean
over each particle's neighbours, not a constant, so for any smooth p it tends to
mean |p_e| / max |p_e| = 0.41 and measures little; ``p_l1_mean`` subtracts the global mean.)
The time per particle-step comes two ways:

- ``solve``: PySPH's logged solve time (``cpu_time`` in its .info file, a wall-clock time of the
  time loop: it leaves out start-up and code generation, and includes the initial evaluation
  and the snapshots' writing) divided by particles x steps;
- ``diff``: the difference of the wall times of two runs of ``--diff-steps`` K1 and K2 steps with
  output disabled, divided by particles x (K2 - K1) (start-up and set-up cancel), as
  bench/pysph_compare.py does.

The orders of the l1 and p_l1_mean errors are taken between successive nx of a scheme and Re.
A case whose predicted time (from the time per particle-step of the largest case of the same
scheme and Re run so far) exceeds ``--max-minutes`` is skipped and said so. The post-processing
functions (``fit_decay_rate``, ``exact_decay_rate``, ``observed_orders``, ``value_at``,
``exact_fields``, ``field_errors`` and ``summarise``) take plain arrays, so they serve for
wenosph's own runs too.

Threads: ``--threads 1`` (the default) sets OMP_NUM_THREADS=1 and does not pass ``--openmp``;
more threads pass ``--openmp``.
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import json
import math
import os
import platform
import re as _re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

EXAMPLE = "pysph.examples.taylor_green"
C0_OVER_U = 10.0  # the example's c0 = 10 U (U = 1, L = 1)


# --------------------------------------------------------------------------------------------
# post-processing on plain arrays (reusable for wenosph's runs)
# --------------------------------------------------------------------------------------------


def exact_decay_rate(re: float, length: float = 1.0) -> float:
    """Decay rate of the velocity of the 2-D Taylor-Green vortex, 8 pi^2 nu / L^2 with nu = L/Re.

    max |v| = U exp(-rate t) for u = -U e^{bt} cos(2 pi x / L) sin(2 pi y / L), b = -rate.
    """
    return 8.0 * math.pi**2 / (re * length)


def fit_decay_rate(
    t: np.ndarray, vmax: np.ndarray, t_min: float = 0.1, t_max: float = 1.0
) -> float:
    """Least-squares decay rate of ``vmax`` over t in [t_min, t_max]: minus the slope of log vmax.

    Only finite, positive samples in the window are used; NaN if fewer than two remain.
    """
    t = np.asarray(t, dtype=float)
    vmax = np.asarray(vmax, dtype=float)
    tol = 1e-9 * max(1.0, abs(t_max))
    keep = (t >= t_min - tol) & (t <= t_max + tol) & np.isfinite(vmax) & (vmax > 0)
    if np.count_nonzero(keep) < 2 or np.ptp(t[keep]) == 0:
        return float("nan")
    slope, _ = np.polyfit(t[keep], np.log(vmax[keep]), 1)
    return float(-slope)


def relative_error(observed: float, exact: float) -> float:
    """Signed relative error observed / exact - 1 (positive: decays too fast)."""
    return float(observed / exact - 1.0)


def value_at(t: np.ndarray, y: np.ndarray, t_target: float, rtol: float = 1e-6) -> float:
    """``y`` at the sample whose time is ``t_target`` (NaN if there is none)."""
    t = np.asarray(t, dtype=float)
    i = np.flatnonzero(np.abs(t - t_target) <= rtol * max(1.0, abs(t_target)))
    return float(np.asarray(y, dtype=float)[i[-1]]) if i.size else float("nan")


def observed_orders(nx: np.ndarray, err: np.ndarray) -> list[float]:
    """Orders log(e_i-1 / e_i) / log(nx_i / nx_i-1) between successive resolutions.

    ``nx`` must increase. One order per pair; NaN where an error is not finite and positive.
    """
    nx = np.asarray(nx, dtype=float)
    err = np.asarray(err, dtype=float)
    if nx.shape != err.shape or np.any(np.diff(nx) <= 0):
        raise ValueError("nx must increase and match err")
    out = []
    for i in range(1, nx.size):
        a, b = err[i - 1], err[i]
        ok = np.isfinite(a) and np.isfinite(b) and a > 0 and b > 0
        out.append(float(np.log(a / b) / np.log(nx[i] / nx[i - 1])) if ok else float("nan"))
    return out


def exact_fields(
    x: np.ndarray, y: np.ndarray, t: float, re: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact u, v, p of the Taylor-Green vortex on the periodic unit square (U = rho0 = 1)."""
    f = math.exp(-exact_decay_rate(re) * t)
    c2x, s2x = np.cos(2 * np.pi * x), np.sin(2 * np.pi * x)
    c2y, s2y = np.cos(2 * np.pi * y), np.sin(2 * np.pi * y)
    p = -0.25 * f * f * (np.cos(4 * np.pi * x) + np.cos(4 * np.pi * y))
    return -f * c2x * s2y, f * s2x * c2y, p


def field_errors(
    x: np.ndarray,
    y: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    p: np.ndarray,
    t: float,
    re: float,
) -> dict[str, float]:
    """Errors of one snapshot against the exact solution, with the example's definitions.

    l1 = mean | |v| - |v_e| | / mean |v_e|;  linf = | max|v| - e^{-rate t} | / e^{-rate t};
    p_l1_mean = mean | (p - mean p) - p_e | / max |p_e|, the pressure error up to the constant
    that a weakly compressible pressure leaves free. (PySPH's own p_l1 subtracts from p its
    mean over each particle's neighbours, not a global constant; see the report.)
    """
    ue, ve, pe = exact_fields(np.asarray(x), np.asarray(y), t, re)
    vmag = np.hypot(u, v)
    vmag_e = np.hypot(ue, ve)
    amp = math.exp(-exact_decay_rate(re) * t)
    p = np.asarray(p, dtype=float)
    return {
        "l1": float(np.mean(np.abs(vmag - vmag_e)) / np.mean(vmag_e)),
        "linf": float(abs(vmag.max() - amp) / amp),
        "p_l1_mean": float(np.mean(np.abs(p - p.mean() - pe)) / np.abs(pe).max()),
    }


def summarise(series: dict[str, np.ndarray], tf: float, re: float, fit_from: float) -> dict:
    """The case's numbers from its time series (t, decay = max |v|, l1, linf, p_l1: arrays).

    Values at t = tf, the fitted decay rate over [fit_from, tf] against the exact one, and a
    status: 'ok', or where max |v| stops being finite, or where the series ends short of tf.
    """
    t = np.asarray(series["t"], dtype=float)
    vmax = np.asarray(series["decay"], dtype=float)
    exact = exact_decay_rate(re)
    rate = fit_decay_rate(t, vmax, fit_from, tf)
    out = {k: value_at(t, series[k], tf) for k in ("l1", "linf", "p_l1")}
    out.update(
        t_final=float(t[-1]),
        decay_rate=rate,
        decay_rate_exact=exact,
        decay_rate_rel_err=relative_error(rate, exact),
        status="ok",
    )
    bad = ~np.isfinite(vmax)
    if bad.any():
        out["status"] = f"non-finite from t = {t[bad][0]:.4g}"
    elif abs(t[-1] - tf) > 1e-6 * max(1.0, tf):
        out["status"] = f"stopped at t = {t[-1]:.4g}"
    return out


def pysph_dt(nx: int, re: float, hdx: float = 1.0) -> float:
    """The example's time step for the weakly compressible schemes: min of CFL, viscous, 0.25."""
    h = hdx / nx
    return min(0.25 * h / (C0_OVER_U + 1.0), 0.125 * h * h * re, 0.25)


def steps_to(tf: float, dt: float) -> int:
    """Steps of size dt to reach tf (the last one shortened to land on it, as PySPH does)."""
    return max(1, math.ceil(tf / dt - 1e-9))


# --------------------------------------------------------------------------------------------
# running PySPH's example
# --------------------------------------------------------------------------------------------


def example_args(
    scheme: str, nx: int, re: float, tf: float, out: str, pfreq: int | None, extra: list[str]
) -> list[str]:
    """Arguments of ``python -m pysph.examples.taylor_green`` for one case."""
    args = ["-m", EXAMPLE, "--scheme", scheme, "--nx", str(nx), "--re", f"{re:g}"]
    args += ["--tf", f"{tf:g}", "-q", "-d", out]
    if pfreq is not None:
        args += ["--pfreq", str(pfreq)]
    return args + extra


def run_pysph(python: str, args: list[str], threads: int, cwd: str) -> tuple[float, str, str, int]:
    """Run PySPH's interpreter; return (wall seconds, stdout, stderr, return code)."""
    cmd = [python, *args] + (["--openmp"] if threads > 1 else [])
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    return time.perf_counter() - t0, p.stdout, p.stderr, p.returncode


def read_info(out: Path) -> dict:
    """PySPH's .info file (JSON: completed, cpu_time = solve wall time)."""
    files = sorted(out.glob("*.info"))
    return json.loads(files[0].read_text()) if files else {}


def last_snapshot(out: Path) -> Path | None:
    """The run's last snapshot (highest step counter in its name), None if there is none."""
    snaps = sorted(out.glob("taylor_green_*.npz"), key=lambda p: int(p.stem.rsplit("_", 1)[1]))
    return snaps[-1] if snaps else None


def read_steps(out: Path) -> int | None:
    """The step counter of the last snapshot (its solver_data, else its file name)."""
    snap = last_snapshot(out)
    if snap is None:
        return None
    try:
        with np.load(snap, allow_pickle=True) as z:  # a dict of plain numbers
            return int(z["solver_data"].item()["count"])
    except Exception:  # an unreadable pickle: fall back to the counter in the name
        return int(snap.stem.rsplit("_", 1)[1])


def read_snapshot(path: Path) -> dict:
    """t and the fluid's x, y, u, v, p from a PySPH snapshot (.npz holding pickled dicts).

    Unpickling needs only NumPy (the arrays are plain ndarrays); it trusts the file, which this
    script's own PySPH run wrote.
    """
    with np.load(path, allow_pickle=True) as z:
        arrays = z["particles"].item()["fluid"]["arrays"]
        t = float(z["solver_data"].item()["t"])
    return {"t": t, **{k: np.asarray(arrays[k], dtype=float) for k in ("x", "y", "u", "v", "p")}}


def read_profile(out: Path) -> dict[str, tuple[int, float]]:
    """PySPH's profile_info.csv: function -> (calls, seconds)."""
    f = out / "profile_info.csv"
    if not f.exists():
        return {}
    with f.open() as fh:
        return {r["function"]: (int(r["calls"]), float(r["time"])) for r in csv.DictReader(fh)}


def parse_banner(stdout: str) -> tuple[int | None, float | None]:
    """Particles and dt from the example's banner '... nfluid = N, dt = D'."""
    m = _re.search(r"nfluid\s*=\s*(\d+),\s*dt\s*=\s*([0-9.eE+-]+)", stdout)
    return (int(m.group(1)), float(m.group(2))) if m else (None, None)


def diff_timing(
    python: str,
    scheme: str,
    nx: int,
    re: float,
    tf: float,
    threads: int,
    k1: int,
    k2: int,
    tmp: Path,
) -> float | None:
    """Seconds a step from two runs of k1 and k2 steps, output off (None if one failed)."""
    walls = []
    for k in (k1, k2):
        extra = ["--max-steps", str(k), "--disable-output"]
        a = example_args(scheme, nx, re, tf, str(tmp / f"d{k}"), None, extra)
        w, _, _, rc = run_pysph(python, a, threads, str(tmp))
        if rc != 0:
            return None
        walls.append(w)
    return (walls[1] - walls[0]) / (k2 - k1)


def run_case(
    python: str,
    scheme: str,
    nx: int,
    re: float,
    tf: float,
    outputs: int,
    threads: int,
    fit_from: float,
    diff_steps: tuple[int, int],
    keep: Path | None,
) -> dict:
    """One case: the full run to tf, its results and (optionally) the two-length timing."""
    nsteps = steps_to(tf, pysph_dt(nx, re))
    pfreq = max(1, round(nsteps / outputs))
    tmp = Path(tempfile.mkdtemp(prefix=f"pysph_tg_{scheme}_re{re:g}_nx{nx}_"))
    try:
        out = tmp / "out"
        args = example_args(scheme, nx, re, tf, str(out), pfreq, [])
        load0 = os.getloadavg()[0]
        wall, so, se, rc = run_pysph(python, args, threads, str(tmp))
        load1 = os.getloadavg()[0]
        n, dt = parse_banner(so)
        case: dict = {
            "scheme": scheme,
            "re": re,
            "nx": nx,
            "tf": tf,
            "pfreq": pfreq,
            "command": ["python", *[a if a != str(out) else "OUTDIR" for a in args]]
            + (["--openmp"] if threads > 1 else []),
            "particles": n if n is not None else nx * nx,
            "dt": dt if dt is not None else pysph_dt(nx, re),
            "steps": read_steps(out),
            "wall_s": wall,
            "solve_s": read_info(out).get("cpu_time"),
            "loadavg_1min": [load0, load1],  # before and after: others' jobs inflate times
        }
        prof = read_profile(out)
        if prof and case["steps"]:
            evals = sum(c for k, (c, _) in prof.items() if k.startswith("acceleration_eval_"))
            case["evals_per_step"] = evals / case["steps"]
            case["initial_evals"] = prof.get("Integrator.initial_acceleration", (None,))[0]
        res = out / "results.npz"
        if res.exists():
            with np.load(res) as z:
                series = {k: np.asarray(z[k], dtype=float) for k in z.files}
            case.update(summarise(series, tf, re, fit_from))
            case["series"] = {k: series[k].tolist() for k in ("t", "decay", "l1", "linf", "p_l1")}
        else:
            case["status"] = "no results.npz"
        snap = last_snapshot(out)
        if snap is not None:
            try:
                sd = read_snapshot(snap)
            except Exception as e:  # a snapshot this NumPy cannot read: say so, go on
                case["snapshot_error"] = repr(e)
            else:
                if abs(sd["t"] - tf) <= 1e-6 * max(1.0, tf):
                    err = field_errors(sd["x"], sd["y"], sd["u"], sd["v"], sd["p"], tf, re)
                    case["p_l1_mean"] = err["p_l1_mean"]
                    case["l1_recomputed"] = err["l1"]
        if rc != 0:
            if res.exists() and "No module named 'matplotlib'" in se:
                case["note"] = "example's plots skipped: no matplotlib in PySPH's environment"
            else:
                case["status"] = f"failed (exit {rc})"
                case["stderr_tail"] = se.strip().splitlines()[-5:]
        nps = case["particles"] * (case["steps"] or 0)
        if case["solve_s"] and nps:
            case["us_per_particle_step_solve"] = 1e6 * case["solve_s"] / nps
        k1, k2 = diff_steps
        if 0 < k1 < k2 <= nsteps and case["status"] == "ok":
            per_step = diff_timing(python, scheme, nx, re, tf, threads, k1, k2, tmp)
            case["diff_steps"] = [k1, k2]
            if per_step is not None:
                case["us_per_particle_step_diff"] = 1e6 * per_step / case["particles"]
        if keep is not None and out.exists():
            dest = keep / f"{scheme}_re{re:g}_nx{nx}"
            shutil.rmtree(dest, ignore_errors=True)
            shutil.copytree(out, dest)
        return case
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def warm_up(python: str, scheme: str, threads: int) -> float:
    """A two-step run so that the scheme's generated extension is compiled and cached."""
    with tempfile.TemporaryDirectory() as tmp:
        a = example_args(
            scheme,
            20,
            100.0,
            1.0,
            str(Path(tmp) / "o"),
            None,
            ["--max-steps", "2", "--disable-output"],
        )
        w, _, se, rc = run_pysph(python, a, threads, tmp)
        if rc != 0:
            raise RuntimeError(f"PySPH warm-up failed for {scheme}:\n{se.strip()[-2000:]}")
        return w


def predicted_minutes(
    cases: list[dict], scheme: str, re: float, particles: int, steps: int
) -> float | None:
    """Minutes a run would take at the solve time per particle-step of the largest case run.

    The largest case of the same scheme and Re, else of the same scheme; None if there is none.
    """
    done = [c for c in cases if c["scheme"] == scheme and c.get("us_per_particle_step_solve")]
    same_re = [c for c in done if c["re"] == re]
    if not (same_re or done):
        return None
    ref = max(same_re or done, key=lambda c: c["particles"])
    return ref["us_per_particle_step_solve"] * 1e-6 * particles * steps / 60


def add_orders(cases: list[dict]) -> None:
    """Order of l1 and p_l1 against the next coarser nx of the same scheme and Re, in place."""
    groups: dict[tuple, list[dict]] = {}
    for c in cases:
        if "l1" in c:
            groups.setdefault((c["scheme"], c["re"]), []).append(c)
    for g in groups.values():
        g.sort(key=lambda c: c["nx"])
        nx = np.array([c["nx"] for c in g])
        for key in ("l1", "p_l1_mean"):
            orders = observed_orders(nx, np.array([c.get(key, np.nan) for c in g]))
            g[0][f"order_{key}"] = None
            for c, o in zip(g[1:], orders, strict=True):
                c[f"order_{key}"] = o if math.isfinite(o) else None


def machine() -> str:
    """The CPU's model name (lscpu, else /proc/cpuinfo, else platform)."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def pysph_version(python: str) -> str:
    p = subprocess.run(
        [python, "-c", "import pysph; print(pysph.__version__)"], capture_output=True, text=True
    )
    if p.returncode != 0:
        raise SystemExit(f"cannot import pysph with {python}:\n{p.stderr.strip()}")
    return p.stdout.strip()


def _fmt(x, spec: str) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, spec)


def markdown(cases: list[dict]) -> str:
    """One markdown table of all cases."""
    head = (
        "| scheme | Re | nx | particles | steps | l1 | linf | p_l1 | p_l1 mean-free | "
        "decay rate (exact) | "
        "rate rel. err | order l1 | wall s | us/particle-step solve (diff) | evals/step | "
        "status |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for c in cases:
        if c.get("status", "").startswith("skipped"):
            lines.append(
                f"| {c['scheme']} | {c['re']:g} | {c['nx']} | {c['nx'] ** 2} | "
                f"{_fmt(c.get('steps'), 'd')} | " + "| " * 10 + f"{c['status']} |"
            )
            continue
        rate = f"{_fmt(c.get('decay_rate'), '.4f')} ({_fmt(c.get('decay_rate_exact'), '.4f')})"
        tpps = (
            f"{_fmt(c.get('us_per_particle_step_solve'), '.3f')} "
            f"({_fmt(c.get('us_per_particle_step_diff'), '.3f')})"
        )
        lines.append(
            f"| {c['scheme']} | {c['re']:g} | {c['nx']} | {c['particles']} | "
            f"{_fmt(c.get('steps'), 'd')} | {_fmt(c.get('l1'), '.3e')} | "
            f"{_fmt(c.get('linf'), '.3e')} | {_fmt(c.get('p_l1'), '.3e')} | "
            f"{_fmt(c.get('p_l1_mean'), '.3e')} | {rate} | "
            f"{_fmt(c.get('decay_rate_rel_err'), '+.3f')} | {_fmt(c.get('order_l1'), '.2f')} | "
            f"{_fmt(c.get('wall_s'), '.1f')} | {tpps} | {_fmt(c.get('evals_per_step'), '.3f')} "
            f"| {c['status']} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--pysph",
        default=os.environ.get("PYSPH_PYTHON"),
        help="the Python interpreter of PySPH's virtual environment ($PYSPH_PYTHON)",
    )
    ap.add_argument("--schemes", nargs="+", default=["wcsph", "edac", "tvf"])
    ap.add_argument("--re", type=float, nargs="+", default=[100.0, 1000.0])
    ap.add_argument("--nx", type=int, nargs="+", default=[25, 50, 100])
    ap.add_argument("--tf", type=float, default=1.0)
    ap.add_argument("--outputs", type=int, default=20, help="about this many snapshots to tf")
    ap.add_argument("--fit-from", type=float, default=0.1, help="decay fit over [this, tf]")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument(
        "--diff-steps",
        type=int,
        nargs=2,
        default=[100, 500],
        metavar=("K1", "K2"),
        help="two run lengths for the difference timing (0 0: none)",
    )
    ap.add_argument(
        "--max-minutes",
        type=float,
        default=40.0,
        help="skip a case predicted to take longer than this",
    )
    ap.add_argument("--json", default="pysph_taylor_green.json", help="JSON output path")
    ap.add_argument("--md", default=None, help="also write the markdown table here")
    ap.add_argument("--keep", default=None, help="copy each case's PySPH output into this folder")
    ap.add_argument("--no-series", action="store_true", help="leave the time series out of JSON")
    args = ap.parse_args(argv)
    if not args.pysph:
        ap.error("--pysph: the path of PySPH's interpreter is required")
    if any(n < 4 for n in args.nx):
        ap.error("--nx: at least 4")
    keep = Path(args.keep) if args.keep else None
    if keep:
        keep.mkdir(parents=True, exist_ok=True)

    meta = {
        "pysph_version": pysph_version(args.pysph),
        "example": EXAMPLE,
        "machine": machine(),
        "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "threads": args.threads,
        "command": [Path(sys.argv[0]).name, *(argv if argv is not None else sys.argv[1:])],
        "timing": "us_per_particle_step_solve: PySPH's logged solve time (.info cpu_time) / "
        "(particles x steps); us_per_particle_step_diff: wall-time difference of "
        f"two runs of {args.diff_steps[0]} and {args.diff_steps[1]} steps, output off",
        "decay_fit": f"least squares of log max|v| against t over [{args.fit_from:g}, tf]; "
        "rel err = fitted / (8 pi^2 / Re) - 1",
    }
    cases: list[dict] = []
    for scheme in args.schemes:
        w = warm_up(args.pysph, scheme, args.threads)
        print(f"# {scheme}: warm-up (compilation) {w:.1f} s", file=sys.stderr)
        for re in args.re:
            for nx in sorted(args.nx):
                nsteps = steps_to(args.tf, pysph_dt(nx, re))
                minutes = predicted_minutes(cases, scheme, re, nx * nx, nsteps)
                if minutes is not None and minutes > args.max_minutes:
                    cases.append(
                        {
                            "scheme": scheme,
                            "re": re,
                            "nx": nx,
                            "particles": nx * nx,
                            "steps": nsteps,
                            "predicted_minutes": minutes,
                            "status": f"skipped: predicted {minutes:.0f} min",
                        }
                    )
                    print(
                        f"# {scheme} Re {re:g} nx {nx}: skipped ({minutes:.0f} min)",
                        file=sys.stderr,
                    )
                    continue
                c = run_case(
                    args.pysph,
                    scheme,
                    nx,
                    re,
                    args.tf,
                    args.outputs,
                    args.threads,
                    args.fit_from,
                    tuple(args.diff_steps),
                    keep,
                )
                if args.no_series:
                    c.pop("series", None)
                cases.append(c)
                print(
                    f"# {scheme} Re {re:g} nx {nx}: {c['status']}, l1 {c.get('l1')}, "
                    f"wall {c['wall_s']:.1f} s",
                    file=sys.stderr,
                )
                add_orders(cases)
                Path(args.json).write_text(json.dumps({**meta, "cases": cases}, indent=1))
    add_orders(cases)
    table = markdown(cases)
    print(table)
    Path(args.json).write_text(json.dumps({**meta, "cases": cases}, indent=1))
    if args.md:
        Path(args.md).write_text(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
