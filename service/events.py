"""Server-sent events: live status of one job, and of every job, for pages and curl.

    GET /jobs/{jobID}/events   the job's status (the body of GET /jobs/{jobID}) at once and at
                               each change, then ``event: end`` once the job is final
    GET /jobs/events           ?status=&processID=&since=: every job whose status, progress or
                               message changes (since the epoch second ``since``, default now)

Each change is ``event: status``, ``id:`` the row's update time in milliseconds and ``data:``
one line of JSON; a comment line every 15 s keeps proxies from closing an idle stream. A client
that reconnects with ``Last-Event-ID`` (EventSource does) continues where it stopped. Polling
``GET /jobs/{jobID}`` works as before: the streams read the same job table (there is no other
channel between the worker processes and the API), every WENOSPH_PROGRESS_SECONDS.

    curl -N http://127.0.0.1:8000/jobs/$JOB/events
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, Query, Request
from fastapi.encoders import jsonable_encoder
from fastapi.responses import StreamingResponse
from sqlmodel import col, select
from starlette.concurrency import run_in_threadpool

from .auth import require_reader
from .errors import NO_SUCH_JOB, Problem, invalid
from .schemas import RESULTS_REL, Link, Status, status_info
from .store import FINAL, Job

EVENT_STREAM = "text/event-stream"
#: latest time a client may name (epoch seconds; the year 5138)
MAX_SECONDS = 1e11
KEEPALIVE_SECONDS = 15.0
#: one event of a stream (OpenAPI 3.0/3.1: the media type's schema is that of an event)
EVENT_SCHEMA = {
    "type": "object",
    "description": "one server-sent event: `status` (data: the job's status JSON, as GET "
    "/jobs/{jobID}) or `end` (data: {jobID, status}); comments keep the stream open",
    "properties": {
        "event": {"type": "string", "enum": ["status", "end"]},
        "data": {"type": "string", "contentMediaType": "application/json"},
        "id": {"type": "string", "pattern": "^[0-9]+$"},
        "retry": {"type": "integer"},
    },
    "required": ["event", "data"],
}
STREAM_DOC = {200: {"content": {EVENT_STREAM: {"schema": EVENT_SCHEMA}}}}

router = APIRouter(tags=["jobs"], dependencies=[Depends(require_reader)])


def _interval(request: Request) -> float:
    return max(0.1, min(1.0, request.app.state.service.settings.progress_seconds))


def status_json(request: Request, job: Job) -> dict[str, Any]:
    """What GET /jobs/{jobID} answers for ``job``."""
    links = [Link(href=str(request.url_for("get_job", job_id=job.id)), rel="self")]
    if job.status == "successful":
        href = str(request.url_for("get_results", job_id=job.id))
        links.append(Link(href=href, rel=RESULTS_REL, type="application/json", title="results"))
    return jsonable_encoder(status_info(job, links))


def sse(event: str, data: Any, id: str | None = None) -> str:
    head = f"id: {id}\n" if id is not None else ""
    return f"{head}event: {event}\ndata: {json.dumps(data, separators=(',', ':'))}\n\n"


def _event_id(job: Job) -> str:
    return str(int(job.updated * 1000))


def _stream(gen: AsyncIterator[str]) -> StreamingResponse:
    return StreamingResponse(
        gen,
        media_type=EVENT_STREAM,
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )


@router.get("/jobs/events", responses=STREAM_DOC, response_class=StreamingResponse)
async def job_list_events(
    request: Request,
    status: Annotated[list[Status] | None, Query(description="only jobs of these states")] = None,
    processID: Annotated[list[str] | None, Query(description="only these processes")] = None,
    since: Annotated[
        float | None,
        Query(
            ge=0.0,
            le=MAX_SECONDS,
            description="epoch seconds: also send changes after this time",
        ),
    ] = None,
    last_event_id: Annotated[
        str | None,
        Header(
            alias="Last-Event-ID",
            max_length=20,
            description="the id of the last event received: continue after it (EventSource)",
        ),
    ] = None,
) -> StreamingResponse:
    """Every change of a job's status, progress or message, as server-sent events."""
    known = request.app.state.processes
    bad = [p for p in processID or () if p not in known]
    if bad:
        raise invalid([("processID", f"unknown process {bad[0]!r}; one of {', '.join(known)}")])
    store = request.app.state.service.store
    start = since if since else time.time()
    if last_event_id is not None and last_event_id.strip():
        given = last_event_id.strip()
        if not given.isdecimal() or not given.isascii() or int(given) > MAX_SECONDS * 1000:
            raise invalid(
                [
                    (
                        "Last-Event-ID",
                        "must be the id of an event of this stream: milliseconds since the "
                        f"epoch, an integer in [0, {int(MAX_SECONDS * 1000)}]",
                    )
                ]
            )
        start = int(given) / 1000.0

    def changed(after: float) -> list[Job]:
        q = select(Job).where(col(Job.updated) > after)
        if status:
            q = q.where(col(Job.status).in_(status))
        if processID:
            q = q.where(col(Job.process).in_(processID))
        with store.session() as s:
            return list(s.exec(q.order_by(col(Job.updated)).limit(500)).all())

    async def gen() -> AsyncIterator[str]:
        after, quiet = start, time.monotonic()
        yield "retry: 2000\n\n"
        while not await request.is_disconnected():
            for job in await run_in_threadpool(changed, after):
                after = max(after, job.updated)
                quiet = time.monotonic()
                yield sse("status", status_json(request, job), _event_id(job))
            if time.monotonic() - quiet > KEEPALIVE_SECONDS:
                quiet = time.monotonic()
                yield ": keep-alive\n\n"
            await asyncio.sleep(_interval(request))

    return _stream(gen())


@router.get("/jobs/{job_id}/events", responses=STREAM_DOC, response_class=StreamingResponse)
async def job_events(request: Request, job_id: str) -> StreamingResponse:
    """The job's status now and at each change; ``event: end`` and the stream closes once the
    job is successful, failed or dismissed."""
    svc = request.app.state.service
    store = svc.store
    if await run_in_threadpool(store.get, job_id) is None:
        raise Problem(404, "No such job", f"there is no job {job_id!r}", type=NO_SUCH_JOB)

    def current() -> Job | None:
        from .jobs import resolve

        job = store.get(job_id)
        return resolve(svc, job) if job is not None else None  # an attached job as its source

    async def gen() -> AsyncIterator[str]:
        seen: tuple | None = None
        quiet = time.monotonic()
        yield "retry: 2000\n\n"
        while not await request.is_disconnected():
            job = await run_in_threadpool(current)
            if job is None:
                yield sse("end", {"jobID": job_id, "status": "gone"})
                return
            key = (job.status, job.progress, job.message, job.updated)
            if key != seen:
                seen, quiet = key, time.monotonic()
                yield sse("status", status_json(request, job), _event_id(job))
            if job.status in FINAL:
                yield sse("end", {"jobID": job.id, "status": job.status})
                return
            if time.monotonic() - quiet > KEEPALIVE_SECONDS:
                quiet = time.monotonic()
                yield ": keep-alive\n\n"
            await asyncio.sleep(_interval(request))

    return _stream(gen())
