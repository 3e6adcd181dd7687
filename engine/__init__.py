"""wenosph engine: the numerics of ALE Riemann-based SPH with WENO reconstruction.

Public seam (used by the CLI, the service and the tests)::

    from engine import load_case, run
    case = load_case("cases/fig2_reconstruction.toml")   # or a mapping
    result = run(case, progress=None)                     # pure: writes no files

See ``engine.case`` for the case keys, ``engine.result`` for what a run returns.
"""

__version__ = "0.1.0"

from .case import (  # noqa: E402
    PROBLEMS,
    Case,
    CaseError,
    ReconstructionCase,
    StudyCase,
    VortexCase,
    case_hash,
    case_schema,
    load_case,
)
from .result import Result, Snapshot  # noqa: E402
from .runner import (  # noqa: E402
    Progress,
    ProgressCallback,
    RunCancelled,
    RunFailed,
    aggregate,
    run,
    run_study,
)

__all__ = [
    "PROBLEMS",
    "Case",
    "CaseError",
    "Progress",
    "ProgressCallback",
    "ReconstructionCase",
    "Result",
    "RunCancelled",
    "RunFailed",
    "Snapshot",
    "StudyCase",
    "VortexCase",
    "aggregate",
    "case_hash",
    "case_schema",
    "load_case",
    "run",
    "run_study",
]
