"""The HTTP API: a subset of OGC API - Processes over the job table, and ``wenosph serve``.

Routes (all but ``/health`` need ``Authorization: Bearer <WENOSPH_TOKEN>`` when a token is set):

    GET    /                               landing page (links)
    GET    /health                         liveness, workers seen, queue length
    GET    /conformance                    OGC conformance classes
    GET    /processes                      every registered problem, and study
    GET    /processes/{id}                 a process and its input schema (from the engine)
    POST   /processes/{id}/execution       {"inputs": {...}} -> 201, Location: /jobs/{jobID}
    GET    /jobs                           ?status=&processID=&limit=&offset=, numberMatched
    GET    /jobs/{jobID}                   status, progress 0-100, message, timestamps
    GET    /jobs/{jobID}/results           norms, table, timings, versions and file links
    GET    /jobs/{jobID}/files             the job's files
    GET    /jobs/{jobID}/files/{name}      one file (JSON, CSV, PNG, HDF5)
    DELETE /jobs/{jobID}                   dismiss: stop, and remove files
    GET    /docs, /redoc, /openapi.json    interactive documentation (offline: service.docs)
    GET    /jobs/events, /jobs/{id}/events server-sent events (service.events)
    GET    /ui/...                         the web pages (service.web)

Routes are thin: validation and budgets live in :mod:`service.jobs`, rows in
:mod:`service.store`, files in :mod:`wenosph.output.files`. Jobs run in separate worker processes
(:mod:`service.worker`), never inside the API process.
"""

from __future__ import annotations

import json
import logging
import os
import secrets
import signal
import subprocess
import sys
import threading
import time
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Depends, FastAPI, Query, Request
from fastapi.encoders import jsonable_encoder
from fastapi.responses import FileResponse, JSONResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.concurrency import run_in_threadpool

import engine
from engine import case_schema, process_names
from engine import problems as registry
from engine.case import model_of
from wenosph.output import files

from . import jobs
from .errors import (
    NO_SUCH_JOB,
    NO_SUCH_PROCESS,
    RESULT_NOT_READY,
    UNAUTHORIZED,
    Problem,
    install,
    invalid,
)
from .guard import Guard, read_limited, require_json
from .schemas import (
    RESULTS_REL,
    FileInfo,
    Health,
    JobList,
    Link,
    Process,
    ProcessList,
    ProcessSummary,
    Status,
    StatusInfo,
    inline_refs,
    normal_numbers,
    status_info,
)
from .settings import Settings, get_settings
from .store import DatabaseDamaged, Store, new_worker_id

log = logging.getLogger("wenosph.api")

#: largest offset of GET /jobs (SQLite's integers are 64-bit; no table is near this)
MAX_OFFSET = 1_000_000_000
STUDY_TITLE = "Convergence study: a case of any problem over several resolutions"
JSON = "application/json"


def title(process: str) -> str:
    return STUDY_TITLE if process == registry.STUDY else registry.get(process).title


# ---- dependencies -------------------------------------------------------------------------


def get_service(request: Request) -> jobs.Service:
    return request.app.state.service


ServiceDep = Annotated[jobs.Service, Depends(get_service)]
_bearer = HTTPBearer(auto_error=False, description="WENOSPH_TOKEN, when the service has one")


