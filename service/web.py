"""The web interface: server-rendered pages (Jinja2) over the same job table and files.

    GET  /ui/                        job list: status, live progress bars, filters, paging
    GET  /ui/jobs/{jobID}            a job: spec, error table, every plot inline, files, dismiss
    POST /ui/jobs/{jobID}/dismiss    dismiss it (form button)
    GET  /ui/jobs/{jobID}/files/{n}  one of its files (plots inline, the rest as downloads)
    GET  /ui/processes               the processes, each with its submission form
    GET  /ui/processes/{id}          the form, generated from the process's input schema
    POST /ui/processes/{id}          submit it; errors are shown next to their fields
    GET  /ui/login, POST /ui/login   the token, kept as a session cookie (:mod:`service.auth`)
    POST /ui/logout
    GET  /ui/static/{name}           the stylesheet and the one small script (live progress)

A browser asking for ``/`` (Accept: text/html) is sent to ``/ui/``; other clients get the JSON
landing page as before. Validation, budgets and dismissal are those of the JSON API
(:mod:`service.jobs`); live progress comes from the event streams (:mod:`service.events`).
Everything a user wrote is escaped by the templates (Jinja2 autoescape); the pages load nothing
from another host, and work without JavaScript (they then refresh while a job runs).
"""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any
from urllib.parse import urlencode

import jinja2
from fastapi import APIRouter, FastAPI, Query, Request
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse, Response
from starlette.concurrency import run_in_threadpool
from starlette.types import ASGIApp, Receive, Scope, Send

import engine
from engine import case_schema
from engine import problems as registry
from wenosph.output import files

from . import auth, docs, events, jobs
from .errors import Problem
from .guard import read_limited
from .schemas import inline_refs, status_info
from .store import FINAL, STATUSES

HERE = Path(__file__).resolve().parent
STATIC = {"style.css": "text/css", "live.js": "text/javascript", "pages.js": "text/javascript"}
PAGE_SIZE = 20
#: largest offset of the job list (as GET /jobs; SQLite's integers are 64-bit)
MAX_OFFSET = 1_000_000_000

env = jinja2.Environment(
    loader=jinja2.FileSystemLoader(HERE / "templates"),
    autoescape=True,  # every value a user wrote is escaped
    undefined=jinja2.StrictUndefined,
    trim_blocks=True,
    lstrip_blocks=True,
)


def _number(v: Any) -> str:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return "" if v is None else str(v)
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else str(v)
    return str(v)


def _size(n: int) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return str(n)


env.filters["number"] = _number
env.filters["size"] = _size


def render(request: Request, name: str, status_code: int = 200, **ctx: Any) -> HTMLResponse:
    """A page; every form on it carries the CSRF token (``_csrf.html``) of the browser's CSRF
    cookie, which is set here if the browser has none yet."""
    ctx.setdefault("title", "wenosph")
    cookie, new = auth.csrf_cookie(request)
    html = env.get_template(name).render(
        request=request,
        token_required=auth.token_required(request),
        logged_in=auth.token_required(request) and auth.authorized(request),
        version=engine.__version__,
        csrf_field=auth.CSRF_FIELD,
        csrf_token=auth.csrf_token(request, cookie),
        **ctx,
    )
    r = HTMLResponse(html, status_code=status_code, headers={"Cache-Control": "no-store"})
    if new:
        r.set_cookie(
            auth.CSRF_COOKIE,
            cookie,
            httponly=True,
            samesite="strict",
            secure=auth.secure(request),
            path="/ui/",
        )
    return r


#: bytes of the login form's body (a token and a path)
LOGIN_BODY = 16 * 1024
#: fields of one form post (a process has at most 35 inputs)
MAX_FORM_FIELDS = 200
#: characters of one field's value (a study's base case, the longest, is a few hundred)
MAX_FIELD_CHARS = 16 * 1024


class Form(dict):
    """A form's fields ({name: [values]}); ``too_long``: the fields whose value was over
    MAX_FIELD_CHARS, by their length (left undecoded)."""

    too_long: dict[str, int]


