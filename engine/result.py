"""Result objects returned by :func:`engine.run` (pure data; nothing is written)."""

from __future__ import annotations

import math
import platform
from dataclasses import dataclass, field
from typing import Any

import numpy as np


def versions() -> dict[str, str]:
    """Software versions recorded with every result."""
    import numba
    import scipy

    from . import __version__

    return {
        "wenosph": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "scipy": scipy.__version__,
        "numba_threads": str(numba.get_num_threads()),
        "machine": platform.machine(),
    }


def _json_safe(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _json_safe(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_safe(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


@dataclass
class Snapshot:
    """Particle fields at one output time (fluid particles first, ``kind`` 0 fluid, 1 dummy)."""

    step: int
    time: float
    t_hat: float
    fields: dict[str, np.ndarray]
    observables: dict[str, float] = field(default_factory=dict)


@dataclass
class Result:
    """What a run or a study produced.

    Attributes
    ----------
    case : the validated case that was run.
    summary : scalar outcomes (error norms, counts, totals), JSON-safe.
    table : rows of the result's error table (list of flat dicts, CSV-ready).
    snapshots : fields at each output time (vortex) or of the evaluation (reconstruction).
    timings : wall time per phase in seconds.
    versions : software versions.
    runs : for a study, the individual results (series label, value, result).
    """

    case: Any
    summary: dict[str, Any]
    table: list[dict[str, Any]]
    snapshots: list[Snapshot] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    versions: dict[str, str] = field(default_factory=versions)
    runs: list[tuple[str, int, Result]] = field(default_factory=list)
    #: a flow run's probe time series (the problem's ``probes``, sampled every
    #: ``probe_interval``): name -> values, with ``t_hat``, ``time`` and ``step``
    history: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def samples(self) -> int:
        """The number of probe samples (0 without probes)."""
        return len(next(iter(self.history.values()))) if self.history else 0

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe summary (no particle arrays); non-finite floats become null."""
        return _json_safe(
            {
                "case": self.case.model_dump(mode="json"),
                "summary": self.summary,
                "table": self.table,
                "timings": self.timings,
                "versions": self.versions,
                "outputs": [
                    {"step": s.step, "time": s.time, "t_hat": s.t_hat, **s.observables}
                    for s in self.snapshots
                ],
                "probes": {"names": list(self.history), "samples": self.samples},
            }
        )
