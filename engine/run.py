"""Running cases: ``run(case)`` for any problem, and the study loop, written once.

A study is a list of independent runs plus an aggregation (error table with observed orders).
:func:`run_study` expands it, hands the runs to an executor and aggregates what comes back. An
executor maps a list of cases to their results while reporting progress:

* :class:`LocalExecutor` - one after the other in this process (optionally through a ``runner``,
  e.g. one that answers from a cache, as ``wenosph reproduce`` does);
* :class:`DaskExecutor` - every run a task on a Dask cluster (``distributed``), Numba's thread
  count set per task so workers do not oversubscribe their cores.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from . import problems as registry
from .case import StudyCase, case_hash
from .checkpoint import Checkpoint, CheckpointMismatch, FlowState
from .driver import Simulation, run_flow
from .numerics.norms import orders
from .progress import Progress, ProgressCallback, RunCancelled
from .result import Result

#: what runs one case: (case, progress) -> Result
Runner = Callable[[Any, ProgressCallback | None], Result]


#: a checkpoint hook of engine.run: called between steps (and after each run of a study) with a
#: function that captures a Checkpoint; it decides whether to call it and where to keep it
Hook = Callable[[Callable[[], Checkpoint]], None]


def run(
    case: Any,
    progress: ProgressCallback | None = None,
    *,
    checkpoint: Hook | None = None,
    resume: Checkpoint | None = None,
) -> Result:
    """Run a validated case (see :func:`engine.load_case`) and return its :class:`Result`.

    ``checkpoint`` and ``resume`` (:mod:`engine.checkpoint`): a hook that may save the run's
    state between steps (a study's: between its runs too), and a saved state to go on from; the
    result is the one of the uninterrupted run. A problem without time steps ignores both (it
    is one pass); a study resumes only with the local executor.
    """
    if resume is not None and resume.case_hash != case_hash(case):
        raise CheckpointMismatch("the checkpoint belongs to another case or engine version")
    if isinstance(case, StudyCase):
        return run_study(case, progress, checkpoint=checkpoint, resume=resume)
    problem = getattr(case, "problem", None)
    if not isinstance(problem, str) or problem not in registry.names():
        raise TypeError(f"not a case: {type(case).__name__}; use engine.load_case first")
    prob = registry.get(problem)
    if _steps_in_time(prob) and (checkpoint is not None or resume is not None):
        h = case_hash(case)
        flow_hook = None
        if checkpoint is not None:

            def flow_hook(capture_flow):
                checkpoint(lambda: Checkpoint(h, [], capture_flow()))

        return run_flow(
            prob, case, progress, checkpoint=flow_hook, resume=resume.current if resume else None
        )
    return prob.run(case, progress)


def simulation(case: Any) -> Simulation:
    """A :class:`~engine.driver.Simulation` of a validated flow case at t = 0 (its problem's
    set-up and the case's scheme options), to step by hand: ``sim.step(t_out)``,
    ``sim.advance_to(t)``, ``sim.scheme``, ``sim.view()``."""
    return Simulation(registry.get(case.problem).build(case), case.scheme_options())


def _steps_in_time(problem: Any) -> bool:
    """Whether the generic driver runs this problem (only then can it save and resume)."""
    return (
        isinstance(problem, registry.FlowProblem) and type(problem).run is registry.FlowProblem.run
    )


def weight(case: Any) -> int:
    """A run's share of a study's work, for progress: particles times steps."""
    s = case.size()
    return max(1, s["particles"] * max(1, s["steps"]))


class Executor(Protocol):
    def map(self, cases: Sequence[Any], progress: ProgressCallback | None) -> list[Result]: ...


class LocalExecutor:
    """Runs one after the other in this process; progress is the weighted fraction done."""

    def __init__(self, runner: Runner | None = None):
        self.runner = runner or run

    def map(
        self,
        cases: Sequence[Any],
        progress: ProgressCallback | None,
        *,
        checkpoint: Callable[[list[Result], Callable[[], FlowState] | None], None] | None = None,
        resume: Checkpoint | None = None,
    ) -> list[Result]:
        """The results of ``cases`` in order. With ``resume``, its finished runs are taken as
        they are and its run in progress goes on from its state; ``checkpoint(results,
        capture)`` is called between the steps of a flow run (``capture`` its state) and after
        each run (``capture`` None)."""
        weights = [weight(c) for c in cases]
        total = float(sum(weights))
        done = 0.0
        results: list[Result] = list(resume.done) if resume is not None else []
        n = len(cases)
        for k, case in enumerate(cases):
            if k < len(results):
                done += weights[k]
                continue
            base = done

            def sub(p: Progress, base=base, w=weights[k], k=k, case=case) -> bool | None:
                if progress is None:
                    return None
                frac = (base + w * p.fraction) / total
                msg = f"run {k + 1}/{n} ({case.name}): {p.message}"
                if progress(Progress(p.step, p.time, p.t_hat, frac, msg)):
                    raise RunCancelled(f"study stopped during run {k + 1}/{n}")
                return None

            if progress is not None and progress(
                Progress(0, 0.0, 0.0, base / total, f"run {k + 1}/{n} starting")
            ):
                raise RunCancelled(f"study stopped before run {k + 1}/{n}")
            t0 = time.perf_counter()
            current = resume.current if resume is not None and k == len(resume.done) else None
            if checkpoint is None and current is None:
                r = self.runner(case, sub)
            else:
                r = self._resumable(case, sub, checkpoint, current, results)
            r.timings.setdefault("total", time.perf_counter() - t0)
            results.append(r)
            done += weights[k]
            if checkpoint is not None and k + 1 < n:
                checkpoint(list(results), None)
        return results

    @staticmethod
    def _resumable(case, sub, checkpoint, current, results) -> Result:
        """One run with the study's hook and its state, if the problem steps in time."""
        prob = registry.get(case.problem)
        if not _steps_in_time(prob):
            return run(case, sub)
        hook = None
        if checkpoint is not None:

            def hook(capture_flow):
                checkpoint(list(results), capture_flow)

        return run_flow(prob, case, sub, checkpoint=hook, resume=current)


def _dask_task(spec: dict[str, Any], numba_threads: int) -> Result:
    """One run on a Dask worker, Numba's threads set explicitly (no oversubscription)."""
    import numba

    from .case import load_case

    numba.set_num_threads(max(1, min(numba_threads, numba.config.NUMBA_NUM_THREADS)))
    t0 = time.perf_counter()
    r = run(load_case(spec))
    r.timings.setdefault("total", time.perf_counter() - t0)
    return r


class DaskExecutor:
    """Every run a task on a Dask cluster; results gathered in order.

    ``client`` is a :class:`distributed.Client`. Progress counts finished runs; a stop request
    cancels the runs not yet finished. A run's own error (e.g. :class:`RunFailed`) is raised
    here. ``key_prefix`` names the tasks (a re-submitted job gets fresh keys).
    """

    def __init__(self, client: Any, numba_threads: int = 1, key_prefix: str = "wenosph"):
        self.client = client
        self.numba_threads = numba_threads
        self.key_prefix = key_prefix

    def map(self, cases: Sequence[Any], progress: ProgressCallback | None) -> list[Result]:
        from distributed import wait

        futures = [
            self.client.submit(
                _dask_task,
                case.model_dump(mode="json"),
                self.numba_threads,
                key=f"{self.key_prefix}-{k}",
                pure=False,
            )
            for k, case in enumerate(cases)
        ]
        try:
            pending = set(futures)
            while pending:
                try:
                    _, pending = wait(list(pending), timeout=0.5, return_when="FIRST_COMPLETED")
                except TimeoutError:  # none finished within the half second: report, wait on
                    pass
                n = len(futures) - len(pending)
                msg = f"{n} of {len(futures)} runs done on Dask"
                if progress is not None and progress(Progress(n, 0.0, 0.0, n / len(futures), msg)):
                    raise RunCancelled(msg)
            return self.client.gather(futures)
        except BaseException:
            self.client.cancel(futures)
            raise


def aggregate(study: StudyCase, results: list[tuple[str, int, Result]]) -> Result:
    """Error table with observed orders (per series) from a study's independent runs."""
    key = study.error_key
    rows = []
    for label in study.labels():
        mine = [(v, r) for lab, v, r in results if lab == label]
        errs = [r.summary.get(key, float("nan")) for _, r in mine]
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


def run_study(
    study: StudyCase,
    progress: ProgressCallback | None = None,
    executor: Executor | None = None,
    *,
    checkpoint: Hook | None = None,
    resume: Checkpoint | None = None,
) -> Result:
    """Run every case of a study through ``executor`` (default: locally, in order), aggregate.

    ``checkpoint`` and ``resume`` as for :func:`run` (the local executor only: a Dask cluster's
    runs are independent tasks, re-run when lost).
    """
    runs = study.expand()
    cases = [c for _, _, c in runs]
    if checkpoint is None and resume is None:
        results = (executor or LocalExecutor()).map(cases, progress)
    else:
        if executor is not None and not isinstance(executor, LocalExecutor):
            raise TypeError("a study resumes from a checkpoint with the local executor only")
        h = case_hash(study)
        hook = None
        if checkpoint is not None:

            def hook(done: list[Result], capture_flow: Callable[[], FlowState] | None) -> None:
                checkpoint(lambda: Checkpoint(h, done, capture_flow() if capture_flow else None))

        results = (executor or LocalExecutor()).map(cases, progress, checkpoint=hook, resume=resume)
    return aggregate(study, [(lab, v, r) for (lab, v, _), r in zip(runs, results, strict=True)])


def error_key(study: StudyCase) -> str:
    """The column a study's orders are computed from."""
    return study.error_key
