"""Validated case specifications: the base models every problem's case builds on.

A case is a frozen pydantic model with a ``problem`` key naming its problem
(:mod:`engine.problems`). Flow problems' cases are :class:`FlowCase` s: their own keys plus the
scheme options (:class:`~engine.schemes.options.SchemeOptions`, one definition for all) and the
output times. :func:`validate` turns pydantic's errors into a :class:`CaseError` whose message
names each offending key and its allowed range.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from collections.abc import Mapping
from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .errors import CaseError
from .form import ui
from .numerics.kernel import smoothing_length
from .numerics.neighbours import _CELL_MARGIN as PERIOD_MARGIN
from .schemes.options import SchemeOptions


class Spec(BaseModel):
    """Base of every case: frozen, no unknown keys, defaults validated."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)

    name: str = Field(
        "unnamed",
        min_length=1,
        max_length=80,
        pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$",
        description="label of the run: letters, digits, '.', '_', '-', starting with a letter or "
        "a digit (it names files and folders: never hidden, never '.' or '..')",
        title="Name",
        json_schema_extra=ui("outputs"),
    )


class ProblemCase(Spec):
    """Base of one problem's case: subclasses add ``problem: Literal[...]`` and their keys.

    Every problem case has a particle spacing ``dx`` (a property) and ``size()``.
    """

    #: the problem whose case this model is, set when the problem is created
    #: (:class:`engine.problems.base.Problem`): a case asks its problem directly, so that this
    #: module, below the problems, never imports them
    PROBLEM: ClassVar[Any] = None

    @property
    def dx(self) -> float:
        raise NotImplementedError

    def problem_object(self) -> Any:
        """The problem this case belongs to (LookupError if its model has none)."""
        problem = type(self).PROBLEM
        if problem is None:
            raise LookupError(f"{type(self).__name__} is the case of no problem")
        return problem

    def size(self) -> dict[str, int]:
        """Particles and time steps of the run, for budgets (see :mod:`engine.problems`)."""
        return self.problem_object().size(self)

    def cost_factor(self) -> float:
        """One particle-step's cost in standard-SPH particle-steps (:mod:`engine.cost`)."""
        return float(self.problem_object().cost_factor(self))


class FlowCase(ProblemCase, SchemeOptions):
    """A time-dependent problem's case: its keys, the scheme options and the output times.

    Output times are in the problem's own time unit (its ``time_scale``), strictly increasing,
    in [0, ``max_output``] (a class attribute a problem may lower).
    """

    #: largest output time a problem allows (in its own unit)
    max_output: ClassVar[float] = 100.0

    outputs: tuple[float, ...] = Field(
        (0.37,),
        min_length=1,
        max_length=50,
        description="output times in the problem's own time unit t_hat, strictly increasing",
        title="Output times",
        json_schema_extra=ui("outputs", unit="t_hat"),
    )

    @model_validator(mode="after")
    def _check_outputs(self) -> FlowCase:
        errs = self.option_errors() + list(self.case_errors()) + self.periodic_errors()
        if errs:
            raise CaseError(errs)  # the output limit may depend on the keys found wrong
        hi = self.output_limit()
        for k, t in enumerate(self.outputs):
            if not (math.isfinite(t) and 0.0 <= t <= hi):
                errs.append((f"outputs[{k}]", f"must be in [0, {hi:g}], got {t}"))
            elif k and t <= self.outputs[k - 1]:
                errs.append((f"outputs[{k}]", "output times must be strictly increasing"))
        if errs:
            raise CaseError(errs)
        return self

    def output_limit(self) -> float:
        """The largest allowed output time of this case (a problem may make it depend on keys)."""
        return self.max_output

    def case_errors(self) -> list[tuple[str, str]]:
        """A problem's checks across keys, as (key, message) pairs (none by default)."""
        return []

    @property
    def h(self) -> float:
        """The smoothing length the problem's ``build`` gives
        (:func:`engine.numerics.kernel.smoothing_length`)."""
        return smoothing_length(self.dx)

    def periodic_lengths(self) -> tuple[float, float]:
        """The periods (Lx, Lz) of the problem's box, 0 in an open direction: the box of the
        problem's ``describe(case)`` (what the writers record), if the model has a problem."""
        problem = type(self).PROBLEM
        return problem.describe(self).box.lengths if problem is not None else (0.0, 0.0)

    def periodic_errors(self) -> list[tuple[str, str]]:
        """The neighbour search radius must not exceed half a period (engine.numerics.neighbours
        refuses it): a case too coarse for its periodic box is rejected here, not at run time."""
        radius = self.search_radius(self.h)
        key = "resolution" if "resolution" in type(self).model_fields else "(case)"
        skin = getattr(self, "verlet_skin", 0.0) if getattr(self, "moving", False) else 0.0
        hint = f" or lower verlet_skin ({skin:g} h)" if skin > 0.0 else ""
        for axis, L in zip("xz", self.periodic_lengths(), strict=True):
            if L > 0.0 and radius * PERIOD_MARGIN > 0.5 * L:
                return [
                    (
                        key,
                        f"too coarse for the periodic box: the neighbour search radius "
                        f"{radius / self.dx:g} dx = {radius:g} exceeds half the period in {axis} "
                        f"({0.5 * L:g}); refine the resolution{hint}",
                    )
                ]
        return []