def require_token(
    svc: ServiceDep,
    creds: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    token = svc.settings.token
    if token is None:
        return
    given = creds.credentials.encode() if creds else b""
    if not secrets.compare_digest(given, token.get_secret_value().encode()):
        raise Problem(
            401,
            "Unauthorized",
            "this service needs the header 'Authorization: Bearer <token>'",
            type=UNAUTHORIZED,
            headers={"WWW-Authenticate": "Bearer"},
        )


def swept(svc: ServiceDep) -> None:
    svc.maybe_sweep()


def known_job(svc: ServiceDep, job_id: str) -> Any:
    job = svc.store.get(job_id)
    if job is None:
        raise Problem(404, "No such job", f"there is no job {job_id!r}", type=NO_SUCH_JOB)
    return jobs.resolve(svc, job)


JobDep = Annotated[Any, Depends(known_job)]

# ---- helpers --------------------------------------------------------------------------------


def _links(request: Request, job: Any) -> list[Link]:
    href = str(request.url_for("get_job", job_id=job.id))
    out = [Link(href=href, rel="self", type=JSON, title="job status")]
    if job.status == "successful":
        href = str(request.url_for("get_results", job_id=job.id))
        out.append(Link(href=href, rel=RESULTS_REL, type=JSON, title="results"))
    return out


def _info(request: Request, job: Any) -> StatusInfo:
    return status_info(job, _links(request, job))


def _require_results(
    svc: jobs.Service, job: Any, digest: tuple[str, ...] = (), need: str = "result.json"
) -> Path:
    """The job's result folder, or 404 naming the job's status.

    Its files are checked against the record of the finish first (sizes; SHA-256 of
    result.json and of the names in ``digest``): a damaged file is never served, and is
    restored or recomputed (:func:`service.jobs.check_files`); ``need`` is the file the route
    cannot answer without (result.json for the results; none for a listing).
    """
    folder = svc.job_dir(job.id)
    if job.status == "successful":
        job = jobs.check_files(svc, job, digest)
    damaged = job.damaged_files() if job.status == "successful" else {}
    if job.status == "successful" and need in damaged:
        raise Problem(
            404,
            "No results",
            f"job {job.id}: {job.message}",
            type=RESULT_NOT_READY,
            jobStatus=job.status,
            progress=job.progress,
            damaged=damaged,
        )
    if job.status != "successful" or not (folder / "result.json").is_file():
        state = job.status if job.status != "successful" else "successful but its files are gone"
        detail = f"job {job.id} is {state}"
        if job.status in ("accepted", "running"):
            detail += f" ({job.progress} %: {job.message})" if job.message else ""
        elif job.message:
            detail += f": {job.message}"
        raise Problem(
            404,
            "Results not ready" if job.status in ("accepted", "running") else "No results",
            detail,
            type=RESULT_NOT_READY,
            jobStatus=job.status,
            progress=job.progress,
        )
    return folder


def _job_files(job: Any, folder: Path) -> list[Path]:
    """The job's result files: those recorded at its finish and not damaged (else, for a job
    of an earlier version, those in its folder)."""
    recorded = job.files_manifest()
    if recorded is None:
        return files.list_files(folder)
    damaged = job.damaged_files()
    return [folder / name for name in sorted(recorded) if name not in damaged]


def _file_infos(request: Request, job: Any, folder: Path) -> list[FileInfo]:
    return [
        FileInfo(
            name=p.name,
            href=str(request.url_for("get_file", job_id=job.id, name=p.name)),
            type=files.MEDIA_TYPES.get(p.suffix, "application/octet-stream"),
            size=p.stat().st_size,
        )
        for p in _job_files(job, folder)
    ]


def _process(request: Request, problem: str) -> ProcessSummary:
    return ProcessSummary(
        id=problem,
        title=title(problem),
        description=(model_of(problem).__doc__ or "").strip(),
        version=engine.__version__,
        links=[
            Link(
                href=str(request.url_for("execute_" + problem)),
                rel="http://www.opengis.net/def/rel/ogc/1.0/execute",
                type=JSON,
                title="execute (POST)",
            )
        ],
    )


def execute_schema(problem: str) -> dict[str, Any]:
    """JSON schema of the execute request of one process (inputs from the engine's model)."""
    inputs = normal_numbers(inline_refs(case_schema(problem)))
    inputs["properties"] = {**inputs["properties"]}
    inputs["properties"]["problem"] = {**inputs["properties"]["problem"], "default": problem}
    inputs["required"] = [r for r in inputs.get("required", []) if r != "problem"]
    return {
        "type": "object",
        "title": f"Execute {problem}",
        "properties": {
            "inputs": inputs,
            "response": {"type": "string", "enum": ["document"], "default": "document"},
            "outputs": {"type": "object", "description": "ignored: every output is written"},
            "subscriber": {"type": "object", "description": "ignored: no callbacks are made"},
        },
        "required": ["inputs"],
        "additionalProperties": False,
    }


# ---- routes ---------------------------------------------------------------------------------

public = APIRouter()
api = APIRouter()


def processes(request: Request) -> list[str]:
    """This application's processes: the registry's problems when it was created, and study."""
    return request.app.state.processes


@public.get(
    "/health",
    response_model=Health,
    tags=["service"],
    responses={503: {"model": Health, "description": "degraded: the reasons are listed"}},
)
def health(svc: ServiceDep) -> JSONResponse:
    """Whether the service can do its work; no token needed. ``degraded`` (503) with the reasons
    when the job database fails its check, when no worker has reported within one lease
    (WENOSPH_LEASE_SECONDS), or when the data directory is not writable; ``workers`` counts the
    worker processes seen within one lease."""
    h = jobs.health(svc)
    return JSONResponse(jsonable_encoder(h), status_code=200 if h.status == "ok" else 503)


@api.get("/", tags=["service"])
def landing(request: Request) -> dict[str, Any]:
    """Landing page: what this service is and where to go."""

    def link(name: str, rel: str, title: str, type: str = JSON) -> dict[str, str]:
        return {"href": str(request.url_for(name)), "rel": rel, "type": type, "title": title}

    return {
        "title": "wenosph job service",
        "description": "ALE Riemann SPH with WENO reconstruction (Antona et al., Water 2021): "
        "submit a case, poll its job, fetch error tables, HDF5 and plots.",
        "links": [
            link("landing", "self", "this document"),
            link("openapi", "service-desc", "OpenAPI document"),
            link("docs", "service-doc", "interactive documentation", "text/html"),
            link("conformance", "http://www.opengis.net/def/rel/ogc/1.0/conformance", "conform"),
            link("list_processes", "http://www.opengis.net/def/rel/ogc/1.0/processes", "processes"),
            link("list_jobs", "http://www.opengis.net/def/rel/ogc/1.0/job-list", "jobs"),
        ],
    }


@api.get("/conformance", tags=["service"])
def conformance() -> dict[str, list[str]]:
    base = "http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/"
    return {"conformsTo": [base + c for c in ("core", "json", "job-list", "dismiss")]}


@api.get("/processes", response_model=ProcessList, tags=["processes"])
def list_processes(request: Request) -> ProcessList:
    return ProcessList(processes=[_process(request, p) for p in processes(request)])


@api.get("/processes/{process_id}", response_model=Process, tags=["processes"])
def get_process(request: Request, process_id: str) -> Process:
    """A process with each input's schema, taken from the engine's own validation."""
    if process_id not in processes(request):
        raise Problem(
            404,
            "No such process",
            f"unknown process {process_id!r}; one of {', '.join(processes(request))}",
            type=NO_SUCH_PROCESS,
        )
    schema = normal_numbers(inline_refs(case_schema(process_id)))
    required = set(schema.get("required", []))
    inputs = {
        key: {
            "title": prop.get("title", key),
            "description": prop.get("description", ""),
            "schema": prop,
            "minOccurs": 1 if key in required and key != "problem" else 0,
            "maxOccurs": 1,
        }
        for key, prop in schema["properties"].items()
    }
    outputs = {
        "result": {"title": "norms, table, timings, versions", "schema": {"type": "object"}},
        "table": {"title": "error table (CSV, JSON)", "schema": {"type": "string"}},
        "plots": {"title": "PNG figures", "schema": {"type": "string", "format": "binary"}},
        "hdf5": {"title": "one H5MD file per run", "schema": {"type": "string"}},
    }
    return Process(
        **_process(request, process_id).model_dump(),
        inputs=inputs,
        outputs=outputs,
        inputSchema=execute_schema(process_id),
    )


def client_of(request: Request) -> str:
    """The client a rate limit counts: its address (a proxy in front shows as one client)."""
    return request.client.host if request.client else ""


def _execute_route(problem: str):
    def execute(request: Request, svc: ServiceDep, body: bytes) -> JSONResponse:
        job = jobs.submit(svc, problem, body, client_of(request))
        info = _info(request, job)
        return JSONResponse(
            jsonable_encoder(info),
            status_code=201,
            headers={"Location": str(request.url_for("get_job", job_id=job.id))},
        )

    async def route(request: Request, svc: ServiceDep) -> JSONResponse:
        require_json(request)  # 415: a browser sends no JSON to another site without asking
        body = await read_limited(request, jobs.MAX_BODY)
        # validation, the budget and the insert are blocking work: keep them off the event loop
        return await run_in_threadpool(execute, request, svc, body)

    route.__name__ = f"execute_{problem}"
    route.__doc__ = (
        f'Submit a {problem} job. Body: `{{"inputs": {{...}}}}` with the case keys of the '
        "schema below (`problem` may be omitted). Answers 201 with `Location: /jobs/{jobID}` and "
        "the job's status; 422 naming the field for a bad case or one over the size budget; 503 "
        "when the queue is full."
    )
    return route


def execute_router(names: list[str]) -> APIRouter:
    """One execute route per process (each with its own request schema in the OpenAPI)."""
    router = APIRouter()
    for name in names:
        router.add_api_route(
            f"/processes/{name}/execution",
            _execute_route(name),
            methods=["POST"],
            name=f"execute_{name}",
            status_code=201,
            response_model=StatusInfo,
            tags=["processes"],
            openapi_extra={
                "requestBody": {
                    "required": True,
                    "content": {JSON: {"schema": execute_schema(name)}},
                }
            },
        )
    return router


@api.post("/processes/{process_id}/execution", tags=["processes"], include_in_schema=False)
def execute_unknown(request: Request, process_id: str) -> None:
    raise Problem(
        404,
        "No such process",
        f"unknown process {process_id!r}; one of {', '.join(processes(request))}",
        type=NO_SUCH_PROCESS,
    )


@api.get("/jobs", response_model=JobList, tags=["jobs"], dependencies=[Depends(swept)])
def list_jobs(
    request: Request,
    svc: ServiceDep,
    status: Annotated[list[Status] | None, Query(description="filter by status")] = None,
    processID: Annotated[
        list[str] | None,
        Query(description="filter by process (a process id of GET /processes)"),
    ] = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET)] = 0,
) -> JobList:
    """Jobs, newest first; ``numberMatched`` counts every job matching the filters."""
    known = processes(request)
    bad = [p for p in processID or () if p not in known]
    if bad:
        raise invalid([("processID", f"unknown process {bad[0]!r}; one of {', '.join(known)}")])
    rows, total = svc.store.jobs(status or (), processID or (), limit, offset)
    links = [Link(href=str(request.url), rel="self", type=JSON, title="this page")]
    if offset + len(rows) < total:
        nxt = request.url.include_query_params(offset=offset + limit)
        links.append(Link(href=str(nxt), rel="next", type=JSON, title="next page"))
    if offset > 0:
        prev = request.url.include_query_params(offset=max(0, offset - limit))
        links.append(Link(href=str(prev), rel="prev", type=JSON, title="previous page"))
    return JobList(
        jobs=[_info(request, jobs.resolve(svc, j)) for j in rows],
        numberMatched=total,
        numberReturned=len(rows),
        links=links,
    )


