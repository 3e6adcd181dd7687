"""End to end: the API (TestClient) with real worker processes on a temporary data directory.

Covers a run from submission to downloaded files, dismissal of a running job, a worker killed
with SIGKILL mid-run, two workers sharing a queue, ``wenosph serve`` itself and the Dask executor.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import h5py
import httpx
import numpy as np
import pytest
from matplotlib.image import imread

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # starlette's deprecation note about httpx2
    from fastapi.testclient import TestClient

from service_helpers import (
    ROOT,
    TIMEOUT,
    Workers,
    fast_settings,
    long_study,
    submit,
    wait_status,
    worker_env,
)

import engine
from service.app import create_app
from service.store import FINAL, Store


@pytest.fixture(scope="module", autouse=True)
def warm_engine() -> None:
    """Compile (or load from Numba's cache) the kernels once here, not in every worker."""
    engine.run(engine.load_case({"problem": "reconstruction", "n": 16}))
    engine.run(engine.load_case({"problem": "reconstruction", "n": 16, "fit": "mls"}))


@pytest.fixture
def workers(tmp_path: Path):
    """Worker subprocesses of one test; every one is killed at teardown."""
    w = Workers(tmp_path)
    try:
        yield w
    finally:
        w.close()


def get(c, url: str) -> httpx.Response:
    r = c.get(url)
    assert r.status_code == 200, r.text
    return r


def running_with_progress(info: dict) -> bool:
    return info["status"] == "running" and info["progress"] > 0


def test_vortex_end_to_end(tmp_path: Path, workers) -> None:
    """A small vortex run: submit, poll, fetch JSON, CSV, every PNG and the HDF5 file."""
    from engine.problems import vortex
    from engine.problems.vortex import pressure_scale

    s = fast_settings(tmp_path / "data", reuse=False)
    w = workers.start(s)
    inputs = {"name": "v10", "resolution": 10, "outputs": [0.05, 0.1]}
    with TestClient(create_app(s)) as c:
        job = submit(c, "vortex", inputs)["jobID"]
        seen = []
        info = wait_status(c, job, until=lambda i: seen.append(i) or i["status"] in FINAL)
        assert info["status"] == "successful", info
        # progress messages name the step and t_hat
        assert all("t_hat" in i["message"] for i in seen if i["progress"] not in (0, 99, 100))
        res = get(c, f"/jobs/{job}/results").json()
        files = {f["name"]: f["href"] for f in res["files"]}
        table = get(c, files["table.json"]).json()
        assert table == res["table"] and [r["t_hat"] for r in table] == [0.05, 0.1]
        rows = list(csv.DictReader(io.StringIO(get(c, files["table.csv"]).text)))
        assert [float(r["p_l2_rms"]) for r in rows] == [r["p_l2_rms"] for r in table]
        assert {"result.json", "table.csv", "table.json", "result.h5", "result.xdmf"} <= set(files)
        # pressure profile, |grad C| map and volume-variation map
        pngs = [n for n in files if n.endswith(".png")]
        assert len(pngs) >= 3, pngs
        for name in pngs:
            img = imread(io.BytesIO(get(c, files[name]).content), format="png")
            assert img.ndim == 3
        h5 = tmp_path / "v.h5"
        h5.write_bytes(get(c, files["result.h5"]).content)
    case = engine.load_case({"problem": "vortex", **inputs})
    with h5py.File(h5, "r") as f:
        fluid = f["particles/fluid"]
        assert fluid["p_hat"]["value"].shape == (2, res["summary"]["particles_fluid"])
        assert f["particles/boundary/x/value"].shape[1] == res["summary"]["particles_boundary"]
        for k, row in enumerate(table):
            x, z = fluid["x"]["value"][k], fluid["z"]["value"][k]
            V, p_hat = fluid["V"]["value"][k], fluid["p_hat"]["value"][k]
            p_ex = vortex.pressure(np.hypot(x, z), case)
            e = p_hat - p_ex / pressure_scale(case)
            assert math.sqrt(np.sum(V * e**2) / np.sum(V)) == pytest.approx(
                row["p_l2_rms"], rel=1e-10
            )
            assert f["observables/p_l2_rms/value"][k] == row["p_l2_rms"]
        assert json.loads(f["parameters"].attrs["spec"])["resolution"] == 10
        assert json.loads(f["parameters"].attrs["versions"]) == res["versions"]
    assert info["attempts"] == 1 and f"claimed job {job} " in workers.log(w)
    assert list(s.tmp_dir.iterdir()) == []


def test_dismiss_running_vortex_within_a_few_steps(tmp_path: Path, workers) -> None:
    s = fast_settings(tmp_path / "data", reuse=False)
    w = workers.start(s)
    with TestClient(create_app(s)) as c:
        job = submit(c, "vortex", {"resolution": 16, "outputs": [5.0]})["jobID"]
        info = wait_status(c, job, until=running_with_progress)
        assert info["message"].startswith("step ") and "t_hat" in info["message"]
        assert c.delete(f"/jobs/{job}").json()["status"] == "dismissed"
        step_then = int(re.match(r"step (\d+)", info["message"]).group(1))
        deadline = time.monotonic() + 120  # only a hung worker gets here
        while (
            m := re.search(rf"job {job} stopped \(stopped at step (\d+)", workers.log(w))
        ) is None:
            assert time.monotonic() < deadline, workers.log(w)
            time.sleep(0.02)
        # counted in steps, not seconds, so that a loaded machine does not matter: the worker
        # learns of the dismissal at its next progress write (every 0.1 s here), a step takes
        # a few milliseconds, and the message read above may itself be 0.1 s old
        assert int(m.group(1)) - step_then <= 60, (step_then, m.group(0))
        assert c.get(f"/jobs/{job}").json()["status"] == "dismissed"
        assert not (s.jobs_dir / job).exists() and list(s.tmp_dir.iterdir()) == []


def test_dismiss_running_job(tmp_path: Path, workers) -> None:
    s = fast_settings(tmp_path / "data", reuse=False)
    w = workers.start(s)
    with TestClient(create_app(s)) as c:
        job = submit(c, "study", long_study(values=16, series=4))["jobID"]
        info = wait_status(c, job, until=running_with_progress)
        run_then = int(re.search(r"run (\d+)/", info["message"]).group(1))
        r = c.delete(f"/jobs/{job}")
        assert r.status_code == 200 and r.json()["status"] == "dismissed"
        # the worker notices at its next progress write and stops within a run or two: counted
        # in runs, not seconds (a loaded machine only slows both down alike)
        deadline = time.monotonic() + 120  # only a hung worker gets here
        while (m := re.search(rf"job {job} stopped \(.*?run (\d+)/", workers.log(w))) is None:
            assert time.monotonic() < deadline, workers.log(w)
            time.sleep(0.05)
        assert int(m.group(1)) - run_then <= 2, (run_then, m.group(0))
        assert c.get(f"/jobs/{job}").json()["status"] == "dismissed"
        assert not (s.jobs_dir / job).exists()
        assert list(s.tmp_dir.iterdir()) == []
        # the worker is free again
        nxt = submit(c, "reconstruction", {"n": 16})["jobID"]
        assert wait_status(c, nxt)["status"] == "successful"
        problem = c.get(f"/jobs/{job}/results").json()
        assert problem["status"] == 404 and problem["jobStatus"] == "dismissed"


def test_killed_worker_job_finishes_on_another(tmp_path: Path, workers) -> None:
    s = fast_settings(tmp_path / "data", reuse=False)
    a = workers.start(s)
    with TestClient(create_app(s)) as c:
        study = long_study("killed", values=6, series=2)
        job = submit(c, "study", study)["jobID"]
        later = submit(c, "reconstruction", {"n": 16})["jobID"]
        wait_status(c, job, until=running_with_progress)
        os.kill(a.pid, signal.SIGKILL)
        a.wait(10)
        assert c.get(f"/jobs/{job}").json()["status"] == "running"  # until its lease expires
        b = workers.start(s)
        info = wait_status(c, job)
        assert info["status"] == "successful", info
        assert info["attempts"] == 2
        assert f"claimed job {job} attempt 2" in workers.log(b)
        # nothing lost: every run's row and file, and the job queued behind it
        res = get(c, f"/jobs/{job}/results").json()
        assert len(res["table"]) == 12 and len(res["runs"]) == 12
        names = {f["name"] for f in res["files"]}
        assert {r["file"] for r in res["runs"]} <= names
        assert wait_status(c, later)["status"] == "successful"
    assert list(s.tmp_dir.iterdir()) == []


def test_two_workers_never_run_the_same_job(tmp_path: Path, workers) -> None:
    s = fast_settings(tmp_path / "data", reuse=False, workers=2)
    with TestClient(create_app(s)) as c:
        ids = [submit(c, "reconstruction", {"n": 16 + k})["jobID"] for k in range(8)]
        procs = [workers.start(s), workers.start(s)]
        for j in ids:
            info = wait_status(c, j)
            assert info["status"] == "successful" and info["attempts"] == 1, info
        health = c.get("/health").json()
        assert health["workers"] == 2
    logs = [workers.log(p) for p in procs]
    for j in ids:
        assert sum(log.count(f"claimed job {j} ") for log in logs) == 1
    for p in procs:
        assert workers.stop(p) == 0  # SIGTERM: a clean exit


def _free_port() -> int:
    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        return sk.getsockname()[1]


def _serve(tmp_path: Path, s, port: int, k: int) -> subprocess.Popen:
    log = open(tmp_path / f"serve-{k}.log", "w")  # noqa: SIM115 - the process holds it
    p = subprocess.Popen(
        [sys.executable, "-m", "wenosph", "serve"],
        env=worker_env(s, WENOSPH_PORT=str(port)),
        cwd=ROOT,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    log.close()
    return p


def _wait_healthy(c: httpx.Client, log: Path, workers: int = 1) -> None:
    deadline = time.monotonic() + 60
    while True:
        try:
            if c.get("/health").json()["workers"] == workers:
                return
        except httpx.TransportError:
            pass
        assert time.monotonic() < deadline, log.read_text()
        time.sleep(0.1)


def _stop_serve(p: subprocess.Popen, s) -> None:
    """SIGTERM `wenosph serve`: it exits 0 and its worker processes are gone."""
    pids = [w.pid for w in Store(s.db_path).workers_alive(60)]
    assert len(pids) == 1
    p.send_signal(signal.SIGTERM)
    assert p.wait(30) == 0
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_serve_runs_api_and_worker_and_a_restart_keeps_jobs(tmp_path: Path) -> None:
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    s = fast_settings(tmp_path / "data", workers=1, reuse=False)
    procs = [_serve(tmp_path, s, port, 0)]
    try:
        with httpx.Client(base_url=base, timeout=10) as c:
            _wait_healthy(c, tmp_path / "serve-0.log")
            r = c.post("/processes/reconstruction/execution", json={"inputs": {"n": 16}})
            assert r.status_code == 201
            done = r.json()["jobID"]
            assert r.headers["location"] == f"{base}/jobs/{done}"
            assert wait_status(c, done, timeout=TIMEOUT)["status"] == "successful"
            job = submit(c, "study", long_study("restart", values=4, series=2))["jobID"]
            wait_status(c, job, until=running_with_progress)
            # stopped mid-run: the worker puts the job back in the queue, no attempt used
            _stop_serve(procs[0], s)
            row = Store(s.db_path).get(job)
            assert row.status == "accepted" and row.attempts == 0, row
            assert "shut down" in row.message
            # ... after saving where it stopped: the study's finished runs
            assert (s.checkpoints_dir / job / "state.h5").is_file()
            procs.append(_serve(tmp_path, s, port, 1))
            _wait_healthy(c, tmp_path / "serve-1.log")
            info = wait_status(c, job, timeout=TIMEOUT)
            assert info["status"] == "successful" and info["attempts"] == 1, info
            log = (tmp_path / "serve-1.log").read_text()
            assert re.search(
                rf"job {job} attempt 1 resumed from its checkpoint at \d+ finished", log
            )
            # the worker removes the checkpoint just after the result is committed (so that a
            # crash between the two keeps one of them): the status can be read in between
            deadline = time.monotonic() + 30
            while (s.checkpoints_dir / job).exists() and time.monotonic() < deadline:
                time.sleep(0.1)
            assert not (s.checkpoints_dir / job).exists()
            assert c.get(f"/jobs/{done}").json()["status"] == "successful"
            assert c.get("/jobs").json()["numberMatched"] == 2
            _stop_serve(procs[1], s)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(10)


def test_dask_executor_runs_a_study(tmp_path: Path, workers) -> None:
    from distributed import LocalCluster

    # one in-process Dask worker with one thread on 127.0.0.1: the service's worker process is
    # a client of this scheduler, and the runs execute here
    with LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp://",
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        s = fast_settings(
            tmp_path / "data",
            reuse=False,
            executor="dask",
            dask_scheduler=cluster.scheduler_address,
        )
        workers.start(s)
        study = {
            "name": "dask",
            "base": {"problem": "reconstruction"},
            "values": [16, 24],
            "series": [
                {"label": "csph", "overrides": {"fit": "csph"}},
                {"label": "mls", "overrides": {"fit": "mls"}},
            ],
        }
        with TestClient(create_app(s)) as c:
            job = submit(c, "study", study)["jobID"]
            info = wait_status(c, job)
            assert info["status"] == "successful", info
            res = get(c, f"/jobs/{job}/results").json()
    local = engine.run(engine.load_case({"problem": "study", **study}))
    assert [r["l2"] for r in res["table"]] == [r["l2"] for r in local.table]
    assert res["summary"]["series"].keys() == local.summary["series"].keys()
    assert len(res["runs"]) == 4
    assert f"job {job}: 4 runs sent to Dask ({cluster.scheduler_address})" in workers.logs()
