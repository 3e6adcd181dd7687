"""The job table, which is also the queue (SQLite through SQLModel).

One row per job. Every change of state is one conditional SQL statement, so that any number of API
and worker processes can share the database file:

* claim: ``UPDATE ... WHERE id = (SELECT ... status = 'accepted' ORDER BY created LIMIT 1) AND
  status = 'accepted' RETURNING id``; SQLite runs one statement under its write lock, so two
  workers never receive the same job;
* every later write of a worker names its (job, worker, attempt) and ``status = 'running'``: a
  worker whose lease expired, or whose job was dismissed, changes nothing and learns it from the
  row count;
* the sweep re-queues running jobs whose lease expired (their worker died) and fails them with a
  clear message after their last attempt, so no job stays ``running`` forever.

Times are seconds since the epoch (REAL columns), shown as ISO 8601 by the API.
"""

from __future__ import annotations

import json
import os
import socket
import time
import uuid
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import Connection, event, text
from sqlalchemy.engine import Engine
from sqlalchemy.exc import OperationalError
from sqlmodel import Field, Session, SQLModel, col, create_engine, func, select

STATUSES = ("accepted", "running", "successful", "failed", "dismissed")
FINAL = ("successful", "failed", "dismissed")


class JobBase(SQLModel):
    process: str = Field(index=True, description="process id: a problem of the registry, or study")
    name: str = Field(description="the case's name")
    spec: str = Field(description="the validated case as JSON")
    spec_hash: str = Field(index=True, description="engine.case_hash of the validated case")


class JobCreate(JobBase):
    """What the API hands the store for a new job."""

    max_attempts: int = 3


class Job(JobBase, table=True):
    """A job row: the queue entry, its lease and its public status."""

    id: str = Field(primary_key=True)
    status: str = Field(default="accepted", index=True)
    progress: int = 0
    message: str = ""
    created: float = Field(index=True)
    updated: float
    started: float | None = None
    finished: float | None = None
    attempts: int = 0
    max_attempts: int = 3
    worker: str | None = None
    lease_expires: float | None = None
    reused_from: str | None = None
    #: JSON {file name: {size, sha256}} of the result folder, recorded when the job finished
    manifest: str | None = None
    #: a job waiting for an identical one (that job's id) instead of computing it again
    attached_to: str | None = Field(default=None, index=True)
    #: JSON {file name: {reason, repair}} of a successful job's files found damaged: not
    #: served until restored from an intact copy (``repair``: the job recomputing the case)
    damaged: str | None = None

    def files_manifest(self) -> dict[str, dict[str, Any]] | None:
        return json.loads(self.manifest) if self.manifest else None

    def damaged_files(self) -> dict[str, dict[str, Any]]:
        return json.loads(self.damaged) if self.damaged else {}

    def case_spec(self) -> dict[str, Any]:
        return json.loads(self.spec)


class Worker(SQLModel, table=True):
    """A worker process seen recently (for /health)."""

    id: str = Field(primary_key=True)
    host: str
    pid: int
    started: float
    seen: float = Field(index=True)
    job: str | None = None
    #: running its start-up case (Settings.warmup): compiling or loading kernels
    warming: bool = False


class WebSession(SQLModel, table=True):
    """A login of the web pages: the SHA-256 of its cookie (never the cookie), its expiry, and
    a digest of the token it was made with (a changed token ends it)."""

    id: str = Field(primary_key=True)
    token: str
    created: float
    expires: float = Field(index=True)


def make_engine(db_path: Path) -> Engine:
    """An SQLAlchemy engine on the database file, in WAL mode with a busy timeout."""
    engine = create_engine(
        f"sqlite:///{db_path}",
        connect_args={"timeout": 30.0, "check_same_thread": False},
    )

    @event.listens_for(engine, "connect")
    def _pragmas(dbapi_conn, _record) -> None:  # pragma: no cover - trivial
        cur = dbapi_conn.cursor()
        # WAL: readers never block the writer; busy_timeout: writers wait for the lock instead of
        # failing at once (a worker's progress write and the API's insert may meet)
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA busy_timeout=30000")
        cur.execute("PRAGMA synchronous=NORMAL")
        cur.close()

    return engine


