"""A worker's warm-up (WENOSPH_WARMUP): the default vortex case run small before the first claim,
reported on /health while it runs, leaving nothing for a default vortex job of another size to
compile; stopped at once by a shutdown; and the worker table of a database made before the
``warming`` column gets it."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numba
from fastapi.testclient import TestClient
from service_helpers import fast_settings

import engine
from engine.problems import WARMUP_CASE
from service.app import create_app
from service.store import Store
from service.worker import JobWorker


def compiled_signatures() -> int:
    """Every compiled specialisation of every Numba dispatcher of the engine's loaded modules."""
    import sys

    n = 0
    for name, mod in list(sys.modules.items()):
        if not name.startswith("engine") or mod is None:
            continue
        for obj in vars(mod).values():
            if isinstance(obj, numba.core.registry.CPUDispatcher):
                n += len(obj.signatures)
    return n


def test_the_warm_up_leaves_a_default_vortex_job_nothing_to_compile(tmp_path: Path, monkeypatch):
    s = fast_settings(tmp_path / "data", warmup=True)
    with TestClient(create_app(s)) as client:
        worker = JobWorker(s)
        seen: list[int] = []
        real = engine.run

        def run_and_look(case, progress=None):  # /health as the warm-up's run starts
            seen.append(client.get("/health").json()["warming"])
            return real(case, progress)

        monkeypatch.setattr(engine, "run", run_and_look)  # what warm_up imports at its call
        seconds = worker.warm_up()
        monkeypatch.undo()
        assert seconds is not None and seconds > 0
        assert seen == [1], seen  # reported while it ran
        assert client.get("/health").json()["warming"] == 0
        # a default vortex case at another size and end time compiles nothing more
        before = compiled_signatures()
        assert before > 0
        r = engine.run(engine.load_case({"problem": "vortex", "resolution": 16, "outputs": [0.02]}))
        assert r.summary["steps"] > 0
        assert compiled_signatures() == before
        assert set(WARMUP_CASE) == {"problem", "resolution", "outputs"}  # every option default


def test_a_shutdown_stops_the_warm_up_at_once(tmp_path: Path) -> None:
    s = fast_settings(tmp_path / "data", warmup=True)
    store = Store(s.db_path)
    worker = JobWorker(s, store=store)
    worker.stop.set()  # SIGTERM before the warm-up's first step
    before = compiled_signatures()
    assert worker.warm_up() is None
    assert compiled_signatures() == before  # stopped before any kernel was compiled or loaded
    (w,) = store.workers_alive(60)
    assert not w.warming
    # and the loop it starts runs no job: the stop was asked for
    assert worker.loop() == 0


def test_a_database_without_the_warming_column_gets_it(tmp_path: Path) -> None:
    db = tmp_path / "jobs.db"
    Store(db).close()
    with sqlite3.connect(db) as con:  # the worker table as an earlier version made it
        con.execute("DROP TABLE worker")
        con.execute(
            "CREATE TABLE worker (id VARCHAR PRIMARY KEY, host VARCHAR NOT NULL, pid INTEGER NOT"
            " NULL, started FLOAT NOT NULL, seen FLOAT NOT NULL, job VARCHAR)"
        )
        con.execute("INSERT INTO worker VALUES ('old', 'h', 1, 0, 1e12, NULL)")
    store = Store(db)
    (w,) = store.workers_alive(60)
    assert w.id == "old" and w.warming is False
    store.worker_seen("new", 0.0, warming=True)
    assert {x.id: x.warming for x in store.workers_alive(60)} == {"old": False, "new": True}
