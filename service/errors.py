"""Errors as JSON problem details (RFC 9457), naming the offending field.

Every error the API returns has ``type``, ``title``, ``status``, ``detail`` and ``instance``; a
client mistake also has ``field`` (the first offending one, as a dotted path such as
``inputs.resolution``) and ``errors`` (all of them, ``[{field, message}]``). Extension members
carry what a client needs to react: ``limit`` for a size budget, ``jobStatus`` for results that
are not ready. Types are OGC API - Processes exception URIs where the standard defines one.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

log = logging.getLogger("wenosph.api")

OGC = "http://www.opengis.net/def/exceptions/ogcapi-processes-1/1.0/"
NO_SUCH_PROCESS = OGC + "no-such-process"
NO_SUCH_JOB = OGC + "no-such-job"
RESULT_NOT_READY = OGC + "result-not-ready"
INVALID_INPUT = "urn:wenosph:problem:invalid-input"
SIZE_LIMIT = "urn:wenosph:problem:size-limit"
QUEUE_FULL = "urn:wenosph:problem:queue-full"
RATE_LIMIT = "urn:wenosph:problem:rate-limit"
UNAUTHORIZED = "urn:wenosph:problem:unauthorized"
NOT_FOUND = "urn:wenosph:problem:not-found"
SERVER_ERROR = "urn:wenosph:problem:server-error"

PROBLEM_JSON = "application/problem+json"


class Problem(Exception):
    """An HTTP error answered as problem details."""

    def __init__(
        self,
        status: int,
        title: str,
        detail: str,
        *,
        type: str = "about:blank",
        errors: Iterable[tuple[str, str]] = (),
        headers: dict[str, str] | None = None,
        **extra: Any,
    ):
        super().__init__(detail)
        self.status = status
        self.title = title
        self.detail = detail
        self.type = type
        self.errors = list(errors)
        self.headers = headers or {}
        self.extra = extra

    def body(self, instance: str) -> dict[str, Any]:
        out: dict[str, Any] = {
            "type": self.type,
            "title": self.title,
            "status": self.status,
            "detail": self.detail,
            "instance": instance,
        }
        if self.errors:
            out["field"] = self.errors[0][0]
            out["errors"] = [{"field": f, "message": m} for f, m in self.errors]
        out.update(self.extra)
        return out

    def response(self, request: Request) -> JSONResponse:
        return JSONResponse(
            self.body(request.url.path),
            status_code=self.status,
            headers=self.headers,
            media_type=PROBLEM_JSON,
        )


#: errors reported in one answer (the first ones, each naming its field); the rest are counted
MAX_ERRORS = 50
#: characters of one error message
MAX_MESSAGE = 500


def invalid(errors: list[tuple[str, str]], title: str = "Invalid input") -> Problem:
    """A 422 naming every offending field, up to MAX_ERRORS of them (``errorsOmitted`` counts
    the rest), so that an answer stays small whatever the request held."""
    shown = [(f[:200], m[:MAX_MESSAGE]) for f, m in errors[:MAX_ERRORS]]
    omitted = len(errors) - len(shown)
    detail = "; ".join(f"{f}: {m}" for f, m in shown)
    extra: dict[str, Any] = {}
    if omitted:
        detail += f"; and {omitted} more errors"
        extra["errorsOmitted"] = omitted
    return Problem(422, title, detail, type=INVALID_INPUT, errors=shown, **extra)


def _field(loc: Iterable[Any]) -> str:
    parts = [str(p) for p in loc]
    if parts and parts[0] in ("query", "path", "header", "cookie"):
        # a parameter's name is what the client typed (drop list indices: ?status=a&status=b)
        return parts[1] if len(parts) > 1 else parts[0]
    if parts and parts[0] == "body":
        parts = parts[1:] or parts
    return ".".join(parts) or "(request)"


async def _problem(request: Request, exc: Problem) -> JSONResponse:
    return exc.response(request)


async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = [(_field(e.get("loc", ())), str(e.get("msg", "invalid"))) for e in exc.errors()]
    return invalid(errors or [("(request)", "invalid request")]).response(request)


def allowed_methods(request: Request) -> list[str]:
    """Every method some route of the application takes on this path (for ``Allow``: the
    routes of one path may be several, GET /jobs/{id} and DELETE /jobs/{id} say)."""
    from starlette.routing import Match

    scope = {**request.scope, "method": "GET"}
    methods: set[str] = set()
    for route in request.app.router.routes:
        for method in getattr(route, "methods", None) or ():
            if route.matches({**scope, "method": method})[0] == Match.FULL:
                methods.add(method)
    return sorted(methods)


async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    titles = {404: "Not found", 405: "Method not allowed", 413: "Request too large"}
    headers = dict(exc.headers or {})
    if exc.status_code == 405:
        headers["Allow"] = ", ".join(allowed_methods(request))
    p = Problem(
        exc.status_code,
        titles.get(exc.status_code, "HTTP error"),
        str(exc.detail),
        type=NOT_FOUND if exc.status_code == 404 else "about:blank",
        headers=headers,
    )
    return p.response(request)


class ServerFaults:
    """ASGI middleware: an exception no handler took becomes a 500 problem, and that is all.

    A fault of the server, never of the client: it is logged with its traceback, answered
    without internals, and not raised further. (Starlette's own handler for ``Exception`` sends
    its response and then re-raises, and uvicorn then closes the connection: the client's next
    request on that keep-alive connection was reset.) An exception after the response started
    cannot be answered any more; it is raised, and the server closes that connection.
    """

    def __init__(self, app: Any):
        self.app = app

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def watched(message: dict) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, receive, watched)
        except Exception:
            log.exception("unhandled error on %s %s", scope.get("method"), scope.get("path"))
            if started:
                raise
            p = Problem(
                500, "Internal server error", "the server failed; see its log", type=SERVER_ERROR
            )
            body = json.dumps(p.body(scope.get("path", ""))).encode()
            headers = [
                (b"content-type", PROBLEM_JSON.encode()),
                (b"content-length", str(len(body)).encode()),
            ]
            await send({"type": "http.response.start", "status": 500, "headers": headers})
            await send({"type": "http.response.body", "body": body})


def install(app: FastAPI) -> None:
    """Answer every error of ``app`` as problem details (a server fault too: 500)."""
    app.add_exception_handler(Problem, _problem)
    app.add_exception_handler(RequestValidationError, _validation)
    app.add_exception_handler(StarletteHTTPException, _http)
    app.add_middleware(ServerFaults)