@api.get("/jobs/{job_id}", response_model=StatusInfo, tags=["jobs"], dependencies=[Depends(swept)])
def get_job(request: Request, job: JobDep) -> StatusInfo:
    return _info(request, job)


@api.delete("/jobs/{job_id}", response_model=StatusInfo, tags=["jobs"])
def dismiss_job(request: Request, svc: ServiceDep, job: JobDep) -> StatusInfo:
    """Dismiss: a queued job never starts, a running one stops within a few steps (its partial
    files are removed), a finished one's files are removed. The job's record stays."""
    return _info(request, jobs.dismiss(svc, job.id))


@api.get("/jobs/{job_id}/results", tags=["jobs"])
def get_results(request: Request, svc: ServiceDep, job: JobDep) -> dict[str, Any]:
    """Error norms (``summary``), the table, timings, versions, outputs and links to the files.

    404 with the job's status (``jobStatus``) while the job is not successful."""
    folder = _require_results(svc, job)
    data = json.loads((folder / "result.json").read_text())
    job = svc.store.get(job.id) or job  # as the check left it
    infos = _file_infos(request, job, folder)
    if job.damaged_files():
        data["damaged"] = job.damaged_files()
    data["jobID"] = job.id
    data["files"] = [i.model_dump() for i in infos]
    data["links"] = [
        Link(href=i.href, rel="enclosure", type=i.type, title=i.name).model_dump() for i in infos
    ]
    return data


