"""Validated case specifications: the one seam shared by the CLI, the service and the tests.

A case is a frozen pydantic model chosen by its ``problem`` key:

* ``reconstruction`` - the paper's Section 3.1 / Fig. 2 reconstruction of sin(pi x) sin(pi y);
* ``vortex`` - the 2-D weakly compressible vortex of Section 3.2 (Figs. 3-6, Tables 1-2);
* ``study`` - a convergence sweep: a base case, one integer parameter swept over ``values``, and
  optional ``series`` of overrides (one curve each).

:func:`load_case` accepts a TOML file path or a mapping and raises :class:`CaseError`, whose
message names each offending key and its allowed range. :func:`case_schema` gives the JSON schema
of a problem (the service publishes it as the process input schema).
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, model_validator

__all__ = [
    "CaseError",
    "ReconstructionCase",
    "VortexCase",
    "StudyCase",
    "Series",
    "Case",
    "load_case",
    "case_schema",
    "case_hash",
    "PROBLEMS",
]


class CaseError(ValueError):
    """A case failed validation. ``errors`` lists (key, message) pairs; str() names them all."""

    def __init__(self, errors: list[tuple[str, str]]):
        self.errors = errors
        super().__init__("; ".join(f"{k}: {m}" for k, m in errors))


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)

    name: str = Field(
        "unnamed",
        min_length=1,
        max_length=80,
        pattern=r"^[A-Za-z0-9._-]+$",
        description="label of the run (letters, digits, '.', '_', '-')",
    )


class ReconstructionCase(_Spec):
    """Reconstruction of f = sin(pi x) sin(pi y) on the periodic square [-1, 1]^2 (paper 3.1).

    Particles sit on an n x n lattice (spacing dx = 2 / n), optionally perturbed by a seeded
    uniform displacement of at most ``perturbation * dx`` per coordinate. Each particle fits a
    degree-2 polynomial from its neighbours within 4 dx (kernel h = 2 dx) and evaluates it at its
    lattice node shifted by (0.1, 0.1) dx.
    """

    problem: Literal["reconstruction"]
    n: int = Field(ge=8, le=2000, description="particles per side of the periodic square")
    fit: Literal["csph", "mls"] = Field("csph", description="corrected SPH or moving least squares")
    csph_form: Literal["reduced", "full"] = Field(
        "reduced", description="corrected SPH system: 5x5 (constant fixed) or 6x6"
    )
    mls_weight: Literal["kernel", "uniform"] = Field(
        "kernel", description="MLS weight: w = W(r, h) or w = 1"
    )
    layout: Literal["lattice", "perturbed"] = "lattice"
    perturbation: float = Field(
        0.1, ge=0.0, lt=0.5, description="maximum displacement per coordinate, in units of dx"
    )
    seed: int = Field(0, ge=0, le=2**32 - 1, description="seed of the perturbation")
    shift: float = Field(
        0.1, ge=-0.5, le=0.5, description="evaluation point offset from the lattice node, in dx"
    )

    @property
    def dx(self) -> float:
        return 2.0 / self.n

    def size(self) -> dict[str, int]:
        """Particle count and number of time steps (0) for budget checks."""
        return {"particles": self.n * self.n, "steps": 0}


class VortexCase(_Spec):
    """The 2-D weakly compressible vortex (paper 3.2, SPEC 2) with one scheme."""

    problem: Literal["vortex"]
    resolution: int = Field(ge=4, le=1000, description="R/dx, particles across the radius")
    scheme: Literal["sph", "rsph"] = Field(
        "rsph", description="standard SPH with artificial viscosity, or ALE Riemann SPH"
    )
    reconstruction: Literal["constant", "muscl", "weno"] = Field(
        "weno", description="RSPH reconstruction of the Riemann states"
    )
    limiter: Literal["minmod", "vanleer"] = Field("minmod", description="MUSCL slope limiter")
    fit: Literal["csph", "mls"] = Field("csph", description="WENO polynomial coefficients")
    csph_form: Literal["reduced", "full"] = Field(
        "reduced",
        description="corrected SPH system; 'full' is unreliable inside WENO (docs/design.md)",
    )
    mls_weight: Literal["kernel", "uniform"] = "kernel"
    transport: Literal["lagrangian", "eulerian", "shifting"] = Field(
        "lagrangian",
        description="transport velocity (RSPH): v0 = v, v0 = 0, or v0 = v - A h |v| grad C "
        "(ALE shifting, beyond the paper: SPEC 5)",
    )
    shift_coefficient: float = Field(
        2.0, ge=0.0, le=1000.0, description="A of the shifting velocity -A h |v| grad C"
    )
    alpha: float = Field(0.05, ge=0.0, le=10.0, description="artificial viscosity (SPH)")
    tensile: bool = Field(True, description="Monaghan's tensile correction (SPH)")
    cfl: float = Field(0.2, gt=0.0, le=1.0, description="CFL number")
    outputs: tuple[float, ...] = Field(
        (0.37,),
        min_length=1,
        max_length=50,
        description="output times t_hat = t u_theta(r0) / r0, increasing, each in [0, 100]",
    )
    riemann_speed: Literal["c0", "max"] = Field(
        "c0", description="Rusanov speed: c0, or max over L, R of |(v - v0) . n| + c0"
    )
    sigma: Literal["scaled", "unscaled"] = Field(
        "scaled", description="WENO smoothness indicator in the common scaled basis or in x"
    )
    weno_lambda: float = Field(1e5, gt=0.0, le=1e12, description="central stencil weight")
    weno_eps: float = Field(1e-14, gt=0.0, le=1.0, description="epsilon of eq. (14)")
    weno_power: float = Field(4.0, gt=0.0, le=16.0, description="power of eq. (14)")
    c0: float = Field(1.0, gt=0.0, le=1e3, description="speed of sound, m/s")
    rho0: float = Field(1.0, gt=0.0, le=1e4, description="reference density, kg/m^2")
    rho_max: float = Field(1.01, gt=0.0, le=1e4, description="asymptotic density rhoM, kg/m^2")
    r0: float = Field(0.1, gt=0.0, le=1e3, description="radius of maximum velocity, m")
    radius: float = Field(0.7, gt=0.0, le=1e4, description="domain radius R, m")
    dummy_layers: int = Field(8, ge=8, le=32, description="rings of dummies, in dx (>= 4h)")

    @model_validator(mode="after")
    def _check(self) -> VortexCase:
        errs = []
        for k, t in enumerate(self.outputs):
            if not (math.isfinite(t) and 0.0 <= t <= 100.0):
                errs.append((f"outputs[{k}]", f"must be in [0, 100], got {t}"))
            elif k and t <= self.outputs[k - 1]:
                errs.append((f"outputs[{k}]", "output times must be strictly increasing"))
        if self.rho_max <= self.rho0:
            errs.append(("rho_max", f"must be greater than rho0 = {self.rho0}"))
        if self.radius <= self.r0:
            errs.append(("radius", f"must be greater than r0 = {self.r0}"))
        if errs:
            raise CaseError(errs)
        return self

    @property
    def dx(self) -> float:
        return self.radius / self.resolution

    def size(self) -> dict[str, int]:
        """Particles (fluid and dummies), fluid particles, and the expected number of steps."""
        from .problems.vortex import count_lattice, time_scale

        n = self.resolution
        h = 2.0 * self.dx
        t_end = self.outputs[-1] * time_scale(self)
        dt = self.cfl * h / self.c0  # the vortex's CFL step in practice (SPEC 6)
        return {
            "particles": count_lattice(n + self.dummy_layers),
            "fluid": count_lattice(n),
            "steps": int(math.ceil(t_end / dt)),
        }


class Series(BaseModel):
    """One curve of a study: a label and the keys it overrides in the base case."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    label: str = Field(min_length=1, max_length=80)
    overrides: dict[str, Any] = Field(default_factory=dict)


