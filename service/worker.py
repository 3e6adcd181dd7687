"""``wenosph worker``: a process that claims queued jobs, runs the engine and writes results.

Loop: sweep expired leases, claim the oldest accepted job (atomically, see :mod:`service.store`),
run it, write its files to ``tmp/<job>.<attempt>/`` and, holding the database's write lock, move
the folder to ``jobs/<job>/`` and mark the job successful. Meanwhile

* a heartbeat thread renews the job's lease every WENOSPH_HEARTBEAT_SECONDS; if the renewal finds
  the job no longer this worker's (dismissed, or re-queued after a lost lease) the run is asked
  to stop;
* the engine's progress callback writes progress and message to the row, at most every
  WENOSPH_PROGRESS_SECONDS, and returns True (stop) once the job was dismissed or the worker is
  shutting down;
* SIGTERM or SIGINT stops the worker after the current step: its running job saves a
  checkpoint and goes back to the queue without using up an attempt;
* every WENOSPH_CHECKPOINT_SECONDS the run's state is saved (``checkpoints/<job>/``, HDF5,
  atomically: :mod:`wenosph.output.checkpoint`); a job claimed again resumes from it and ends
  exactly as an uninterrupted run (:mod:`engine.checkpoint`);
* a job that ran longer than WENOSPH_MAX_JOB_SECONDS (its earlier attempts' time counted from
  its checkpoint) fails, with a message saying so.

With WENOSPH_WARMUP (on by default) a worker first runs the default vortex case for a few
steps (``engine.problems.WARMUP_CASE``), so that the kernels a default case needs are compiled,
or loaded from Numba's cache, before a job waits on them: about a minute on a fresh checkout, a
few seconds with the cache. /health counts the workers still at it (``warming``); a job queued
meanwhile starts when it ends.

A worker killed outright (kill -9, lost machine) stops renewing its lease; the next sweep (by
any worker or the API) re-queues the job, or fails it after its last attempt; a supervising
``wenosph serve`` re-queues it as soon as it sees the process gone.

Numba threads: ``NUMBA_NUM_THREADS`` if set, else WENOSPH_NUMBA_THREADS, else the cores divided
among WENOSPH_WORKERS worker processes (at least one each), so workers do not oversubscribe.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sqlalchemy.exc import OperationalError

from wenosph.output import files

from .settings import Settings, get_settings
from .store import DatabaseDamaged, Job, Store, new_worker_id

log = logging.getLogger("wenosph.worker")


class WallClockExceeded(RuntimeError):
    """The job ran longer than WENOSPH_MAX_JOB_SECONDS (over its attempts)."""


class JobClock:
    """Wall seconds a job has run: those of earlier attempts (from its checkpoint) plus this
    attempt's, against the limit."""

    def __init__(self, limit: float, spent: float = 0.0):
        self.limit = limit
        self.spent = spent
        self.start = time.monotonic()

    def elapsed(self) -> float:
        return self.spent + time.monotonic() - self.start

    def check(self, where: str) -> None:
        elapsed = self.elapsed()
        if elapsed > self.limit:
            raise WallClockExceeded(
                f"the job ran {elapsed:.0f} s, over its wall-clock limit of {self.limit:g} s "
                f"(WENOSPH_MAX_JOB_SECONDS); stopped at {where}"
            )


def set_numba_threads(settings: Settings) -> int:
    """Size this process's Numba pool (never above the pool numba was started with)."""
    import numba

    if "NUMBA_NUM_THREADS" in os.environ and not settings.numba_threads:
        n = numba.config.NUMBA_NUM_THREADS
    else:
        n = min(settings.worker_threads(), numba.config.NUMBA_NUM_THREADS)
    numba.set_num_threads(n)
    return n


