"""Save and restore a run between two steps, so that a resumed run ends as the uninterrupted one.

Pure data (the engine writes no files): :mod:`wenosph.output.checkpoint` writes these to HDF5.

A :class:`FlowState` is everything that decides the rest of a flow run:

* the integrator's time and step count (the time as the float it is, so that landing on the
  output times is the same);
* the scheme's arrays (:meth:`engine.schemes.base.Scheme.state_arrays`): positions and volumes
  of every particle and the scheme's own state (RSPH: mass, momentum and the shifting velocity;
  standard SPH: density, velocity and mass), and its fallback count;
* the neighbour lists' build count and the positions they were built from: on restore the lists
  are built again from those positions, so they are the very rows of the uninterrupted run (the
  same pairs in the same order, hence the same round-off) and are rebuilt at the same steps (the
  Verlet-skin test compares against those positions). A list rebuilt from the current positions
  would hold the same pairs in another order, and the results would differ in round-off;
* how many output times are done, their snapshots and table rows, and the time spent so far.

Everything else is recomputed at the next stage from these: the reconstruction, the face states
(numbered from the rebuilt rows), an Eulerian WENO run's stored matrix inverses (computed from
the fixed positions and volumes alone, and its first solve is the same product inverse x
right-hand side as every later one), the boundary's positions and state (functions of t).

A :class:`Checkpoint` is what :func:`engine.run` resumes from: the run's (or study's) case hash,
the finished runs of a study, and the state of the run in progress.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .result import Result, Snapshot
from .spec import case_hash

if TYPE_CHECKING:
    from .driver import Simulation

#: the scalar timings a flow state carries over (seconds), beside the scheme's
TIMING_KEYS = ("setup", "loop", "diagnostics")


class CheckpointMismatch(ValueError):
    """A checkpoint that belongs to another case (or engine version) than the one resumed."""


@dataclass
class FlowState:
    """One flow run between two steps; see the module docstring."""

    case_hash: str
    t: float
    step: int
    outputs_done: int
    arrays: dict[str, np.ndarray]
    lists_version: int
    lists_x: np.ndarray | None
    lists_z: np.ndarray | None
    fallbacks: int
    snapshots: list[Snapshot] = field(default_factory=list)
    rows: list[dict[str, Any]] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    #: the probe series so far (engine.result.Result.history)
    history: dict[str, list[float]] = field(default_factory=dict)


@dataclass
class Checkpoint:
    """What a run resumes from: ``done`` (a study's finished runs, in order) and ``current``
    (the flow run in progress, if any)."""

    case_hash: str
    done: list[Result] = field(default_factory=list)
    current: FlowState | None = None
    #: whatever the caller keeps with it (the service: wall seconds spent)
    meta: dict[str, Any] = field(default_factory=dict)


def capture(
    sim: Simulation,
    case: Any,
    outputs_done: int,
    snapshots: list[Snapshot],
    rows: list[dict[str, Any]],
    timings: dict[str, float],
    history: dict[str, list[float]] | None = None,
) -> FlowState:
    """The state of ``sim`` (running ``case``) between two steps, as copies."""
    scheme, integ = sim.scheme, sim.integrator
    lists = scheme.lists
    built = lists.nb is not None
    return FlowState(
        case_hash=case_hash(case),
        t=float(integ.t),
        step=int(integ.step_count),
        outputs_done=int(outputs_done),
        arrays={**scheme.state_arrays(), **integ.state_arrays()},
        lists_version=int(lists.version),
        lists_x=lists._xref.copy() if built else None,
        lists_z=lists._zref.copy() if built else None,
        fallbacks=int(scheme.fallbacks),
        snapshots=list(snapshots),
        rows=[dict(r) for r in rows],
        timings={**timings, **_scheme_timings(sim)},
        history={k: list(v) for k, v in (history or {}).items()},
    )


def _scheme_timings(sim: Simulation) -> dict[str, float]:
    tm = sim.scheme.timings
    return {
        "scheme.reconstruction": tm.reconstruction,
        "scheme.rates": tm.rates,
        "scheme.boundary": tm.boundary,
        "scheme.stages": float(tm.stages),
        "scheme.neighbours": sim.scheme.lists.seconds,
        "scheme.update": sim.integrator.update_seconds,
    }


def restore(sim: Simulation, case: Any, state: FlowState) -> None:
    """Put ``sim`` (just built for ``case``) into ``state``; CheckpointMismatch if the state is
    of another case or engine version."""
    if state.case_hash != case_hash(case):
        raise CheckpointMismatch(
            f"the checkpoint belongs to another case or engine version ({state.case_hash[:12]}, "
            f"this case {case_hash(case)[:12]})"
        )
    scheme, integ = sim.scheme, sim.integrator
    lists = scheme.lists
    if state.lists_x is not None:
        from .numerics.neighbours import build_neighbours

        p = scheme.particles
        if state.lists_x.shape != (p.n,):
            raise CheckpointMismatch("the checkpoint's particle count differs from the case's")
        lists.nb = build_neighbours(
            state.lists_x,
            state.lists_z,
            lists.radius,
            inner=lists.inner,
            nquery=p.nf,
            box=p.box.lengths,
            origin=p.box.origin,
        )
        lists._xref = np.array(state.lists_x, dtype=np.float64)
        lists._zref = np.array(state.lists_z, dtype=np.float64)
    lists.version = int(state.lists_version)
    scheme.restore(state.arrays)
    integ.restore(state.arrays)
    scheme.fallbacks = int(state.fallbacks)
    integ.t = float(state.t)
    integ.step_count = int(state.step)
    tm = scheme.timings
    tm.reconstruction = state.timings.get("scheme.reconstruction", 0.0)
    tm.rates = state.timings.get("scheme.rates", 0.0)
    tm.boundary = state.timings.get("scheme.boundary", 0.0)
    tm.stages = int(state.timings.get("scheme.stages", 0))
    lists.seconds = state.timings.get("scheme.neighbours", 0.0)
    integ.update_seconds = state.timings.get("scheme.update", 0.0)
    tm.update = integ.update_seconds


__all__ = ["Checkpoint", "CheckpointMismatch", "FlowState", "capture", "restore"]