def parse_form(body: bytes) -> Form:
    """An urlencoded body's fields in one pass: more than MAX_FORM_FIELDS is 413, and a value
    longer than MAX_FIELD_CHARS is not decoded (its work and memory stay bounded)."""
    from urllib.parse import unquote_plus

    form, form.too_long = Form(), {}
    text = body.decode("utf-8", "replace")
    if text.count("&") + text.count(";") >= MAX_FORM_FIELDS:
        raise Problem(413, "Request too large", f"the form has more than {MAX_FORM_FIELDS} fields")
    for pair in text.split("&"):
        if not pair:
            continue
        name, _, value = pair.partition("=")
        name = unquote_plus(name[:200])
        if len(value) > MAX_FIELD_CHARS:  # its decoded text is at least a third of this
            decoded_min = len(value) // 3
            if decoded_min > MAX_FIELD_CHARS or len(unquote_plus(value)) > MAX_FIELD_CHARS:
                form.too_long[name] = max(decoded_min, MAX_FIELD_CHARS + 1)
                continue
        form.setdefault(name, []).append(unquote_plus(value))
    return form


async def read_form(request: Request, limit: int) -> Form:
    """A form post's fields, its body read while it streams and refused past ``limit`` (413),
    and its CSRF token checked (403): every state-changing form goes through here."""
    form = parse_form(await read_limited(request, limit))
    auth.check_csrf(request, form)
    return form


class NeedLogin(Exception):
    pass


def _guard(request: Request) -> None:
    if not auth.authorized(request):
        raise NeedLogin()


def _svc(request: Request) -> jobs.Service:
    return request.app.state.service


def _process_title(process: str) -> str:
    if process == registry.STUDY:
        return "Convergence study: a case of any problem over several resolutions"
    return registry.get(process).title


# ---- forms from the input schema ----------------------------------------------------------
#
# The form is the process's input schema laid out for a person: each property's title, unit
# (``x-unit``), description and bounds; its section (``x-group``: problem, scheme, outputs,
# advanced, the last folded away), required inputs first; and the condition under which it
# applies (``x-when``: a key applies when each named key has one of the listed values). An input
# that does not apply is hidden (by static/pages.js, as the controlling inputs change) and is not
# sent. Nothing here names a problem's keys: engine.form documents the extensions.

GROUPS = {
    "required": "Required",
    "problem": "Problem",
    "scheme": "Scheme",
    "outputs": "Outputs",
    "advanced": "Advanced",
}


@dataclass
class FormField:
    """One input of a process, as a form control."""

    name: str
    label: str
    help: str
    widget: str  # select, integer, number, text, list, json, boolean
    options: list[str] = field(default_factory=list)
    choices: list[Any] = field(default_factory=list)  # the enum's values, typed as in the schema
    value: str = ""
    required: bool = False
    limits: str = ""
    errors: list[str] = field(default_factory=list)
    unit: str = ""
    group: str = "advanced"
    when: dict[str, list[str]] = field(default_factory=dict)
    applies: bool = True

    @property
    def error(self) -> str:
        return "; ".join(self.errors)

    @property
    def when_json(self) -> str:
        return json.dumps(self.when, separators=(",", ":")) if self.when else ""


