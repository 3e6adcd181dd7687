"""What happens between an HTTP request and the job table: validation, budgets, reuse, dismissal.

Kept apart from the routes (which stay thin) and from the store (which knows only rows).
"""

from __future__ import annotations

import functools
import json
import logging
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from engine import CaseError, case_hash, load_case, process_names
from engine import problems as registry
from engine.cost import estimate
from wenosph.output import files

from .errors import QUEUE_FULL, RATE_LIMIT, SIZE_LIMIT, Problem, invalid
from .settings import Settings
from .store import Job, JobCreate, Store

log = logging.getLogger("wenosph.api")

MAX_BODY = 1 << 20  # bytes of an execute request
EXECUTE_KEYS = ("inputs", "outputs", "response", "subscriber")
#: keys of one JSON object of a request: a case has at most 35, a study's parts fewer; an object
#: with more is refused before validation, so that validation's work stays a small multiple of
#: the body's size
MAX_KEYS = 100
#: items of one JSON array of a request (output times: 50, a study's values: far fewer)
MAX_ITEMS = 1000
#: ':' and ',' bytes of a whole body, counted before it is parsed: a study of 12 series of
#: every key, with labels full of colons, has fewer than 2,000 of each
MAX_BODY_KEYS = 5000
MAX_BODY_COMMAS = 20000


@dataclass
class Service:
    """The data directory of one API process: settings, job store and folders."""

    settings: Settings
    store: Store = field(init=False)
    _last_sweep: float = field(default=0.0, init=False)
    #: files whose SHA-256 matched their record, by path: (inode, size, mtime_ns) then
    _verified: dict[Path, tuple[int, int, int]] = field(default_factory=dict, init=False)

    def __post_init__(self) -> None:
        from .auth import LoginLimiter

        self.settings.jobs_dir.mkdir(parents=True, exist_ok=True)
        self.settings.tmp_dir.mkdir(parents=True, exist_ok=True)
        self.store = Store(self.settings.db_path)  # DatabaseDamaged if it is
        self.orphans = self.report_orphans()
        self.secret = secret_key(self.settings.data_dir)
        s = self.settings
        self.logins = LoginLimiter(
            s.login_attempts, s.login_backoff_seconds, s.login_backoff_max_seconds
        )
        self.submissions = RateLimiter(s.submit_burst, s.submit_per_minute / 60.0)

    def report_orphans(self) -> list[str]:
        """Result folders that no job row names (the database was replaced or deleted): logged
        in one line at start-up; they are not served."""
        known = self.store.job_ids()
        orphans = sorted(
            p.name
            for p in self.settings.jobs_dir.iterdir()
            if p.is_dir() and not p.name.startswith(".") and p.name not in known
        )
        if orphans:
            shown = ", ".join(orphans[:5]) + (" ..." if len(orphans) > 5 else "")
            log.warning(
                "%d result folders under %s belong to no job of %s (%s): the database was "
                "replaced or deleted? They are not served; restore the database, or move them "
                "away",
                len(orphans),
                self.settings.jobs_dir,
                self.settings.db_path,
                shown,
            )
        return orphans

    def job_dir(self, job_id: str) -> Path:
        return self.settings.jobs_dir / job_id

    @staticmethod
    def _stamp(path: Path) -> tuple[int, int, int] | None:
        try:
            st = path.stat()
        except OSError:
            return None
        return (st.st_ino, st.st_size, st.st_mtime_ns)

    def verified(self, path: Path) -> bool:
        """Whether ``path`` matched its SHA-256 and has not been touched since."""
        stamp = self._stamp(path)
        return stamp is not None and self._verified.get(path) == stamp

    def mark_verified(self, path: Path) -> None:
        stamp = self._stamp(path)
        if stamp is not None:
            if len(self._verified) > 100_000:
                self._verified.clear()
            self._verified[path] = stamp

    def maybe_sweep(self) -> None:
        """Re-queue or fail jobs of dead workers (at most once per heartbeat interval)."""
        now = time.monotonic()
        if now - self._last_sweep < self.settings.heartbeat_seconds:
            return
        self._last_sweep = now
        requeued, failed = self.store.sweep()
        for j in requeued:
            log.warning("job %s re-queued: its worker stopped renewing the lease", j)
        for j in failed:
            log.warning("job %s failed: its worker was lost on its last attempt", j)