class StudyCase(_Spec):
    """A convergence study: ``base`` run at each of ``values`` of its resolution parameter.

    ``parameter`` is ``n`` for reconstruction studies and ``resolution`` for vortex studies.
    Each series overrides keys of the base (one curve of the plot). Every run is an independent
    case, validated when the study is loaded.
    """

    problem: Literal["study"]
    base: dict[str, Any] = Field(
        description="a reconstruction or vortex case (without the swept key)"
    )
    values: tuple[int, ...] = Field(min_length=2, max_length=20, description="swept resolutions")
    series: tuple[Series, ...] = Field((), max_length=12)
    norm: Literal["rms", "integral"] = Field("rms", description="error norm of the table's orders")

    @model_validator(mode="after")
    def _check(self) -> StudyCase:
        errs: list[tuple[str, str]] = []
        problem = self.base.get("problem")
        if problem not in ("reconstruction", "vortex"):
            errs.append(("base.problem", "must be 'reconstruction' or 'vortex'"))
            raise CaseError(errs)
        if sorted(set(self.values)) != list(self.values):
            errs.append(("values", "must be strictly increasing"))
        labels = [s.label for s in self.series]
        if len(set(labels)) != len(labels):
            errs.append(("series", "labels must be unique"))
        if errs:
            raise CaseError(errs)
        for k, run in enumerate(self.runs_unchecked()):
            try:
                _validate(run)
            except CaseError as e:
                where = f"series[{k // len(self.values)}]" if self.series else "base"
                raise CaseError([(f"{where}.{key}", msg) for key, msg in e.errors]) from None
        return self

    @property
    def parameter(self) -> str:
        return "n" if self.base["problem"] == "reconstruction" else "resolution"

    def labels(self) -> list[str]:
        return [s.label for s in self.series] or [self.base.get("name", self.name)]

    def runs_unchecked(self) -> list[dict[str, Any]]:
        out = []
        for s in self.series or (Series(label=self.base.get("name", self.name)),):
            for v in self.values:
                spec = dict(self.base)
                spec.update(s.overrides)
                spec[self.parameter] = v
                spec["name"] = _safe_name(f"{self.name}-{s.label}-{v}")
                out.append(spec)
        return out

    def expand(self) -> list[tuple[str, int, ReconstructionCase | VortexCase]]:
        """The study's runs as (series label, swept value, case), series-major."""
        runs = [_validate(r) for r in self.runs_unchecked()]
        labels = self.labels()
        nv = len(self.values)
        return [(labels[k // nv], self.values[k % nv], c) for k, c in enumerate(runs)]

    def size(self) -> dict[str, int]:
        sizes = [c.size() for _, _, c in self.expand()]
        return {
            "particles": max(s["particles"] for s in sizes),
            "steps": sum(s["steps"] for s in sizes),
            "runs": len(sizes),
        }


def _safe_name(s: str) -> str:
    """A file-name-safe label: runs of other characters become one '-'."""
    out = "".join(ch if ch.isalnum() or ch in "._-" else "-" for ch in s)
    while "--" in out:
        out = out.replace("--", "-")
    return out.strip("-")[:80] or "unnamed"


Case = Annotated[ReconstructionCase | VortexCase | StudyCase, Field(discriminator="problem")]
_ADAPTER: TypeAdapter = TypeAdapter(Case)
PROBLEMS: dict[str, type[_Spec]] = {
    "reconstruction": ReconstructionCase,
    "vortex": VortexCase,
    "study": StudyCase,
}


def _allowed(model: type[BaseModel], key: str) -> str:
    """A short description of a field's allowed values, from its JSON schema."""
    prop = model.model_json_schema().get("properties", {}).get(key)
    if prop is None:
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


def _validate(data: Mapping[str, Any]):
    if not isinstance(data, Mapping):
        raise CaseError([("(case)", "a case must be a mapping of keys to values")])
    problem = data.get("problem")
    if problem is None:
        raise CaseError([("problem", "missing; one of 'reconstruction', 'vortex', 'study'")])
    if problem not in PROBLEMS:
        raise CaseError(
            [
                (
                    "problem",
                    f"unknown problem {problem!r}; one of 'reconstruction', 'vortex', 'study'",
                )
            ]
        )
    model = PROBLEMS[problem]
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
            allowed = _allowed(model, loc[0]) if loc else ""
            if allowed and err["type"] not in ("extra_forbidden",):
                msg = f"{msg} (allowed: {allowed})"
            errs.append((key, msg))
        raise CaseError(errs) from None


def load_case(
    source: str | Path | Mapping[str, Any],
) -> ReconstructionCase | VortexCase | StudyCase:
    """Load and validate a case from a TOML file path or a mapping.

    Raises :class:`CaseError` naming every offending key, :class:`FileNotFoundError` for a
    missing file.
    """
    if isinstance(source, Mapping):
        return _validate(source)
    path = Path(source)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise CaseError([("(file)", f"{path}: not valid TOML: {e}")]) from None
    data.setdefault("name", _safe_name(path.stem))
    return _validate(data)


def case_schema(problem: str) -> dict[str, Any]:
    """JSON schema of one problem's case (the service's process input schema)."""
    if problem not in PROBLEMS:
        raise KeyError(problem)
    return PROBLEMS[problem].model_json_schema()


def case_hash(case: ReconstructionCase | VortexCase | StudyCase) -> str:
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