@api.get("/jobs/{job_id}/files", response_model=list[FileInfo], tags=["jobs"])
def list_job_files(request: Request, svc: ServiceDep, job: JobDep) -> list[FileInfo]:
    """The job's files that are whole (a damaged one is left out until it is restored)."""
    folder = _require_results(svc, job, need="")
    return _file_infos(request, svc.store.get(job.id) or job, folder)


@api.get("/jobs/{job_id}/files/{name}", tags=["jobs"], response_class=FileResponse)
def get_file(svc: ServiceDep, job: JobDep, name: str) -> FileResponse:
    """One of the job's own files (names as listed by ``/jobs/{jobID}/files``)."""
    folder = _require_results(svc, job, need=name)
    match = [p for p in _job_files(job, folder) if p.name == name]
    if match:
        # the file itself whole (SHA-256 once, then while it stays untouched)
        folder = _require_results(svc, job, (name,), need=name)
    if not match:
        raise Problem(404, "No such file", f"job {job.id} has no file {name!r}", type=NO_SUCH_JOB)
    p = match[0]
    return FileResponse(
        p, media_type=files.MEDIA_TYPES.get(p.suffix, "application/octet-stream"), filename=name
    )


# ---- the application ------------------------------------------------------------------------


def create_app(settings: Settings | None = None) -> FastAPI:
    """The API on one data directory (settings from the environment unless given)."""
    settings = settings or get_settings()
    service = jobs.Service(settings)
    names = process_names()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        yield
        service.store.close()

    app = FastAPI(
        title="wenosph job service",
        version=engine.__version__,
        description=(
            "A subset of OGC API - Processes for the wenosph engine: submit a case of any of its "
            f"problems ({', '.join(names)}), poll the job, fetch error tables (CSV, JSON), "
            "HDF5 (H5MD) "
            "and PNG plots. Errors are problem details naming the field."
        ),
        docs_url=None,
        redoc_url=None,
        openapi_url=None,
        lifespan=lifespan,
    )
    app.state.service = service
    app.state.processes = names
    install(app)
    app.include_router(public)
    # the execute routes first: the catch-all POST /processes/{id}/execution answers the rest
    app.include_router(execute_router(names), dependencies=[Depends(require_token)])
    app.include_router(api, dependencies=[Depends(require_token)])
    # the web pages, the event streams and /docs, /redoc, /openapi.json (service.web)
    from . import web

    web.install(app)
    # outermost: the Host header, the base URL and the origin of state-changing requests
    app.add_middleware(Guard, allowed_hosts=settings.host_names(), base_url=settings.base_url)
    return app