def secret_key(data_dir: Path) -> bytes:
    """The data directory's secret key (``secret.key``, 32 random bytes, mode 0600), made on
    first use: it signs the web forms' CSRF tokens, so they outlive a restart of the API."""
    import os
    import secrets

    path = Path(data_dir) / "secret.key"
    try:
        key = path.read_bytes()
        if len(key) == 32:
            return key
    except FileNotFoundError:
        pass
    key = secrets.token_bytes(32)
    tmp = path.with_name(f".secret.key.{os.getpid()}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.write(fd, key)
    finally:
        os.close(fd)
    try:
        os.link(tmp, path)  # the first process to get here wins; the others read its key
    except FileExistsError:
        key = path.read_bytes()
    finally:
        tmp.unlink(missing_ok=True)
    return key


class RateLimiter:
    """A token bucket per client: ``burst`` requests at once, then ``rate`` a second.

    In memory of the API process; at most ``clients`` clients remembered (the least recently
    seen forgotten first, which only ever gives a client a full bucket again).
    """

    def __init__(self, burst: int, rate: float, clients: int = 10_000):
        from collections import OrderedDict
        from threading import Lock

        self.burst, self.rate, self.clients = burst, rate, clients
        self._buckets: OrderedDict[str, tuple[float, float]] = OrderedDict()
        self._lock = Lock()

    def take(self, client: str, now: float | None = None) -> float:
        """Take one request from the client's bucket: 0 if allowed, else the seconds to wait."""
        now = time.monotonic() if now is None else now
        with self._lock:
            level, then = self._buckets.pop(client, (float(self.burst), now))
            level = min(float(self.burst), level + (now - then) * self.rate)
            wait = 0.0
            if level >= 1.0:
                level -= 1.0
            else:
                wait = (1.0 - level) / self.rate
            self._buckets[client] = (level, now)
            while len(self._buckets) > self.clients:
                self._buckets.popitem(last=False)
        return wait


#: seconds an integrity check of the database stands for /health (it reads the whole file)
INTEGRITY_SECONDS = 30.0


def _database_problem(svc: Service) -> str | None:
    """Why the job database cannot be used, or None: SQLite's quick check (at most every
    INTEGRITY_SECONDS) and a read of the job table (every time)."""
    from sqlalchemy import text

    now = time.monotonic()
    try:
        with svc.store.write() as c:
            c.execute(text("SELECT count(*) FROM job")).one()
        cached = getattr(svc, "_integrity", None)
        if cached is None or now - cached[0] > INTEGRITY_SECONDS:
            with svc.store.write() as c:
                rows = [r[0] for r in c.execute(text("PRAGMA quick_check")).all()]
            cached = (now, None if rows == ["ok"] else rows[0][:200])
            svc._integrity = cached  # type: ignore[attr-defined]
        return f"the job database failed its check: {cached[1]}" if cached[1] else None
    except Exception as e:  # malformed, unreadable, locked past the busy timeout, gone
        svc._integrity = None  # type: ignore[attr-defined]
        return f"the job database failed its check: {type(e).__name__}: {str(e)[:200]}"


def _data_dir_problem(svc: Service) -> str | None:
    """Why the data directory cannot take new results, or None (a file is made and removed)."""
    import os

    for folder in (svc.settings.jobs_dir, svc.settings.tmp_dir):
        probe = folder / f".health.{os.getpid()}"
        try:
            fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            os.close(fd)
            probe.unlink()
        except OSError as e:
            return f"the data directory is not writable: {folder.name}/: {e.strerror or e}"
    return None


def health(svc: Service) -> Any:
    """The service's health (GET /health): ``degraded`` with the reasons, else ``ok``."""
    import engine

    from .schemas import Health

    reasons = []
    db = _database_problem(svc)
    queued = running = None
    workers = warming = 0
    if db:
        reasons.append(db)
    else:
        try:
            alive = svc.store.workers_alive(svc.settings.lease_seconds)
            workers, warming = len(alive), sum(bool(w.warming) for w in alive)
            queued, running = svc.store.count_queue(), svc.store.count("running")
        except Exception as e:
            reasons.append(f"the job database failed a read: {type(e).__name__}")
        if not workers:
            reasons.append(
                "no worker has reported within the lease "
                f"({svc.settings.lease_seconds:g} s, WENOSPH_LEASE_SECONDS): queued jobs wait"
            )
    disk = _data_dir_problem(svc)
    if disk:
        reasons.append(disk)
    return Health(
        status="degraded" if reasons else "ok",
        reasons=reasons,
        version=engine.__version__,
        workers=workers,
        warming=warming,
        queued=queued,
        running=running,
    )


def parse_execute(process: str, body: bytes) -> Any:
    """Validate an OGC execute request ``{"inputs": {...}}`` into an engine case.

    Every client mistake raises a 422 :class:`Problem` naming the field.
    """
    if len(body) > MAX_BODY:
        raise Problem(413, "Request too large", f"the body exceeds {MAX_BODY} bytes")
    if not body.strip():
        raise invalid([("body", 'empty; send a JSON object {"inputs": {...}}')])
    # before parsing (C-speed counts): no case has this many keys or items, and parsing and
    # validating that many would cost a thousand times a case's work
    colons, commas = body.count(b":"), body.count(b",")
    if colons > MAX_BODY_KEYS or commas > MAX_BODY_COMMAS:
        raise invalid(
            [
                (
                    "body",
                    f"{colons} ':' and {commas} ',': more keys or items than any case has "
                    f"(at most {MAX_BODY_KEYS} and {MAX_BODY_COMMAS}; a study has at most a "
                    "few hundred keys)",
                )
            ]
        )
    try:
        # the bounded conversion only where a long integer literal is (a C-speed search): the
        # decoder's own integers are faster than a Python hook called for each
        long_int = b"0" * (MAX_INT_DIGITS + 1) in body.translate(_DIGITS_AS_ZERO)
        data = json.loads(body, parse_int=_parse_int) if long_int else json.loads(body)
    except UnicodeDecodeError:
        raise invalid([("body", "not UTF-8 text")], "Malformed JSON") from None
    except json.JSONDecodeError as e:
        msg = f"malformed JSON: {e.msg} at line {e.lineno}, column {e.colno}"
        raise invalid([("body", msg)], "Malformed JSON") from None
    except RecursionError:
        raise invalid([("body", "JSON nested too deeply")], "Malformed JSON") from None
    if not isinstance(data, dict):
        raise invalid([("body", f'must be a JSON object {{"inputs": {{...}}}}, got {_kind(data)}')])
    shape = shape_errors(data)
    if shape:
        raise invalid(shape)
    errors = [
        (k, f"unknown key; allowed keys: {', '.join(EXECUTE_KEYS)}")
        for k in data
        if k not in EXECUTE_KEYS
    ]
    if "inputs" not in data:
        errors.append(("inputs", 'missing required key: the case, e.g. {"inputs": {...}}'))
    elif not isinstance(data["inputs"], dict):
        errors.append(("inputs", f"must be an object of case keys, got {_kind(data['inputs'])}"))
    if data.get("response", "document") != "document":
        errors.append(("response", "only 'document' is supported (results are references)"))
    for key in ("outputs", "subscriber"):
        if key in data and not isinstance(data[key], dict):
            errors.append((key, f"must be an object (it is ignored), got {_kind(data[key])}"))
    if errors:
        raise invalid(errors)
    inputs = dict(data["inputs"])
    kinds = type_errors(process, inputs)
    if kinds:
        raise invalid(kinds)
    if inputs.get("problem", process) != process:
        raise invalid([("inputs.problem", f"must be {process!r} for this process, or omitted")])
    inputs["problem"] = process
    try:
        return load_case(inputs)
    except CaseError as e:
        raise invalid([(f"inputs.{k}", m) for k, m in e.errors]) from None


#: longest integer literal converted: beyond, int() costs quadratic time and Python refuses
#: 4300 digits; no case key is near 30 digits (budgets and bounds refuse far less)
MAX_INT_DIGITS = 30
#: every digit as "0" and every other byte as " ": a run of MAX_INT_DIGITS + 1 zeros is a
#: long integer literal (or a long digit run inside a string, which only costs the hook)
_DIGITS_AS_ZERO = bytes(48 if 48 <= b <= 57 else 32 for b in range(256))


def _parse_int(literal: str) -> int | float:
    """An integer literal, bounded before conversion: a longer one is +-inf, which every key
    then refuses by name ("Input should be a finite number")."""
    if len(literal.lstrip("-")) > MAX_INT_DIGITS:
        return -math.inf if literal.startswith("-") else math.inf
    return int(literal)


def _path(parent: str, key: Any) -> str:
    if isinstance(key, int):
        return f"{parent}[{key}]"
    return f"{parent}.{key}" if parent else str(key)


def shape_errors(data: Any, limit: int = 20) -> list[tuple[str, str]]:
    """What no case may hold, found in one pass over the parsed body (linear in its size):
    objects of more than MAX_KEYS keys, arrays of more than MAX_ITEMS items, and subnormal
    numbers (0 < |x| < 2.2e-308: no key is meaningful there, and arithmetic on them is slow
    and loses precision). Each error names its field (dotted path); at most ``limit``."""
    errors: list[tuple[str, str]] = []
    stack: list[tuple[str, Any]] = [("", data)]
    while stack and len(errors) < limit:
        where, node = stack.pop()
        if isinstance(node, dict):
            if len(node) > MAX_KEYS:
                errors.append(
                    (where or "body", f"an object of {len(node)} keys; at most {MAX_KEYS}")
                )
                continue
            stack.extend((_path(where, k), v) for k, v in reversed(node.items()))
        elif isinstance(node, list):
            if len(node) > MAX_ITEMS:
                errors.append((where, f"an array of {len(node)} items; at most {MAX_ITEMS}"))
                continue
            stack.extend((_path(where, k), v) for k, v in reversed(list(enumerate(node))))
        elif isinstance(node, float) and node != 0.0 and abs(node) < sys.float_info.min:
            errors.append(
                (
                    where,
                    f"{node!r} is subnormal; a number must be 0 or of magnitude at least "
                    f"{sys.float_info.min!r}",
                )
            )
    return errors


_JSON_TYPES = {bool: "boolean", str: "string", list: "array", dict: "object", type(None): "null"}


def _json_type(v: Any) -> str:
    if isinstance(v, float):
        return "integer" if v.is_integer() else "number"
    return "integer" if type(v) is int else _JSON_TYPES.get(type(v), "unknown")


def _allows(schema: dict[str, Any], v: Any) -> bool | None:
    """Whether ``v``'s JSON type is one the schema names (None: the schema names none, or
    ``v`` is a non-finite number, an integer of too many digits say, which the case's
    validation refuses by name)."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    branches = schema.get("anyOf") or schema.get("oneOf") or [schema]
    types = {b.get("type") for b in branches if isinstance(b, dict)} - {None}
    if not types:
        return None
    t = _json_type(v)
    return t in types or (t == "integer" and "number" in types)


@functools.cache
def _input_properties(process: str) -> dict[str, Any]:
    from engine import case_schema

    from .schemas import inline_refs

    return inline_refs(case_schema(process)).get("properties", {})


def type_errors(process: str, inputs: dict[str, Any]) -> list[tuple[str, str]]:
    """Each input whose JSON type is not one its published schema allows (a boolean for a
    number, say, which pydantic's lax mode would take as 0 or 1), and each such item of an
    array input: the case's schema is the contract, strictly."""
    props = _input_properties(process)
    errors: list[tuple[str, str]] = []
    for key, v in inputs.items():
        prop = props.get(key)
        if prop is None:
            continue  # an unknown key: the case's validation names it
        if _allows(prop, v) is False:
            errors.append((f"inputs.{key}", f"must be of type {_types(prop)}, got {_kind(v)}"))
            continue
        if isinstance(v, list):
            items = next(
                (b.get("items") for b in prop.get("anyOf", [prop]) if b.get("type") == "array"),
                None,
            )
            for k, item in enumerate(v if isinstance(items, dict) else ()):
                if _allows(items, item) is False:
                    errors.append(
                        (
                            f"inputs.{key}[{k}]",
                            f"must be of type {_types(items)}, got {_kind(item)}",
                        )
                    )
    return errors


def _types(schema: dict[str, Any]) -> str:
    branches = schema.get("anyOf") or [schema]
    return " or ".join(str(b.get("type")) for b in branches if b.get("type"))


def _kind(v: Any) -> str:
    return {list: "an array", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(v), "a number" if isinstance(v, int | float) else type(v).__name__
    )


def check_budget(case: Any, settings: Settings) -> None:
    """422 with the limit if a case exceeds the service's size budget: particles of a run, steps
    and runs of a job, and its estimated cost (:mod:`engine.cost`) against WENOSPH_MAX_COST."""
    size = case.size()
    if case.problem == registry.STUDY:
        where = "inputs.values"
    else:
        where = f"inputs.{registry.get(case.problem).resolution_key}"
    checks = [
        ("particles", size["particles"], settings.max_particles, where),
        ("steps", size["steps"], settings.max_steps, "inputs.outputs"),
        ("runs", size.get("runs", 1), settings.max_runs, "inputs.values"),
    ]
    if case.problem == registry.STUDY:
        checks[1] = ("steps", size["steps"], settings.max_steps, "inputs.values")
    for name, value, limit, fld in checks:
        if value > limit:
            env = f"WENOSPH_MAX_{name.upper()}"
            raise Problem(
                422,
                "Case too large",
                f"{fld}: the case needs {value} {name}; this service allows at most {limit} "
                f"({env})",
                type=SIZE_LIMIT,
                errors=[(fld, f"{value} {name} exceeds the limit of {limit}")],
                limit={"name": name, "limit": limit, "requested": value, "setting": env},
            )
    cost = estimate(case)
    if cost.units > settings.max_cost:
        fld = checks[0][3]
        hours = cost.seconds / 3600.0
        raise Problem(
            422,
            "Case too costly",
            f"{fld}: the case is estimated at {cost.units:.3g} cost units (particles x steps x "
            f"the scheme's factor: {cost.particles} x {cost.steps} steps, about {hours:.3g} h "
            f"of the reference machine); this service allows at most {settings.max_cost:.3g} "
            "(WENOSPH_MAX_COST): lower the resolution, the last output time or the number of "
            "runs, or choose a cheaper scheme",
            type=SIZE_LIMIT,
            errors=[(fld, f"estimated {cost.units:.3g} cost units exceed {settings.max_cost:.3g}")],
            limit={
                "name": "cost",
                "limit": settings.max_cost,
                "requested": cost.units,
                "setting": "WENOSPH_MAX_COST",
                "unit": "standard-SPH particle-steps (engine.cost)",
                "estimatedSeconds": cost.seconds,
                "particles": cost.particles,
                "steps": cost.steps,
                "runs": cost.runs,
            },
        )


def submit(svc: Service, process: str, body: bytes, client: str = "") -> Job:
    """Validate, check the budgets, answer from an identical earlier job or queue a new one.

    Every submission that passes validation takes one from ``client``'s rate limit first
    (WENOSPH_SUBMIT_BURST, WENOSPH_SUBMIT_PER_MINUTE: 429 beyond), whatever it then becomes, a
    queued job, one attached to an identical job, or one answered from an earlier job's files;
    queued and attached jobs count toward WENOSPH_MAX_QUEUED (503 beyond).
    """
    if process not in process_names():
        raise KeyError(process)
    case = parse_execute(process, body)
    check_budget(case, svc.settings)
    wait = svc.submissions.take(client)
    if wait > 0:
        retry = max(1, math.ceil(wait))
        raise Problem(
            429,
            "Too many submissions",
            f"this client submitted more than {svc.settings.submit_burst} jobs at once or "
            f"{svc.settings.submit_per_minute:g} a minute (WENOSPH_SUBMIT_BURST, "
            f"WENOSPH_SUBMIT_PER_MINUTE); retry in {retry} s",
            type=RATE_LIMIT,
            headers={"Retry-After": str(retry)},
            limit={
                "name": "submissions",
                "burst": svc.settings.submit_burst,
                "perMinute": svc.settings.submit_per_minute,
                "retryAfter": retry,
            },
        )
    spec_hash = case_hash(case)
    new = JobCreate(
        process=process,
        name=case.name,
        spec=json.dumps(case.model_dump(mode="json"), sort_keys=True),
        spec_hash=spec_hash,
        max_attempts=svc.settings.max_attempts,
    )
    if svc.settings.reuse:
        job = _reuse(svc, new)
        if job is not None:
            return job
    # one statement: the queue limit holds under concurrent submissions, and an identical case
    # already queued or running takes the new job as a follower (no second computation)
    job = svc.store.create_queued(new, svc.settings.max_queued, attach=svc.settings.reuse)
    if job is None:
        queued = svc.store.count("accepted")
        retry = max(1, math.ceil(svc.settings.poll_seconds * 10))
        raise Problem(
            503,
            "Queue full",
            f"{queued} jobs are waiting (queued, or attached to an identical job), the limit is "
            f"{svc.settings.max_queued} (WENOSPH_MAX_QUEUED); retry later",
            type=QUEUE_FULL,
            headers={"Retry-After": str(retry)},
            limit={"name": "queued", "limit": svc.settings.max_queued, "queued": queued},
        )
    return job


def settle(store: Store, jobs_dir: Path, job: Job, src: Job) -> None:
    """A follower takes its finished source's outcome: a copy of its files, or its failure."""
    if src.status == "successful" and src.damaged_files():
        return  # the next look hands the case on (resolve)
    if src.status == "successful":
        dst = jobs_dir / job.id
        try:
            files.clone_folder(jobs_dir / src.id, dst)
        except FileNotFoundError:
            return  # dismissed this very moment: the next look detaches
        msg = f"answered from job {src.id}, which ran the identical validated case"
        if not store.settle_follower(job.id, src, "successful", msg, src.manifest):
            files.remove_folder(dst)  # dismissed meanwhile
    elif src.status == "failed":
        msg = f"failed: the identical case failed in job {src.id}: {src.message}"
        store.settle_follower(job.id, src, "failed", msg)


def settle_followers(store: Store, jobs_dir: Path, src_id: str) -> None:
    """Every job waiting for ``src_id`` takes its outcome (the worker, when a job ends)."""
    src = store.get(src_id)
    if src is None or src.status not in ("successful", "failed"):
        return
    for job in store.followers_of(src_id):
        settle(store, jobs_dir, job, src)


def resolve(svc: Service, job: Job) -> Job:
    """A job attached to an identical one, as it stands: the source's outcome once it has one
    (its files copied, or its failure), else the source's status and progress (shown, not
    stored). A source that will not give a result (dismissed, gone, damaged) hands the wait on:
    its oldest follower is queued to compute the case itself."""
    if job.attached_to is None or job.status != "accepted":
        return job
    src = svc.store.get(job.attached_to)
    if src is not None and src.status == "successful":
        src = check_files(svc, src, "all")
    if (
        src is None
        or src.status == "dismissed"
        or (src.status == "failed" and src.message.startswith("damaged: "))
        or (src.status == "successful" and src.damaged_files())
    ):
        why = f"job {job.attached_to}, which ran the identical case, gave no result"
        svc.store.detach_followers(job.attached_to, why)
        return svc.store.get(job.id) or job
    if src.status in ("successful", "failed"):
        settle(svc.store, svc.settings.jobs_dir, job, src)
        return svc.store.get(job.id) or job
    shown = job.model_copy()
    shown.status, shown.progress = src.status, src.progress
    shown.started = src.started
    shown.message = f"attached to job {src.id} (the identical case): {src.message}".rstrip(": ")
    return shown


def damage(svc: Service, job: Job, digest: tuple[str, ...] | str = ()) -> dict[str, str]:
    """What is wrong with a successful job's files, by file: each recorded file present with
    its recorded size, result.json (and the names in ``digest``, or ``"all"``) with its
    recorded SHA-256. A job finished before manifests were recorded: result.json must parse."""
    folder = svc.job_dir(job.id)
    recorded = job.files_manifest()
    if recorded is None:
        try:
            json.loads((folder / "result.json").read_text())
        except (OSError, ValueError) as e:
            return {"result.json": f"result.json is unreadable ({type(e).__name__})"}
        return {}
    wanted = set(recorded) if digest == "all" else {"result.json", *digest}
    out: dict[str, str] = {}
    for name, want in sorted(recorded.items()):
        p = folder / name
        try:
            size = p.stat().st_size
        except OSError:
            out[name] = f"{name} is missing"
            continue
        if size != want["size"]:
            out[name] = f"{name} has {size} bytes, {want['size']} were written"
        elif name in wanted and not svc.verified(p):
            if files.sha256_file(p) != want["sha256"]:
                out[name] = f"{name} has changed since it was written (SHA-256 differs)"
            else:
                svc.mark_verified(p)
    return out


def check_files(svc: Service, job: Job, digest: tuple[str, ...] | str = ()) -> Job:
    """The job as it is now, its files checked (:func:`damage`).

    A damaged file is never served. It is restored at once from an intact copy (another job of
    the same case whose file is whole: hard-linked in, its record taken), else it is recorded
    as damaged, for this job and every job sharing that stored file, and the case is queued to
    be recomputed (or an identical job already queued or running is waited for): when that job
    ends its file replaces the damaged one (:func:`repair_from`). The job's other files are
    served meanwhile; it stays successful. A job of an earlier version without a record of its
    files is failed, saying so, if its result.json is unreadable.
    """
    if job.status != "successful":
        return job
    problems = damage(svc, job, digest)
    known = job.damaged_files()
    if not problems and not known:
        return job
    if job.files_manifest() is None:
        msg = (
            f"damaged: its result files changed after it finished ({problems['result.json']}); "
            "they are not served and never reused: submit the case again to compute it anew"
        )
        log.error("job %s: %s", job.id, msg)
        return svc.store.mark_damaged(job.id, msg) or job
    damaged = {n: dict(known.get(n, {})) for n in {*known, *problems}}
    for name, why in problems.items():
        if name not in known:
            log.error("job %s: result file damaged: %s", job.id, why)
        damaged[name]["reason"] = why
    for name in sorted(damaged):
        restored = _restore(svc, job, name)
        if restored is not None:
            job = restored
            del damaged[name]
    if not damaged:
        return svc.store.get(job.id) or job
    repair = _recompute(svc, job, damaged)
    for rec in damaged.values():
        rec["repair"] = repair
    names = ", ".join(sorted(damaged))
    how = f"being recomputed by job {repair}" if repair else "to be recomputed (queue full)"
    reasons = "; ".join(rec["reason"] for _, rec in sorted(damaged.items()))
    msg = f"successful; damaged: {names} ({reasons}): not served, {how}; its other files are served"
    marked = svc.store.set_damaged(job.id, damaged, msg) or job
    # every job sharing a damaged stored file (hard links of one file) is damaged the same way
    for other in svc.store.find_successful(job.spec_hash):
        if other.id == job.id:
            continue
        shared = {
            n: rec
            for n, rec in damaged.items()
            if n not in other.damaged_files() and _same_file(svc, job, other, n)
        }
        if shared:
            svc.store.set_damaged(other.id, {**other.damaged_files(), **shared}, msg)
    return marked


def _same_file(svc: Service, a: Job, b: Job, name: str) -> bool:
    try:
        return (svc.job_dir(a.id) / name).samefile(svc.job_dir(b.id) / name)
    except OSError:
        return False


def _restore(svc: Service, job: Job, name: str) -> Job | None:
    """Restore a damaged file of ``job`` from an intact copy of another job of the same case
    (checked whole: size and SHA-256); the restored job, or None if there is no such copy."""
    mine = svc.job_dir(job.id) / name
    for other in svc.store.find_successful(job.spec_hash):
        if other.id == job.id or name in other.damaged_files():
            continue
        record = (other.files_manifest() or {}).get(name)
        theirs = svc.job_dir(other.id) / name
        if record is None or _same_file(svc, job, other, name):
            continue
        try:
            whole = theirs.stat().st_size == record["size"] and (
                svc.verified(theirs) or files.sha256_file(theirs) == record["sha256"]
            )
        except OSError:
            continue
        if whole and _link_into(theirs, mine):
            log.warning("job %s: %s restored from job %s", job.id, name, other.id)
            return svc.store.replace_file(job.id, name, record, other.id)
    return None


def _link_into(src: Path, dst: Path) -> bool:
    """Put ``src``'s file at ``dst`` (a hard link, else a copy), atomically."""
    import os
    import shutil

    tmp = dst.with_name(f".{dst.name}.restore")
    try:
        tmp.unlink(missing_ok=True)
        try:
            os.link(src, tmp)
        except OSError:
            shutil.copy2(src, tmp)
        os.replace(tmp, dst)
        return True
    except OSError:
        tmp.unlink(missing_ok=True)
        return False


def _recompute(svc: Service, job: Job, damaged: dict[str, dict[str, Any]]) -> str | None:
    """The job that recomputes ``job``'s case to restore its damaged files: one already queued
    or running for the case, else a new queued one (None while the queue is full)."""
    repair = next((r.get("repair") for r in damaged.values() if r.get("repair")), None)
    if repair:
        current = svc.store.get(repair)
        if current is not None and current.status in ("accepted", "running"):
            return repair
    active = svc.store.active_of(job.spec_hash)
    if active is not None:
        return active.id
    new = JobCreate(
        process=job.process,
        name=job.name,
        spec=job.spec,
        spec_hash=job.spec_hash,
        max_attempts=svc.settings.max_attempts,
    )
    created = svc.store.create_queued(new, svc.settings.max_queued, attach=False)
    if created is None:
        return None
    names = ", ".join(sorted(damaged))
    svc.store.note(
        created.id, f"queued: recomputes the case of job {job.id}, whose {names} was damaged"
    )
    log.warning("job %s: its case is recomputed by job %s (damaged: %s)", job.id, created.id, names)
    return created.id


def repair_from(store: Store, jobs_dir: Path, src: Job) -> list[str]:
    """Jobs of ``src``'s case with damaged files take ``src``'s (just finished, recorded whole)
    copies of them: hard links, their records replaced. Returns the repaired jobs' ids."""
    src = store.get(src.id) or src
    recorded = src.files_manifest() or {}
    if src.status != "successful" or src.damaged_files():
        return []
    repaired = []
    for job in store.damaged_of(src.spec_hash):
        if job.id == src.id:
            continue
        for name in sorted(job.damaged_files()):
            if name in recorded and _link_into(jobs_dir / src.id / name, jobs_dir / job.id / name):
                store.replace_file(job.id, name, recorded[name], src.id)
                repaired.append(job.id)
    return sorted(set(repaired))


def _reuse(svc: Service, new: JobCreate) -> Job | None:
    """A new successful job whose files are linked from an earlier one of the same spec hash.

    The earlier job's files are checked whole (sizes and SHA-256) first: a damaged job is
    marked so and never copied.
    """
    import uuid

    for src in svc.store.find_successful(new.spec_hash):
        src = check_files(svc, src, "all")
        if src.status != "successful" or src.damaged_files():
            continue
        job_id = uuid.uuid4().hex
        try:
            files.clone_folder(svc.job_dir(src.id), svc.job_dir(job_id))
        except FileNotFoundError:
            continue  # that job was dismissed meanwhile: try an older one
        now = time.time()
        try:
            return svc.store.create(
                new,
                status="successful",
                id=job_id,
                progress=100,
                started=now,
                finished=now,
                reused_from=src.id,
                manifest=src.manifest,
                message=f"answered from job {src.id}, which ran the identical validated case",
            )
        except BaseException:
            files.remove_folder(svc.job_dir(job_id))
            raise
    return None


def dismiss(svc: Service, job_id: str) -> Job | None:
    """Dismiss a job and remove its files (finished) or partial files (running)."""
    job = svc.store.dismiss(job_id)
    if job is None:
        return None
    # jobs waiting for this one's result: the oldest computes the case itself
    svc.store.detach_followers(job_id, f"job {job_id}, whose result it waited for, was dismissed")
    files.remove_folder(svc.job_dir(job_id))
    files.remove_folder(svc.settings.checkpoints_dir / job_id)
    for tmp in svc.settings.tmp_dir.glob(f"{job_id}.*"):
        files.remove_folder(tmp)
    return job
