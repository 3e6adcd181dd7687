"""What happens between an HTTP request and the job table: validation, budgets, reuse, dismissal.

Kept apart from the routes (which stay thin) and from the store (which knows only rows).
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from engine import CaseError, case_hash, load_case, process_names
from engine import problems as registry
from engine.cost import estimate
from wenosph.output import files

from .errors import QUEUE_FULL, SIZE_LIMIT, Problem, invalid
from .settings import Settings
from .store import Job, JobCreate, Store

log = logging.getLogger("wenosph.api")

MAX_BODY = 1 << 20  # bytes of an execute request
EXECUTE_KEYS = ("inputs", "outputs", "response", "subscriber")


@dataclass
class Service:
    """The data directory of one API process: settings, job store and folders."""

    settings: Settings
    store: Store = field(init=False)
    _last_sweep: float = field(default=0.0, init=False)
    #: files whose SHA-256 matched their record, by path: (inode, size, mtime_ns) then
    _verified: dict[Path, tuple[int, int, int]] = field(default_factory=dict, init=False)

    def __post_init__(self) -> None:
        self.settings.jobs_dir.mkdir(parents=True, exist_ok=True)
        self.settings.tmp_dir.mkdir(parents=True, exist_ok=True)
        self.store = Store(self.settings.db_path)  # DatabaseDamaged if it is
        self.orphans = self.report_orphans()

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


def parse_execute(process: str, body: bytes) -> Any:
    """Validate an OGC execute request ``{"inputs": {...}}`` into an engine case.

    Every client mistake raises a 422 :class:`Problem` naming the field.
    """
    if len(body) > MAX_BODY:
        raise Problem(413, "Request too large", f"the body exceeds {MAX_BODY} bytes")
    if not body.strip():
        raise invalid([("body", 'empty; send a JSON object {"inputs": {...}}')])
    try:
        data = json.loads(body, parse_int=_parse_int)
    except UnicodeDecodeError:
        raise invalid([("body", "not UTF-8 text")], "Malformed JSON") from None
    except json.JSONDecodeError as e:
        msg = f"malformed JSON: {e.msg} at line {e.lineno}, column {e.colno}"
        raise invalid([("body", msg)], "Malformed JSON") from None
    except RecursionError:
        raise invalid([("body", "JSON nested too deeply")], "Malformed JSON") from None
    if not isinstance(data, dict):
        raise invalid([("body", f'must be a JSON object {{"inputs": {{...}}}}, got {_kind(data)}')])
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
    if errors:
        raise invalid(errors)
    inputs = dict(data["inputs"])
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


def _parse_int(literal: str) -> int | float:
    """An integer literal, bounded before conversion: a longer one is +-inf, which every key
    then refuses by name ("Input should be a finite number")."""
    if len(literal.lstrip("-")) > MAX_INT_DIGITS:
        return -math.inf if literal.startswith("-") else math.inf
    return int(literal)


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


def submit(svc: Service, process: str, body: bytes) -> Job:
    """Validate, check the budgets, answer from an identical earlier job or queue a new one."""
    if process not in process_names():
        raise KeyError(process)
    case = parse_execute(process, body)
    check_budget(case, svc.settings)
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
        queued = svc.store.count_queue()
        retry = max(1, math.ceil(svc.settings.poll_seconds * 10))
        raise Problem(
            503,
            "Queue full",
            f"{queued} jobs are waiting, the limit is {svc.settings.max_queued} "
            "(WENOSPH_MAX_QUEUED); retry later",
            type=QUEUE_FULL,
            headers={"Retry-After": str(retry)},
            limit={"name": "queued", "limit": svc.settings.max_queued, "queued": queued},
        )
    return job


def settle(store: Store, jobs_dir: Path, job: Job, src: Job) -> None:
    """A follower takes its finished source's outcome: a copy of its files, or its failure."""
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


def damage(svc: Service, job: Job, digest: tuple[str, ...] | str = ()) -> str | None:
    """What is wrong with a successful job's files, or None: each recorded file present with
    its recorded size, result.json (and the names in ``digest``, or ``"all"``) with its
    recorded SHA-256. A job finished before manifests were recorded: result.json must parse."""
    folder = svc.job_dir(job.id)
    recorded = job.files_manifest()
    if recorded is None:
        try:
            json.loads((folder / "result.json").read_text())
        except (OSError, ValueError) as e:
            return f"result.json is unreadable ({type(e).__name__})"
        return None
    wanted = "all" if digest == "all" else ("result.json", *digest)
    todo = wanted if wanted == "all" else tuple(n for n in wanted if not svc.verified(folder / n))
    problems = files.check_manifest(folder, recorded, todo)
    if not problems:
        for name in recorded if todo == "all" else todo:
            svc.mark_verified(folder / name)
    return "; ".join(problems) or None


def check_files(svc: Service, job: Job, digest: tuple[str, ...] | str = ()) -> Job:
    """The job as it is if its files are whole; else marked damaged (failed, never reused)."""
    problem = damage(svc, job, digest)
    if problem is None:
        return job
    log.error("job %s: result files damaged: %s", job.id, problem)
    msg = (
        f"damaged: its result files changed after it finished ({problem}); they are not served "
        "and never reused: submit the case again to compute it anew"
    )
    return svc.store.mark_damaged(job.id, msg) or job


def _reuse(svc: Service, new: JobCreate) -> Job | None:
    """A new successful job whose files are linked from an earlier one of the same spec hash.

    The earlier job's files are checked whole (sizes and SHA-256) first: a damaged job is
    marked so and never copied.
    """
    import uuid

    for src in svc.store.find_successful(new.spec_hash):
        if check_files(svc, src, "all").status != "successful":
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
