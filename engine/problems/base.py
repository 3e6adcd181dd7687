"""The problem protocol: what one module under ``engine/problems/`` declares.

A problem is an instance of a :class:`Problem` subclass, exported by its module as ``PROBLEM``
(the registry, :mod:`engine.problems`, finds it by that name). It declares

* ``name``, ``title`` and its case model ``Case`` (a :class:`~engine.spec.ProblemCase` with
  ``problem: Literal[name]``; flow problems' cases are :class:`~engine.spec.FlowCase` s);
* ``resolution_key`` (the integer key a convergence study sweeps), ``primary_error`` and
  ``norms`` (norm name -> observable key: what a study's orders are computed from);
* ``example`` - a small valid case (seconds to run): the generic tests run it through the
  engine, the writers, the plots and the service, and the API shows it as an example;
* ``describe(case)`` -> :class:`Description`: box, dimension, fields and observables it writes,
  plots - everything writers and plots need;
* ``size(case)`` -> particles and time steps (budgets, progress weights), and
  ``cost_factor(case)`` -> the cost of a particle-step in standard-SPH ones (:mod:`engine.cost`;
  a flow case's scheme gives it);
* ``exact(case, x, z, t)`` -> fields of the exact or reference solution at points, where one
  exists (plots overlay it);
* ``run(case, progress)`` -> :class:`~engine.result.Result`.

A time-dependent problem subclasses :class:`FlowProblem` and gives, instead of ``run``,

* ``build(case)`` -> :class:`~engine.setup.Setup`: particles, fluid and boundary at t = 0;
* ``time_scale(case)`` -> seconds per unit of its output times;
* ``diagnostics(case, view)`` -> (extra fields, observables) at an output time, from a
  :class:`FlowView` of the particles;

and the generic driver (:func:`engine.driver.run_flow`) builds the scheme the case names, steps
it with the integrator onto each output time and collects the result.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from ..cost import H_OVER_DX_MEASURED, PERIODIC_FACTOR, scheme_factor, support_factor
from ..driver import run_flow
from ..particles import Box
from ..progress import ProgressCallback
from ..result import Result
from ..schemes.options import SchemeOptions
from ..setup import Setup
from ..view import FlowView


@dataclass(frozen=True)
class PlotSpec:
    """One figure of a single run, drawn by the generic plots from snapshot fields.

    kind: ``map`` (fluid particles coloured by ``field``), ``line`` (``field`` along
    ``axis`` = 0 of the other coordinate, within half a spacing, with the exact solution if the
    problem has one), ``radial`` (``field`` of every fluid particle against its distance
    from the origin, with the exact solution) or ``profile`` (``field`` of every fluid particle
    against its ``axis`` coordinate, e.g. pressure against height, with the exact solution
    along the middle of the extent) or ``history`` (the probe ``field`` against time, with the
    problem's reference data; drawn once, at the last output).
    """

    stem: str
    kind: Literal["map", "line", "radial", "profile", "history"]
    field: str
    label: str
    cmap: str = "viridis"
    symmetric: bool = False
    scale: float = 1.0
    axis: Literal["x", "z"] = "x"


@dataclass(frozen=True)
class Description:
    """What a problem says about one case; writers and plots read nothing else.

    box: the periodic lengths (and origin) of the domain; ``extent`` the lower and upper
    corners (x0, z0, x1, z1) of the region the particles fill. ``length_scale`` and
    ``length_label`` non-dimensionalise coordinates in plots (x / r0 -> x_hat); ``time_label``
    names the output time unit. ``fields`` and ``observables`` map names to descriptions;
    ``convergence_axis`` is ``resolution`` (plot errors against the resolution key) or ``dx``;
    ``reference_order`` the slope of the dashed line in convergence plots.
    """

    problem: str
    title: str
    box: Box
    extent: tuple[float, float, float, float]
    fields: dict[str, str]
    observables: dict[str, str]
    plots: tuple[PlotSpec, ...] = ()
    dimension: int = 2
    length_scale: float = 1.0
    length_label: str = "x"
    time_label: str = "t"
    convergence_axis: Literal["resolution", "dx"] = "resolution"
    resolution_label: str = "resolution"
    error_label: str = "error"
    has_exact: bool = False
    reference_order: float = 3.0


#: fields every flow problem writes (all particles, fluid first; ``kind`` 0 fluid, 1 boundary)
BASE_FIELDS = {
    "x": "x coordinate",
    "z": "z coordinate",
    "V": "particle volume",
    "rho": "density",
    "vx": "x velocity",
    "vz": "z velocity",
    "kind": "0 fluid, 1 boundary",
}


class Problem:
    """Base of every problem; see the module docstring."""

    name: ClassVar[str]
    title: ClassVar[str]
    Case: ClassVar[type]
    resolution_key: ClassVar[str] = "resolution"
    primary_error: ClassVar[str]
    norms: ClassVar[dict[str, str]] = {}
    example: ClassVar[dict[str, Any]] = {}

    def __init__(self) -> None:
        # the case model knows its problem (engine.spec.ProblemCase.PROBLEM): a case asks it
        # for its size and its box without the registry
        case = getattr(type(self), "Case", None)
        if case is not None:
            case.PROBLEM = self

    def describe(self, case: Any) -> Description:
        raise NotImplementedError

    def size(self, case: Any) -> dict[str, int]:
        raise NotImplementedError

    def cost_factor(self, case: Any) -> float:
        """Cost of one particle-step in standard-SPH particle-steps (:mod:`engine.cost`): the
        scheme's factor for a flow case, 1 otherwise unless the problem says better."""
        if isinstance(case, SchemeOptions):
            periodic = any(L > 0 for L in self.describe(case).box.lengths)
            # the water problems' smoothing length (h_over_dx); the others' is the factors' own
            support = support_factor(getattr(case, "h_over_dx", H_OVER_DX_MEASURED))
            return scheme_factor(case) * (PERIODIC_FACTOR if periodic else 1.0) * support
        return 1.0

    def exact(self, case: Any, x: np.ndarray, z: np.ndarray, t: float) -> dict[str, np.ndarray]:
        """Fields of the exact solution at (x, z) and time t (in seconds); {} if none."""
        return {}

    def run(self, case: Any, progress: ProgressCallback | None = None) -> Result:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<problem {self.name!r}>"


class FlowProblem(Problem):
    """A time-dependent problem run by the generic driver; see the module docstring.

    A problem with time series (a wave gauge, a pressure sensor, a front's position) names them
    in ``probes`` (name -> description) and measures them in ``probe(case, view)``; the driver
    samples them at t = 0 and then every ``probe_interval(case)`` (in the problem's time unit)
    into the result's ``history``, which the HDF5 file (``/probes``), ``probes.csv`` and the
    ``history`` plots carry. ``references(case)`` gives data to draw beside them (experiments).
    """

    #: time series the problem measures (name -> description); none by default
    probes: ClassVar[dict[str, str]] = {}

    def probe_interval(self, case: Any) -> float:
        """Time between probe samples, in the problem's time unit."""
        return 0.01

    def probe(self, case: Any, view: FlowView) -> dict[str, float]:
        """The probes' values now (every name of ``probes``)."""
        return {}

    def references(self, case: Any) -> dict[str, list[tuple[str, np.ndarray, np.ndarray]]]:
        """Data to draw beside a probe's series: name -> [(label, t_hat, values)]."""
        return {}

    def analyse(self, case: Any, history: dict[str, np.ndarray]) -> dict[str, float]:
        """Figures from the whole probe series (a period, a decay rate), added to the run's
        summary and its last table row; none by default."""
        return {}

    def build(self, case: Any) -> Setup:
        raise NotImplementedError

    def time_scale(self, case: Any) -> float:
        """Seconds per unit of the case's output times."""
        return 1.0

    def diagnostics(
        self, case: Any, view: FlowView
    ) -> tuple[dict[str, np.ndarray], dict[str, float]]:
        """Extra fields (all particles) and observables at an output time."""
        return {}, {}

    def run(self, case: Any, progress: ProgressCallback | None = None) -> Result:
        return run_flow(self, case, progress)
