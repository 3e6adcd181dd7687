"""Public shapes of the API (OGC API - Processes names: jobID, processID, numberMatched ...)."""

from __future__ import annotations

import copy
from datetime import UTC, datetime
from typing import Any, Literal

from pydantic import BaseModel, Field

from .store import Job

Status = Literal["accepted", "running", "successful", "failed", "dismissed"]
RESULTS_REL = "http://www.opengis.net/def/rel/ogc/1.0/results"


class Link(BaseModel):
    href: str
    rel: str
    type: str | None = None
    title: str | None = None


class StatusInfo(BaseModel):
    """A job's status (OGC statusInfo, plus attempts, name and reuse)."""

    jobID: str
    processID: str
    type: Literal["process"] = "process"
    status: Status
    message: str = ""
    progress: int = Field(ge=0, le=100)
    created: str
    started: str | None = None
    finished: str | None = None
    updated: str
    attempts: int
    name: str
    reusedFrom: str | None = None
    links: list[Link] = []


class JobList(BaseModel):
    jobs: list[StatusInfo]
    numberMatched: int
    numberReturned: int
    links: list[Link] = []


class ProcessSummary(BaseModel):
    id: str
    title: str
    description: str
    version: str
    jobControlOptions: list[str] = ["async-execute", "dismiss"]
    outputTransmission: list[str] = ["reference"]
    links: list[Link] = []


class ProcessList(BaseModel):
    processes: list[ProcessSummary]
    links: list[Link] = []


class Process(ProcessSummary):
    """A process with its inputs (each with its JSON schema) and outputs."""

    inputs: dict[str, dict[str, Any]]
    outputs: dict[str, dict[str, Any]]
    inputSchema: dict[str, Any]


class FileInfo(BaseModel):
    name: str
    href: str
    type: str
    size: int


class Health(BaseModel):
    status: Literal["ok", "degraded"]
    reasons: list[str] = Field(
        default=[], description="why the service is degraded (empty when ok)"
    )
    version: str
    workers: int = Field(description="worker processes that reported within one lease")
    warming: int = Field(
        0,
        description="of those, the ones still running their start-up case (WENOSPH_WARMUP: "
        "compiling or loading the kernels of a default case; jobs wait for them meanwhile)",
    )
    queued: int | None = Field(description="jobs waiting for a worker (null: database failed)")
    running: int | None = Field(description="jobs running (null: the database failed)")


def iso(t: float | None) -> str | None:
    if t is None:
        return None
    return datetime.fromtimestamp(t, UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def status_info(job: Job, links: list[Link]) -> StatusInfo:
    return StatusInfo(
        jobID=job.id,
        processID=job.process,
        status=job.status,  # type: ignore[arg-type]
        message=job.message,
        progress=job.progress,
        created=iso(job.created) or "",
        started=iso(job.started),
        finished=iso(job.finished),
        updated=iso(job.updated) or "",
        attempts=job.attempts,
        name=job.name,
        reusedFrom=job.reused_from,
        links=links,
    )


def inline_refs(schema: dict[str, Any]) -> dict[str, Any]:
    """The schema with local ``$ref``s to ``$defs`` replaced by their targets (no recursion).

    Needed to place one problem's schema inside the OpenAPI document, where ``#/$defs`` would
    resolve against the wrong root.
    """
    schema = copy.deepcopy(schema)
    defs = schema.pop("$defs", {})

    def walk(node: Any) -> Any:
        if isinstance(node, dict):
            ref = node.get("$ref")
            if isinstance(ref, str) and ref.startswith("#/$defs/"):
                target = walk(copy.deepcopy(defs[ref.split("/")[-1]]))
                rest = {k: walk(v) for k, v in node.items() if k != "$ref"}
                return {**target, **rest}
            return {k: walk(v) for k, v in node.items()}
        if isinstance(node, list):
            return [walk(v) for v in node]
        return node

    return walk(schema)


#: the smallest positive normal float: the service refuses the subnormals below it
MIN_NORMAL = 2.2250738585072014e-308


def normal_numbers(schema: dict[str, Any]) -> dict[str, Any]:
    """The schema with every number's subnormal range excluded, as the service refuses it
    (:func:`service.jobs.shape_errors`): an exclusive minimum of 0 becomes the minimum
    MIN_NORMAL; a range that holds 0 says ``not`` the subnormals on either side of it."""
    schema = copy.deepcopy(schema)
    subnormal_pos = {"exclusiveMinimum": 0.0, "exclusiveMaximum": MIN_NORMAL}
    subnormal_neg = {"exclusiveMinimum": -MIN_NORMAL, "exclusiveMaximum": 0.0}

    def walk(node: Any) -> None:
        if isinstance(node, list):
            for v in node:
                walk(v)
            return
        if not isinstance(node, dict):
            return
        for v in node.values():
            walk(v)
        if node.get("type") != "number":
            return
        if node.get("exclusiveMinimum") == 0 and "minimum" not in node:
            del node["exclusiveMinimum"]
            node["minimum"] = MIN_NORMAL
            return
        lo = node.get("minimum", node.get("exclusiveMinimum"))
        if lo is not None and lo > 0:
            return
        hi = node.get("maximum", node.get("exclusiveMaximum"))
        ranges = [subnormal_pos] if hi is None or hi > 0 else []
        if lo is None or lo < 0:
            ranges.append(subnormal_neg)
        if ranges:
            node["not"] = {"anyOf": ranges} if len(ranges) > 1 else ranges[0]

    walk(schema)
    return schema
