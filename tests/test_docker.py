"""The compose deployment, built and exercised: docs/service.md's curl session against it, the
Numba cache of the image used by the worker, the health checks of both services, and a worker
process killed mid-job (its container brought back by the restart policy).

Marked ``docker`` (minutes: it builds the image), run with ``python -m pytest -m docker``. Needs a
running Docker engine (Debian: apt-get install -y docker.io docker-compose, then dockerd). The
base image is pulled, or else built from Debian's packages by docker/build-base-image.sh; the
Python packages come from a local wheelhouse (docker/fetch-wheels.sh) unless
WENOSPH_DOCKER_WHEELS=0, so the build needs no network inside the containers. Measured times are
printed and written to ``docker-times.json`` in the test's folder.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import httpx
import pytest
from web_helpers import free_port

ROOT = Path(__file__).resolve().parents[1]
BASE_IMAGE = re.search(r"^ARG BASE_IMAGE=(\S+)", (ROOT / "Dockerfile").read_text(), re.M).group(1)
pytestmark = pytest.mark.docker


def run(cmd, env=None, timeout=1800, check=True, **kw) -> subprocess.CompletedProcess:
    p = subprocess.run(
        cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout, **kw
    )
    if check and p.returncode != 0:
        raise AssertionError(
            f"{cmd} failed ({p.returncode}):\n{p.stdout[-4000:]}\n{p.stderr[-4000:]}"
        )
    return p


def compose_command() -> list[str]:
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    return ["docker", "compose"]


@pytest.fixture(scope="module")
def deployment(tmp_path_factory):
    if shutil.which("docker") is None or run(["docker", "info"], check=False).returncode:
        pytest.skip(
            "no running Docker engine (apt-get install -y docker.io docker-compose; dockerd)"
        )
    times: dict[str, float | str] = {}
    if run(["docker", "image", "inspect", BASE_IMAGE], check=False).returncode:
        if run(["docker", "pull", BASE_IMAGE], check=False, timeout=600).returncode:
            if shutil.which("debootstrap") is None:
                pytest.skip(f"{BASE_IMAGE} cannot be pulled and debootstrap is missing")
            t0 = time.monotonic()
            run(["bash", "docker/build-base-image.sh", BASE_IMAGE])
            times["stand-in base image build (s)"] = round(time.monotonic() - t0, 1)
    folder = tmp_path_factory.mktemp("docker")
    port = free_port()
    project = f"wenosphtest{os.getpid()}"
    env = {
        **os.environ,
        "WENOSPH_PUBLISH_PORT": str(port),
        # a killed worker's job is re-queued after this lease (the default is 60 s)
        "WENOSPH_LEASE_SECONDS": "8",
        "WENOSPH_HEARTBEAT_SECONDS": "1",
    }
    if os.environ.get("WENOSPH_DOCKER_WHEELS", "1") != "0":
        run(["bash", "docker/fetch-wheels.sh"])
        env["PIP_NO_INDEX"] = "1"
    compose = [*compose_command(), "-p", project]
    t0 = time.monotonic()
    build = run([*compose, "build"], env=env)
    times["image build (s)"] = round(time.monotonic() - t0, 1)
    m = re.search(r"Sending build context to Docker daemon\s+(\S+)", build.stdout + build.stderr)
    if m:
        times["build context"] = m.group(1)
    try:
        t0 = time.monotonic()
        run([*compose, "up", "-d"], env=env, timeout=600)
        base = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:
            try:
                h = httpx.get(base + "/health", timeout=3).json()
                if h["workers"] >= 1:
                    break
            except (httpx.HTTPError, ValueError):
                pass
            time.sleep(0.5)
        else:
            raise AssertionError("the deployment did not report a worker within 180 s")
        times["compose up to a worker seen (s)"] = round(time.monotonic() - t0, 1)
        yield {"compose": compose, "env": env, "base": base, "folder": folder, "times": times}
    finally:
        logs = run([*compose, "logs", "--no-color"], env=env, check=False)
        (folder / "compose.log").write_text(logs.stdout + logs.stderr)
        run([*compose, "down", "-v", "--remove-orphans"], env=env, check=False, timeout=300)
        (folder / "docker-times.json").write_text(json.dumps(times, indent=1))
        print("\nmeasured:", json.dumps(times, indent=1), "\nfolder:", folder)


def container(d, service: str) -> str:
    return run([*d["compose"], "ps", "-q", service], env=d["env"]).stdout.split()[0]


def numba_cache(d) -> list[str]:
    """Every file of the worker's Numba cache with its modification time."""
    cmd = 'find "$NUMBA_CACHE_DIR" -type f -printf "%P %T@\\n" | sort'
    out = run(["docker", "exec", container(d, "worker"), "sh", "-c", cmd]).stdout
    return out.splitlines()


def readme_session() -> str:
    text = (ROOT / "docs" / "service.md").read_text()
    start = text.index("A session to paste")
    return re.search(r"```sh\n(.*?)```", text[start:], re.S).group(1)