def _scalar_type(prop: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """The JSON type of a property (the non-null branch of an optional one)."""
    if "anyOf" in prop:
        branches = [b for b in prop["anyOf"] if b.get("type") != "null"]
        if len(branches) == 1:
            return branches[0].get("type", "string"), {**prop, **branches[0]}
        return "json", prop
    return prop.get("type", "json"), prop


def _limits(p: dict[str, Any]) -> str:
    lo = (
        f"> {p['exclusiveMinimum']:g}"
        if "exclusiveMinimum" in p
        else (f">= {p['minimum']:g}" if "minimum" in p else "")
    )
    hi = (
        f"< {p['exclusiveMaximum']:g}"
        if "exclusiveMaximum" in p
        else (f"<= {p['maximum']:g}" if "maximum" in p else "")
    )
    return ", ".join(x for x in (lo, hi) if x)


def _shown(value: Any, widget: str) -> str:
    if value is None:
        return ""
    if widget == "boolean":
        return "true" if value else "false"
    if widget == "list":
        return ", ".join(_number(v) if isinstance(v, float) else str(v) for v in value)
    if widget == "json":
        return json.dumps(value, indent=1)
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _sentence(text: str) -> str:
    return text[:1].upper() + text[1:] if text else text


def form_fields(process: str) -> list[FormField]:
    """The process's inputs (``problem`` aside) as form fields, defaults filled in, in the
    form's order: the required ones first, then by section, each in the schema's order."""
    schema = inline_refs(case_schema(process))
    required = set(schema.get("required", []))
    out = []
    for name, prop in schema["properties"].items():
        if name == "problem":
            continue
        kind, p = _scalar_type(prop)
        if "enum" in p:
            widget = "select"
        elif kind in ("integer", "number", "boolean"):
            widget = kind
        elif kind == "string":
            widget = "text"
        elif kind == "array" and p.get("items", {}).get("type") in ("number", "integer"):
            widget = "list"
        else:
            widget = "json"
        f = FormField(
            name=name,
            label=p.get("title", name),
            help=_sentence(p.get("description", "")),
            widget=widget,
            options=[str(o) for o in p.get("enum", [])],
            choices=list(p.get("enum", [])),
            required=name in required and "default" not in prop,
            limits=_limits(p),
            unit=p.get("x-unit", ""),
            group=p.get("x-group", "advanced") if p.get("x-group") in GROUPS else "advanced",
            when={k: [str(v) for v in vs] for k, vs in (p.get("x-when") or {}).items()},
        )
        if widget == "list":
            f.limits = _limits(p.get("items", {}))
            f.help = (f.help + "; " if f.help else "") + "comma-separated"
        if widget == "json":
            f.help = (f.help + "; " if f.help else "") + "JSON"
        f.value = _shown(prop.get("default"), widget) if "default" in prop else ""
        if f.required:
            f.group = "required"
        out.append(f)
    order = list(GROUPS)
    return sorted(out, key=lambda f: order.index(f.group))  # stable: the schema's order within


def apply_conditions(fields: list[FormField]) -> None:
    """Mark each field that applies to the values shown (``x-when``); a condition on a field
    that does not apply itself is not met. Repeated until nothing changes (chains)."""
    by_name = {f.name: f for f in fields}
    for _ in range(len(fields)):
        changed = False
        for f in fields:
            ok = all(
                k in by_name and by_name[k].applies and by_name[k].value.strip() in allowed
                for k, allowed in f.when.items()
            )
            if ok != f.applies:
                f.applies, changed = ok, True
        if not changed:
            break


def _sections(fields: list[FormField]) -> list[tuple[str, str, list[FormField]]]:
    return [
        (key, title, [f for f in fields if f.group == key])
        for key, title in GROUPS.items()
        if any(f.group == key for f in fields)
    ]


def _parse(f: FormField, raw: str) -> tuple[bool, Any, str]:
    """(present, value, error) for one field's text; a value the form cannot read is passed on
    as text, for the engine's validation to name."""
    raw = raw.strip()
    if raw == "":
        return False, None, ""
    try:
        if f.widget == "select":
            # an option's text back to its value: a numeric enum (degree 1, 2, 3) stays a number
            return True, next((c for c in f.choices if str(c) == raw), raw), ""
        if f.widget == "integer":
            return True, int(raw), ""
        if f.widget == "number":
            return True, float(raw), ""
        if f.widget == "boolean":
            return True, {"true": True, "false": False}.get(raw.lower(), raw), ""
        if f.widget == "list":
            parts = [x for x in raw.replace(";", ",").replace(" ", ",").split(",") if x]
            return True, [int(x) if x.lstrip("+-").isdigit() else float(x) for x in parts], ""
        if f.widget == "json":
            return True, json.loads(raw), ""
    except json.JSONDecodeError as e:
        return False, None, f"not valid JSON: {e.msg} at line {e.lineno}, column {e.colno}"
    except ValueError:
        if f.widget == "list":
            return False, None, "a comma-separated list of numbers"
        return True, raw, ""
    return True, raw, ""


def _field_of(path: str, names: set[str]) -> str | None:
    """The form field an error's location names (``inputs.outputs[1]`` -> ``outputs``)."""
    parts = path.split(".")
    if parts and parts[0] == "inputs":
        parts = parts[1:]
    head = re.match(r"[A-Za-z_]\w*", parts[0]) if parts else None
    return head.group(0) if head and head.group(0) in names else None


def _place_errors(p: Problem, fields: list[FormField], general: list[str]) -> None:
    """A problem's errors onto their fields (every one of them), the rest into ``general``."""
    names = {f.name for f in fields}
    by_name = {f.name: f for f in fields}
    for where, message in p.errors or []:
        name = _field_of(where, names)
        if name is None:
            general.append(f"{where}: {message}")
        elif not by_name[name].errors or message not in by_name[name].errors:
            by_name[name].errors.append(message)
    if not p.errors:
        general.append(f"{p.title}: {p.detail}")


# ---- routes --------------------------------------------------------------------------------

router = APIRouter(prefix="/ui", include_in_schema=False)


@router.get("/static/{name}", name="ui_static")
def static(name: str) -> FileResponse:
    if name not in STATIC:
        raise Problem(404, "Not found", f"no file {name!r}")
    return FileResponse(HERE / "static" / name, media_type=STATIC[name])


@router.get("/login", name="ui_login")
def login_form(request: Request, next: str = "/ui/") -> Response:
    return render(request, "login.html", title="Log in", next=auth.safe_next(next), error="")


@router.post("/login")
async def login(request: Request) -> Response:
    """A new session for the right token; wrong ones back off per client (429)."""
    svc = _svc(request)
    client = request.client.host if request.client else ""
    wait = svc.logins.wait(client)
    if wait > 0:
        raise auth.too_many(wait)
    form = await read_form(request, LOGIN_BODY)
    token = form.get("token", [""])[-1]
    nxt = auth.safe_next(form.get("next", ["/ui/"])[-1])
    if not auth.token_required(request):
        return RedirectResponse(nxt, status_code=303)
    if not auth.check_token(request, token):
        backoff = svc.logins.failed(client)
        error = "wrong token; try again"
        if backoff > 0:
            error += f" in {max(1, math.ceil(backoff))} s"
        return render(request, "login.html", 401, title="Log in", next=nxt, error=error)
    svc.logins.succeeded(client)
    r = RedirectResponse(nxt, status_code=303)
    auth.end_session(request)  # a session is one login: a new login never keeps an old cookie
    r.set_cookie(
        auth.COOKIE,
        await run_in_threadpool(auth.new_session, request),
        max_age=int(svc.settings.session_seconds),
        httponly=True,
        samesite="strict",
        secure=auth.secure(request),
        path="/",
    )
    return r


@router.post("/logout")
async def logout(request: Request) -> Response:
    """End this session (its row is deleted: the cookie no longer opens anything)."""
    await read_form(request, LOGIN_BODY)
    auth.end_session(request)
    r = RedirectResponse("/ui/login" if auth.token_required(request) else "/ui/", status_code=303)
    r.delete_cookie(auth.COOKIE, path="/")
    return r


@router.get("/", name="ui_jobs")
def job_list(
    request: Request,
    status: str = "",
    process: str = "",
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET)] = 0,
) -> Response:
    _guard(request)
    svc = _svc(request)
    svc.maybe_sweep()
    names = request.app.state.processes
    statuses = [status] if status in STATUSES else []
    procs = [process] if process in names else []
    rows, total = svc.store.jobs(statuses, procs, PAGE_SIZE, offset)
    rows = [jobs.resolve(svc, j) for j in rows]
    query = {k: v for k, v in (("status", status), ("process", process)) if v}

    def page(off: int) -> str:
        return "/ui/?" + urlencode({**query, "offset": off})

    prev = page(max(0, offset - PAGE_SIZE)) if offset > 0 else None
    nxt = page(offset + PAGE_SIZE) if offset + len(rows) < total else None
    stream = "/jobs/events?" + urlencode(
        [("since", f"{time.time():.3f}")]
        + [("status", s) for s in statuses]
        + [("processID", p) for p in procs]
    )
    return render(
        request,
        "jobs.html",
        title="Jobs",
        jobs=[status_info(j, []) for j in rows],
        total=total,
        first=offset + 1 if rows else 0,
        last=offset + len(rows),
        prev=prev,
        next=nxt,
        status=status if statuses else "",
        process=process if procs else "",
        statuses=STATUSES,
        processes=names,
        stream=stream,
        live=any(j.status not in FINAL for j in rows),
    )


