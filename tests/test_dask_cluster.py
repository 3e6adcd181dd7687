"""A study on a real Dask cluster of separate processes on 127.0.0.1: ``dask scheduler`` and two
``dask worker`` processes with one thread each. The same numbers as the local executor, with a
worker killed mid-study (the scheduler re-runs its tasks on the other), through the engine's
DaskExecutor, ``wenosph run --dask`` and the service worker with WENOSPH_EXECUTOR=dask.

Marked ``dask_cluster`` (about a minute): ``python -m pytest -m dask_cluster``.
"""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
from service_helpers import ROOT, Workers, fast_settings, long_study, submit, wait_status
from web_helpers import free_port

import engine

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

# the `dask` command of this Python (distributed's scheduler and worker commands)
DASK = shutil.which("dask", path=str(Path(sys.executable).parent)) or shutil.which("dask")
pytestmark = [
    pytest.mark.dask_cluster,
    pytest.mark.skipif(DASK is None, reason="no `dask` command (pip install distributed)"),
]


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("WENOSPH_")}
    env["NUMBA_NUM_THREADS"] = "1"
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


class Cluster:
    """``dask scheduler`` and ``dask worker`` processes, each in its own session."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.procs: dict[str, subprocess.Popen] = {}

    def _start(self, name: str, args: list[str]) -> subprocess.Popen:
        log = open(self.folder / f"{name}.log", "w")  # noqa: SIM115 - closed below
        p = subprocess.Popen(
            [DASK, *args],
            env=_env(),
            cwd=self.folder,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        log.close()
        self.procs[name] = p
        return p

    def start(self, workers: int = 2) -> None:
        self._start(
            "scheduler",
            ["scheduler", "--host", "127.0.0.1", "--port", str(self.port), "--no-dashboard"],
        )
        for k in range(workers):
            self._start(
                f"worker{k}",
                [
                    "worker",
                    self.address,
                    "--nthreads",
                    "1",
                    "--host",
                    "127.0.0.1",
                    "--no-dashboard",
                    "--name",
                    f"w{k}",
                    "--memory-limit",
                    "0",
                ],
            )

    def kill(self, name: str) -> None:
        """SIGKILL a worker and its nanny (the whole process group): the cluster loses it."""
        p = self.procs[name]
        os.killpg(p.pid, signal.SIGKILL)
        p.wait(10)

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs.values():
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(10)


@pytest.fixture
def cluster(tmp_path: Path):
    c = Cluster(tmp_path)
    c.start()
    from distributed import Client

    try:
        with Client(c.address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
            yield c, client
    finally:
        c.close()


def errors(result) -> dict[tuple[str, int], float]:
    key = result.case.error_key
    return {(r["series"], r[result.case.parameter]): r[key] for r in result.table}


def test_study_on_a_cluster_survives_a_killed_worker(cluster) -> None:
    c, client = cluster
    study = engine.load_case({**long_study("cluster", values=8, series=2), "problem": "study"})
    local = engine.run_study(study)
    by_worker = {info["name"]: addr for addr, info in client.scheduler_info()["workers"].items()}
    killed: dict[str, list] = {}

    def progress(p) -> None:
        done = p.step
        if not killed and done >= 2:
            busy = client.processing()
            victim = max(by_worker, key=lambda name: len(busy.get(by_worker[name], ())))
            killed[victim] = list(busy.get(by_worker[victim], ()))
            c.kill("worker" + victim[1:])

    remote = engine.run_study(study, progress, engine.DaskExecutor(client, key_prefix="kill"))
    assert killed, "the study finished before a worker could be killed"
    ((victim, lost),) = killed.items()
    assert lost, f"{victim} had no task when it was killed"
    deadline = time.monotonic() + 30
    while len(client.scheduler_info()["workers"]) != 1 and time.monotonic() < deadline:
        time.sleep(0.2)
    assert len(client.scheduler_info()["workers"]) == 1  # the cluster lost the worker
    assert errors(remote) == pytest.approx(errors(local), rel=1e-12, abs=0.0)
    assert [r["order"] for r in remote.table] == pytest.approx(
        [r["order"] for r in local.table], rel=1e-10, nan_ok=True
    )


SMALL = {
    "name": "small",
    "problem": "study",
    "base": {"problem": "reconstruction"},
    "values": [16, 24, 32],
    "series": [{"label": "csph", "overrides": {}}, {"label": "mls", "overrides": {"fit": "mls"}}],
}


def test_cli_run_with_dask_gives_the_local_table(cluster, tmp_path: Path) -> None:
    c, _ = cluster
    case = tmp_path / "small.toml"
    case.write_text(
        'name = "small"\nproblem = "study"\nvalues = [16, 24, 32]\n[base]\nproblem = '
        '"reconstruction"\n[[series]]\nlabel = "csph"\n[[series]]\nlabel = "mls"\n'
        '[series.overrides]\nfit = "mls"\n'
    )
    out = {}
    for name, extra in (("dask", ["--dask", c.address]), ("local", [])):
        folder = tmp_path / name
        subprocess.run(
            [sys.executable, "-m", "wenosph", "run", str(case), "--out", str(folder), "--quiet"]
            + extra,
            env=_env(),
            check=True,
            timeout=300,
        )
        out[name] = list(csv.DictReader((folder / "table.csv").open()))
    keep = ("series", "n", "l2", "linf", "order")
    assert [{k: r[k] for k in keep} for r in out["dask"]] == [
        {k: r[k] for k in keep} for r in out["local"]
    ]


def test_service_worker_sends_a_study_to_the_cluster(cluster, tmp_path: Path) -> None:
    c, _ = cluster
    settings = fast_settings(tmp_path / "data", executor="dask", dask_scheduler=c.address)
    workers = Workers(tmp_path)
    try:
        from service.app import create_app

        with TestClient(create_app(settings)) as client:
            workers.start(settings)
            job = submit(client, "study", {k: v for k, v in SMALL.items() if k != "problem"})
            info = wait_status(client, job["jobID"])
            assert info["status"] == "successful", (info, workers.logs())
            table = client.get(f"/jobs/{job['jobID']}/results").json()["table"]
    finally:
        workers.close()
    assert "runs sent to Dask (tcp://127.0.0.1" in workers.logs()
    local = engine.run_study(engine.load_case(SMALL))
    assert {(r["series"], r["n"]): r["l2"] for r in table} == errors(local)