class DatabaseDamaged(RuntimeError):
    """The job database cannot be used; str() says in one line what is wrong and what to do."""


def check_database(db_path: Path) -> None:
    """Refuse a damaged job database before anything uses it (SQLite's integrity check).

    A missing file is fine (a new one is created). Raises :class:`DatabaseDamaged` with one
    line naming the file, the fault and the remedy.
    """
    import sqlite3

    db_path = Path(db_path)
    if not db_path.exists():
        return
    remedy = (
        f"move it aside (mv {db_path} {db_path}.damaged, and its -wal and -shm files) and start "
        "again: a new, empty job database is created; the result folders stay on disk, and the "
        "start-up names those no job knows"
    )
    try:
        con = sqlite3.connect(db_path, timeout=30.0)
        try:
            rows = con.execute("PRAGMA integrity_check").fetchall()
            names = con.execute("SELECT name FROM sqlite_master WHERE type = 'table'").fetchall()
        finally:
            con.close()
        tables = {r[0] for r in names}
    except sqlite3.DatabaseError as e:  # not a database, malformed, unreadable
        raise DatabaseDamaged(f"the job database {db_path} is damaged ({e}); {remedy}") from None
    problems = [r[0] for r in rows if r[0] != "ok"]
    if problems:
        first = problems[0] + (f" and {len(problems) - 1} more" if len(problems) > 1 else "")
        raise DatabaseDamaged(
            f"the job database {db_path} is damaged (integrity check: {first}); {remedy}"
        )
    if tables and "job" not in tables:
        raise DatabaseDamaged(
            f"{db_path} is an SQLite database but not a wenosph job database (no job table); "
            "point WENOSPH_DATA_DIR elsewhere or move the file aside"
        )


def new_worker_id() -> str:
    return f"{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:6]}"