def _job(request: Request, job_id: str) -> Any:
    job = _svc(request).store.get(job_id)
    if job is None:
        raise Problem(404, "No such job", f"there is no job {job_id!r}")
    return jobs.resolve(_svc(request), job)  # an attached job as its source stands


@router.get("/jobs/{job_id}", name="ui_job")
def job_page(request: Request, job_id: str) -> Response:
    _guard(request)
    svc = _svc(request)
    svc.maybe_sweep()
    job = _job(request, job_id)
    if job.status == "successful":
        job = jobs.check_files(svc, job)  # damaged files: the job says so, nothing is shown
    folder = svc.job_dir(job.id)
    result: dict[str, Any] = {}
    listing: list[Path] = []
    damaged = job.damaged_files() if job.status == "successful" else {}
    if job.status == "successful":
        listing = [p for p in files.list_files(folder) if p.name not in damaged]
        if "result.json" not in damaged and (folder / "result.json").is_file():
            try:
                result = json.loads((folder / "result.json").read_text())
            except (OSError, ValueError):
                result = {}
    table = result.get("table") or []
    columns = list(dict.fromkeys(k for r in table for k in r))
    summary = {
        k: v for k, v in (result.get("summary") or {}).items() if not isinstance(v, dict | list)
    }
    return render(
        request,
        "job.html",
        title=f"Job {job.name}",
        job=status_info(job, []),
        final=job.status in FINAL,
        spec=json.dumps(job.case_spec(), indent=2),
        table=table,
        columns=columns,
        summary=summary,
        timings=result.get("timings") or {},
        plot_groups=plot_groups([p.name for p in listing if p.suffix == ".png"], result),
        files=[(p.name, p.stat().st_size) for p in listing],
    )