#: the largest step count an estimate reports (more is "at least this many")
MAX_STEPS_ESTIMATE = 10**15


def step_estimate(t_end: float, dt: float) -> int:
    """ceil(t_end / dt) for a budget, finite whatever the inputs: capped at MAX_STEPS_ESTIMATE
    (a zero, subnormal or non-finite dt counts as the cap, never as an error)."""
    try:
        steps = t_end / dt
    except ZeroDivisionError:
        return MAX_STEPS_ESTIMATE if t_end > 0 else 0
    if not math.isfinite(steps) or steps >= MAX_STEPS_ESTIMATE:
        return MAX_STEPS_ESTIMATE
    return max(0, math.ceil(steps))


@functools.cache
def _properties(model: type[BaseModel]) -> dict[str, Any]:
    """The JSON schema's properties of a case model, built once per model: an error message
    reads it for each error, and a request may carry thousands of errors."""
    return model.model_json_schema().get("properties", {})


def _property(model: type[BaseModel], key: str) -> dict[str, Any]:
    return _properties(model).get(key) or {}


def allowed(model: type[BaseModel], key: str) -> str:
    """A short description of a field's allowed values, from its JSON schema."""
    prop = _property(model, key)
    if not prop:
        return ""
    if "enum" in prop:
        return "one of " + ", ".join(repr(v) for v in prop["enum"])
    if "const" in prop:
        return repr(prop["const"])
    lo = prop.get("minimum", prop.get("exclusiveMinimum"))
    hi = prop.get("maximum", prop.get("exclusiveMaximum"))
    if lo is None and hi is None:
        return prop.get("type", "")
    left = "(" if "exclusiveMinimum" in prop else "["
    right = ")" if "exclusiveMaximum" in prop else "]"
    kind = prop.get("type", "number")
    lo_s = "-inf" if lo is None else lo
    hi_s = "inf" if hi is None else hi
    return f"{kind} in {left}{lo_s}, {hi_s}{right}"


def validate(model: type[BaseModel], data: Mapping[str, Any]) -> Any:
    """``model.model_validate(data)`` with errors as a :class:`CaseError` naming the keys."""
    try:
        return model.model_validate(dict(data))
    except CaseError:
        raise
    except ValidationError as e:
        errs = []
        for err in e.errors():
            loc = [str(p) for p in err["loc"]]
            key = ".".join(loc) or "(case)"
            msg = err["msg"]
            if err["type"] == "missing":
                msg = "missing required key"
            elif err["type"] == "extra_forbidden":
                msg = f"unknown key; allowed keys: {', '.join(sorted(model.model_fields))}"
            elif err["type"] == "value_error" and isinstance(
                err.get("ctx", {}).get("error"), CaseError
            ):
                for k, m in err["ctx"]["error"].errors:
                    errs.append((k, m))
                continue
            allowed_s = allowed(model, loc[0]) if loc else ""
            if allowed_s and err["type"] not in ("extra_forbidden",):
                msg = f"{msg} (allowed: {allowed_s})"
            reason = _property(model, loc[0]).get("minimumReason") if loc else None
            if reason and err["type"] in ("greater_than_equal", "greater_than"):
                msg = f"{msg}: {reason}"
            errs.append((key, msg))
        raise CaseError(errs) from None


def case_hash(case: Any) -> str:
    """SHA-256 of the validated spec and the engine version (the name is not part of it).

    Keys left at their default value are left out, so that a new option with a default does
    not change the hash of every earlier case (a changed default needs a new engine version).
    For a study, its base, series and values are hashed as given after validation.
    """
    from . import __version__

    spec = case.model_dump(mode="json", exclude_defaults=True)
    spec["problem"] = case.problem
    spec.pop("name", None)
    blob = json.dumps({"spec": spec, "engine": __version__}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()
