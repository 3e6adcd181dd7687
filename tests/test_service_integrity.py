"""Stored files are checked, not trusted, and the database at start-up (7).

Each file's size and SHA-256 are recorded when its job finishes; a file found shorter, missing or
changed is never served nor copied by identical-spec reuse: the job is failed with a message
saying so, and submitting the case again computes it anew.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # starlette's deprecation note about httpx2
    from fastapi.testclient import TestClient

from service_helpers import fast_settings, submit

from service.app import create_app
from service.worker import JobWorker
from wenosph.output.files import sha256_file

CASE = {"n": 16, "name": "one"}


@pytest.fixture
def settings(tmp_path: Path):
    return fast_settings(tmp_path / "data")


@pytest.fixture
def client(settings):
    with TestClient(create_app(settings)) as c:
        yield c


def finished(client, settings, case=CASE) -> str:
    job = submit(client, "reconstruction", case)["jobID"]
    JobWorker(settings).loop(max_jobs=1)
    assert client.get(f"/jobs/{job}").json()["status"] == "successful"
    return job


def truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def flip_a_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))  # same size: only the SHA-256 tells


def assert_damaged(client, job: str, r, words: str) -> str:
    """The answer is a 404 saying the file is damaged; the job stays successful, says which
    file is damaged and which job recomputes it; returns that job's id."""
    assert r.status_code == 404, r.text
    body = r.json()
    assert body["jobStatus"] == "successful" and "damaged" in body["detail"], body
    assert words in body["detail"], body
    info = client.get(f"/jobs/{job}").json()
    assert info["status"] == "successful" and "damaged: " in info["message"], info
    assert words in info["message"] and "being recomputed by job " in info["message"]
    return info["message"].split("being recomputed by job ")[1][:32]


def test_each_file_is_recorded_with_its_size_and_sha256(client, settings) -> None:
    job = finished(client, settings)
    row = JobWorker(settings).store.get(job)
    recorded = json.loads(row.manifest)
    folder = settings.jobs_dir / job
    assert set(recorded) == {p.name for p in folder.iterdir()}
    for name, rec in recorded.items():
        assert rec == {"size": (folder / name).stat().st_size, "sha256": sha256_file(folder / name)}
    listed = {f["name"]: f["size"] for f in client.get(f"/jobs/{job}/files").json()}
    assert listed == {n: r["size"] for n, r in recorded.items()}


def test_a_truncated_result_json_is_a_damaged_job_not_a_500(client, settings) -> None:
    job = finished(client, settings)
    truncate(settings.jobs_dir / job / "result.json")
    r = client.get(f"/jobs/{job}/results")
    repair = assert_damaged(client, job, r, "result.json has")
    # its other files are still served
    assert client.get(f"/jobs/{job}/files/result.h5").status_code == 200
    # never reused: the identical case waits for the recomputation, and then is served whole
    again = submit(client, "reconstruction", {**CASE, "name": "two"})
    assert again["status"] == "accepted" and again.get("reusedFrom") is None
    assert f"attached to job {repair}" in again["message"]
    JobWorker(settings).loop(max_jobs=1)
    for j in (job, again["jobID"], repair):
        res = client.get(f"/jobs/{j}/results")
        assert res.status_code == 200 and res.json()["summary"]["n"] == 16, j
    assert "restored from job" in client.get(f"/jobs/{job}").json()["message"]


def test_a_truncated_result_h5_is_never_served(client, settings) -> None:
    job = finished(client, settings)
    truncate(settings.jobs_dir / job / "result.h5")
    assert_damaged(client, job, client.get(f"/jobs/{job}/files/result.h5"), "result.h5 has")
    listed = [f["name"] for f in client.get(f"/jobs/{job}/files").json()]
    assert "result.h5" not in listed and "result.json" in listed


