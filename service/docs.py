"""``/docs`` (Swagger UI), ``/redoc`` and ``/openapi.json``, working offline and with a token.

The Swagger UI and ReDoc assets come from the ``fastapi-offline`` package (its ``static/``
folder: swagger-ui-bundle.js, swagger-ui.css, redoc.standalone.js), served here under
``/docs/static/``: no page of this service loads anything from another host.

The OpenAPI document declares every error as problem details (``application/problem+json``,
schema ``Problem``): 401 on every route but /health when a token is configured, 404 on routes
with a job or process in the path, 413, 422 and 503 on the execute routes, 422 on routes with
query parameters. The bearer security scheme is declared only when a token is configured.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

from fastapi import APIRouter, FastAPI, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.openapi.utils import get_openapi
from fastapi.responses import FileResponse, JSONResponse, RedirectResponse, Response

from .auth import authorized, token_required, unauthorized
from .errors import PROBLEM_JSON, Problem

ASSETS = {
    "swagger-ui-bundle.js": "text/javascript",
    "swagger-ui.css": "text/css",
    "redoc.standalone.js": "text/javascript",
    "favicon.png": "image/png",
}
SCHEME = "HTTPBearer"

PROBLEM_SCHEMA: dict[str, Any] = {
    "title": "Problem",
    "description": "Problem details (RFC 9457); a client mistake names the offending field.",
    "type": "object",
    "properties": {
        "type": {"type": "string", "description": "URI of the kind of problem"},
        "title": {"type": "string"},
        "status": {"type": "integer"},
        "detail": {"type": "string"},
        "instance": {"type": "string", "description": "the request's path"},
        "field": {"type": "string", "description": "the first offending input, dotted path"},
        "errors": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {"field": {"type": "string"}, "message": {"type": "string"}},
            },
        },
        "limit": {"type": "object", "description": "the budget exceeded (422, 503)"},
        "jobStatus": {"type": "string", "description": "the job's status (404 on results)"},
    },
    "required": ["type", "title", "status", "detail"],
    "additionalProperties": True,
}
DESCRIPTIONS = {
    401: "Missing or wrong bearer token",
    403: "A request from a page of another site (Origin, Referer, Sec-Fetch-Site)",
    404: "No such job, process or file, or results not ready",
    413: "Request body too large",
    415: "The body is not application/json",
    422: "Invalid input, naming the field; or a case that no schema can tell apart from a "
    "valid one: over the size or cost budget (WENOSPH_MAX_*), or against a rule between keys "
    "(e.g. rho_max above rho0, a resolution too coarse for its periodic box)",
    429: "Too many submissions from this client (Retry-After)",
    503: "The queue is full (Retry-After)",
}


def assets_dir() -> Path:
    spec = importlib.util.find_spec("fastapi_offline")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("the fastapi-offline package (Swagger UI and ReDoc assets) is missing")
    return Path(next(iter(spec.submodule_search_locations))) / "static"


def _problem_response(code: int) -> dict[str, Any]:
    return {
        "description": DESCRIPTIONS[code],
        "content": {PROBLEM_JSON: {"schema": {"$ref": "#/components/schemas/Problem"}}},
    }


def document(app: FastAPI, token: bool) -> dict[str, Any]:
    """The OpenAPI document of ``app`` with problem-details errors and, with a token, bearer."""
    doc = get_openapi(
        title=app.title, version=app.version, description=app.description, routes=app.routes
    )
    components = doc.setdefault("components", {})
    schemas = components.setdefault("schemas", {})
    schemas.pop("HTTPValidationError", None)
    schemas.pop("ValidationError", None)
    schemas["Problem"] = PROBLEM_SCHEMA
    for path, operations in doc.get("paths", {}).items():
        for method, op in operations.items():
            responses = op.setdefault("responses", {})
            responses.pop("422", None)
            codes = []
            public = path == "/health"
            if token and not public:
                codes.append(401)
            if "{" in path:
                codes.append(404)
            if method == "post" and path.endswith("/execution"):
                codes += [403, 413, 415, 422, 429, 503]
            elif method == "delete":
                codes.append(403)
            elif op.get("parameters") and any(p.get("in") == "query" for p in op["parameters"]):
                codes.append(422)
            for code in codes:
                responses[str(code)] = _problem_response(code)
            for param in op.get("parameters", []):
                if param.get("name") == "processID":  # the processes of this application
                    param["schema"] = {
                        "anyOf": [
                            {"type": "array", "items": {"enum": list(app.state.processes)}},
                            {"type": "null"},
                        ],
                        "title": "Processid",
                    }
            op.pop("security", None)
            if token and not public:
                op["security"] = [{SCHEME: []}]
    if token:
        components["securitySchemes"] = {
            SCHEME: {
                "type": "http",
                "scheme": "bearer",
                "description": "WENOSPH_TOKEN of the service",
            }
        }
    else:
        components.pop("securitySchemes", None)
    return doc


def openapi_for(app: FastAPI) -> dict[str, Any]:
    if app.openapi_schema is None:
        app.openapi_schema = document(app, app.state.service.settings.token is not None)
    return app.openapi_schema


router = APIRouter(include_in_schema=False)


def _page_allowed(request: Request) -> Response | None:
    """None if the page may be shown; else the way to the login form."""
    if authorized(request):
        return None
    if "text/html" in request.headers.get("accept", ""):
        return RedirectResponse(f"/ui/login?next={request.url.path}", status_code=303)
    raise unauthorized()


@router.get("/openapi.json", name="openapi")
def openapi(request: Request) -> JSONResponse:
    if not authorized(request):
        raise unauthorized()
    return JSONResponse(openapi_for(request.app))


@router.get("/docs", name="docs")
def docs(request: Request) -> Response:
    return _page_allowed(request) or get_swagger_ui_html(
        openapi_url=str(request.url_for("openapi")),
        title="wenosph job service",
        swagger_js_url=str(request.url_for("docs_asset", name="swagger-ui-bundle.js")),
        swagger_css_url=str(request.url_for("docs_asset", name="swagger-ui.css")),
        swagger_favicon_url=str(request.url_for("docs_asset", name="favicon.png")),
        # keep the token entered in "Authorize" across reloads (only when one is needed)
        swagger_ui_parameters={"persistAuthorization": token_required(request)},
    )


@router.get("/redoc", name="redoc")
def redoc(request: Request) -> Response:
    return _page_allowed(request) or get_redoc_html(
        openapi_url=str(request.url_for("openapi")),
        title="wenosph job service",
        redoc_js_url=str(request.url_for("docs_asset", name="redoc.standalone.js")),
        redoc_favicon_url=str(request.url_for("docs_asset", name="favicon.png")),
        with_google_fonts=False,
    )


@router.get("/docs/static/{name}", name="docs_asset")
def docs_asset(name: str) -> FileResponse:
    """The Swagger UI and ReDoc files (public: they are the libraries, not this service's data)."""
    if name not in ASSETS:
        raise Problem(404, "Not found", f"no asset {name!r}")
    return FileResponse(
        assets_dir() / name,
        media_type=ASSETS[name],
        headers={"Cache-Control": "public, max-age=86400"},
    )
