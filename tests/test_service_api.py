"""The HTTP API in-process (TestClient): every kind of bad input, auth, paging, reuse, restart.

Jobs that must finish here are run by the worker's own loop in this process; the tests with
worker processes are in test_service_e2e.py.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # starlette's deprecation note about httpx2
    from fastapi.testclient import TestClient

from service_helpers import JSON_BODY, fast_settings, submit

import engine
from service.app import create_app
from service.worker import JobWorker

RECON = "/processes/reconstruction/execution"


@pytest.fixture
def settings(tmp_path: Path):
    return fast_settings(tmp_path / "data")


@pytest.fixture
def client(settings):
    with TestClient(create_app(settings)) as c:
        yield c


def problem(r, status: int, field: str | None = None) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert {"type", "title", "status", "detail"} <= set(body)
    assert body["status"] == status
    if field is not None:
        assert body["field"] == field, body
        assert field in body["detail"]
    return body


def run_queued(settings, n: int = 1) -> None:
    JobWorker(settings).loop(max_jobs=n)


# ---- discovery ------------------------------------------------------------------------------


def test_landing_processes_and_schema(client) -> None:
    assert any(link["rel"] == "service-desc" for link in client.get("/").json()["links"])
    ids = [p["id"] for p in client.get("/processes").json()["processes"]]
    assert ids == [*engine.problems.names(), "study"]
    assert {"acoustic_pulse", "reconstruction", "vortex"} <= set(ids)
    d = client.get("/processes/vortex").json()
    assert d["inputs"]["resolution"]["schema"]["minimum"] == 4
    assert d["inputs"]["resolution"]["minOccurs"] == 1
    assert "inputs" in d["inputSchema"]["properties"]
    s = client.get("/processes/study").json()
    assert "$ref" not in str(s["inputs"]["series"]["schema"])  # defs inlined
    # the engine's schema shows in the OpenAPI document behind /docs
    doc = client.get("/openapi.json").json()
    body = doc["paths"]["/processes/vortex/execution"]["post"]["requestBody"]
    props = body["content"]["application/json"]["schema"]["properties"]["inputs"]["properties"]
    assert props["resolution"]["maximum"] == 1000
    assert client.get("/docs").status_code == 200
    assert client.get("/conformance").status_code == 200
    problem(client.get("/processes/nope"), 404)


# ---- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("body", "field"),
    [
        (b"{", "body"),  # malformed JSON
        (b"", "body"),
        (b"\xff\xfe", "body"),
        (b"[1, 2]", "body"),
        (b"[" * 100_000, "body"),  # too deep for the JSON parser
        (b'{"inputs": 3}', "inputs"),
        (b'{"input": {"n": 16}}', "input"),  # unknown top-level key
        (b'{"inputs": {"n": 16, "colour": 1}}', "inputs.colour"),  # unknown key
        (b'{"inputs": {"n": "many"}}', "inputs.n"),  # wrong type
        (b'{"inputs": {"n": [16]}}', "inputs.n"),
        (b'{"inputs": {"n": 3}}', "inputs.n"),  # out of range
        (b'{"inputs": {"n": 16, "fit": "spline"}}', "inputs.fit"),
        (b'{"inputs": {"n": 16, "perturbation": 0.7}}', "inputs.perturbation"),
        (b'{"inputs": {}}', "inputs.n"),  # missing
        (b'{"inputs": {"n": 16, "problem": "vortex"}}', "inputs.problem"),
        (b'{"inputs": {"n": 16}, "response": "raw"}', "response"),
    ],
)
def test_bad_execute_bodies_are_422_naming_the_field(client, body: bytes, field: str) -> None:
    p = problem(client.post(RECON, content=body, headers=JSON_BODY), 422, field)
    assert p["errors"][0]["field"] == field


def test_oversized_body_is_413(client) -> None:
    body = b'{"inputs": {"name": "' + b"x" * (2 << 20) + b'"}}'
    problem(client.post(RECON, content=body, headers=JSON_BODY), 413)


def test_bad_vortex_and_study_inputs(client) -> None:
    r = client.post("/processes/vortex/execution", json={"inputs": {"resolution": 2}})
    problem(r, 422, "inputs.resolution")
    r = client.post(
        "/processes/vortex/execution",
        json={"inputs": {"resolution": 10, "outputs": [0.2, 0.1]}},
    )
    problem(r, 422, "inputs.outputs[1]")
    study = {"base": {"problem": "reconstruction"}, "values": [16, 8]}
    problem(client.post("/processes/study/execution", json={"inputs": study}), 422)
    study = {
        "base": {"problem": "reconstruction"},
        "values": [16, 32],
        "series": [{"label": "a", "overrides": {"fit": "bogus"}}],
    }
    body = problem(client.post("/processes/study/execution", json={"inputs": study}), 422)
    assert body["field"].startswith("inputs.series[0]") and "fit" in body["field"]
    problem(client.post("/processes/nope/execution", json={"inputs": {}}), 404)


def test_size_budget_is_422_with_the_limit(tmp_path: Path) -> None:
    s = fast_settings(tmp_path, max_particles=1000, max_runs=3)
    with TestClient(create_app(s)) as c:
        body = problem(c.post(RECON, json={"inputs": {"n": 40}}), 422, "inputs.n")
        assert body["limit"] == {
            "name": "particles",
            "limit": 1000,
            "requested": 1600,
            "setting": "WENOSPH_MAX_PARTICLES",
        }
        assert "1000" in body["detail"]
        study = {"base": {"problem": "reconstruction"}, "values": [10, 12, 14, 16]}
        body = problem(c.post("/processes/study/execution", json={"inputs": study}), 422)
        assert body["limit"]["name"] == "runs" and body["limit"]["limit"] == 3


def test_full_queue_is_503(tmp_path: Path) -> None:
    with TestClient(create_app(fast_settings(tmp_path, max_queued=2, reuse=False))) as c:
        submit(c, "reconstruction", {"n": 16})
        submit(c, "reconstruction", {"n": 17})
        r = c.post(RECON, json={"inputs": {"n": 18}})
        body = problem(r, 503)
        assert "Retry-After" in r.headers and body["limit"]["limit"] == 2


def test_query_and_path_mistakes(client) -> None:
    problem(client.get("/jobs?limit=abc"), 422, "limit")
    problem(client.get("/jobs?limit=0"), 422, "limit")
    problem(client.get("/jobs?offset=-1"), 422, "offset")
    problem(client.get("/jobs?status=finished"), 422, "status")
    problem(client.get("/jobs?processID=nope"), 422, "processID")
    problem(client.get("/jobs/nope"), 404)
    problem(client.get("/jobs/nope/results"), 404)
    problem(client.get("/jobs/nope/files/result.json"), 404)
    problem(client.delete("/jobs/nope"), 404)
    problem(client.get("/no/such/route"), 404)
    problem(client.put("/jobs"), 405)


# ---- auth -----------------------------------------------------------------------------------


def test_token_protects_everything_but_health(tmp_path: Path) -> None:
    with TestClient(create_app(fast_settings(tmp_path, token="s3cret"))) as c:
        assert c.get("/health").json()["status"] in ("ok", "degraded")  # no token needed
        for path in (
            "/",
            "/processes",
            "/processes/vortex",
            "/jobs",
            "/jobs/x",
            "/docs",
            "/openapi.json",
            "/conformance",
        ):
            r = c.get(path)
            problem(r, 401)
            assert r.headers["www-authenticate"] == "Bearer"
        problem(c.post(RECON, json={"inputs": {"n": 16}}), 401)
        problem(c.get("/jobs", headers={"Authorization": "Bearer wrong"}), 401)
        problem(c.get("/jobs", headers={"Authorization": "Basic s3cret"}), 401)
        ok = {"Authorization": "Bearer s3cret"}
        assert c.get("/jobs", headers=ok).status_code == 200
        assert c.post(RECON, json={"inputs": {"n": 16}}, headers=ok).status_code == 201


# ---- lifecycle without worker processes -----------------------------------------------------


def test_results_of_unfinished_job_404_with_status(client) -> None:
    job = submit(client, "reconstruction", {"n": 16})
    assert job["status"] == "accepted" and job["progress"] == 0
    loc = client.post(RECON, json={"inputs": {"n": 20}})
    assert loc.headers["location"].endswith(f"/jobs/{loc.json()['jobID']}")
    body = problem(client.get(f"/jobs/{job['jobID']}/results"), 404)
    assert body["jobStatus"] == "accepted" and "accepted" in body["detail"]
    body = problem(client.get(f"/jobs/{job['jobID']}/files/result.json"), 404)
    assert body["jobStatus"] == "accepted"


def test_dismissed_queued_job_never_starts(client, settings) -> None:
    job = submit(client, "reconstruction", {"n": 16})
    r = client.delete(f"/jobs/{job['jobID']}")
    assert r.status_code == 200 and r.json()["status"] == "dismissed"
    assert JobWorker(settings).store.claim("w", 10) is None
    info = client.get(f"/jobs/{job['jobID']}").json()
    assert info["status"] == "dismissed" and info["started"] is None
    assert client.delete(f"/jobs/{job['jobID']}").status_code == 200  # idempotent


def test_finished_job_files_are_served_and_dismiss_removes_them(client, settings) -> None:
    job = submit(client, "reconstruction", {"n": 16, "name": "one"})
    run_queued(settings)
    info = client.get(f"/jobs/{job['jobID']}").json()
    assert info["status"] == "successful" and info["progress"] == 100
    assert info["finished"] >= info["started"] >= info["created"]
    res = client.get(f"/jobs/{job['jobID']}/results").json()
    names = {f["name"] for f in res["files"]}
    assert {"result.json", "table.csv", "table.json", "result.h5", "error_map.png"} <= names
    png = client.get(f"/jobs/{job['jobID']}/files/error_map.png")
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert png.content[:8] == b"\x89PNG\r\n\x1a\n"
    # only the job's own files: no traversal, no hidden or temporary names
    for name in ("..%2Fjobs.sqlite", "%2Fetc%2Fpasswd", ".result.json.tmp", "nope.h5"):
        assert client.get(f"/jobs/{job['jobID']}/files/{name}").status_code == 404
    folder = settings.jobs_dir / job["jobID"]
    assert folder.is_dir()
    assert client.delete(f"/jobs/{job['jobID']}").json()["status"] == "dismissed"
    assert not folder.exists()
    problem(client.get(f"/jobs/{job['jobID']}/results"), 404)


def test_identical_spec_is_answered_from_an_earlier_job(client, settings) -> None:
    first = submit(client, "reconstruction", {"n": 16, "name": "a"})
    run_queued(settings)
    # same validated spec (defaults spelled out, another name): no new run
    again = submit(client, "reconstruction", {"n": 16, "fit": "csph", "name": "b"})
    assert again["status"] == "successful" and again["reusedFrom"] == first["jobID"]
    a = client.get(f"/jobs/{first['jobID']}/results").json()
    b = client.get(f"/jobs/{again['jobID']}/results").json()
    assert a["summary"] == b["summary"]
    # the copy outlives the original's dismissal
    client.delete(f"/jobs/{first['jobID']}")
    assert client.get(f"/jobs/{again['jobID']}/files/result.h5").status_code == 200
    other = submit(client, "reconstruction", {"n": 16, "fit": "mls"})
    assert other["status"] == "accepted"


def test_job_list_filters_and_paging(client, settings) -> None:
    ids = [submit(client, "reconstruction", {"n": 16 + k})["jobID"] for k in range(5)]
    client.delete(f"/jobs/{ids[0]}")
    page = client.get("/jobs?limit=2&offset=0").json()
    assert page["numberMatched"] == 5 and page["numberReturned"] == 2
    assert [j["jobID"] for j in page["jobs"]] == ids[::-1][:2]
    assert any(link["rel"] == "next" for link in page["links"])
    last = client.get("/jobs?limit=2&offset=4").json()
    assert [j["jobID"] for j in last["jobs"]] == [ids[0]]
    assert not any(link["rel"] == "next" for link in last["links"])
    acc = client.get("/jobs?status=accepted&processID=reconstruction").json()
    assert acc["numberMatched"] == 4
    both = client.get("/jobs?status=accepted&status=dismissed").json()
    assert both["numberMatched"] == 5
    assert client.get("/jobs?processID=vortex").json()["numberMatched"] == 0


def test_restarted_service_keeps_every_job(tmp_path: Path) -> None:
    s = fast_settings(tmp_path)
    with TestClient(create_app(s)) as c:
        done = submit(c, "reconstruction", {"n": 16})["jobID"]
        run_queued(s)
        queued = submit(c, "reconstruction", {"n": 20})["jobID"]
        gone = submit(c, "reconstruction", {"n": 24})["jobID"]
        c.delete(f"/jobs/{gone}")
        before = c.get("/jobs").json()
    with TestClient(create_app(s)) as c:
        after = c.get("/jobs").json()
        assert after["numberMatched"] == 3
        assert after["jobs"] == before["jobs"]
        assert {j["jobID"]: j["status"] for j in after["jobs"]} == {
            done: "successful",
            queued: "accepted",
            gone: "dismissed",
        }
        assert c.get(f"/jobs/{done}/files/table.csv").status_code == 200
    run_queued(s)  # the queued job survives the restart and still runs
    with TestClient(create_app(s)) as c:
        assert c.get(f"/jobs/{queued}").json()["status"] == "successful"


def test_health(client) -> None:
    r = client.get("/health")
    h = r.json()
    assert r.status_code == 503 and h["status"] == "degraded"  # no worker has reported
    assert h["workers"] == 0 and h["queued"] == 0
    client.app.state.service.store.worker_seen("w1", 0.0)
    r = client.get("/health")
    assert r.status_code == 200 and r.json()["status"] == "ok" and r.json()["reasons"] == []


def test_failed_run_is_failed_with_its_message(client, settings) -> None:
    import engine

    class Failing(JobWorker):
        def execute(self, job, case, progress, cancelled, **kw):
            raise engine.RunFailed("v: NaN in the corrector of step 7 (t_hat = 0.0700)")

    job = submit(client, "reconstruction", {"n": 16})["jobID"]
    Failing(settings).loop(max_jobs=1)
    info = client.get(f"/jobs/{job}").json()
    assert info["status"] == "failed" and info["finished"] is not None
    assert info["message"].startswith("run failed: ") and "step 7" in info["message"]
    body = problem(client.get(f"/jobs/{job}/results"), 404)
    assert body["jobStatus"] == "failed" and "step 7" in body["detail"]
    assert list(settings.tmp_dir.iterdir()) == [] and not (settings.jobs_dir / job).exists()
