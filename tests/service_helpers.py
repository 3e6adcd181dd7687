"""Helpers of the job-service tests: fast settings, worker subprocesses, polling."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from service.settings import Settings

ROOT = Path(__file__).resolve().parents[1]

# short leases so that a killed worker's job is re-queued within seconds
FAST = {
    "heartbeat_seconds": 0.3,
    "lease_seconds": 3.0,  # ten heartbeats: a loaded machine does not lose leases
    "poll_seconds": 0.1,
    "progress_seconds": 0.1,
    "warmup": False,  # the tests that measure it turn it on
}
#: the header of a JSON body (the execute routes answer 415 without it)
JSON_BODY = {"Content-Type": "application/json"}
# wait long enough for a first Numba compilation in a fresh checkout (no cache yet)
TIMEOUT = 240.0


def fast_settings(data_dir: Path, **over: Any) -> Settings:
    return Settings(data_dir=data_dir, **{**FAST, **over})


def worker_env(settings: Settings, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("WENOSPH_")}
    for name, value in settings.model_dump().items():
        if value is None:
            continue
        if name == "token":
            value = value.get_secret_value()
        env[f"WENOSPH_{name.upper()}"] = str(value)
    env["NUMBA_NUM_THREADS"] = "1"  # two cores: tests run workers side by side
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.update(extra)
    return env


class Workers:
    """Worker subprocesses of one test, each logging to a file; all killed at teardown."""

    def __init__(self, log_dir: Path):
        self.log_dir = log_dir
        self.procs: list[tuple[subprocess.Popen, Path]] = []

    def start(self, settings: Settings, **env: str) -> subprocess.Popen:
        log = self.log_dir / f"worker-{len(self.procs)}.log"
        fh = open(log, "w")  # noqa: SIM115 - closed with the process at teardown
        p = subprocess.Popen(
            [sys.executable, "-m", "service.worker"],
            env=worker_env(settings, **env),
            cwd=ROOT,
            stdout=fh,
            stderr=subprocess.STDOUT,
        )
        fh.close()
        self.procs.append((p, log))
        return p

    def log(self, p: subprocess.Popen) -> str:
        return next(path for q, path in self.procs if q is p).read_text()

    def logs(self) -> str:
        return "\n".join(path.read_text() for _, path in self.procs)

    def stop(self, p: subprocess.Popen, timeout: float = 30.0) -> int:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
        return p.wait(timeout)

    def close(self) -> None:
        for p, _ in self.procs:
            if p.poll() is None:
                p.kill()
            p.wait(10)


def wait_status(
    client: Any,
    job_id: str,
    statuses: tuple[str, ...] = ("successful", "failed", "dismissed"),
    timeout: float = TIMEOUT,
    until: Any = None,
    headers: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Poll a job until its status is one of ``statuses`` (or ``until(info)`` is true)."""
    deadline = time.monotonic() + timeout
    info: dict[str, Any] = {}
    while time.monotonic() < deadline:
        info = client.get(f"/jobs/{job_id}", headers=headers or {}).json()
        if until(info) if until else info["status"] in statuses:
            return info
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} still {info.get('status')} after {timeout} s: {info}")


def submit(client: Any, process: str, inputs: dict[str, Any], **kw: Any) -> dict[str, Any]:
    r = client.post(f"/processes/{process}/execution", json={"inputs": inputs}, **kw)
    assert r.status_code == 201, r.text
    return r.json()


def long_study(name: str = "long", values: int = 12, series: int = 2) -> dict[str, Any]:
    """A reconstruction study of a few seconds, with progress between its runs."""
    fits = ["csph", "mls"]
    return {
        "name": name,
        "base": {"problem": "reconstruction", "layout": "perturbed"},
        "values": [150 + 10 * k for k in range(values)],
        "series": [
            {"label": f"s{k}", "overrides": {"fit": fits[k % 2], "seed": k}} for k in range(series)
        ],
    }