class Heartbeat(threading.Thread):
    """Renews a job's lease; sets ``lost`` when the job stopped being this worker's."""

    def __init__(
        self, store: Store, job: Job, settings: Settings, lost: threading.Event, started: float
    ):
        super().__init__(name=f"heartbeat-{job.id[:8]}", daemon=True)
        self.store, self.job, self.settings, self.lost = store, job, settings, lost
        self.started = started
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.wait(self.settings.heartbeat_seconds):
            try:
                if not self.store.renew(self.job, self.settings.lease_seconds):
                    self.lost.set()
                    return
                self.store.worker_seen(self.job.worker or "?", self.started, self.job.id)
            except Exception:  # a locked or busy database: try again at the next beat
                log.exception("heartbeat of job %s failed", self.job.id)

    def stop(self) -> None:
        self.done.set()
        self.join()


class JobWorker:
    """The claim-run-write loop of one worker process."""

    def __init__(
        self,
        settings: Settings,
        store: Store | None = None,
        worker_id: str | None = None,
    ):
        self.settings = settings
        self.store = store or Store(settings.db_path)
        self.id = worker_id or new_worker_id()
        self.stop = threading.Event()
        self.started = time.time()
        self._last_housekeeping = 0.0
        self._dask_client: Any = None
        self._dask_cluster: Any = None
        settings.jobs_dir.mkdir(parents=True, exist_ok=True)
        settings.tmp_dir.mkdir(parents=True, exist_ok=True)
        settings.checkpoints_dir.mkdir(parents=True, exist_ok=True)

    # ---- loop ---------------------------------------------------------------------------

    def loop(self, max_jobs: int | None = None) -> int:
        """Claim and run jobs until stopped (or ``max_jobs`` are done); returns jobs run."""
        done = 0
        log.info("worker %s on %s", self.id, Path(self.settings.data_dir).resolve())
        try:
            if self.settings.warmup:
                self.warm_up()
            while not self.stop.is_set() and (max_jobs is None or done < max_jobs):
                try:
                    self.housekeeping()
                    job = self.store.claim(self.id, self.settings.lease_seconds)
                except OperationalError:  # locked beyond the busy timeout, or a full disk
                    log.exception("worker %s: the job database is unavailable", self.id)
                    self.stop.wait(max(1.0, self.settings.poll_seconds))
                    continue
                if job is None:
                    self.stop.wait(self.settings.poll_seconds)
                    continue
                self.run_job(job)
                done += 1
        finally:
            self.store.worker_gone(self.id)
            self.close()
        return done

    def warm_up(self) -> float | None:
        """Run engine.problems.WARMUP_CASE before the first claim; returns its seconds (None: it
        failed or was stopped, which is logged and changes nothing else). The worker reports
        itself warming meanwhile, from a thread (the run holds the main one)."""
        from engine import RunCancelled, load_case, run
        from engine.problems import WARMUP_CASE

        t0 = time.perf_counter()
        beating = threading.Event()

        def beat() -> None:
            while not beating.wait(self.settings.heartbeat_seconds):
                try:
                    self.store.worker_seen(self.id, self.started, warming=True)
                except OperationalError:
                    log.warning("worker %s: heartbeat during the warm-up failed", self.id)

        self.store.worker_seen(self.id, self.started, warming=True)  # before the run starts
        thread = threading.Thread(target=beat, name="warm-up heartbeat", daemon=True)
        thread.start()
        log.info("worker %s warming up: %s", self.id, WARMUP_CASE)
        try:
            run(load_case(WARMUP_CASE), lambda p: self.stop.is_set())
        except RunCancelled:
            log.info("worker %s: warm-up stopped", self.id)
            return None
        except Exception:
            log.exception("worker %s: the warm-up failed; jobs run regardless", self.id)
            return None
        finally:
            beating.set()
            thread.join()
            self.store.worker_seen(self.id, self.started, warming=False)
        seconds = time.perf_counter() - t0
        log.info("worker %s warmed up in %.1f s", self.id, seconds)
        return seconds

    def housekeeping(self, force: bool = False) -> None:
        """Sweep expired leases, remove orphaned temporary folders, report this worker alive."""
        now = time.monotonic()
        if not force and now - self._last_housekeeping < self.settings.heartbeat_seconds:
            return
        self._last_housekeeping = now
        supervisor = os.environ.get("WENOSPH_SUPERVISOR_PID")
        if supervisor and os.getppid() != int(supervisor):
            log.warning("supervisor %s is gone: stopping", supervisor)
            self.stop.set()
            return
        self.store.worker_seen(self.id, self.started)
        requeued, failed = self.store.sweep()
        for j in requeued:
            log.warning("job %s re-queued: its worker stopped renewing its lease", j)
        for j in failed:
            log.warning("job %s failed: its worker was lost on its last attempt", j)
        running = self.store.running_attempts()
        for p in self.settings.tmp_dir.iterdir():
            job_id, _, attempt = p.name.partition(".")
            if (job_id, int(attempt) if attempt.isdigit() else -1) not in running:
                files.remove_folder(p) if p.is_dir() else p.unlink(missing_ok=True)
        # a checkpoint is kept while its job may still run (queued again, or running)
        for p in self.settings.checkpoints_dir.iterdir():
            job = self.store.get(p.name)
            if job is None or job.status not in ("accepted", "running"):
                files.remove_folder(p) if p.is_dir() else p.unlink(missing_ok=True)

    # ---- one job ------------------------------------------------------------------------

    def run_job(self, job: Job) -> str:
        """Run one claimed job to its end; returns the job's resulting status for this worker."""
        log.info(
            "worker %s claimed job %s attempt %d (%s)", self.id, job.id, job.attempts, job.name
        )
        lost = threading.Event()
        beat = Heartbeat(self.store, job, self.settings, lost, self.started)
        beat.start()
        tmp = self.settings.tmp_dir / f"{job.id}.{job.attempts}"
        try:
            return self._run(job, lost, tmp)
        finally:
            beat.stop()
            files.remove_folder(tmp)
            self.store.worker_seen(self.id, self.started, None)

    def checkpoint_dir(self, job: Job) -> Path:
        return self.settings.checkpoints_dir / job.id

    def _run(self, job: Job, lost: threading.Event, tmp: Path) -> str:
        from engine import CaseError, RunCancelled, RunFailed, load_case
        from engine.checkpoint import CheckpointMismatch

        t0 = time.perf_counter()
        cancelled = self._cancel_check(lost)
        hook = None
        try:
            case = load_case(job.case_spec())
            resume, note = self._resume_from(job, case)
            clock = JobClock(
                self.settings.max_job_seconds, resume.meta.get("seconds", 0.0) if resume else 0.0
            )
            progress = self._progress_writer(job, lost, cancelled, clock)
            hook = self._checkpointer(job, lost, clock)
            if not self.store.renew(
                job,
                self.settings.lease_seconds,
                0,
                note
                or f"setting up on worker {self.id} (a worker's first run loads or compiles the "
                "Numba kernels)",
            ):
                lost.set()
                return self._stopped(job, lost, "before it started")
            result = self.execute(job, case, progress, cancelled, checkpoint=hook, resume=resume)
        except RunCancelled as e:
            if not lost.is_set() and hook is not None:
                hook.flush()  # type: ignore[attr-defined]
            return self._stopped(job, lost, str(e))
        except CheckpointMismatch as e:  # read back, but not of this case: start afresh
            log.warning("job %s: %s; its checkpoint is removed", job.id, e)
            files.remove_folder(self.checkpoint_dir(job))
            self.store.release(job, f"re-queued: {e}; it starts again from step 0")
            return "released"
        except WallClockExceeded as e:
            self._failed(job, f"failed: {e}")
            log.warning("job %s: %s", job.id, e)
            return "failed"
        except RunFailed as e:
            self._failed(job, f"run failed: {e}")
            log.warning("job %s failed: %s", job.id, e)
            return "failed"
        except CaseError as e:  # stored specs were valid when accepted; an engine update may not
            self._failed(job, f"the case is no longer valid for this engine: {e}")
            return "failed"
        except Exception as e:
            log.error("job %s: %s", job.id, traceback.format_exc())
            self._failed(job, f"internal error while running: {type(e).__name__}: {e}")
            return "failed"
        seconds = time.perf_counter() - t0
        # a shutdown asked for now still writes the finished run; a dismissal does not
        if lost.is_set() or not self.store.renew(
            job, self.settings.lease_seconds, 99, "writing result files"
        ):
            lost.set()
            return self._stopped(job, lost, "after its run")
        try:
            files.remove_folder(tmp)
            files.write_result(result, tmp)
        except Exception as e:
            log.error("job %s: %s", job.id, traceback.format_exc())
            self.store.fail(job, f"internal error while writing results: {type(e).__name__}: {e}")
            return "failed"
        final = self.settings.jobs_dir / job.id
        message = f"done in {seconds:.1f} s"
        try:
            recorded = files.manifest(tmp)  # sizes and SHA-256, checked before serving
        except Exception as e:
            log.error("job %s: %s", job.id, traceback.format_exc())
            self._failed(job, f"internal error while recording results: {type(e).__name__}: {e}")
            return "failed"
        try:
            with self.store.finishing(job, message, recorded) as ours:
                if ours:
                    files.remove_folder(final)  # a stale folder of an abandoned attempt
                    os.replace(tmp, final)
        except Exception as e:  # the status change was rolled back
            log.error("job %s: %s", job.id, traceback.format_exc())
            self._failed(job, f"internal error while storing results: {type(e).__name__}: {e}")
            return "failed"
        if not ours:
            log.info("job %s was dismissed or taken over; its results are discarded", job.id)
            return "discarded"
        files.remove_folder(self.checkpoint_dir(job))
        self._settle_followers(job)
        log.info("job %s successful in %.1f s", job.id, seconds)
        return "successful"

    def _failed(self, job: Job, message: str) -> None:
        """Fail the job; its checkpoint goes (a failed job is not resumed)."""
        if self.store.fail(job, message):
            files.remove_folder(self.checkpoint_dir(job))
            self._settle_followers(job)

    def _settle_followers(self, job: Job) -> None:
        """Jobs attached to this one (identical cases) take its outcome now (the API would at
        their next look; this way event streams see them end too)."""
        from .jobs import repair_from, settle_followers

        try:
            settle_followers(self.store, self.settings.jobs_dir, job.id)
        except Exception:  # the API settles them when they are next looked at
            log.exception("job %s: settling the jobs attached to it failed", job.id)
        try:  # jobs of the same case whose files were damaged take this one's
            for other in repair_from(self.store, self.settings.jobs_dir, job):
                log.warning("job %s: its damaged files restored from job %s", other, job.id)
        except Exception:  # the API restores them when they are next looked at
            log.exception("job %s: restoring damaged files of its case failed", job.id)

    # ---- checkpoints --------------------------------------------------------------------

    def _resume_from(self, job: Job, case: Any) -> tuple[Any, str | None]:
        """The job's checkpoint if it has a usable one (and a progress note saying so)."""
        from engine import case_hash
        from wenosph.output.checkpoint import CheckpointUnreadable, read_checkpoint

        folder = self.checkpoint_dir(job)
        if not (folder / "state.h5").is_file():
            return None, None
        try:
            ckpt = read_checkpoint(folder)
        except CheckpointUnreadable as e:
            log.warning("job %s: checkpoint unreadable, starting from step 0: %s", job.id, e)
            files.remove_folder(folder)
            return None, f"its checkpoint was unreadable ({e}); starting from step 0"
        if ckpt.case_hash != case_hash(case):
            log.warning("job %s: checkpoint of another engine version; from step 0", job.id)
            files.remove_folder(folder)
            return None, "its checkpoint is of another engine version; starting from step 0"
        where = []
        if ckpt.done:
            where.append(f"{len(ckpt.done)} finished runs")
        if ckpt.current is not None:
            where.append(f"step {ckpt.current.step}")
        note = f"resumed from its checkpoint at {', '.join(where) or 'its start'}"
        log.info("job %s attempt %d %s on worker %s", job.id, job.attempts, note, self.id)
        return ckpt, note

    def _checkpointer(self, job: Job, lost: threading.Event, clock: JobClock) -> Callable | None:
        """The engine's checkpoint hook: saves every WENOSPH_CHECKPOINT_SECONDS, and once more
        when the worker is asked to stop (its job then resumes where it stopped)."""
        interval = self.settings.checkpoint_seconds
        if interval <= 0:
            return None
        from wenosph.output.checkpoint import write_checkpoint

        folder = self.checkpoint_dir(job)
        last = [time.monotonic()]
        saved_for_stop = [False]
        latest: list[Callable[[], Any] | None] = [None]

        def hook(capture: Callable[[], Any], force: bool = False) -> None:
            latest[0] = capture
            if lost.is_set():  # dismissed, or no longer this worker's: not ours to write
                return
            stopping = self.stop.is_set() or force
            if stopping and saved_for_stop[0]:
                return
            if not stopping and time.monotonic() - last[0] < interval:
                return
            try:
                ckpt = capture()
                ckpt.meta = {
                    "seconds": clock.elapsed(),
                    "job": job.id,
                    "attempt": job.attempts,
                    "worker": self.id,
                    "written": time.time(),
                }
                write_checkpoint(ckpt, folder)
                if ckpt.current is not None:
                    log.debug("job %s: checkpoint at step %d", job.id, ckpt.current.step)
            except Exception:  # a full disk: the run goes on, a crash costs more work
                log.exception("job %s: writing its checkpoint failed", job.id)
            last[0] = time.monotonic()
            saved_for_stop[0] = stopping

        def flush() -> None:
            """Save where the run stopped (a shutdown between a study's runs, say)."""
            if latest[0] is not None:
                hook(latest[0], force=True)

        hook.flush = flush  # type: ignore[attr-defined]
        return hook

    def _stopped(self, job: Job, lost: threading.Event, where: str) -> str:
        if lost.is_set():
            log.info("job %s stopped (%s): dismissed, or no longer this worker's", job.id, where)
            return "dismissed"
        self.store.release(job, f"re-queued: worker {self.id} shut down")
        log.info("job %s put back in the queue (worker shutting down)", job.id)
        return "released"

    def _cancel_check(self, lost: threading.Event) -> Callable[[], bool]:
        return lambda: lost.is_set() or self.stop.is_set()

    def _progress_writer(
        self,
        job: Job,
        lost: threading.Event,
        cancelled: Callable[[], bool],
        clock: JobClock | None = None,
    ) -> Callable[[Any], bool]:
        from engine import RunCancelled

        last = [0.0]
        asked = [False]

        def progress(p: Any) -> bool:
            if clock is not None:
                clock.check(describe(p) or "its start")
            if asked[0]:
                # the stop was asked for and the run went on (a study between its runs, or a
                # problem that does not check the answer): stop it from here
                raise RunCancelled("dismissed, or the worker is shutting down")
            now = time.monotonic()
            if now - last[0] >= self.settings.progress_seconds or p.fraction >= 1.0:
                last[0] = now
                pct = int(min(99.0, max(0.0, 100.0 * p.fraction)))
                try:
                    ok = self.store.renew(job, self.settings.lease_seconds, pct, describe(p))
                except Exception:  # busy database: the heartbeat keeps the lease meanwhile
                    log.exception("progress write of job %s failed", job.id)
                    ok = True
                if not ok:
                    lost.set()
            asked[0] = cancelled()
            return asked[0]

        return progress

    # ---- executors ----------------------------------------------------------------------

    def execute(
        self,
        job: Job,
        case: Any,
        progress: Callable,
        cancelled: Callable,
        checkpoint: Callable | None = None,
        resume: Any = None,
    ) -> Any:
        """Run a case here (saving and resuming checkpoints), or a study's runs on Dask
        (WENOSPH_EXECUTOR=dask: lost runs are run again, there is no checkpoint)."""
        import engine

        if case.problem == "study" and self.settings.executor == "dask":
            return self._run_study_dask(job, case, progress, cancelled)
        return engine.run(case, progress=progress, checkpoint=checkpoint, resume=resume)

    def _dask(self) -> Any:
        if self._dask_client is None:
            from distributed import Client, LocalCluster

            if self.settings.dask_scheduler:
                self._dask_client = Client(self.settings.dask_scheduler, timeout="30s")
            else:
                # no cluster named: one in this process (in-process transport, no ports), one
                # thread; Numba threads are set per task
                self._dask_cluster = LocalCluster(
                    n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
                )
                self._dask_client = Client(self._dask_cluster)
        return self._dask_client

    def _run_study_dask(self, job: Job, study: Any, progress: Callable, cancelled: Callable):
        from engine import DaskExecutor, run_study

        where = self.settings.dask_scheduler or "an in-process LocalCluster"
        log.info("job %s: %d runs sent to Dask (%s)", job.id, len(study.expand()), where)
        executor = DaskExecutor(
            self._dask(),
            numba_threads=self.settings.dask_numba_threads,
            key_prefix=f"wenosph-{job.id}-{job.attempts}",
        )

        def watched(p: Any) -> bool:
            return bool(progress(p)) or cancelled()

        # a run's own error (RunFailed ...) is raised by the executor
        return run_study(study, watched, executor)

    def close(self) -> None:
        if self._dask_client is not None:
            self._dask_client.close()
            self._dask_client = None
        if self._dask_cluster is not None:
            self._dask_cluster.close()
            self._dask_cluster = None