class Store:
    """The job database of one data directory."""

    def __init__(self, db_path: Path, check: bool = True):
        self.db_path = Path(db_path)
        self.db_path.parent.mkdir(parents=True, exist_ok=True)
        if check:
            check_database(self.db_path)
        self.engine = make_engine(self.db_path)
        self._init()

    def job_ids(self) -> set[str]:
        with self.session() as s:
            return set(s.exec(select(Job.id)).all())

    def _init(self) -> None:
        # several processes may start at once on a fresh directory: create_all checks first,
        # but two can still race to CREATE TABLE; the loser finds the tables on its retry
        for attempt in range(5):
            try:
                SQLModel.metadata.create_all(self.engine)
                self._add_columns()
                return
            except OperationalError:
                if attempt == 4:
                    raise
                time.sleep(0.2 * (attempt + 1))

    #: columns added since the first release, by table: a database of an earlier version
    #: gets them
    ADDED_COLUMNS = {
        "job": {"manifest": "TEXT", "attached_to": "VARCHAR", "damaged": "TEXT"},
        "worker": {"warming": "BOOLEAN NOT NULL DEFAULT 0"},
    }

    def _add_columns(self) -> None:
        with self.write() as c:
            for table, columns in self.ADDED_COLUMNS.items():
                have = {row[1] for row in c.execute(text(f"PRAGMA table_info({table})")).all()}
                for name, kind in columns.items():
                    if name not in have:
                        c.execute(text(f"ALTER TABLE {table} ADD COLUMN {name} {kind}"))

    def close(self) -> None:
        self.engine.dispose()

    @contextmanager
    def session(self) -> Iterator[Session]:
        with Session(self.engine, expire_on_commit=False) as s:
            yield s

    @contextmanager
    def write(self) -> Iterator[Connection]:
        """A transaction for raw statements (committed on exit, rolled back on error)."""
        with self.engine.begin() as conn:
            yield conn

    # ---- API side -------------------------------------------------------------------------

    def create(self, new: JobCreate, *, status: str = "accepted", **extra: Any) -> Job:
        now = time.time()
        job = Job(
            id=extra.pop("id", None) or uuid.uuid4().hex,
            created=now,
            updated=now,
            status=status,
            **new.model_dump(),
            **extra,
        )
        with self.session() as s:
            s.add(job)
            s.commit()
        return job

    def create_queued(self, new: JobCreate, max_queued: int, attach: bool = True) -> Job | None:
        """Queue a new job unless the queue is full, in one statement (atomic under SQLite's
        write lock: concurrent submissions never overshoot ``max_queued``).

        With ``attach``, a job identical to one already queued or running (same spec hash) is
        attached to it instead: it waits for that job's result rather than computing it again.
        Attached jobs wait too: they count toward ``max_queued`` like queued ones, so identical
        submissions cannot grow the table past it. Returns the new row, or None when full.
        """
        now = time.time()
        row = None
        with self.write() as c:
            row = c.execute(
                text(
                    "WITH src AS (SELECT id FROM job WHERE :attach AND spec_hash = :hash"
                    "             AND status IN ('accepted', 'running') AND attached_to IS NULL"
                    "             ORDER BY created, rowid LIMIT 1)"
                    " INSERT INTO job (id, process, name, spec, spec_hash, status, progress,"
                    "  message, created, updated, attempts, max_attempts, attached_to)"
                    " SELECT :id, :process, :name, :spec, :hash, 'accepted', 0,"
                    "  CASE WHEN src.id IS NULL THEN '' ELSE 'attached to job ' || src.id ||"
                    "   ', which runs the identical validated case' END,"
                    "  :now, :now, 0, :max_attempts, src.id"
                    " FROM (SELECT 1) LEFT JOIN src ON 1"
                    " WHERE (SELECT count(*) FROM job WHERE status = 'accepted') < :max_queued"
                    " RETURNING id"
                ),
                {
                    "attach": 1 if attach else 0,
                    "id": uuid.uuid4().hex,
                    "process": new.process,
                    "name": new.name,
                    "spec": new.spec,
                    "hash": new.spec_hash,
                    "now": now,
                    "max_attempts": new.max_attempts,
                    "max_queued": max_queued,
                },
            ).first()
        return self.get(row[0]) if row else None

    def followers_of(self, src: str) -> list[Job]:
        with self.session() as s:
            q = select(Job).where(Job.attached_to == src, Job.status == "accepted")
            return list(s.exec(q.order_by(col(Job.created))).all())

    def detach_followers(self, src: str, why: str) -> str | None:
        """``src`` will not give its result (dismissed, gone, damaged): its oldest waiting
        follower becomes a queued job of its own (it was accepted: no queue limit) and the
        others wait for that one. Returns the promoted job's id."""
        now = time.time()
        with self.write() as c:
            row = c.execute(
                text(
                    "UPDATE job SET attached_to = NULL, message = :m, updated = :now"
                    " WHERE id = (SELECT id FROM job WHERE attached_to = :src"
                    "             AND status = 'accepted' ORDER BY created, rowid LIMIT 1)"
                    " RETURNING id"
                ),
                {"src": src, "now": now, "m": f"queued: {why}"[:500]},
            ).first()
            if row is None:
                return None
            c.execute(
                text(
                    "UPDATE job SET attached_to = :new, updated = :now,"
                    " message = 'attached to job ' || :new || ', which runs the identical"
                    " validated case'"
                    " WHERE attached_to = :src AND status = 'accepted'"
                ),
                {"src": src, "new": row[0], "now": now},
            )
        return row[0]

    def settle_follower(
        self, job_id: str, src: Job, status: str, message: str, manifest: str | None = None
    ) -> bool:
        """A follower takes its source's outcome: 'successful' (its files were copied) or
        'failed'. False if the follower changed meanwhile (dismissed, detached)."""
        now = time.time()
        with self.write() as c:
            r = c.execute(
                text(
                    "UPDATE job SET status = :st, message = :m, progress = :p, updated = :now,"
                    " started = COALESCE(started, :now), finished = :now, attached_to = NULL,"
                    " reused_from = :rf, manifest = :manifest"
                    " WHERE id = :id AND status = 'accepted' AND attached_to = :src"
                ),
                {
                    "st": status,
                    "m": message[:2000],
                    "p": 100 if status == "successful" else 0,
                    "now": now,
                    "rf": src.id if status == "successful" else None,
                    "manifest": manifest,
                    "id": job_id,
                    "src": src.id,
                },
            )
            return r.rowcount == 1

    def count_queue(self) -> int:
        """Jobs waiting for a worker (attached ones wait for another job, not in the queue)."""
        with self.session() as s:
            q = select(func.count()).select_from(Job).where(Job.status == "accepted")
            return int(s.exec(q.where(col(Job.attached_to).is_(None))).one())

    def get(self, job_id: str) -> Job | None:
        with self.session() as s:
            return s.get(Job, job_id)

    def jobs(
        self,
        statuses: Sequence[str] = (),
        processes: Sequence[str] = (),
        limit: int = 100,
        offset: int = 0,
    ) -> tuple[list[Job], int]:
        """Jobs newest first, and how many match the filters in total."""
        q = select(Job)
        n = select(func.count()).select_from(Job)
        if statuses:
            q = q.where(col(Job.status).in_(statuses))
            n = n.where(col(Job.status).in_(statuses))
        if processes:
            q = q.where(col(Job.process).in_(processes))
            n = n.where(col(Job.process).in_(processes))
        q = q.order_by(col(Job.created).desc(), col(Job.id)).offset(offset).limit(limit)
        with self.session() as s:
            return list(s.exec(q).all()), int(s.exec(n).one())

    def count(self, status: str) -> int:
        with self.session() as s:
            q = select(func.count()).select_from(Job).where(Job.status == status)
            return int(s.exec(q).one())

    def find_successful(self, spec_hash: str) -> list[Job]:
        """Successful jobs of this spec hash, newest first."""
        q = (
            select(Job)
            .where(Job.spec_hash == spec_hash, Job.status == "successful")
            .order_by(col(Job.finished).desc())
        )
        with self.session() as s:
            return list(s.exec(q).all())

    def dismiss(self, job_id: str) -> Job | None:
        """Mark a job dismissed (whatever its state). None if there is no such job.

        A queued job is then never claimed; its running worker sees the row change at its next
        progress write or heartbeat and stops; the caller removes the job's files.
        """
        now = time.time()
        with self.write() as c:
            c.execute(
                text(
                    "UPDATE job SET status = 'dismissed', message = :msg, updated = :now,"
                    " finished = COALESCE(finished, :now), lease_expires = NULL"
                    " WHERE id = :id AND status != 'dismissed'"
                ),
                {"id": job_id, "now": now, "msg": "dismissed by the client"},
            )
        return self.get(job_id)

    # ---- worker side ----------------------------------------------------------------------

    def claim(self, worker: str, lease_seconds: float) -> Job | None:
        """Atomically take the oldest accepted job for ``worker``; None if the queue is empty."""
        now = time.time()
        with self.write() as c:
            row = c.execute(
                text(
                    "UPDATE job SET status = 'running', worker = :w, attempts = attempts + 1,"
                    " started = COALESCE(started, :now), lease_expires = :exp, updated = :now,"
                    " progress = 0, message = 'claimed by worker ' || :w"
                    " WHERE id = (SELECT id FROM job WHERE status = 'accepted'"
                    "             AND attached_to IS NULL ORDER BY created, rowid LIMIT 1)"
                    " AND status = 'accepted' RETURNING id"
                ),
                {"w": worker, "now": now, "exp": now + lease_seconds},
            ).first()
        return self.get(row[0]) if row else None

    def renew(
        self,
        job: Job,
        lease_seconds: float,
        progress: int | None = None,
        message: str | None = None,
    ) -> bool:
        """Extend the lease (and write progress); False if the job is no longer this worker's."""
        now = time.time()
        sets = "lease_expires = :exp, updated = :now"
        params: dict[str, Any] = {
            "id": job.id,
            "w": job.worker,
            "a": job.attempts,
            "now": now,
            "exp": now + lease_seconds,
        }
        if progress is not None:
            sets += ", progress = :p"
            params["p"] = max(0, min(100, int(progress)))
        if message is not None:
            sets += ", message = :m"
            params["m"] = message[:500]
        with self.write() as c:
            r = c.execute(
                text(
                    f"UPDATE job SET {sets} WHERE id = :id AND worker = :w AND attempts = :a"
                    " AND status = 'running'"
                ),
                params,
            )
            return r.rowcount == 1

    @contextmanager
    def finishing(
        self, job: Job, message: str, manifest: dict[str, Any] | None = None
    ) -> Iterator[bool]:
        """Mark ``job`` successful inside a write transaction; yields whether it is still ours.

        While the block runs the database's write lock is held, so a dismissal cannot come
        between the block's work (moving the result folder into place) and the commit. An
        exception in the block rolls the status change back. ``manifest`` is the result
        folder's files with their sizes and SHA-256 (checked before they are served or reused).
        """
        with self.write() as c:
            yield self._transition(
                c,
                job,
                "status = 'successful', progress = 100, message = :m, finished = :now,"
                " updated = :now, lease_expires = NULL, manifest = :manifest",
                message,
                manifest=json.dumps(manifest, sort_keys=True) if manifest is not None else None,
            )

    def mark_damaged(self, job_id: str, message: str) -> Job | None:
        """A successful job whose files are damaged: failed, with ``message`` (never reused)."""
        now = time.time()
        with self.write() as c:
            c.execute(
                text(
                    "UPDATE job SET status = 'failed', message = :m, updated = :now"
                    " WHERE id = :id AND status = 'successful'"
                ),
                {"id": job_id, "m": message[:2000], "now": now},
            )
        return self.get(job_id)

    def set_damaged(self, job_id: str, damaged: dict[str, Any], message: str) -> Job | None:
        """Record which files of a successful job are damaged (none: the job is whole again)."""
        now = time.time()
        with self.write() as c:
            c.execute(
                text(
                    "UPDATE job SET damaged = :d, message = :m, updated = :now"
                    " WHERE id = :id AND status = 'successful'"
                ),
                {
                    "id": job_id,
                    "d": json.dumps(damaged, sort_keys=True) if damaged else None,
                    "m": message[:2000],
                    "now": now,
                },
            )
        return self.get(job_id)

    def replace_file(
        self, job_id: str, name: str, record: dict[str, Any], source: str
    ) -> Job | None:
        """A damaged file of a successful job restored from job ``source``: its manifest entry
        becomes the copy's, and the file is no longer damaged (one statement, under the write
        lock, so that concurrent repairs of other files of the job are kept)."""
        with self.write() as c:
            row = c.execute(
                text("SELECT manifest, damaged FROM job WHERE id = :id AND status = 'successful'"),
                {"id": job_id},
            ).first()
            if row is None:
                return None
            manifest = json.loads(row[0]) if row[0] else {}
            damaged = json.loads(row[1]) if row[1] else {}
            manifest[name] = record
            damaged.pop(name, None)
            if damaged:
                names = ", ".join(sorted(damaged))
                msg = f"successful; damaged: {names} (being recomputed); {name} restored"
            else:
                msg = f"successful; its damaged files were restored from job {source}"
            c.execute(
                text(
                    "UPDATE job SET manifest = :mf, damaged = :d, message = :m, updated = :now"
                    " WHERE id = :id AND status = 'successful'"
                ),
                {
                    "id": job_id,
                    "mf": json.dumps(manifest, sort_keys=True),
                    "d": json.dumps(damaged, sort_keys=True) if damaged else None,
                    "m": msg,
                    "now": time.time(),
                },
            )
        return self.get(job_id)

    def active_of(self, spec_hash: str) -> Job | None:
        """The oldest queued or running job of this spec hash that computes it (not attached)."""
        q = (
            select(Job)
            .where(Job.spec_hash == spec_hash, col(Job.status).in_(("accepted", "running")))
            .where(col(Job.attached_to).is_(None))
            .order_by(col(Job.created))
        )
        with self.session() as s:
            return s.exec(q).first()

    def note(self, job_id: str, message: str) -> None:
        """Set the message of a queued job (why it was queued)."""
        with self.write() as c:
            c.execute(
                text("UPDATE job SET message = :m WHERE id = :id AND status = 'accepted'"),
                {"id": job_id, "m": message[:500]},
            )

    def damaged_of(self, spec_hash: str) -> list[Job]:
        """Successful jobs of this spec hash with damaged files."""
        q = select(Job).where(
            Job.spec_hash == spec_hash, Job.status == "successful", col(Job.damaged).is_not(None)
        )
        with self.session() as s:
            return list(s.exec(q).all())

    def fail(self, job: Job, message: str) -> bool:
        with self.write() as c:
            return self._transition(
                c,
                job,
                "status = 'failed', message = :m, finished = :now, updated = :now,"
                " lease_expires = NULL",
                message[:2000],
            )

    def release(self, job: Job, message: str) -> bool:
        """Put a running job back in the queue (its worker is shutting down); not an attempt."""
        with self.write() as c:
            return self._transition(
                c,
                job,
                "status = 'accepted', worker = NULL, lease_expires = NULL,"
                " attempts = attempts - 1, progress = 0, message = :m, updated = :now",
                message,
            )

    @staticmethod
    def _transition(c, job: Job, assignments: str, message: str, **params: Any) -> bool:
        """One guarded state change of a running job: applied only while the row still names
        this worker and attempt and the job is running; True if it was applied.

        ``assignments`` is one of this module's constant SET clauses, never user input.
        """
        r = c.execute(
            text(
                f"UPDATE job SET {assignments}"
                " WHERE id = :id AND worker = :w AND attempts = :a AND status = 'running'"
            ),
            {
                "id": job.id,
                "w": job.worker,
                "a": job.attempts,
                "now": time.time(),
                "m": message,
                **params,
            },
        )
        return r.rowcount == 1

    def sweep(self) -> tuple[list[str], list[str]]:
        """Re-queue or fail running jobs whose lease expired: (re-queued ids, failed ids)."""
        now = time.time()
        with self.write() as c:
            requeued = c.execute(
                text(
                    "UPDATE job SET status = 'accepted', lease_expires = NULL, progress = 0,"
                    " updated = :now, message = 're-queued: worker ' || COALESCE(worker, '?')"
                    " || ' was lost (no heartbeat) during attempt ' || attempts || ' of '"
                    " || max_attempts, worker = NULL"
                    " WHERE status = 'running' AND lease_expires < :now"
                    " AND attempts < max_attempts RETURNING id"
                ),
                {"now": now},
            ).all()
            failed = c.execute(
                text(
                    "UPDATE job SET status = 'failed', lease_expires = NULL, finished = :now,"
                    " updated = :now, message = 'failed: its worker was lost (no heartbeat)'"
                    " || ' in each of ' || attempts || ' attempts; last worker '"
                    " || COALESCE(worker, '?')"
                    " WHERE status = 'running' AND lease_expires < :now"
                    " AND attempts >= max_attempts RETURNING id"
                ),
                {"now": now},
            ).all()
        return [r[0] for r in requeued], [r[0] for r in failed]

    def release_worker(self, worker: str, why: str) -> tuple[list[str], list[str]]:
        """Re-queue (or fail, after its last attempt) the job of a worker known to be dead, at
        once rather than when its lease expires: (re-queued ids, failed ids). The attempt
        counts: the job was running when its worker died."""
        now = time.time()
        why = why[:300]
        with self.write() as c:
            requeued = c.execute(
                text(
                    "UPDATE job SET status = 'accepted', lease_expires = NULL, progress = 0,"
                    " updated = :now, message = 're-queued: ' || :why || ' during attempt '"
                    " || attempts || ' of ' || max_attempts, worker = NULL"
                    " WHERE status = 'running' AND worker = :w AND attempts < max_attempts"
                    " RETURNING id"
                ),
                {"now": now, "w": worker, "why": why},
            ).all()
            failed = c.execute(
                text(
                    "UPDATE job SET status = 'failed', lease_expires = NULL, finished = :now,"
                    " updated = :now, message = 'failed: ' || :why || ' in its last attempt ('"
                    " || attempts || ' of ' || max_attempts || ')'"
                    " WHERE status = 'running' AND worker = :w AND attempts >= max_attempts"
                    " RETURNING id"
                ),
                {"now": now, "w": worker, "why": why},
            ).all()
            c.execute(text("DELETE FROM worker WHERE id = :w"), {"w": worker})
        return [r[0] for r in requeued], [r[0] for r in failed]

    def running_attempts(self) -> set[tuple[str, int]]:
        """(job id, attempt) of every running job."""
        with self.session() as s:
            rows = s.exec(select(Job.id, Job.attempts).where(Job.status == "running")).all()
        return {(i, a) for i, a in rows}

    # ---- web sessions ---------------------------------------------------------------------

    def add_session(self, digest: str, token: str, seconds: float) -> None:
        now = time.time()
        with self.write() as c:
            c.execute(text("DELETE FROM websession WHERE expires < :now"), {"now": now})
            c.execute(
                text(
                    "INSERT INTO websession (id, token, created, expires)"
                    " VALUES (:id, :token, :now, :exp)"
                ),
                {"id": digest, "token": token, "now": now, "exp": now + seconds},
            )

    def session_valid(self, digest: str, token: str) -> bool:
        with self.session() as s:
            row = s.get(WebSession, digest)
        return row is not None and row.token == token and row.expires > time.time()

    def drop_session(self, digest: str) -> None:
        with self.write() as c:
            c.execute(text("DELETE FROM websession WHERE id = :id"), {"id": digest})

    # ---- workers (for /health) ------------------------------------------------------------

    def worker_seen(
        self, worker: str, started: float, job: str | None = None, warming: bool = False
    ) -> None:
        now = time.time()
        host, pid = socket.gethostname(), os.getpid()
        with self.write() as c:
            c.execute(
                text(
                    "INSERT INTO worker (id, host, pid, started, seen, job, warming)"
                    " VALUES (:id, :host, :pid, :started, :now, :job, :warming)"
                    " ON CONFLICT(id) DO UPDATE SET seen = :now, job = :job, warming = :warming"
                ),
                {
                    "id": worker,
                    "host": host,
                    "pid": pid,
                    "started": started,
                    "now": now,
                    "job": job,
                    "warming": warming,
                },
            )

    def worker_gone(self, worker: str) -> None:
        with self.write() as c:
            c.execute(text("DELETE FROM worker WHERE id = :id"), {"id": worker})

    def workers_alive(self, within: float) -> list[Worker]:
        with self.session() as s:
            q = select(Worker).where(Worker.seen >= time.time() - within)
            return list(s.exec(q).all())