class LiveServer:
    """An application served by uvicorn on 127.0.0.1 in a thread of this process (a real
    HTTP/1.1 server: keep-alive, Content-Length, connection resets are real)."""

    def __init__(self, app: Any):
        import socket

        import uvicorn

        with socket.socket() as sk:
            sk.bind(("127.0.0.1", 0))
            self.port = sk.getsockname()[1]
        self.base = f"http://127.0.0.1:{self.port}"
        config = uvicorn.Config(app, host="127.0.0.1", port=self.port, log_level="warning")
        self.server = uvicorn.Server(config)
        self.thread: Any = None

    def __enter__(self) -> LiveServer:
        import threading

        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started:
            assert time.monotonic() < deadline and self.thread.is_alive(), "server did not start"
            time.sleep(0.02)
        return self

    def __exit__(self, *exc: Any) -> None:
        self.server.should_exit = True
        self.thread.join(30)


def exchange(port: int, requests: list[bytes], timeout: float = 30.0) -> list[tuple[int, bytes]]:
    """Send raw HTTP/1.1 requests one after the other on ONE connection; (status, body) of each.

    Raises ConnectionError if the server closes the connection before the last answer: the
    keep-alive connection did not stay usable.
    """
    import socket

    out = []
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as sk:
        buf = b""
        for req in requests:
            sk.sendall(req)
            while b"\r\n\r\n" not in buf:
                chunk = sk.recv(65536)
                if not chunk:
                    raise ConnectionError(f"closed after {len(out)} answers")
                buf += chunk
            head, _, buf = buf.partition(b"\r\n\r\n")
            lines = head.decode("latin-1").split("\r\n")
            status = int(lines[0].split()[1])
            length = next(
                int(v)
                for k, _, v in (x.partition(":") for x in lines[1:])
                if k.strip().lower() == "content-length"
            )
            while len(buf) < length:
                chunk = sk.recv(65536)
                if not chunk:
                    raise ConnectionError(f"closed inside answer {len(out) + 1}")
                buf += chunk
            out.append((status, buf[:length]))
            buf = buf[length:]
    return out


def http_request(method: str, path: str, body: bytes = b"", **headers: str) -> bytes:
    """A raw HTTP/1.1 request (keep-alive) with a JSON body."""
    lines = [f"{method} {path} HTTP/1.1", "Host: 127.0.0.1"]
    if body or method in ("POST", "PUT"):
        lines += ["Content-Type: application/json", f"Content-Length: {len(body)}"]
    lines += [f"{k.replace('_', '-')}: {v}" for k, v in headers.items()]
    return ("\r\n".join(lines) + "\r\n\r\n").encode() + body


class ServeProcess:
    """``wenosph serve`` as a subprocess on a free port of 127.0.0.1, logging to a file."""

    def __init__(self, settings: Settings, log: Path, **env: str):
        import socket

        with socket.socket() as sk:
            sk.bind(("127.0.0.1", 0))
            self.port = sk.getsockname()[1]
        self.base = f"http://127.0.0.1:{self.port}"
        fh = open(log, "w")  # noqa: SIM115 - the process holds it
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "wenosph", "serve"],
            env=worker_env(settings, WENOSPH_PORT=str(self.port), **env),
            cwd=ROOT,
            stdout=fh,
            stderr=subprocess.STDOUT,
        )
        fh.close()

    def stop(self, timeout: float = 30.0) -> int:
        """SIGTERM (serve stops its workers), then kill if it is still there."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait(10)


def serve_process(settings: Settings, log: Path, **env: str) -> ServeProcess:
    return ServeProcess(settings, log, **env)


def wait_healthy(client: Any, log: Path, workers: int = 1, timeout: float = 60.0) -> None:
    """Until /health answers with ``workers`` workers seen."""
    import httpx

    deadline = time.monotonic() + timeout
    while True:
        try:
            if client.get("/health").json()["workers"] == workers:
                return
        except httpx.TransportError:
            pass
        assert time.monotonic() < deadline, log.read_text()
        time.sleep(0.1)