def test_a_file_changed_in_place_is_never_served(client, settings) -> None:
    job = finished(client, settings)
    ok = client.get(f"/jobs/{job}/files/result.h5")
    assert ok.status_code == 200  # whole: served, and its digest remembered
    flip_a_byte(settings.jobs_dir / job / "result.h5")
    r = client.get(f"/jobs/{job}/files/result.h5")
    assert_damaged(client, job, r, "result.h5 has changed")


def test_identical_spec_reuse_never_copies_a_damaged_job(client, settings) -> None:
    first = finished(client, settings)
    flip_a_byte(settings.jobs_dir / first / "table.csv")  # a file no route read yet
    again = submit(client, "reconstruction", {**CASE, "name": "again"})
    assert again["status"] == "accepted" and again.get("reusedFrom") is None, again
    info = client.get(f"/jobs/{first}").json()
    assert info["status"] == "successful" and "table.csv has changed" in info["message"]
    # a whole job is still reused, with its record
    JobWorker(settings).loop(max_jobs=1)
    assert client.get(f"/jobs/{again['jobID']}").json()["status"] == "successful"
    third = submit(client, "reconstruction", {**CASE, "name": "third"})
    assert third["status"] == "successful" and third["reusedFrom"] is not None
    assert client.get(f"/jobs/{third['jobID']}/files/result.h5").status_code == 200
    # the first job took the recomputed table.csv: whole again
    assert client.get(f"/jobs/{first}/files/table.csv").status_code == 200
    row = client.app.state.service.store.get(first)
    assert row.damaged is None
    assert (
        sha256_file(settings.jobs_dir / first / "table.csv")
        == json.loads(row.manifest)["table.csv"]["sha256"]
    )


def test_a_damaged_shared_file_fails_that_file_only_and_is_recomputed(client, settings) -> None:
    """Seven jobs of one case share their stored files (hard links: stored once, counted by
    the file system). One truncated result.h5 is that file of all seven: each answers 404 for
    it, serves every other file, and one recomputation restores it for all."""
    first = finished(client, settings)
    ids = [first] + [
        submit(client, "reconstruction", {**CASE, "name": f"r{k}"})["jobID"] for k in range(6)
    ]
    h5 = settings.jobs_dir / first / "result.h5"
    assert h5.stat().st_nlink == 7  # one file, seven jobs
    truncate(settings.jobs_dir / ids[3] / "result.h5")
    repair = assert_damaged(
        client, ids[3], client.get(f"/jobs/{ids[3]}/files/result.h5"), "result.h5 has"
    )
    pngs = [f["name"] for f in client.get(f"/jobs/{first}/files").json() if ".png" in f["name"]]
    assert pngs
    for j in ids:
        assert client.get(f"/jobs/{j}/files/result.h5").status_code == 404, j
        for name in ("result.json", "table.csv", *pngs):
            assert client.get(f"/jobs/{j}/files/{name}").status_code == 200, (j, name)
        res = client.get(f"/jobs/{j}/results")
        assert res.status_code == 200 and set(res.json()["damaged"]) == {"result.h5"}
        assert client.get(f"/jobs/{j}").json()["status"] == "successful"
    # exactly one recomputation was queued, for all of them
    queued = client.get("/jobs?status=accepted").json()["jobs"]
    assert [q["jobID"] for q in queued] == [repair]
    # a dismissed job takes only its own links: the others keep their files
    client.delete(f"/jobs/{ids[6]}")
    JobWorker(settings).loop(max_jobs=1)
    for j in ids[:6]:
        r = client.get(f"/jobs/{j}/files/result.h5")
        assert r.status_code == 200, j
        row = client.app.state.service.store.get(j)
        assert row.damaged is None and "restored from job" in row.message
        assert json.loads(row.manifest)["result.h5"]["sha256"] == sha256_file(
            settings.jobs_dir / j / "result.h5"
        )
    assert client.get(f"/jobs/{repair}").json()["status"] == "successful"


# ---- the database at start-up (item 7) -------------------------------------------------------