# ---- wenosph serve --------------------------------------------------------------------------


class Workers:
    """Worker subprocesses on one data directory, restarted if one dies while serving.

    Each worker gets its id from here (``WENOSPH_WORKER_ID``), so that when one dies its running
    job is put back in the queue at once (:meth:`Store.release_worker`), not a lease later.
    """

    #: seconds between two looks at the worker processes
    WATCH_SECONDS = 0.5

    def __init__(self, settings: Settings, count: int):
        self.settings = settings
        self.count = count
        self.procs: list[subprocess.Popen] = []
        self.ids: list[str] = []
        self._stop = threading.Event()
        self._watch: threading.Thread | None = None
        self._store: Store | None = None

    def _env(self, worker_id: str) -> dict[str, str]:
        env = dict(os.environ)
        env["WENOSPH_WORKER_ID"] = worker_id
        env["WENOSPH_DATA_DIR"] = str(Path(self.settings.data_dir).resolve())
        env["WENOSPH_WORKERS"] = str(self.count)
        # size each worker's Numba pool before numba is imported there: cores / workers
        env.setdefault("NUMBA_NUM_THREADS", str(self.settings.worker_threads()))
        # a worker whose supervisor is gone (even by kill -9) stops after its current job
        env["WENOSPH_SUPERVISOR_PID"] = str(os.getpid())
        return env

    def _spawn(self) -> tuple[subprocess.Popen, str]:
        worker_id = f"{new_worker_id()}-w"
        # own session: a terminal's Ctrl-C reaches `serve` only, which then stops the workers
        p = subprocess.Popen(
            [sys.executable, "-m", "service.worker"],
            env=self._env(worker_id),
            start_new_session=True,
        )
        log.info("started worker process %d (%s)", p.pid, worker_id)
        return p, worker_id

    def start(self) -> None:
        self._store = Store(self.settings.db_path)
        spawned = [self._spawn() for _ in range(self.count)]
        self.procs = [p for p, _ in spawned]
        self.ids = [i for _, i in spawned]
        self._watch = threading.Thread(target=self._supervise, name="workers", daemon=True)
        self._watch.start()

    def _supervise(self) -> None:
        while not self._stop.wait(self.WATCH_SECONDS):
            for k, p in enumerate(self.procs):
                if p.poll() is not None and not self._stop.is_set():
                    self._lost(k, p)

    def _lost(self, k: int, p: subprocess.Popen) -> None:
        """Worker k died: its job back in the queue now, and another worker in its place."""
        why = f"worker process {p.pid} ({self.ids[k]}) exited with {p.returncode}"
        log.warning("%s; starting another", why)
        try:
            requeued, failed = self._store.release_worker(self.ids[k], why)
            for j in requeued:
                log.warning("job %s re-queued at once: %s", j, why)
            for j in failed:
                log.warning("job %s failed: %s on its last attempt", j, why)
        except Exception:  # the database is busy: the lease expires and the sweep does it
            log.exception("releasing the job of %s failed", self.ids[k])
        self.procs[k], self.ids[k] = self._spawn()

    def stop(self, timeout: float = 20.0) -> None:
        """SIGTERM every worker (each puts its running job back in the queue), then wait."""
        self._stop.set()
        if self._watch is not None:
            self._watch.join()
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + timeout
        for p in self.procs:
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("worker %d did not stop; killing it", p.pid)
                p.kill()
                p.wait()
        if self._store is not None:
            self._store.close()


def serve(host: str | None = None, port: int | None = None) -> int:
    """``wenosph serve``: the API on ``host:port`` plus WENOSPH_WORKERS worker processes."""
    import uvicorn

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    settings = get_settings()
    host = host or settings.host
    port = port or settings.port
    try:
        app = create_app(settings)  # creates the data directory and tables before the workers
    except DatabaseDamaged as e:
        print(f"wenosph serve: {e}", file=sys.stderr)
        return 2
    workers = Workers(settings, settings.workers)
    workers.start()
    log.info(
        "data directory %s, %d worker(s); API on http://%s:%d/",
        Path(settings.data_dir).resolve(),
        settings.workers,
        host,
        port,
    )
    # uvicorn re-raises the signal that stopped it once it has shut down; with the default
    # handlers that would end this process before the workers are stopped, so note it instead
    caught: list[int] = []
    previous = {
        sig: signal.signal(sig, lambda signum, _frame: caught.append(signum))
        for sig in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        # open event streams end with the server: at most a few seconds' wait on shutdown
        uvicorn.run(app, host=host, port=port, log_level="info", timeout_graceful_shutdown=3)
    finally:
        workers.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    log.info("stopped (signal %s)", caught[0] if caught else "none")
    return 0