def plot_groups(pngs: list[str], result: dict[str, Any]) -> list[tuple[str, list[tuple[str, str]]]]:
    """The plots of a job by output time: [(heading, [(file, caption)])].

    A run with several output times has ``<stem>_t<k>.png`` for each earlier time k and
    ``<stem>.png`` for the last (:func:`wenosph.output.plots.figures_for`); its groups are
    headed by each time as the case gave it. A study, or a single time, is one group."""
    outputs = [o.get("t_hat", o.get("time")) for o in result.get("outputs") or []]
    stems = [n[: -len(".png")] for n in pngs if not re.search(r"_t\d+\.png$", n)]
    if len(outputs) < 2:
        return [("Plots", [(n, n[: -len(".png")]) for n in pngs])] if pngs else []
    groups = []
    for k, t in enumerate(outputs):
        suffix = "" if k == len(outputs) - 1 else f"_t{k}"
        entries = [(f"{st}{suffix}.png", st) for st in stems if f"{st}{suffix}.png" in pngs]
        if entries:
            groups.append((f"t_hat = {_number(t)}", entries))
    shown = {n for _, entries in groups for n, _ in entries}
    rest = [(n, n[: -len(".png")]) for n in pngs if n not in shown]
    return groups + ([("Other plots", rest)] if rest else [])


@router.post("/jobs/{job_id}/dismiss", name="ui_dismiss")
async def dismiss(request: Request, job_id: str) -> Response:
    _guard(request)
    if not auth.same_origin(request):
        raise Problem(403, "Forbidden", "a form of another site cannot dismiss jobs here")
    form = await read_form(request, LOGIN_BODY)
    job = _job(request, job_id)
    if form.get("confirm", [""])[-1] != "yes":  # without the page's script: ask on a page
        folder = _svc(request).job_dir(job.id)
        listing = files.list_files(folder) if folder.is_dir() else []
        return render(
            request,
            "dismiss.html",
            title=f"Dismiss {job.name}?",
            job=status_info(job, []),
            final=job.status in FINAL,
            count=len(listing),
            size=sum(p.stat().st_size for p in listing),
        )
    await run_in_threadpool(jobs.dismiss, _svc(request), job.id)
    return RedirectResponse(f"/ui/jobs/{job.id}", status_code=303)


@router.get("/jobs/{job_id}/files/{name}", name="ui_file")
def job_file(request: Request, job_id: str, name: str) -> Response:
    if not auth.authorized(request):
        raise auth.unauthorized()
    job = _job(request, job_id)
    folder = _svc(request).job_dir(job.id)
    listed = job.status == "successful" and any(p.name == name for p in files.list_files(folder))
    if listed:
        job = jobs.check_files(_svc(request), job, (name,))  # never serve a damaged file
    match = (
        [p for p in files.list_files(folder) if p.name == name]
        if listed and job.status == "successful" and name not in job.damaged_files()
        else []
    )
    if not match:
        raise Problem(404, "No such file", f"job {job.id} has no file {name!r}")
    p = match[0]
    return FileResponse(
        p,
        media_type=files.MEDIA_TYPES.get(p.suffix, "application/octet-stream"),
        filename=name,
        content_disposition_type="inline" if p.suffix == ".png" else "attachment",
    )


