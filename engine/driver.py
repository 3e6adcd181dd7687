"""The generic run of a flow problem: build, step onto each output time, diagnose, collect.

Written once for every time-dependent problem (:class:`engine.problems.base.FlowProblem`): the
problem gives the set-up, the time scale and the diagnostics; the scheme named by the case's
options (:mod:`engine.schemes`) and the predictor-corrector (:mod:`engine.integrator`) do the
rest. The progress callback is called after every step and may stop the run; a checkpoint hook
may save the run's state there, and a run may resume from such a state (engine.checkpoint).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from .checkpoint import FlowState, capture, restore
from .integrator import Integrator
from .particles import ParticleSet
from .progress import Progress, ProgressCallback, RunCancelled, RunFailed
from .result import Result, Snapshot
from .schemes import BlowUp, Scheme, make_scheme
from .view import FlowView

if TYPE_CHECKING:
    from .problems.base import FlowProblem
    from .schemes.options import SchemeOptions
    from .setup import Setup

#: the scheme's counters that a run with probes records at every probe sample, as running
#: totals (series name -> scheme attribute; 0 where the scheme has none): the reconstructions
#: that fell back (a WENO particle to the constant one, a MUSCL gradient with too few members at
#: the free surface set to zero) and the WENO lateral stencils left out of a combination (too
#: few members or ill-conditioned); the difference of two samples is their count in between
SCHEME_COUNTERS = {"fallbacks": "fallbacks", "weno_lateral_dropped_total": "dropped"}


def build_scheme(problem: FlowProblem, case: Any) -> Scheme:
    """The case's scheme on the problem's particles at t = 0."""
    return make_scheme(problem.build(case), case.scheme_options())


class Simulation:
    """A scheme and its integrator on one set-up, to step by hand (tests, notebooks, studies
    of an operator): ``Simulation(setup, options)``, or :func:`engine.simulation` for a case."""

    def __init__(self, setup: Setup, options: SchemeOptions):
        self.scheme = make_scheme(setup, options)
        self.integrator = Integrator(self.scheme, options.integrator)

    @property
    def t(self) -> float:
        return self.integrator.t

    @property
    def step_count(self) -> int:
        return self.integrator.step_count

    def step(self, t_out: float) -> float:
        return self.integrator.step(t_out)

    def advance_to(self, t_out: float, on_step=None) -> None:
        self.integrator.advance_to(t_out, on_step)

    def view(self, t_hat: float | None = None) -> FlowView:
        """The particles now (boundary placed at the current time)."""
        t = self.integrator.t
        return view(self.scheme, t, t if t_hat is None else t_hat, self.integrator.step_count)


def view(scheme: Scheme, t: float, t_hat: float, step: int) -> FlowView:
    """Copies of the particles and their primitive state at time t (boundary placed at t)."""
    scheme.sync(t)
    p = scheme.particles
    rho, vx, vz = (np.array(a, dtype=np.float64) for a in scheme.primitive())
    ps = ParticleSet(p.x.copy(), p.z.copy(), p.V.copy(), p.nf, p.h, p.box)
    wx, wz = (np.array(a[: p.nf], dtype=np.float64) for a in scheme.transport())
    return FlowView(t, t_hat, step, ps, rho, vx, vz, scheme.totals(), scheme.name, wx, wz)


#: a checkpoint hook: called after every step with a function that captures the run's state
#: (engine.checkpoint.FlowState); it decides whether to call it (and where to keep the state)
CheckpointHook = Callable[[Callable[[], "FlowState"]], None]


def run_flow(
    problem: FlowProblem,
    case: Any,
    progress: ProgressCallback | None = None,
    *,
    checkpoint: CheckpointHook | None = None,
    resume: FlowState | None = None,
) -> Result:
    """Run one flow case to each of its output times; see :func:`engine.run`.

    ``checkpoint`` is called after every step (before ``progress``, so that a run asked to stop
    can still be saved) with a function returning the run's state; ``resume`` is such a state
    (:mod:`engine.checkpoint`), from which the run goes on exactly as it would have.
    """
    wall0 = time.perf_counter()
    sim = Simulation(problem.build(case), case.scheme_options())
    scheme, integ = sim.scheme, sim.integrator
    tscale = problem.time_scale(case)
    outs = [t * tscale for t in case.outputs]
    t_end = outs[-1]
    snaps: list[Snapshot] = []
    rows: list[dict] = []
    spent = {"setup": 0.0, "loop": 0.0, "diagnostics": 0.0}
    first = 0
    if resume is not None:
        restore(sim, case, resume)
        snaps = list(resume.snapshots)
        rows = [dict(r) for r in resume.rows]
        first = resume.outputs_done
        spent.update({k: resume.timings.get(k, 0.0) for k in spent})
    setup_s = time.perf_counter() - wall0
    diag_s = 0.0
    key = problem.resolution_key
    # the probes' series, sampled at t = 0 and every probe interval (resumed with the run)
    history: dict[str, list[float]] = {}
    interval = 0.0
    next_probe = [math.inf]
    if problem.probes:
        interval = problem.probe_interval(case) * tscale
        names = ("t_hat", "time", "step", *problem.probes, *SCHEME_COUNTERS)
        if resume is not None and resume.history:
            history = {k: list(v) for k, v in resume.history.items()}
            for k in names:  # a checkpoint written before a series existed: nan before it
                history.setdefault(k, [math.nan] * len(history["time"]))
            next_probe[0] = history["time"][-1] + interval
        else:
            history = {k: [] for k in names}
            next_probe[0] = 0.0

    def sample() -> None:
        t = integ.t
        if t < next_probe[0] * (1.0 - 1e-12) - 1e-300:
            return
        v = view(scheme, t, t / tscale, integ.step_count)
        values = problem.probe(case, v)
        history["t_hat"].append(t / tscale)
        history["time"].append(t)
        history["step"].append(float(integ.step_count))
        for k in problem.probes:
            history[k].append(float(values.get(k, math.nan)))
        for k, attr in SCHEME_COUNTERS.items():
            history[k].append(float(getattr(scheme, attr, 0)))
        while next_probe[0] <= t * (1.0 + 1e-12):
            next_probe[0] += interval if interval > 0.0 else math.inf

    loop0 = time.perf_counter()
    done = [first]

    def state() -> FlowState:
        loop_so_far = time.perf_counter() - loop0 - diag_s
        return capture(
            sim,
            case,
            done[0],
            snaps,
            rows,
            {
                "setup": spent["setup"] + setup_s,
                "loop": spent["loop"] + loop_so_far,
                "diagnostics": spent["diagnostics"] + diag_s,
            },
            history,
        )

    def on_step() -> None:
        if history:
            sample()
        if checkpoint is not None:
            checkpoint(state)
        if progress is None:
            return
        th = integ.t / tscale
        frac = integ.t / t_end if t_end > 0 else 1.0
        stop = progress(
            Progress(
                step=integ.step_count,
                time=integ.t,
                t_hat=th,
                fraction=min(1.0, frac),
                message=f"step {integ.step_count}, t_hat = {th:.4f}",
            )
        )
        if stop:
            raise RunCancelled(f"stopped at step {integ.step_count}, t_hat = {th:.4f}")

    if history:
        sample()  # t = 0 (a resumed run has its samples)
    for k, (t_hat, t_out) in enumerate(zip(case.outputs, outs, strict=True)):
        if k < first:
            continue
        try:
            integ.advance_to(t_out, on_step)
        except BlowUp as e:
            raise RunFailed(f"{case.name}: {e} (t_hat = {integ.t / tscale:.4f})") from None
        d0 = time.perf_counter()
        v = view(scheme, integ.t, t_hat, integ.step_count)
        extra, obs = problem.diagnostics(case, v)
        obs = {**obs, **v.totals, "fallbacks": int(scheme.fallbacks)}
        kind = np.zeros(v.particles.n, np.int8)
        kind[v.nf :] = 1
        fields = {
            "x": v.x,
            "z": v.z,
            "V": v.V,
            "rho": v.rho,
            "vx": v.vx,
            "vz": v.vz,
            "kind": kind,
            **extra,
        }
        diag_s += time.perf_counter() - d0
        snaps.append(
            Snapshot(
                step=integ.step_count, time=integ.t, t_hat=t_hat, fields=fields, observables=obs
            )
        )
        rows.append(
            {
                key: getattr(case, key),
                "dx": case.dx,
                "t_hat": t_hat,
                "step": integ.step_count,
                **obs,
            }
        )
        done[0] = k + 1
    loop_s = spent["loop"] + time.perf_counter() - loop0 - diag_s
    diag_s += spent["diagnostics"]
    steps = max(integ.step_count, 1)
    timings = {
        "setup": spent["setup"] + setup_s,
        "loop": loop_s,
        "diagnostics": diag_s,
        "per_step": loop_s / steps,
        **scheme.timing_dict(),
        "total": spent["setup"]
        + spent["loop"]
        + spent["diagnostics"]
        + time.perf_counter()
        - wall0,
    }
    summary = {
        "particles_fluid": scheme.nf,
        "particles_boundary": scheme.particles.n - scheme.nf,
        "steps": integ.step_count,
        "neighbours_mean": scheme.lists.mean_neighbours,
        "rebuilds": scheme.lists.version,
        **scheme.stats(),
        **rows[-1],
    }
    hist = {k: np.asarray(v, dtype=np.float64) for k, v in history.items()}
    if hist:
        found = problem.analyse(case, hist)
        summary.update(found)
        rows[-1].update(found)
    return Result(
        case=case, summary=summary, table=rows, snapshots=snaps, timings=timings, history=hist
    )
