"""The problem registry: every module of this package that defines ``PROBLEM`` is a problem.

Adding a problem is adding a module here (see docs/design.md, "Adding a problem"): the engine,
the command line, the job service, the writers and the plots find it through this registry and
need no code of their own for it. Problems from other installed packages join through the entry
point group ``wenosph.problems`` (each entry point names a :class:`~engine.problems.base.Problem`
instance), and :func:`register` adds one at run time (a notebook, a test).
"""

from __future__ import annotations

import importlib
import pkgutil
import threading
from importlib.metadata import entry_points

from .base import Description, FlowProblem, FlowView, PlotSpec, Problem

_REGISTRY: dict[str, Problem] = {}
_DISCOVERED = False
_DONE = False
_LOCK = threading.RLock()
#: the name a study takes in the ``problem`` key (not a problem of its own)
STUDY = "study"


def register(problem: Problem, *, replace: bool = False) -> Problem:
    """Add a problem to the registry under ``problem.name``."""
    name = getattr(problem, "name", None)
    if not isinstance(problem, Problem) or not name:
        raise TypeError(f"not a problem: {problem!r}")
    if name == STUDY:
        raise ValueError(f"{STUDY!r} is reserved for convergence studies")
    if name in _REGISTRY and not replace and _REGISTRY[name] is not problem:
        raise ValueError(f"a problem named {name!r} is already registered")
    _REGISTRY[name] = problem
    return problem


def unregister(name: str) -> None:
    _REGISTRY.pop(name, None)


def _discover() -> None:
    # threads asking at once (an API's first requests) wait for one discovery; a problem module
    # that asks the registry while it is imported finds it being discovered (re-entrant lock)
    global _DISCOVERED, _DONE
    if _DONE:
        return
    with _LOCK:
        if _DISCOVERED:
            return
        _DISCOVERED = True
        for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
            if info.name == "base" or info.name.startswith("_"):
                continue
            module = importlib.import_module(f"{__name__}.{info.name}")
            problem = getattr(module, "PROBLEM", None)
            if problem is not None:
                register(problem)
        for ep in entry_points(group="wenosph.problems"):
            register(ep.load())
        _DONE = True


#: the case a job service's worker runs small at its start (its WENOSPH_WARMUP): the vortex with
#: every scheme option at its default (the web form's first job), smallest, for two output
#: intervals' worth of steps; here, so that the service names no problem itself
WARMUP_CASE = {"problem": "vortex", "resolution": 10, "outputs": [0.005, 0.01]}


def problems() -> dict[str, Problem]:
    """Every registered problem by name (built-in ones in module order)."""
    _discover()
    return dict(_REGISTRY)


def names() -> list[str]:
    return list(problems())


def get(name: str) -> Problem:
    """The problem called ``name``; KeyError naming the known ones otherwise."""
    reg = problems()
    if name not in reg:
        raise KeyError(f"unknown problem {name!r}; one of {', '.join(reg)}")
    return reg[name]


__all__ = [
    "STUDY",
    "WARMUP_CASE",
    "Description",
    "FlowProblem",
    "FlowView",
    "PlotSpec",
    "Problem",
    "get",
    "names",
    "problems",
    "register",
    "unregister",
]