def describe(p: Any) -> str:
    """A progress message naming the step and t_hat (vortex runs) or the run (studies)."""
    msg = p.message or ""
    if p.step and "step" not in msg:
        msg = f"{msg}; step {p.step}" if msg else f"step {p.step}"
    if p.t_hat and "t_hat" not in msg:
        msg += f", t_hat {p.t_hat:.4f}"
    return msg


def check(settings: Settings) -> int:
    """``python -m service.worker --check``: 0 if a worker of this host has reported within
    one lease (WENOSPH_LEASE_SECONDS), else 1, with one line saying why (a container's
    health check: the worker's own heartbeat in the job database)."""
    import socket

    try:
        store = Store(settings.db_path)
        try:
            alive = [
                w
                for w in store.workers_alive(settings.lease_seconds)
                if w.host == socket.gethostname()
            ]
        finally:
            store.close()
    except Exception as e:  # a damaged or unreadable database is unhealthy too
        print(f"unhealthy: the job database: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    if not alive:
        print(
            f"unhealthy: no worker of {socket.gethostname()} reported within "
            f"{settings.lease_seconds:g} s",
            file=sys.stderr,
        )
        return 1
    print(f"healthy: {len(alive)} worker(s) reporting")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``wenosph worker`` and ``python -m service.worker``."""
    argv = sys.argv[1:] if argv is None else argv
    if argv == ["--check"]:
        return check(get_settings())
    logging.basicConfig(
        level=logging.INFO, format="%(asctime)s %(name)s[%(process)d] %(message)s", force=True
    )
    settings = get_settings()
    threads = set_numba_threads(settings)
    # a supervising `wenosph serve` names its workers, to release a dead one's job at once
    try:
        w = JobWorker(settings, worker_id=os.environ.get("WENOSPH_WORKER_ID") or None)
    except DatabaseDamaged as e:
        print(f"wenosph worker: {e}", file=sys.stderr)
        return 2
    log.info("numba threads %d", threads)

    def _stop(signum: int, _frame: Any) -> None:
        log.info("signal %d: stopping after the current step", signum)
        w.stop.set()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    w.loop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
