"""Orchestration: ``run(case)`` dispatches on the problem; studies loop over independent runs."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from .case import ReconstructionCase, StudyCase, VortexCase
from .norms import orders
from .result import Result


class RunCancelled(RuntimeError):
    """The progress callback asked the run to stop."""


class RunFailed(RuntimeError):
    """The run broke down (NaN or blow-up); the message names step and time."""


@dataclass(frozen=True)
class Progress:
    """What a progress callback receives between steps."""

    step: int
    time: float
    t_hat: float
    fraction: float  # 0..1 of the whole run (or study)
    message: str


#: a callback returning True asks the run to stop (it then raises RunCancelled)
ProgressCallback = Callable[[Progress], bool | None]


def run(case, progress: ProgressCallback | None = None) -> Result:
    """Run a validated case (see :func:`engine.load_case`) and return its :class:`Result`."""
    if isinstance(case, ReconstructionCase):
        from .problems.reconstruction import run_reconstruction

        return run_reconstruction(case, progress)
    if isinstance(case, VortexCase):
        from .problems.vortex import run_vortex

        return run_vortex(case, progress)
    if isinstance(case, StudyCase):
        return run_study(case, progress)
    raise TypeError(f"not a case: {type(case).__name__}; use engine.load_case first")


def error_key(case) -> str:
    """The column a study's orders are computed from."""
    if isinstance(case, StudyCase):
        if case.base["problem"] == "reconstruction":
            return "l2"
        return "p_l2_rms" if case.norm == "rms" else "p_l2_integral"
    raise TypeError("error_key needs a study")


def aggregate(study: StudyCase, results: list[tuple[str, int, Result]]) -> Result:
    """Error table with observed orders (per series) from a study's independent runs."""
    key = error_key(study)
    rows = []
    for label in study.labels():
        mine = [(v, r) for lab, v, r in results if lab == label]
        errs = [r.summary[key] for _, r in mine]
        dxs = [r.case.dx for _, r in mine]
        for (v, r), p in zip(mine, orders(errs, dxs), strict=True):
            row = {"series": label, study.parameter: v, "dx": r.case.dx}
            row.update({k: x for k, x in r.table[-1].items() if k not in row})
            row["order"] = p
            row["seconds"] = r.timings.get("total")
            rows.append(row)
    summary = {"error": key, "series": {}}
    for label in study.labels():
        ps = [r["order"] for r in rows if r["series"] == label][1:]
        summary["series"][label] = {"orders": ps, "last_order": ps[-1] if ps else None}
    timings = {"total": sum(r.timings.get("total", 0.0) for _, _, r in results)}
    return Result(case=study, summary=summary, table=rows, timings=timings, runs=list(results))


def run_study(study: StudyCase, progress: ProgressCallback | None = None) -> Result:
    """Run every case of a study in this process, in order, then aggregate."""
    runs = study.expand()
    weights = [max(1, c.size()["particles"] * max(1, c.size()["steps"])) for _, _, c in runs]
    total = float(sum(weights))
    done = 0.0
    results = []
    for k, (label, value, case) in enumerate(runs):
        base = done

        def sub(p: Progress, base=base, w=weights[k], label=label, value=value, k=k) -> bool | None:
            if progress is None:
                return None
            frac = (base + w * p.fraction) / total
            msg = f"run {k + 1}/{len(runs)} ({label}, {study.parameter}={value}): {p.message}"
            if progress(Progress(p.step, p.time, p.t_hat, frac, msg)):
                raise RunCancelled(f"study stopped during run {k + 1}/{len(runs)}")
            return None

        if progress is not None and progress(
            Progress(0, 0.0, 0.0, base / total, f"run {k + 1}/{len(runs)} starting")
        ):
            raise RunCancelled(f"study stopped before run {k + 1}/{len(runs)}")

        t0 = time.perf_counter()
        r = run(case, sub)
        r.timings.setdefault("total", time.perf_counter() - t0)
        results.append((label, value, r))
        done += weights[k]
    return aggregate(study, results)
