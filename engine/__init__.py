"""wenosph engine: the numerics of ALE Riemann-based SPH with WENO reconstruction.

Public seam (used by the command line, the service and the tests)::

    from engine import load_case, run
    case = load_case("cases/fig2_reconstruction.toml")   # or a mapping
    result = run(case, progress=None)                     # pure: writes no files

Layout: :mod:`engine.numerics` (kernel, neighbours, basis, fits, WENO, MUSCL, Riemann flux,
operators: compiled, arrays in and out), :mod:`engine.schemes` (standard SPH and ALE Riemann SPH
behind one interface), :mod:`engine.integrator` (the predictor-corrector), :mod:`engine.boundary`
(boundary kinds), :mod:`engine.problems` (one module per problem, found by the registry),
:mod:`engine.case` (loading and studies), :mod:`engine.run` (``run``, ``run_study``).
"""

__version__ = "0.2.0"

# before any kernel is defined: Numba's cache invalidated by a change anywhere in the engine
from . import (
    _jitcache,  # noqa: E402, F401
    problems,  # noqa: E402
)
from .case import (  # noqa: E402
    CaseError,
    Series,
    StudyCase,
    case_hash,
    case_schema,
    load_case,
    process_names,
)
from .progress import Progress, ProgressCallback, RunCancelled, RunFailed  # noqa: E402
from .result import Result, Snapshot  # noqa: E402
from .run import (  # noqa: E402
    DaskExecutor,
    LocalExecutor,
    aggregate,
    run,
    run_study,
    simulation,
)

__all__ = [
    "CaseError",
    "DaskExecutor",
    "LocalExecutor",
    "Progress",
    "ProgressCallback",
    "Result",
    "RunCancelled",
    "RunFailed",
    "Series",
    "Snapshot",
    "StudyCase",
    "aggregate",
    "case_hash",
    "case_schema",
    "load_case",
    "process_names",
    "problems",
    "run",
    "run_study",
    "simulation",
]