@router.get("/processes", name="ui_processes")
def process_list(request: Request) -> Response:
    _guard(request)
    procs = [(p, _process_title(p)) for p in request.app.state.processes]
    return render(request, "processes.html", title="Submit a job", processes=procs)


def _form(request: Request, process: str, fields: list[FormField], errors: list[str], code: int):
    apply_conditions(fields)
    summary = [(f.name, f.label, m) for f in fields for m in f.errors]
    summary += [("", "", m) for m in errors]
    return render(
        request,
        "submit.html",
        code,
        title=f"Submit {process}",
        process=process,
        process_title=_process_title(process),
        sections=_sections(fields),
        summary=summary,
        advanced_open=any(f.errors for f in fields if f.group == "advanced"),
    )


def _known_process(request: Request, process: str) -> None:
    if process not in request.app.state.processes:
        raise Problem(404, "No such process", f"unknown process {process!r}")


@router.get("/processes/{process}", name="ui_submit")
def submit_form(request: Request, process: str) -> Response:
    _guard(request)
    _known_process(request, process)
    return _form(request, process, form_fields(process), [], 200)


@router.post("/processes/{process}")
async def submit(request: Request, process: str) -> Response:
    _guard(request)
    _known_process(request, process)
    if not auth.same_origin(request):
        raise Problem(403, "Forbidden", "a form of another site cannot submit jobs here")
    form = await read_form(request, jobs.MAX_BODY)
    fields = form_fields(process)
    for f in fields:
        if f.name in form:  # an input that was hidden was not sent: it keeps its default
            f.value = form[f.name][-1]
    apply_conditions(fields)  # what applies follows the values sent
    inputs: dict[str, Any] = {}
    for f in fields:
        if not f.applies:
            continue
        if f.name in form.too_long or len(f.value) > MAX_FIELD_CHARS:  # not parsed, not shown
            f.errors.append(
                f"longer than {MAX_FIELD_CHARS} characters; a case's value is far shorter"
            )
            f.value = ""
            continue
        present, value, error = _parse(f, f.value)
        if error:
            f.errors.append(error)
        if present:
            inputs[f.name] = value
    request_body = json.dumps({"inputs": inputs}).encode()
    general: list[str] = []
    # validation first, so that every mistake is reported at once and nothing is queued
    settings = _svc(request).settings

    def validate() -> None:
        jobs.check_budget(jobs.parse_execute(process, request_body), settings)

    try:
        await run_in_threadpool(validate)
    except Problem as p:
        _place_errors(p, fields, general)
    if general or any(f.errors for f in fields):
        return _form(request, process, fields, general, 422)
    try:
        client = request.client.host if request.client else ""
        job = await run_in_threadpool(jobs.submit, _svc(request), process, request_body, client)
    except Problem as p:  # over a budget, the queue is full, or too many submissions
        _place_errors(p, fields, general)
        return _form(request, process, fields, general, p.status)
    return RedirectResponse(f"/ui/jobs/{job.id}", status_code=303)


# ---- installation ---------------------------------------------------------------------------


class BrowserLanding:
    """Send a browser asking for ``/`` to the job list; every other client gets the JSON."""

    def __init__(self, app: ASGIApp):
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["path"] == "/" and scope["method"] in ("GET", "HEAD"):
            accept = dict(scope["headers"]).get(b"accept", b"").decode("latin-1")
            if "text/html" in accept and b"f=json" not in scope.get("query_string", b""):
                await RedirectResponse("/ui/", status_code=303)(scope, receive, send)
                return
        await self.app(scope, receive, send)


async def _need_login(request: Request, exc: NeedLogin) -> Response:
    target = request.url.path + (f"?{request.url.query}" if request.url.query else "")
    return RedirectResponse("/ui/login?" + urlencode({"next": target}), status_code=303)


def install(app: FastAPI) -> None:
    """Add the web pages, the event streams and the offline documentation to ``app``."""
    before = len(app.router.routes)
    app.include_router(events.router)
    # /jobs/events must come before the API's /jobs/{job_id}
    added = app.router.routes[before:]
    del app.router.routes[before:]
    app.router.routes[:0] = added
    app.include_router(docs.router)
    app.include_router(router)
    app.add_exception_handler(NeedLogin, _need_login)
    app.add_middleware(BrowserLanding)
    app.openapi = lambda: docs.openapi_for(app)  # type: ignore[method-assign]
