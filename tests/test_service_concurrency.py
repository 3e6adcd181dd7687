"""Concurrent submissions: the queue limit holds, identical cases attach.

The queue limit was overshot (7 accepted against 5: the count and the insert were two
statements); now one statement does both under SQLite's write lock. Identical cases submitted
while the first is queued or running were all computed; now they wait for it and take its
result (and its failure), and take over if it is dismissed.
"""

from __future__ import annotations

import threading
import warnings
from pathlib import Path

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # starlette's deprecation note about httpx2
    from fastapi.testclient import TestClient

from service_helpers import fast_settings, submit

import engine
from service import jobs
from service.app import create_app
from service.errors import Problem
from service.worker import JobWorker


def _burst(svc: jobs.Service, specs: list[bytes], out: list, barrier: threading.Barrier) -> None:
    barrier.wait()
    for body in specs:
        try:
            out.append(jobs.submit(svc, "reconstruction", body).id)
        except Problem as p:
            out.append(p.status)


@pytest.mark.parametrize("limit", [1, 5])
def test_concurrent_submissions_never_overshoot_the_queue_limit(tmp_path: Path, limit) -> None:
    s = fast_settings(tmp_path, max_queued=limit, reuse=False)
    # two API processes' worth of services on one database, eight threads each
    services = [jobs.Service(s), jobs.Service(s)]
    threads, results = [], []
    barrier = threading.Barrier(16)
    for k in range(16):
        body = [f'{{"inputs": {{"n": {20 + 2 * k + r}}}}}'.encode() for r in range(2)]
        out: list = []
        results.append(out)
        threads.append(threading.Thread(target=_burst, args=(services[k % 2], body, out, barrier)))
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    answers = [a for out in results for a in out]
    accepted = [a for a in answers if isinstance(a, str)]
    assert len(answers) == 32
    assert len(accepted) == limit, answers
    assert sorted(set(answers) - set(accepted)) == [503]
    assert services[0].store.count_queue() == limit


@pytest.fixture
def settings(tmp_path: Path):
    return fast_settings(tmp_path / "data", max_queued=5)


@pytest.fixture
def client(settings):
    with TestClient(create_app(settings)) as c:
        yield c


def test_an_identical_case_waits_for_the_first_and_takes_its_result(client, settings) -> None:
    first = submit(client, "reconstruction", {"n": 16, "name": "a"})["jobID"]
    twins = [submit(client, "reconstruction", {"n": 16, "name": f"b{k}"}) for k in range(3)]
    for t in twins:
        assert t["status"] == "accepted" and f"attached to job {first}" in t["message"], t
    # followers wait for no worker (queued: 1), but they count toward the queue limit: with
    # max_queued = 5, one more job of any case is accepted, and then none
    assert client.get("/health").json()["queued"] == 1
    other = submit(client, "reconstruction", {"n": 20})["jobID"]
    full = client.post("/processes/reconstruction/execution", json={"inputs": {"n": 16}})
    assert full.status_code == 503, full.text
    # the first running: its followers show its status and progress
    worker = JobWorker(settings)
    job = worker.store.claim("w", 60.0)
    assert job.id == first
    worker.store.renew(job, 60.0, 42, "step 7")
    info = client.get(f"/jobs/{twins[0]['jobID']}").json()
    assert (info["status"], info["progress"]) == ("running", 42) and "step 7" in info["message"]
    worker.store.release(job, "back")
    JobWorker(settings).loop(max_jobs=2)  # the first and the other one: nothing else is queued
    for t in twins:
        info = client.get(f"/jobs/{t['jobID']}").json()
        assert info["status"] == "successful" and info["reusedFrom"] == first, info
        assert info["attempts"] == 0  # never computed
        r = client.get(f"/jobs/{t['jobID']}/files/result.h5")
        assert r.status_code == 200
    assert client.get(f"/jobs/{other}").json()["status"] == "successful"
    listed = {j["jobID"]: j["status"] for j in client.get("/jobs").json()["jobs"]}
    assert set(listed.values()) == {"successful"} and len(listed) == 5


def test_a_dismissed_first_hands_the_case_to_its_oldest_follower(client, settings) -> None:
    first = submit(client, "reconstruction", {"n": 16, "name": "a"})["jobID"]
    b = submit(client, "reconstruction", {"n": 16, "name": "b"})["jobID"]
    c = submit(client, "reconstruction", {"n": 16, "name": "c"})["jobID"]
    client.delete(f"/jobs/{first}")
    info_b = client.get(f"/jobs/{b}").json()
    assert info_b["status"] == "accepted" and "queued" in info_b["message"], info_b
    assert f"attached to job {b}" in client.get(f"/jobs/{c}").json()["message"]
    JobWorker(settings).loop(max_jobs=1)
    assert client.get(f"/jobs/{b}").json()["attempts"] == 1
    info_c = client.get(f"/jobs/{c}").json()
    assert info_c["status"] == "successful" and info_c["reusedFrom"] == b


def test_a_follower_of_a_failed_case_fails_with_its_message(client, settings) -> None:
    class Failing(JobWorker):
        def execute(self, job, case, progress, cancelled, **kw):
            raise engine.RunFailed("v: NaN in the corrector of step 7")

    first = submit(client, "reconstruction", {"n": 16})["jobID"]
    twin = submit(client, "reconstruction", {"n": 16, "name": "twin"})["jobID"]
    Failing(settings).loop(max_jobs=1)
    info = client.get(f"/jobs/{twin}").json()
    assert info["status"] == "failed" and f"failed in job {first}" in info["message"]
    assert "step 7" in info["message"]
    # a later submission computes it again (a failure is not a result)
    again = submit(client, "reconstruction", {"n": 16, "name": "again"})
    assert again["status"] == "accepted" and "attached" not in again["message"]