def test_readme_session_against_the_deployment(deployment) -> None:
    d = deployment
    before = numba_cache(d)
    assert any(".nbc " in line for line in before), before[:5]
    script = readme_session().replace("BASE=http://127.0.0.1:8000", f"BASE={d['base']}")
    work = d["folder"] / "session"
    work.mkdir()
    t0 = time.monotonic()
    p = subprocess.run(
        ["bash", "-e", "-c", script], cwd=work, capture_output=True, text=True, timeout=900
    )
    d["times"]["curl session (s)"] = round(time.monotonic() - t0, 1)
    out = p.stdout
    (d["folder"] / "session.out").write_text(out + "\n--- stderr\n" + p.stderr)
    assert p.returncode == 0, out[-3000:] + p.stderr[-3000:]
    assert "HTTP/1.1 201 Created" in out and "successful 100 %" in out
    assert "saved vortex20-pressure_profile.png" in out
    assert (work / "vortex20.h5").stat().st_size > 10_000
    assert "p_hat" in out and '"field":"inputs.resolution"' in out.replace(" ", "")
    job = json.loads((work / "submit.txt").read_text().splitlines()[-1])
    info = httpx.get(f"{d['base']}/jobs/{job['jobID']}").json()
    start = info["started"]
    d["times"]["first job: submitted to successful (s)"] = round(
        _seconds(info["finished"]) - _seconds(info["created"]), 2
    )
    d["times"]["first job: worker message"] = info["message"]
    assert start is not None and info["attempts"] == 1
    # the worker loaded the kernels compiled into the image: its Numba cache is unchanged
    assert numba_cache(d) == before
    # the web pages and the documentation's assets are in the image too
    page = httpx.get(f"{d['base']}/ui/jobs/{job['jobID']}")
    assert page.status_code == 200 and "pressure_profile.png" in page.text
    assert httpx.get(f"{d['base']}/docs/static/swagger-ui-bundle.js").status_code == 200


def _seconds(iso: str) -> float:
    from datetime import datetime

    return datetime.fromisoformat(iso.replace("Z", "+00:00")).timestamp()


def health_of(d, service: str) -> str:
    fmt = "{{if .State.Health}}{{.State.Health.Status}}{{else}}none{{end}}"
    return run(["docker", "inspect", "--format", fmt, container(d, service)]).stdout.strip()


def test_both_services_have_health_checks_from_the_heartbeat(deployment) -> None:
    """The API's health check is /health (200 only when not degraded: a worker reporting, the
    database whole, the data directory writable); the worker's is its own heartbeat."""
    d = deployment
    image = run(
        ["docker", "image", "inspect", "wenosph:latest", "--format", "{{json .Config.Healthcheck}}"]
    ).stdout.strip()
    assert image == "null"  # the image runs both: the compose file gives each its check
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        states = {s: health_of(d, s) for s in ("api", "worker")}
        if states == {"api": "healthy", "worker": "healthy"}:
            break
        time.sleep(1)
    assert states == {"api": "healthy", "worker": "healthy"}, states
    assert httpx.get(d["base"] + "/health").json()["status"] == "ok"


def restarts(d, service: str) -> int:
    fmt = "{{.RestartCount}}"
    return int(run(["docker", "inspect", "--format", fmt, container(d, service)]).stdout)


def test_a_killed_worker_container_is_brought_back_and_finishes_the_job(deployment) -> None:
    """The worker process is killed (SIGKILL, as the kernel's OOM killer does): its container
    ends, the restart policy brings it back, and the job is finished by the new worker after
    the lease, with no one starting anything. (/health stays "ok" here: the new worker reports
    within the lease; /health without a worker is tested in test_service_hardening.py.)"""
    d = deployment
    with httpx.Client(base_url=d["base"], timeout=30) as c:
        r = c.post(
            "/processes/vortex/execution",
            json={"inputs": {"name": "killed", "resolution": 40, "outputs": [1.0]}},
        )
        assert r.status_code == 201, r.text
        job = r.json()["jobID"]
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            info = c.get(f"/jobs/{job}").json()
            if info["status"] == "running" and info["progress"] >= 5:
                break
            time.sleep(0.2)
        else:
            raise AssertionError(f"job never ran: {info}")
        before = restarts(d, "worker")
        worker = container(d, "worker")
        # the worker is the child of the container's init (PID 1): SIGKILL it from inside
        run(["docker", "exec", worker, "sh", "-c", "kill -9 $(cat /proc/1/task/1/children)"])
        t0 = time.monotonic()
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline:
            info = c.get(f"/jobs/{job}").json()
            if info["status"] in ("successful", "failed", "dismissed"):
                break
            time.sleep(0.5)
        d["times"]["killed worker: to the job's success, restarted by the policy (s)"] = round(
            time.monotonic() - t0, 1
        )
        assert info["status"] == "successful" and info["attempts"] == 2, info
        assert restarts(d, "worker") == before + 1
        assert c.get(f"/jobs/{job}/files/result.h5").status_code == 200
        deadline = time.monotonic() + 120
        while health_of(d, "worker") != "healthy" and time.monotonic() < deadline:
            time.sleep(1)
        assert health_of(d, "worker") == "healthy"