def malformed_database(settings) -> None:
    """A real job database with a few hundred rows, then cut in half (as a full disk would)."""
    import sqlite3

    from service.store import JobCreate, Store

    store = Store(settings.db_path)
    for k in range(400):
        store.create(
            JobCreate(process="reconstruction", name=f"j{k}", spec="{}" * 50, spec_hash="h")
        )
    store.close()
    con = sqlite3.connect(settings.db_path)
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.close()
    for extra in settings.db_path.parent.glob("jobs.sqlite-*"):
        extra.unlink()
    truncate(settings.db_path)


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_a_damaged_database_stops_serve_with_one_line(tmp_path: Path, damage: str) -> None:
    import subprocess
    import sys

    from service_helpers import ROOT, worker_env

    s = fast_settings(tmp_path / "data", workers=1)
    s.data_dir.mkdir(parents=True)
    if damage == "garbage":
        s.db_path.write_bytes(b"this is not a database\n" * 200)
    else:
        malformed_database(s)
    for argv in (["-m", "wenosph", "serve"], ["-m", "service.worker"]):
        r = subprocess.run(
            [sys.executable, *argv],
            env=worker_env(s),
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 2, (r.stdout, r.stderr)
        lines = [line for line in r.stderr.splitlines() if line.strip()]
        assert len(lines) == 1, r.stderr
        assert "Traceback" not in r.stderr + r.stdout
        assert str(s.db_path) in lines[0] and "damaged" in lines[0]
        assert "move it aside" in lines[0] and "start again" in lines[0]


def test_a_deleted_database_reports_the_result_folders_it_hides(client, settings, caplog) -> None:
    job = finished(client, settings)
    client.app.state.service.store.close()
    for p in settings.data_dir.glob("jobs.sqlite*"):
        p.unlink()
    with caplog.at_level("WARNING", logger="wenosph.api"):
        app = create_app(settings)
    assert app.state.service.orphans == [job]
    (line,) = [r.getMessage() for r in caplog.records if "belong to no job" in r.getMessage()]
    assert "1 result folders" in line and job in line and str(settings.jobs_dir) in line
    with TestClient(app) as c:  # and the service runs on its new, empty database
        assert c.get("/jobs").json()["numberMatched"] == 0
        assert c.get(f"/jobs/{job}/results").status_code == 404


@pytest.mark.parametrize("bad", ["garbage", "another case"])
def test_a_checkpoint_that_does_not_fit_is_not_resumed(client, settings, bad, caplog) -> None:
    """A damaged checkpoint, or one of another case, is dropped: the job runs from step 0."""
    import engine
    from wenosph.output.checkpoint import write_checkpoint

    case = {"resolution": 8, "outputs": [0.05]}
    job = submit(client, "vortex", case)["jobID"]
    folder = settings.checkpoints_dir / job
    if bad == "garbage":
        folder.mkdir(parents=True)
        (folder / "state.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)
    else:
        other = engine.load_case({"problem": "vortex", "resolution": 10, "outputs": [0.05]})
        saved = []
        engine.run(other, checkpoint=lambda cap: saved or saved.append(cap()))
        write_checkpoint(saved[0], folder)
    with caplog.at_level("WARNING", logger="wenosph.worker"):
        JobWorker(settings).loop(max_jobs=1)
    info = client.get(f"/jobs/{job}").json()
    assert info["status"] == "successful" and info["attempts"] == 1, info
    assert "starting from step 0" in caplog.text or "from step 0" in caplog.text
    whole = engine.run(engine.load_case({"problem": "vortex", **case}))
    res = client.get(f"/jobs/{job}/results").json()
    assert res["summary"]["p_l2_rms"] == whole.summary["p_l2_rms"]
    assert not folder.exists()


def test_the_web_pages_never_serve_a_damaged_file_either(client, settings) -> None:
    job = finished(client, settings)
    assert client.get(f"/ui/jobs/{job}/files/result.h5").status_code == 200
    truncate(settings.jobs_dir / job / "result.h5")
    assert client.get(f"/ui/jobs/{job}/files/result.h5").status_code == 404
    page = client.get(f"/ui/jobs/{job}").text
    assert "damaged" in page and "result.h5 has" in page
